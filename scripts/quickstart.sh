#!/usr/bin/env bash
# Install sb3-cair into .venv (if needed), train CAIR on its default task with its default teacher,
# save the model and plot the learning curve under quickstart_output/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
. .venv/bin/activate
python -m sb3_cair.quickstart "$@"
