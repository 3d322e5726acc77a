#!/usr/bin/env bash
# Publish every finished seed run of the studies beside this page (tuned-seed-<k>/, multitask-seed-<k>/: without
# checkpoints or tensorboard files), and once every seed of plan.sh has finished, aggregate each study and put the
# paper preset's study, the tuned one and the control side by side (compared/). Safe to run at any stop: unfinished
# seeds are left to save_partial.sh, which runs this first.
#   ./publish.sh        (reads ~/ml10-runs/study-tuned and ~/ml10-runs/study-multitask; OUT= to read elsewhere)
set -eu
PY=${PY:-/work/main/.venv/bin/python}
OUT=${OUT:-$HOME/ml10-runs}
HERE=$(cd "$(dirname "$0")" && pwd)
. $HERE/plan.sh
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
    rm -rf $dest && mkdir -p $dest
    for entry in $run/*; do
      case $(basename $entry) in checkpoints|events.out.tfevents.*) continue ;; esac
      cp -r $entry $dest/
    done
    rm -rf $HERE/partial/study-$study/seed-$seed  # its checkpoint is no longer needed to continue it
    echo "published $dest"
  done
done
for run in $OUT/control-step-size-seed*; do  # the control's evaluations with a step size of its own
  [ -d $run ] || continue
  dest=$HERE/$(basename $run)
  mkdir -p $dest && cp -r $run/. $dest/
  echo "published $dest"
done
if [ -n "$missing" ]; then
  echo "not aggregated yet: no final evaluation for$missing (run run_study.sh again)"
  exit 0
fi
for study in tuned multitask; do
  cli study --aggregate $HERE/$study-seed-* --into $HERE/$study-study
done
cli compare $HERE/../2026-12-13-study-3-seeds $HERE/tuned-study $HERE/multitask-study \
  --names paper tuned multitask --reference multitask --out $HERE/compared
