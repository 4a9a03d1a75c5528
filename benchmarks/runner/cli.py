"""The command line of ``benchmarks/run.py`` (its docstring is the guide), and the loop that runs a profile."""

from __future__ import annotations

import argparse
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

from .backend import Backend
from .cell import Cell, estimate_seconds, make_cells
from .local import LocalBackend, default_jobs
from .profiles import PROFILES
from .ray_backend import RayBackend

DEFAULT_RESULTS = Path(__file__).resolve().parents[1] / "results"


def fmt_time(seconds: float) -> str:
    seconds = round(seconds)
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def progress(
    running: list[tuple[Cell, int, float]],
    waiting: int,
    queued_steps: int,
    done: int,
    total: int,
    t0: float,
    resumed_at: dict[str, int] | None = None,
) -> str:
    """
    A progress report: cells done, each running cell's (cell, steps so far, seconds so far), and an ETA. A cell that
    resumed from a checkpoint counts its speed from the step it resumed at (``resumed_at``, by label), not from 0.
    """
    lines = [f"[{fmt_time(time.time() - t0)}] cells done {done}/{total}, running {len(running)}, waiting {waiting}"]
    rates = []
    for cell, steps, elapsed in running:
        made = steps - (resumed_at or {}).get(cell.label, 0)
        rate = made / elapsed if elapsed > 0 and made > 0 else 0.0
        rates.append(rate)
        left = (cell.budget.steps - steps) / rate if rate > 0 else float("nan")
        eta = fmt_time(left) if left == left else "?"
        lines.append(
            f"    {cell.label:32s} {steps:>8,}/{cell.budget.steps:,} steps "
            f"({100 * steps / cell.budget.steps:3.0f}%), {fmt_time(elapsed)}, ~{eta} left"
        )
    if rates and waiting and any(rates):
        mean_rate = max(sum(rates) / len(rates), 1e-9)
        queued = queued_steps / mean_rate / max(len(running), 1)
        lines.append(f"    queue: ~{fmt_time(queued)} more at the current speed")
    return "\n".join(lines)


