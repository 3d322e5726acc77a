#!/usr/bin/env bash
# Issue 21 section 5: the tuned preset's study (3 seeds x 300 iterations) and the multi-task control (2 seeds x 300),
# one run after another (in the order at the end); re-running continues where it stopped (every run is
# checkpointed every 10 iterations).
#   CODE=<a git archive export of the code> ./run_study.sh
# Runs that the lever comparison already made with the same configuration and seed are continued to 300 iterations
# (`reproduce --resume DIR --iterations 300`: their first iterations are those of the 300-iteration run) instead of
# being trained again from the start: seed 0 from its 120-iteration run, seed 1 and the control's seeds from their
# 40-iteration runs (copies, in the study's directory; the published runs stay as they are).
set -u
CODE=${CODE:?export the code first: git archive HEAD | tar -x -C DIR, then CODE=DIR}
PY=${PY:-/work/main/.venv/bin/python}
LEVERS=$(cd "$(dirname "$0")/../2026-12-17-levers-40-iterations" && pwd)  # the published lever runs
OUT=${OUT:-$HOME/ml10-runs}
CLI=sb3_maml.app.cli
HERE=$(cd "$(dirname "$0")" && pwd)
. $HERE/plan.sh
. $HERE/../continue_run.sh
# On a machine that does not have them, the seed runs of earlier sessions come back first: the finished ones from
# their published copies beside this page (<study>-seed-<k>, kept as they are), the unfinished ones from their
# newest checkpoint and logs, committed under partial/<study>/ at each stop (each then continues from it).
for part in $HERE/tuned-seed-* $HERE/multitask-seed-* $HERE/partial/study-*/seed-*; do
  [ -d $part ] || continue
  case $part in
    */partial/*) study=$(basename $(dirname $part)) seed=$(basename $part) ;;
    *) name=$(basename $part) study=study-${name%-seed-*} seed=seed-${name##*-seed-} ;;
  esac
  [ -d $OUT/$study/$seed ] && continue
  mkdir -p $OUT/$study && cp -r $part $OUT/$study/$seed
  [ -f $HERE/partial/$study/study_config.json ] && [ ! -f $OUT/$study/study_config.json ] && cp $HERE/partial/$study/study_config.json $OUT/$study/
  echo "$(date -u +%T) restored $OUT/$study/$seed from $part"
done
for part in $HERE/control-step-size-seed*; do  # the control's published evaluations with a step of its own (those
  # of both splits, with their chosen.json; not the separate training and held-out ones of seed 0's first sweep)
  [ -f $part/chosen.json ] && [ ! -d $OUT/$(basename $part) ] && cp -r $part $OUT/
done
cli() { echo "$(date -u +%T) $*"; PYTHONPATH=$CODE $PY -m $CLI "$@" --no-progress-bar; echo "$(date -u +%T) rc=$?"; }
continued() {  # study-dir seed source-run: a copy of the source as the study's seed-<k>, continued to 300 iterations
  # and finished there: `reproduce --resume` trains what is left, then writes the final evaluation, the videos and
  # the report, as the study's own seeds end (a seed already at 300 iterations gets only those).
  local dest=$1/seed-$2 src=$3
  if [ ! -d $dest ]; then
    copy_for_continuing $src $dest || { echo "seed $2 starts afresh in the study"; return; }
  fi
  [ -f $dest/final_evaluation.json ] && return  # finished (here, or restored from its published copy)
  cli reproduce --resume $dest --iterations 300 >> $dest.log 2>&1
}
# The tuned preset: what the 120-iteration comparison chose (TUNED_FLAGS, and the two runs it continues).
TUNED_FLAGS=${TUNED_FLAGS?the flags of the chosen arm over --preset tuned (may be empty), e.g. "--learn-inner-lr"}
TUNED_SEED0=${TUNED_SEED0:?the chosen arm's 120-iteration run}
TUNED_SEED1=${TUNED_SEED1:?the chosen arm's 40-iteration seed-1 run}
# The tuned study's seeds and the control's alternate, so that at any stop the finished ones pair up seed by seed:
# tuned 0, control 0, tuned 1, control 1, then the control's aggregate and the tuned study's new seed 2.
continued $OUT/study-tuned 0 $TUNED_SEED0
continued $OUT/study-multitask 0 $LEVERS/multitask-seed0
continued $OUT/study-tuned 1 $TUNED_SEED1
continued $OUT/study-multitask 1 $LEVERS/multitask-seed1
cli study --out $OUT/study-multitask --preset multitask --seeds $MULTITASK_SEEDS >> $OUT/study-multitask.log 2>&1
for seed in $MULTITASK_SEEDS; do  # the control with a step size of its own, chosen on training tasks
  [ -f $OUT/study-multitask/seed-$seed/final_evaluation.json ] || continue
  MODEL=$OUT/study-multitask/seed-$seed/model.zip SEED=$seed OUT=$OUT/control-step-size-seed$seed PYTHONPATH=$CODE \
    PY=$PY $HERE/control_step_size.sh >> $OUT/control-step-size.log 2>&1
done
cli study --out $OUT/study-tuned --preset tuned $TUNED_FLAGS --seeds $TUNED_SEEDS >> $OUT/study-tuned.log 2>&1
