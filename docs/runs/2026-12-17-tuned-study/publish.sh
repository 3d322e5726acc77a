#!/usr/bin/env bash
# Publish every finished seed run of the studies beside this page (tuned-seed-<k>/, multitask-seed-<k>/: without
# checkpoints or tensorboard files), and once every seed of plan.sh has finished, aggregate each study and put the
# paper preset's study, the tuned one and the control (with MAML's step and with the step chosen for each of its seeds
# by control_step_size.sh) side by side (compared/; the tuned one against the own-step control alone in
# compared-own-step/). Safe to run at any stop: unfinished seeds are left to
# save_partial.sh, which runs this first.
#   ./publish.sh        (reads ~/ml10-runs/study-tuned and ~/ml10-runs/study-multitask; OUT= to read elsewhere)
set -eu
PY=${PY:-/work/main/.venv/bin/python}
OUT=$(realpath -m "${OUT:-$HOME/ml10-runs}")  # before the cd below
# from the repository's root, with paths relative to it: the aggregates and the comparison record their runs'
# directories as given, and committed pages must not carry one machine's checkout path
SELF=$(cd "$(dirname "$0")" && pwd)  # this page's folder, whichever way the script was called
cd "$SELF/../../.."
HERE=docs/runs/$(basename "$SELF")
. $HERE/plan.sh
. $HERE/../continue_run.sh
cli() { $PY -m sb3_maml.app.cli "$@"; }
missing=""
for study in tuned multitask; do
  [ $study = tuned ] && seeds=$TUNED_SEEDS || seeds=$MULTITASK_SEEDS
  for seed in $seeds; do
    run=$OUT/study-$study/seed-$seed dest=$HERE/$study-seed-$seed
    if [ ! -f $run/final_evaluation.json ]; then
      [ -f $dest/final_evaluation.json ] || missing="$missing $study-seed-$seed"
      continue
    fi
    publish_run $run $dest
    rm -rf $HERE/partial/study-$study/seed-$seed  # its checkpoint is no longer needed to continue it
  done
done
for run in $OUT/control-step-size-seed*; do  # the control's evaluations with a step size of its own, once the
  # sweep is done (chosen.json): an interrupted one is finished by run_study.sh, not published
  [ -f $run/chosen.json ] || continue
  dest=$HERE/$(basename $run)
  rm -rf $dest && cp -r $run $dest
  echo "published $dest"
done
if [ -n "$missing" ]; then
  echo "not aggregated yet: no final evaluation for$missing (run run_study.sh again)"
  exit 0
fi
for seed in $MULTITASK_SEEDS; do  # the control with the step size chosen for each seed (control_step_size.sh)
  chosen=$HERE/control-step-size-seed$seed/chosen.json
  [ -f $chosen ] || { echo "not aggregated yet: no $chosen (run run_study.sh again)"; exit 0; }
done
for study in tuned multitask; do
  cli study --aggregate $HERE/$study-seed-* --into $HERE/$study-study
done
own=()  # each control seed's evaluation with its own step size, as the runs of one study
for seed in $MULTITASK_SEEDS; do
  size=$($PY -c "import json, sys; print(json.load(open(sys.argv[1]))['chosen'])" $HERE/control-step-size-seed$seed/chosen.json)
  own+=($HERE/control-step-size-seed$seed/inner-lr-$size)
done
cli study --aggregate "${own[@]}" --into $HERE/multitask-own-step-study
cli compare docs/runs/2026-12-13-study-3-seeds $HERE/tuned-study $HERE/multitask-study $HERE/multitask-own-step-study \
  --names paper tuned multitask multitask-own-step --reference multitask --out $HERE/compared
# the tuned preset against the control with its own step (the fairer control: MAML's step of 0.1 breaks it)
cli compare $HERE/tuned-study $HERE/multitask-own-step-study --names tuned multitask-own-step \
  --reference multitask-own-step --out $HERE/compared-own-step
