#!/usr/bin/env bash
# The multi-task control with a step size of its own (README.md, "The control with a step size of its own"): for
# the control's seed SEED, adapt with inner steps of 0.03, 0.01 and 0.003 (0.1, MAML's, is its final evaluation's)
# on training and held-out tasks alike, choose the size with the highest mean success over k=1..3 on the training
# tasks (ties: the larger), and write the choice to OUT/chosen.json. Held-out tasks play no part in the choice; their
# numbers for the sizes not chosen show how much it mattered. Each evaluation uses the run's own seed, so its tasks and
# resets are those of the run's final evaluation, and OUT/inner-lr-<size>/ is a run directory that a study aggregates
# (ml10-maml study --aggregate; publish.sh aggregates the chosen sizes' directories over the seeds).
#   SEED=0 OUT=<dir> [MODEL=<model.zip>] ./control_step_size.sh
set -eu
SEED=${SEED:?the control seed whose model to evaluate}
OUT=${OUT:?a directory for the evaluations, e.g. control-step-size-seed$SEED beside this file}
PY=${PY:-/work/main/.venv/bin/python}
M=${MODEL:-$(cd "$(dirname "$0")" && pwd)/multitask-seed-$SEED/model.zip}  # default: the published seed run's
SIZES="0.03 0.01 0.003"
for lr in $SIZES; do
  [ -f $OUT/inner-lr-$lr/final_evaluation.json ] || $PY -m sb3_maml.app.cli evaluate $M --seed $SEED --inner-lr $lr \
    --env ML10-test-v0 --train-env ML10-train-v0 --out $OUT/inner-lr-$lr
done
$PY - $OUT $SIZES <<'PY'
import json, os, sys
import numpy as np
out, sizes = sys.argv[1], sys.argv[2:]
def score(size, split):  # mean success (%) over k = 1..3
    final = json.load(open(f"{out}/inner-lr-{size}/final_evaluation.json"))
    return 100 * float(np.asarray(final[split]["maml"]["success"]).mean(axis=0)[1:].mean())
scores = {size: {split: score(size, split) for split in ("train", "test")} for size in sizes}
chosen = max(sizes, key=lambda size: (scores[size]["train"], float(size)))
choice = {"rule": "highest mean success over k=1..3 on the training tasks; ties: the larger size",
          "mean_success_k1_to_3_percent": scores, "chosen": chosen}
with open(f"{out}/chosen.json.tmp", "w") as f:  # the sweep's end marker: written whole or not at all
    json.dump(choice, f, indent=1)
os.replace(f"{out}/chosen.json.tmp", f"{out}/chosen.json")
print(f"chosen on training tasks: {chosen} ({json.dumps(scores)})")
PY
