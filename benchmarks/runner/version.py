"""Which sb3-cair a process imports: the one code-version function of the benchmarks."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path


def installed_package_folder() -> Path | None:
    """The folder of the ``sb3_cair`` this interpreter imports (a checkout's, or the installed package's)."""
    spec = importlib.util.find_spec("sb3_cair")
    return Path(spec.origin).parent if spec is not None and spec.origin else None


def code_version() -> str:
    """
    The sb3-cair this interpreter imports: its git commit (short; ``+changes`` if ``sb3_cair/`` differs from it)
    when it is a checkout, else ``sb3-cair <version>``; ``?`` if it cannot be imported.
    """
    package = installed_package_folder()
    if package is None:
        return "?"
    git = ["git", "-C", str(package.parent)]
    try:
        commit = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False)
        changed = subprocess.run([*git, "status", "--porcelain", "--", "sb3_cair"], capture_output=True, text=True,
                                 check=False)  # fmt: skip
    except OSError:
        commit = None
    if commit is not None and commit.returncode == 0 and commit.stdout.strip():
        return commit.stdout.strip() + ("+changes" if changed.stdout.strip() else "")
    version = package / "version.txt"
    return "sb3-cair " + version.read_text().strip() if version.exists() else "?"
