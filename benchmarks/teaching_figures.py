"""
The teaching guide's two pictures, from a real session: ``python -m sb3_cair.teach`` run as a person runs it, its page
open in headless chromium (Playwright), and at the end a screenshot of the page (the live view beside the same entry
without a teacher) and the session's ``summary.png``.

    python benchmarks/teaching_figures.py --env BipedalWalker-v3 -n 3000 --out docs/_static

The presses are scripted, not a person's judgement: good and bad alternately every ``--press-every`` seconds, held
for a stretch in toggle mode in the middle, so that the pictures show every kind of mark. The images say what the
page and the summary look like, not what teaching achieves. Needs Debian's chromium and the tests extra.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="BipedalWalker-v3")
    parser.add_argument("-n", type=int, default=3000, help="the session's steps")
    parser.add_argument("--pace", type=float, default=30.0, help="steps per second")
    parser.add_argument("--press-every", type=float, default=2.0, help="seconds between scripted presses")
    parser.add_argument("--out", type=Path, default=Path("docs/_static"))
    args = parser.parse_args(argv)
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("teaching_figures.py needs Debian's chromium: apt-get install -y chromium")
    runs = Path("/tmp") / f"teaching_figures_{int(time.time())}"
    command = [sys.executable, "-m", "sb3_cair.teach", "--env", args.env, "-n", str(args.n), "--steps-per-second",
               str(args.pace), "--port", "0", "--seed", "0", "--out", str(runs), "--checkpoint-every", "0"]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert process.stdout is not None
    line = process.stdout.readline()
    while not line.startswith("Teach at "):  # (the live settings are printed first)
        if not line:
            raise SystemExit(f"the session did not start: {process.communicate()[0][-2000:]}")
        line = process.stdout.readline()
    url = line.split()[2]
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.env.split("-")[0].lower()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1100, "height": 1000})
        page.goto(url)
        page.wait_for_function("() => window.teachingPage.controls", timeout=60_000)
        page.keyboard.press(" ")  # start
        started, value, held = time.monotonic(), 1, False
        seconds = args.n / args.pace
        while process.poll() is None:
            elapsed = time.monotonic() - started
            if not held and elapsed > 0.4 * seconds:  # a stretch held in toggle mode, once
                held = True
                page.keyboard.press("t")
                page.keyboard.press("k")
                page.wait_for_timeout(int(0.1 * seconds * 1000))
                page.keyboard.press("c")
                page.keyboard.press("t")
            page.keyboard.press("k" if value > 0 else "j")
            value = -value
            if elapsed > 0.9 * seconds:
                page.screenshot(path=str(args.out / f"teaching_page_{stem}.png"), full_page=True)
            page.wait_for_timeout(int(args.press_every * 1000))
        browser.close()
    output = process.communicate(timeout=120)[0]
    (run_dir,) = runs.iterdir()
    shutil.copy(run_dir / "summary.png", args.out / f"teaching_summary_{stem}.png")
    summary = json.loads((run_dir / "summary.json").read_text())
    print(output[-2000:])
    print(json.dumps({k: summary[k] for k in ("steps", "presses", "episodes", "updates_per_step")}))
    print(f"wrote {args.out / f'teaching_page_{stem}.png'} and {args.out / f'teaching_summary_{stem}.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
