"""
Run a benchmark profile: a matrix of (task, row = algorithm and teacher, seed) cells, each an rl-zoo3 training
run through ``sb3_cair.train`` with periodic evaluation, written under ``<results>/<profile>/``.

    python benchmarks/run.py quick                      # the whole matrix, 3 seeds (about two hours here)
    python benchmarks/run.py smoke --results /tmp/bench  # seconds; used by the tests
    python benchmarks/run.py quick --only rpm/cair-push rpm/sac --seeds 0 1

A finished cell (``cell.json`` with ``"status": "done"``) is never rerun, so a profile can be completed over several
sittings. A cell left unfinished (interrupted) resumes from its last checkpoint where its profile takes them (the
long ones: every 10,000 steps, with ``sb3_cair.train --exact-resume``, so that the resumed cell makes the same
evaluations as one that ran through); otherwise, or without a checkpoint yet, it is deleted and run again from
scratch. A done cell's checkpoints are deleted (they hold the replay buffers: hundreds of MB). Cells run in
parallel, up to ``--jobs`` (default: the number of cores), each with one torch thread. Every algorithm of a
task gets the same seeds, steps and evaluation schedule.

On a Ray cluster (``pip install -e ".[cluster]"`` on every node), the same cells as Ray tasks, one CPU each:

    python benchmarks/run.py quick --backend ray --address auto      # the cluster this machine belongs to
    python benchmarks/run.py quick --backend ray --address ray://head:10001 --gpus-per-cell 0.25

A cell's files come back to this machine's results folder (or, with ``--shared-results``, workers write them
into a folder every node sees at the same path); resuming, progress and the report are as with the local backend.
A cell lost with its worker or node is rerun (``--retries``); a killed driver leaves its cells unfinished, to be
rerun when it is started again. Ray runs workers at niceness 15: a cell records its niceness in ``cell.json``
(start the nodes with ``RAY_worker_niceness=0`` for cells at normal priority on machines shared with other work).

In a sitting of limited length (a session, a cluster allocation), ``--time-limit 2h30m`` starts only the cells
that should finish in time, by the seconds per step of the same row's finished cells (the slowest one, in this
profile's folder if it has any, else in another profile's with the same step budget, else in any other); a cell
with no finished cell to go by is started.
Cells already running are never stopped; those not started are listed and left for the next sitting.

Then: ``python benchmarks/summarize.py <results>/<profile>``.

The runner itself is the package ``benchmarks/runner/`` (its docstring says which module holds what).
"""

import sys

from runner.cli import main

if __name__ == "__main__":
    sys.exit(main(description=__doc__))
