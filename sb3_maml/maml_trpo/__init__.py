"""MAML-TRPO: Model-Agnostic Meta-Learning (Finn et al., 2017) with a trust-region outer step (Schulman et al.,
2015), as an SB3 ``OnPolicyAlgorithm`` (:class:`MAMLTRPO`).

Papers: Finn, Abbeel & Levine, "Model-Agnostic Meta-Learning for Fast Adaptation of Deep Networks" (ICML 2017,
https://arxiv.org/abs/1703.03400); Schulman et al., "Trust Region Policy Optimization" (ICML 2015,
https://arxiv.org/abs/1502.05477). The defaults follow the ML10 evaluation of Atamuradov ("Evaluating MAML on
MetaWorld ML10"): 20 tasks per meta-batch, 10 episodes per task, one inner policy-gradient step of size 0.1,
KL bound 0.01.

One meta-iteration (one ``collect_rollouts`` and one ``train``):

1. sample ``meta_batch_size`` tasks from the env (``env.unwrapped.sample_tasks``);
2. for each, run ``n_steps`` steps with the current policy, then take ``num_inner_steps`` vanilla
   policy-gradient steps of size ``inner_lr`` (collecting fresh steps with the adapted policy before each
   further step), then collect ``n_steps`` steps with the adapted policy;
3. outer step: maximise the adapted policies' surrogate on the last data, differentiated through the
   inner steps (second order unless ``first_order``), with the mean KL between the adapted policies
   before and after the step (summed over action dimensions) at most ``target_kl``: conjugate gradient
   on Fisher-vector products through the adaptation, then a backtracking line search that keeps the
   parameters bit-identical when no step is accepted;
4. fit the value network to the returns of all the iteration's data (``baseline="value"``).

``total_timesteps`` counts every env step, before and after adaptation, as SB3 does: one iteration is
``meta_batch_size * n_steps * (num_inner_steps + 1)`` steps, so the paper's 300 iterations of 20 tasks
x 10 episodes x 150 steps x 2 phases are ``total_timesteps=18_000_000``.

The inner step adapts the policy MLP, the action head and ``log_std`` (``adapt_log_std=False`` keeps
``log_std`` out of it; the outer step always trains it); the value network is never adapted.
Episodes cut by the time limit are treated as over, without bootstrapping, as in garage's MAML-TRPO.

Baselines (``baseline``, :mod:`sb3_maml.common.baselines`): ``"value"`` is the policy's value network, fitted after each
iteration, and the only one that trains it; ``"linear"`` a linear feature baseline refitted on each task's data,
as in the public implementations; ``"fitted_value"`` a value MLP with a time feature fitted on each phase's
standardised returns before that phase's advantages.

Sampling: the backend is built on first use as ``sampler_class(env_factory, policy, n_workers, **sampler_kwargs)``
(:class:`sb3_maml.sampling.Sampler`). With ``n_workers=1``, or with a VecEnv that is not a DummyVecEnv, tasks are
stepped in this process. Results do not depend on the backend or the number of workers: task i of a phase draws
its resets and action noise from its own seeded streams. Tasks come from
:class:`sb3_maml.maml_trpo.task_stream.TaskStream`,
which saves with the model, as do the global random generators' states, so a loaded model continues exactly as
the saved one would have.
"""

from sb3_maml.maml_trpo.maml_trpo import MAMLTRPO
from sb3_maml.maml_trpo.policies import MlpPolicy
from sb3_maml.maml_trpo.progress import StopTraining

__all__ = ["MAMLTRPO", "MlpPolicy", "StopTraining"]
