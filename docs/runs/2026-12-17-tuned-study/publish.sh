#!/usr/bin/env bash
# When run_study.sh has finished both studies: publish every seed run beside this page (without its checkpoints),
# aggregate each study, and put the paper preset's study, the tuned one and the control side by side.
#   ./publish.sh        (reads ~/ml10-runs/study-tuned and ~/ml10-runs/study-multitask; OUT= to read elsewhere)
set -eu
PY=${PY:-/work/main/.venv/bin/python}
OUT=${OUT:-$HOME/ml10-runs}
HERE=$(cd "$(dirname "$0")" && pwd)
cli() { $PY -m sb3_maml.app.cli "$@"; }
for study in tuned multitask; do
  for run in $OUT/study-$study/seed-*; do
    [ -f $run/final_evaluation.json ] || { echo "$run has not finished: run run_study.sh again first"; exit 1; }
  done
done
for study in tuned multitask; do
  for run in $OUT/study-$study/seed-*; do
    dest=$HERE/$study-$(basename $run)  # e.g. tuned-seed-0
    rm -rf $dest && mkdir -p $dest
    for entry in $run/*; do
      case $(basename $entry) in checkpoints|events.out.tfevents.*) continue ;; esac
      cp -r $entry $dest/
    done
    echo "published $dest"
  done
  cli study --aggregate $HERE/$study-seed-* --into $HERE/$study-study
done
cli compare $HERE/../2026-12-13-study-3-seeds $HERE/tuned-study $HERE/multitask-study \
  --names paper tuned multitask --reference multitask --out $HERE/compared
