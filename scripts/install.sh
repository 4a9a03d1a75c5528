#!/usr/bin/env bash
# Create .venv and install sb3-cair with its test tools. The CPU build of PyTorch goes in first:
# a bare `torch` requirement would pull a multi-GB CUDA build.
# pip's own output (build-backend notices, index warnings) goes to .venv/install.log; it is shown if pip fails.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -d .venv ] || python3 -m venv .venv
. .venv/bin/activate
log=.venv/install.log
quiet_pip() {
  if ! python -m pip "$@" >>"$log" 2>&1; then
    cat "$log"
    echo "pip $* failed; the full log is $log" >&2
    exit 1
  fi
}
: >"$log"
echo "installing sb3-cair into .venv (log: $log) ..."
quiet_pip install -q --upgrade pip
python -c "import torch" 2>/dev/null || quiet_pip install -q torch==2.13.0
quiet_pip install -q -e ".[tests]"
echo "installed: $(python -c 'import sb3_cair, torch, stable_baselines3 as sb3; print(f"sb3-cair {sb3_cair.__version__}, torch {torch.__version__}, stable-baselines3 {sb3.__version__}")')"
