"""Shared by the benchmark scripts: what machine and versions a result came from, and writing it."""

from __future__ import annotations

import json
import os
import platform
import time
from typing import Any

from runner.version import code_version

__all__ = ["code_version", "cpu_name", "load_cair_to_act", "machine", "write_result"]


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    return {
        "processor": cpu_name(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "date": time.strftime("%Y-%m-%d"),
    }


def write_result(path: str, result: dict[str, Any], show: list[str]) -> None:
    """Write ``result`` (with the machine added) as JSON to ``path`` and print the ``show`` keys."""
    result = {**result, "machine": machine()}
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "w") as f:
        json.dump(result, f, indent=2)
    print(json.dumps({k: result[k] for k in show}, indent=2))


def load_cair_to_act(model_path: Any, env: Any) -> Any:
    """A saved CAIR model that only acts: loaded with its env (a model trained with ``HerReplayBuffer`` needs one to
    load), on the CPU, with no room for replay."""
    from sb3_cair import CAIR

    return CAIR.load(model_path, env=env, device="cpu", buffer_size=1, teach_buffer_size=1)
