#!/usr/bin/env bash
# Issue 21 section 4: the lever arms at 40 iterations, one after another; re-running resumes or skips.
#   CODE=<a git archive export of the code> ./run_arms.sh   (runs in ~/ml10-runs/cmp40; ./save_arms.sh publishes the
#   finished arms here and saves the unfinished ones under partial/)
# The frozen export keeps later edits away from the running processes. Arms finished so far sit beside this file.
set -u
CODE=${CODE:?export the code first: git archive HEAD | tar -x -C DIR, then CODE=DIR}
PY=${PY:-/work/main/.venv/bin/python}
OUT=${OUT:-$HOME/ml10-runs/cmp40}
mkdir -p $OUT
HERE=$(cd "$(dirname "$0")" && pwd)
. $HERE/../continue_run.sh
CLI=sb3_maml.cli; [ -d $CODE/sb3_maml/app ] && CLI=sb3_maml.app.cli  # where the CLI lives in that export
# The arms were defined over the tuned preset of their day, the paper's configuration with baseline=linear. Since the
# tuned preset learns its step sizes (2026-12-18), the fixed-size arms say so (the CLI's --fixed-inner-lr, from 3bdf838)
# and give the one inner step: their configurations stay those of the arms already published.
LINEAR="--fixed-inner-lr --num-inner-steps 1"
done_or_restored() {  # arm file: true (saying so) if the arm's run, here or published beside this file, has written
  # that file; otherwise an arm a previous session left unfinished (its newest checkpoint, committed under partial/)
  # comes back into $OUT to resume from there
  if [ -f $OUT/$1/$2 ] || [ -f $HERE/$1/$2 ]; then echo "skip $1 (done)"; return 0; fi
  if [ ! -d $OUT/$1 ] && [ -d $HERE/partial/$1 ]; then cp -r $HERE/partial/$1 $OUT/$1; fi
  return 1
}
run() {  # name seed flags...
  local name=$1 seed=$2; shift 2
  local dir=$OUT/$name-seed$seed
  done_or_restored $name-seed$seed model.zip && return
  if [ -d $dir ]; then
    echo "$(date -u +%T) resume $dir"
    PYTHONPATH=$CODE $PY -m $CLI train --resume $dir --no-progress-bar > $dir.resume-$(date +%s).log 2>&1
  else
    echo "$(date -u +%T) start $dir"
    PYTHONPATH=$CODE $PY -m $CLI train --out $dir --preset tuned --iterations ${ITERATIONS:-40} --seed $seed --no-progress-bar "$@" > $dir.log 2>&1
  fi
  echo "$(date -u +%T) done $dir rc=$?"
}
continue_to() {  # name seed source-name iterations: the source arm's run (here or published) continued in a copy to
  # that many iterations, then finished as the studies' seeds are (`reproduce`: final evaluation of both splits)
  local name=$1 seed=$2 src=$3 n=$4
  local dir=$OUT/$name-seed$seed
  done_or_restored $name-seed$seed final_evaluation.json && return
  if [ ! -d $dir ]; then
    local from=$OUT/$src-seed$seed; [ -d $from ] || from=$HERE/$src-seed$seed
    copy_for_continuing $from $dir || return
  fi
  echo "$(date -u +%T) continue $dir to $n iterations"
  PYTHONPATH=$CODE $PY -m $CLI reproduce --resume $dir --iterations $n --no-progress-bar > $dir.resume-$(date +%s).log 2>&1
  echo "$(date -u +%T) done $dir rc=$?"
}
# the two-seed pairs of the leading levers first, then what the tuned preset is chosen on, then the rest
run learned-lr 1 --learn-inner-lr
run no-adapt-log-std 1 --no-adapt-log-std
run multitask 1 --preset multitask
for S in 0 1; do  # three phases per iteration: about 1.5 times a one-step arm
  run two-steps-learned-lr $S --num-inner-steps 2 --learn-inner-lr
done
# the leading lever and today's tuned preset carried to 120 iterations on one seed (the paper preset's gain closed
# only after about 120): with the two-step arms, what the tuned preset is chosen on, so before the inner-lr seed-1 arms
ITERATIONS=120 run learned-lr-120-iterations 0 --learn-inner-lr
# two trained steps led the 40-iteration training gain on both seeds (+11.8 points against +8.6): carried too
ITERATIONS=120 run two-steps-learned-lr-120-iterations 0 --num-inner-steps 2 --learn-inner-lr
# then the tuned study (../2026-12-17-tuned-study/run_study.sh) may go first: what follows completes the table
for S in 0 1; do
  run inner-lr-0.2 $S --inner-lr 0.2 $LINEAR
  run inner-lr-0.05 $S --inner-lr 0.05 $LINEAR
done
# the Fisher subsample's learning runs (issue 22): 40 iterations each, so before the 180-iteration continuation below
run fisher-5 0 --fisher-subsample 5 $LINEAR
run fisher-5 1 --fisher-subsample 5 $LINEAR
# the one-step arm with learned sizes (held-out 6.0% -> 21.3% after its step at 100-120 iterations) carried to the
# studies' 300 iterations, one seed: whether one trained step reaches issue 21's targets at k=1, which the two-step
# tuned preset, trained for two, reaches on seed 1 (25.0% held-out) and not on seed 0 (8.5%)
continue_to learned-lr-300-iterations 0 learned-lr-120-iterations 300
# the linear baseline alone (the tuned preset until 2026-12-18) to 120 iterations too, the reference of the two above
ITERATIONS=120 run linear-120-iterations 0 $LINEAR
