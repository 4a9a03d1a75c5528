#!/usr/bin/env bash
# Run every line of a sweep file as `python benchmarks/teach_learning.py <line> <extra args>`, two at a time.
#   bash benchmarks/sweeps/run_sweep.sh benchmarks/sweeps/teach_oracle.txt --steps 10000 --seed 0
set -euo pipefail
cd "$(dirname "$0")/../.."
sweep=$1; shift
extra="$*"
grep -v '^#' "$sweep" | grep -v '^$' | xargs -P "${JOBS:-2}" -I{} sh -c \
  "OMP_NUM_THREADS=1 python benchmarks/teach_learning.py {} $extra > /dev/null 2>&1 || echo 'FAILED: {}'"
