# MAML-TRPO for the RL Baselines3 Zoo: python -m sb3_maml.app.zoo --algo maml_trpo --env ML10-train-v0
#
# Evaluation: the zoo's own EvalCallback (--eval-freq) scores the *unadapted* policy, which says little
# of a meta-learner; the launcher turns it off unless --eval-freq is given, and MetaEvalCallback below
# evaluates held-out tasks after adaptation instead (every eval_freq meta-iterations).

# The paper's configuration (Atamuradov): 300 iterations of 20 tasks x 10 episodes x 150 steps, before
# and after one inner step of size 0.1, KL bound 0.01; 60,000 env steps per iteration.
ML10-train-v0:
  n_timesteps: 18000000
  policy: MlpPolicy
  meta_batch_size: 20
  episodes_per_task: 10
  inner_lr: 0.1
  num_inner_steps: 1
  learn_inner_lr: false
  adapt_log_std: true
  first_order: false
  target_kl: 0.01
  fisher_subsample: 1
  baseline: value
  inner_objective: reinforce
  adapted_tensors: all
  inequality_coef: 0.0
  normalize_advantage: true
  policy_kwargs:
    net_arch:
      pi: [100, 100]
      vf: [32, 32]
  gamma: 0.99
  gae_lambda: 1.0
  callback:
    - sb3_maml.evaluation.callbacks.MetaEvalCallback:
        eval_env: ML10-test-v0
        eval_freq: 10
        n_tasks: 10
        num_inner_steps: 1
        episodes_per_step: 10

# The 2-D navigation of the MAML paper (Finn et al., 2017): 20 tasks x 20 episodes x 100 steps, inner
# step 0.1, 500 iterations (2,000,000 env steps).
MAML-PointNav-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  meta_batch_size: 20
  episodes_per_task: 20
  inner_lr: 0.1
  num_inner_steps: 1
  target_kl: 0.01
  baseline: linear
  gamma: 0.99
  gae_lambda: 1.0
  callback:
    - sb3_maml.evaluation.callbacks.MetaEvalCallback:
        eval_env: MAML-PointNav-v0
        eval_freq: 25
        n_tasks: 20
        num_inner_steps: 1
        episodes_per_step: 20
