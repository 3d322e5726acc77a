#!/usr/bin/env bash
# At a session's stop, after the runner is stopped: publish the finished seed runs (publish.sh), and copy each
# unfinished one (its newest checkpoint, config.json, progress.csv, eval_history.json and tensorboard files) into
# partial/<study>/seed-<k> beside this file, with the study's study_config.json, for run_study.sh to restore on the
# next machine.
set -u
OUT=${OUT:-$HOME/ml10-runs}
HERE=$(cd "$(dirname "$0")" && pwd)
. $HERE/../continue_run.sh
$HERE/publish.sh
for run in $OUT/study-*/seed-*; do
  [ -d $run/checkpoints ] || continue
  [ -f $run/final_evaluation.json ] && continue
  study=$(basename $(dirname $run)) seed=$(basename $run)
  save_newest $run $HERE/partial/$study/$seed || continue
  [ -f $OUT/$study/study_config.json ] && cp $OUT/$study/study_config.json $HERE/partial/$study/
done
