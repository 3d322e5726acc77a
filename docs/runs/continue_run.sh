# Sourced by the run scripts of docs/runs/: copy_for_continuing SRC DEST copies the run in SRC into DEST (its config,
# logs and checkpoints; for a published run, which keeps its final model only, that model.zip as the checkpoint of its
# last iteration: the same state), so that `ml10-maml train|reproduce --resume DEST --iterations N` continues it to N
# iterations in DEST and SRC stays as it is. Needs PY (the Python with ml10-maml). Fails, saying why, if SRC holds no run.
copy_for_continuing() {
  local src=$1 dest=$2
  [ -f $src/config.json ] || { echo "no run in $src"; return 1; }
  mkdir -p $dest/checkpoints
  cp $src/config.json $src/progress.csv $src/eval_history.json $dest/
  cp $src/events.out.tfevents.* $dest/ 2>/dev/null
  if ls $src/checkpoints/maml_*_iterations.zip > /dev/null 2>&1; then
    cp $src/checkpoints/maml_*_iterations.zip $dest/checkpoints/
  else
    local n=$($PY -c "import json, sys; print(json.load(open(sys.argv[1]))['config']['iterations'])" $src/config.json)
    cp $src/model.zip $dest/checkpoints/$(printf 'maml_%05d_iterations.zip' $n)
  fi
}
