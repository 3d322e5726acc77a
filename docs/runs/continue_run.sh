# Sourced by the run scripts of docs/runs/. Three ways of carrying a run to another directory:
# - copy_for_continuing SRC DEST copies the run in SRC into DEST (its config, logs and checkpoints; for a published
#   run, which keeps its final model only, that model.zip as the checkpoint of its last iteration: the same state), so
#   that `ml10-maml train|reproduce --resume DEST --iterations N` continues it to N iterations in DEST and SRC stays as
#   it is. Needs PY (the Python with ml10-maml). Fails, saying why, if SRC holds no run.
# - save_newest RUN DEST replaces DEST by the unfinished run in RUN cut to its newest checkpoint (its logs and that
#   checkpoint only), which `--resume DEST` continues on another machine: what a session's stop commits. Says what
#   it saved; fails, saying why, if RUN has no checkpoint.
# - publish_run RUN DEST replaces DEST by the finished run in RUN without its checkpoints and tensorboard files (the
#   model, logs, evaluations and figures stay): what docs/runs/ commits of a run.
copy_logs() {  # src dest: the files of a run that `--resume` reads besides its checkpoints
  cp $1/config.json $1/progress.csv $1/eval_history.json $2/
  cp $1/events.out.tfevents.* $2/ 2>/dev/null || true  # tensorboard logs (SB3 writes a new file per resume)
}
copy_for_continuing() {
  local src=$1 dest=$2
  [ -f $src/config.json ] || { echo "no run in $src"; return 1; }
  mkdir -p $dest/checkpoints
  copy_logs $src $dest
  if ls $src/checkpoints/maml_*_iterations.zip > /dev/null 2>&1; then
    cp $src/checkpoints/maml_*_iterations.zip $dest/checkpoints/
  else
    local n=$($PY -c "import json, sys; print(json.load(open(sys.argv[1]))['config']['iterations'])" $src/config.json)
    cp $src/model.zip $dest/checkpoints/$(printf 'maml_%05d_iterations.zip' $n)
  fi
}
save_newest() {
  local run=$1 dest=$2
  local newest=$(ls $run/checkpoints/maml_*_iterations.zip 2>/dev/null | sort | tail -1)
  [ -n "$newest" ] || { echo "no checkpoint in $run"; return 1; }
  rm -rf $dest && mkdir -p $dest/checkpoints
  copy_logs $run $dest
  cp $newest $dest/checkpoints/
  echo "saved $dest ($(basename $newest))"
}
publish_run() {
  local run=$1 dest=$2 entry
  rm -rf $dest && mkdir -p $dest
  for entry in $run/*; do
    case $(basename $entry) in checkpoints|events.out.tfevents.*) continue ;; esac
    cp -r $entry $dest/
  done
  echo "published $dest"
}
