"""The evaluation protocols users compare against, how evaluation phases are seeded, and the benchmark facts
that say how a number was made.

- ``"ours"``, the paper's (:func:`sb3_maml.evaluation.adaptation_rollouts`): each column is the episodes the next
  inner step adapts on.
- ``"metaworld_plus"`` (:func:`metaworld_plus_rollouts`): Meta-World+'s (McLean et al., 2025) adapt-on-10,
  report-3 protocol, without the bias of ``metaworld.evaluation``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
from stable_baselines3.common.vec_env import VecEnv

from sb3_maml.meta_env import episode_limit
from sb3_maml.sampling import Rollouts, VecEnvSampler
from sb3_maml.sampling.base import keep_going

if TYPE_CHECKING:
    from sb3_maml.maml_trpo import MAMLTRPO

PHASE_SEED_STRIDE = 100_000
"""Evaluation phase k (the data after k inner steps) seeds its resets and action noise with
``seed + k * PHASE_SEED_STRIDE``; task i of a phase then uses ``+ i`` (see :class:`~sb3_maml.sampling.Sampler`)."""


def phase_seed(seed: int, step: int) -> int:
    """The seed of evaluation phase ``step``: the data collected after ``step`` inner steps."""
    return seed + step * PHASE_SEED_STRIDE


PROTOCOLS = ("ours", "metaworld_plus")
"""Evaluation protocols: ``"ours"`` (the paper's: each column is the episodes the next inner step adapts on)
and ``"metaworld_plus"`` (:func:`metaworld_plus_rollouts`)."""
METAWORLD_PLUS_EPISODES = {"adaptation_episodes": 10, "evaluation_episodes": 3}
"""``metaworld.evaluation.metalearning_evaluation``'s defaults: episodes per inner step, episodes reported."""
EVALUATION_SEED_OFFSET = PHASE_SEED_STRIDE // 2
"""The reported episodes of phase k under ``"metaworld_plus"`` seed with ``phase_seed(seed, k) + this``, so
they are not replays of the episodes the step adapted on."""


def metaworld_plus_rollouts(
    model: MAMLTRPO,
    tasks: Sequence[Any],
    vec_env: VecEnv,
    num_steps: int,
    seed: int,
    deterministic: bool = False,
    adaptation_episodes: int = METAWORLD_PLUS_EPISODES["adaptation_episodes"],
    evaluation_episodes: int = METAWORLD_PLUS_EPISODES["evaluation_episodes"],
) -> list[Rollouts]:
    """Meta-World+'s protocol without its bias: per task, adapt on ``adaptation_episodes`` episodes per inner
    step, and report ``evaluation_episodes`` separate episodes of the policy after 0..``num_steps`` steps.

    ``metaworld.evaluation.metalearning_evaluation`` does the same per held-out goal but tallies successes
    per family until every family has its episodes, so envs that finish early and reset are counted again.
    Here each task (one VecEnv column) contributes exactly its own complete episodes, from a fixed number of
    steps. Column 0 (no step) is not in Meta-World+'s number; it is reported so the gain can be read.

    :return: the reported rollouts after 0..``num_steps`` steps (sampled, or acting with the mean with
        ``deterministic``); the inner steps always adapt on sampled episodes.
    """
    sampler = VecEnvSampler(vec_env, model.policy)
    limit = episode_limit(vec_env)
    params = model._initial_params(len(tasks))
    reported = []
    for step in range(num_steps + 1):
        seed_k = phase_seed(seed, step)
        reported.append(
            sampler.collect(
                tasks,
                params,
                evaluation_episodes * limit,
                keep_going,
                seed_k + EVALUATION_SEED_OFFSET,
                deterministic=deterministic,
            )
        )
        if step < num_steps:
            support = sampler.collect(tasks, params, adaptation_episodes * limit, keep_going, seed_k)
            params = model.adapt(support, params)
    return reported


def benchmark_facts(env: gym.Env | VecEnv | str) -> dict[str, Any]:
    """What users mix up when comparing numbers (Metaworld #436): the episode length, the benchmark seed and
    the reward function version of a meta-env (from its spec's kwargs; defaults 0 and ``"v2"``)."""
    if isinstance(env, str):
        registered = gym.spec(env)
        kwargs, length = dict(registered.kwargs), registered.max_episode_steps
    else:
        spec = getattr(env.envs[0] if hasattr(env, "envs") else env, "spec", None)
        kwargs = dict(spec.kwargs) if spec is not None else {}
        length = episode_limit(env) if isinstance(env, VecEnv) else getattr(spec, "max_episode_steps", None)
    return {
        "max_episode_steps": length,
        "benchmark_seed": kwargs.get("benchmark_seed", 0),
        "reward_function_version": kwargs.get("reward_function_version", "v2"),
    }
