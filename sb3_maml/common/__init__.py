"""What every layer above uses and nothing of them: the inner step's maths (:mod:`~sb3_maml.common.adaptation`), the
advantage baselines, the meta-env interface, the global random state, argument checks and atomic file I/O."""
