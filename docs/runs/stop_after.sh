#!/usr/bin/env bash
# Stops a run script of docs/runs/ (run_study.sh, run_arms.sh) and everything it started once RUN_DIR holds its
# checkpoint of iteration N (checkpoints come every 10 iterations), so that a session ends on a checkpoint and
# loses no iterations; then save the unfinished runs for the next machine (the study's save_partial.sh, the levers'
# save_arms.sh).
#   setsid nohup docs/runs/stop_after.sh ~/ml10-runs/study-tuned/seed-2 250 > ~/ml10-runs/stop.log 2>&1 &
# If RUN_DIR finishes before iteration N (its final_evaluation.json), the runner is left to go on.
set -u
run=${1:?the run directory to watch} n=${2:?the checkpoint iteration to stop after}
checkpoint=$run/checkpoints/$(printf 'maml_%05d_iterations.zip' $n)
until [ -f $checkpoint ]; do
  [ -f $run/final_evaluation.json ] && { echo "$(date -u +%T) $run finished before iteration $n: not stopped"; exit 0; }
  sleep 5
done
sleep 5  # the checkpoint is written to a temporary file and renamed: once it is there, it is whole
for script in run_study.sh run_arms.sh; do
  for pid in $(pgrep -f "docs/runs/.*$script"); do
    pgid=$(ps -o pgid= -p $pid | tr -d ' ')
    [ -n "$pgid" ] && kill -TERM -- -$pgid && echo "$(date -u +%T) stopped $script (process group $pgid) after $checkpoint"
  done
done
