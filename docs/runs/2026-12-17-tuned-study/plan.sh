# The studies' seeds, read by run_study.sh, publish.sh and save_partial.sh (one list for the three).
TUNED_SEEDS="0 1 2"      # the tuned preset's study: 3 seeds x 300 iterations
MULTITASK_SEEDS="0 1"    # the multi-task control: 2 seeds x 300 iterations
