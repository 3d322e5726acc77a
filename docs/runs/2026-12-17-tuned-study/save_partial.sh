#!/usr/bin/env bash
# At a session's stop, after the runner is stopped: publish the finished seed runs (publish.sh), and copy each
# unfinished one (its newest checkpoint, config.json, progress.csv, eval_history.json and tensorboard files) into
# partial/<study>/seed-<k> beside this file, with the study's study_config.json, for run_study.sh to restore on the
# next machine.
set -u
OUT=${OUT:-$HOME/ml10-runs}
HERE=$(cd "$(dirname "$0")" && pwd)
$HERE/publish.sh
for run in $OUT/study-*/seed-*; do
  [ -d $run/checkpoints ] || continue
  [ -f $run/final_evaluation.json ] && continue
  study=$(basename $(dirname $run)) seed=$(basename $run)
  newest=$(ls $run/checkpoints/maml_*_iterations.zip 2>/dev/null | sort | tail -1)
  [ -n "$newest" ] || continue
  dest=$HERE/partial/$study/$seed
  rm -rf $dest && mkdir -p $dest/checkpoints
  cp $run/config.json $run/progress.csv $run/eval_history.json $dest/
  cp $newest $dest/checkpoints/
  cp $run/events.out.tfevents.* $dest/ 2>/dev/null  # tensorboard logs (SB3 writes a new file per resume)
  [ -f $OUT/$study/study_config.json ] && cp $OUT/$study/study_config.json $HERE/partial/$study/
  echo "saved $dest ($(basename $newest))"
done
