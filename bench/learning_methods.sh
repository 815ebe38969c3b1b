#!/usr/bin/env bash
# One button-press learning curve per method (seed 0, 1 expert demonstration, the oracle),
# each appended to bench/results/learning_methods.jsonl; a method already there is skipped, so
# the script resumes where it stopped. Usage: bench/learning_methods.sh [STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-20000}
OUT=bench/results/learning_methods.jsonl
for m in ailp airl pebble bc-pebble drex-pebble sac; do
  if [ -f "$OUT" ] && grep -q "\"method\": \"$m\", .*\"steps\": $STEPS," "$OUT"; then continue; fi
  rm -rf "runs/bench-methods/button-press-$m-d1e-s0"
  MUJOCO_GL=egl .venv/bin/python bench/learning.py --method "$m" --steps "$STEPS" --eval-interval 5000 \
    --run-root runs/bench-methods --results "$OUT"
done
.venv/bin/python bench/learning.py --summary --results "$OUT"
