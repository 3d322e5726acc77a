#!/usr/bin/env bash
# The multi-task control's own step size, seed 0 (docs/runs/2026-12-17-tuned-study/README.md): chosen on training
# tasks by the mean success over k=1..3 among 0.03, 0.01 and 0.003 (0.1, MAML's, is its final evaluation's), then
# scored on held-out tasks with the chosen one. Ran on 2026-12-18 05:00-05:10 UTC with an export of 31707f7.
#   OUT=<dir> ./run.sh
set -eu
OUT=${OUT:?a directory for the evaluations}
PY=${PY:-/work/main/.venv/bin/python}
M=$(cd "$(dirname "$0")/.." && pwd)/multitask-seed-0/model.zip
for lr in 0.03 0.01 0.003; do
  $PY -m sb3_maml.app.cli evaluate $M --env ML10-train-v0 --inner-lr $lr --out $OUT/train-$lr
done
$PY -m sb3_maml.app.cli evaluate $M --env ML10-test-v0 --inner-lr 0.003 --out $OUT/test-0.003
