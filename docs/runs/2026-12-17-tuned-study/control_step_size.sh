#!/usr/bin/env bash
# The multi-task control with a step size of its own (README.md, "The control with a step size of its own"): for
# the control's seed SEED, evaluate on training tasks with inner steps of 0.03, 0.01 and 0.003 (0.1, MAML's, is its
# final evaluation's), choose the size with the highest mean success over k=1..3 there (ties: the larger), then
# score that size on held-out tasks. Each evaluation uses the run's own seed, so its tasks and resets are those of
# the run's final evaluation. Seed 0 ran on 2026-12-18 05:00-05:10 UTC with an export of 31707f7.
#   SEED=0 OUT=<dir> [MODEL=<model.zip>] ./control_step_size.sh     (writes OUT/train-<size>, OUT/test-<size>)
set -eu
SEED=${SEED:?the control seed whose model to evaluate}
OUT=${OUT:?a directory for the evaluations, e.g. control-step-size-seed$SEED beside this file}
PY=${PY:-/work/main/.venv/bin/python}
M=${MODEL:-$(cd "$(dirname "$0")" && pwd)/multitask-seed-$SEED/model.zip}  # default: the published seed run's
SIZES="0.03 0.01 0.003"
for lr in $SIZES; do
  [ -f $OUT/train-$lr/final_evaluation.json ] || \
    $PY -m sb3_maml.app.cli evaluate $M --env ML10-train-v0 --seed $SEED --inner-lr $lr --out $OUT/train-$lr
done
chosen=$($PY - $OUT $SIZES <<'PY'
import json, sys
import numpy as np
out, sizes = sys.argv[1], sys.argv[2:]
def score(size):  # mean success over k = 1..3 on the training tasks
    success = np.asarray(json.load(open(f"{out}/train-{size}/final_evaluation.json"))["test"]["maml"]["success"])
    return float(success.mean(axis=0)[1:].mean())
print(max(sizes, key=lambda size: (score(size), float(size))))
PY
)
echo "chosen on training tasks: $chosen"
[ -f $OUT/test-$chosen/final_evaluation.json ] || \
  $PY -m sb3_maml.app.cli evaluate $M --env ML10-test-v0 --seed $SEED --inner-lr $chosen --out $OUT/test-$chosen