def main(argv: list[str] | None = None, description: str | None = None) -> int:
    parser = argparse.ArgumentParser(description=description or __doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("profile", choices=sorted(PROFILES))
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    parser.add_argument("--jobs", type=int, help="cells at a time (local: default the cores over --threads; ray: default "
                        "as many as the cluster's free CPUs take)")  # fmt: skip
    parser.add_argument("--only", nargs="+", help="rows to run, e.g. rpm/cair-push bw/sac")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads per cell (default 1, as every profile has run): more for a cell run alone, e.g. so that a "
        "long cell ends within a sitting (BipedalWalker-v3's CAIR runs 1.4 times as fast on 2 threads, RESULTS.md 18); "
        "--jobs times --threads should not exceed the cores",
    )
    parser.add_argument("--seeds", nargs="+", type=int)
    parser.add_argument("--progress-every", type=float, default=30.0, help="seconds between progress lines")
    parser.add_argument("--dry-run", action="store_true", help="print the cells' commands and exit")
    parser.add_argument(
        "--time-limit",
        help="start only the cells that should finish within this time from now (e.g. 2h30m, 90m, 5400), "
        "by the same row's finished cells; the others are left for the next sitting",
    )
    parser.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local: processes on this machine; ray: one Ray task per cell (pip install -e '.[cluster]')",
    )
    ray_group = parser.add_argument_group("ray backend")
    ray_group.add_argument(
        "--address",
        help="the cluster: 'auto' (the one started on this machine with `ray start`), "
        "'host:port', or 'ray://host:port' (Ray Client); default: start Ray on this machine",
    )
    ray_group.add_argument("--gpus-per-cell", type=float, default=0.0, help="GPUs (or a fraction) each cell reserves")
    ray_group.add_argument(
        "--shared-results",
        action="store_true",
        help="the results folder is at the same path on "
        "every node (a shared filesystem): workers write cells there instead of sending them back",
    )
    ray_group.add_argument("--retries", type=int, default=2,
                           help="times a cell lost with its worker or node is rerun (default 2)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.backend == "local" and (args.address or args.gpus_per_cell or args.shared_results):
        parser.error("--address, --gpus-per-cell and --shared-results are options of --backend ray")
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    if args.threads < 1:
        parser.error(f"--threads must be at least 1, got {args.threads}")
    cores = os.cpu_count() or 1
    if args.backend == "local" and args.jobs is not None and args.jobs * args.threads > cores:
        fits = default_jobs(args.threads)
        parser.error(
            f"--jobs {args.jobs} times --threads {args.threads} is more than this machine's {cores} cores, "
            f"and the cells would slow each other down: use --jobs {fits} (the default with that --threads)"
        )
    if args.gpus_per_cell < 0 or args.retries < 0:
        parser.error("--gpus-per-cell and --retries cannot be negative")
    deadline = None
    if args.time_limit is not None:
        try:
            limit = parse_duration(args.time_limit)
        except ValueError as error:
            parser.error(f"--time-limit: {error}")
        if limit <= 0:
            parser.error(f"--time-limit must be more than zero, got {args.time_limit!r}")
        deadline = time.time() + limit

    results = args.results.resolve()
    cells = make_cells(args.profile, results, args.only, args.seeds, args.threads)
    if args.dry_run:
        for cell in cells:
            print(("[done] " if cell.is_done() else "") + " ".join(cell.command()))
        return 0
    pending = [c for c in cells if not c.is_done()]
    backend = LocalBackend(args) if args.backend == "local" else RayBackend(args)
    print(f"profile {args.profile}: {len(cells)} cells, {len(cells) - len(pending)} already done, {len(pending)} to run, "
          f"{backend.describe()}")  # fmt: skip
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        failed = run_profile(backend, cells, pending, args.progress_every, deadline, lambda c: estimate_seconds(c, results))
    except KeyboardInterrupt:
        for label in backend.stop():
            print(f"stopped {label} (next time it goes on from its last checkpoint, or from scratch without one)")
        return 130
    finally:
        backend.close()
    return 1 if failed else 0


def parse_duration(text: str) -> float:
    """Seconds in ``"5400"``, ``"90m"``, ``"2h"``, ``"2h30m"`` or ``"1.5h"``."""
    import re

    match = re.fullmatch(r"\s*(?:(\d+(?:\.\d+)?)h)?\s*(?:(\d+(?:\.\d+)?)m)?\s*(?:(\d+(?:\.\d+)?)s?)?\s*", text)
    if not text.strip() or match is None:
        raise ValueError(f"a duration like 5400, 90m, 2h or 2h30m, got {text!r}")
    hours, minutes, seconds = (float(group) if group else 0.0 for group in match.groups())
    return 3600 * hours + 60 * minutes + seconds


def run_profile(
    backend: Backend,
    cells: list[Cell],
    pending: list[Cell],
    progress_every: float,
    deadline: float | None = None,
    estimate: Callable[[Cell], float | None] | None = None,
) -> list[str]:
    """
    Run the pending cells on a backend, reporting as they start and end; the labels of the failed ones. With a
    ``deadline`` (a ``time.time()``), a cell is started only if its ``estimate`` (seconds; None: nothing to go by)
    fits before it. The estimate is asked when the cell is due to start, so cells finished meanwhile count.
    """
    done, failed, total = len(cells) - len(pending), [], len(cells)
    t0 = last_report = time.time()
    pending, left = list(pending), []
    resumed_at: dict[str, int] = {}
    while pending or backend.running():
        while pending and backend.has_room():
            cell = pending.pop(0)
            expected = estimate(cell) if deadline is not None and estimate is not None else None
            if deadline is not None and expected is not None and time.time() + expected > deadline:
                left.append(cell.label)
                print(f"later  {cell.label}: about {fmt_time(expected)}, "
                      f"{fmt_time(max(deadline - time.time(), 0))} left", flush=True)  # fmt: skip
                continue
            point = cell.resume_point()
            resumed_at[cell.label] = point[1] if point else 0
            backend.submit(cell)
            estimated = f" (about {fmt_time(expected)})" if expected is not None else ""
            print(f"start  {cell.label}{estimated}", flush=True)
        for cell, ok, seconds in backend.collect(timeout=1.0):
            if ok:
                done += 1
                print(f"done   {cell.label} in {fmt_time(seconds)}", flush=True)
            else:
                failed.append(cell.label)
                print(f"FAILED {cell.label}; see {cell.folder / 'train.log'}", flush=True)
        if time.time() - last_report >= progress_every and backend.running():
            running = backend.progress()
            queued = pending + backend.waiting()
            print(progress(running, len(queued), sum(c.budget.steps for c in queued), done, total, t0, resumed_at), flush=True)
            last_report = time.time()
    print(f"finished: {done}/{total} cells done" + (f", failed: {failed}" if failed else "")
          + (f", left for a later sitting (would not finish in time): {left}" if left else ""))  # fmt: skip
    return failed
