#!/usr/bin/env bash
# At a session's stop, after run_arms.sh's runner is stopped (../stop_after.sh), and whenever an arm has finished:
# publish each finished arm in ~/ml10-runs/cmp40 that is not beside this file yet (without checkpoints or tensorboard
# files; its partial/ copy, no longer needed, deleted), and save each unfinished one, cut to its newest checkpoint,
# into partial/<arm> for run_arms.sh to restore on the next machine. An arm has finished once it wrote model.zip
# (`train`), and final_evaluation.json too if it is a continuation (`reproduce`, run_arms.sh's continue_to).
#   ./save_arms.sh      (OUT= to read elsewhere than ~/ml10-runs/cmp40)
# Then regenerate results.md's table (its first lines say how) and update partial/README.md.
set -u
OUT=${OUT:-$HOME/ml10-runs/cmp40}
HERE=$(cd "$(dirname "$0")" && pwd)
. $HERE/../continue_run.sh
for run in $OUT/*-seed[0-9]*/; do
  run=${run%/} arm=$(basename $run)
  [ -d $HERE/$arm ] && continue  # published
  finished=no
  if [ -f $run/model.zip ]; then
    # a continuation resumes with the iterations it is continued to recorded in its resumes (config.json)
    continued=$(python3 -c "import json, sys; print(any('iterations' in r for r in json.load(open(sys.argv[1])).get('resumes', [])))" $run/config.json)
    { [ $continued = False ] || [ -f $run/final_evaluation.json ]; } && finished=yes
  fi
  if [ $finished = yes ]; then
    publish_run $run $HERE/$arm && rm -rf $HERE/partial/$arm
  else
    save_newest $run $HERE/partial/$arm
  fi
done
