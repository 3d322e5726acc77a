"""The evaluation protocols users compare against, how evaluation phases are seeded, and the benchmark facts
that say how a number was made.

- ``"ours"``, the paper's (:func:`sb3_maml.evaluation.adaptation_rollouts`): each column is the episodes the next
  inner step adapts on.
- ``"metaworld_plus"`` (:func:`metaworld_plus_rollouts`): Meta-World+'s (McLean et al., 2025) adapt-on-10,
  report-3 protocol, without the bias of ``metaworld.evaluation``: reported episodes end at their first success and
  averages weight families equally, as there (:data:`PROTOCOL_FACTS`).

Both protocols take their inner steps through :func:`inner_step`.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.vec_env import VecEnv

from sb3_maml.common.adaptation import Params
from sb3_maml.common.meta_env import episode_limit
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
PROTOCOL_FACTS = {
    "ours": {"episodes_end_at_first_success": False, "family_weighted_means": False},
    "metaworld_plus": {"episodes_end_at_first_success": True, "family_weighted_means": True},
}
"""How each protocol counts, recorded by :func:`benchmark_facts`. ``episodes_end_at_first_success``: a reported
episode's return is its sum of rewards up to and including its first successful step, as under Metaworld's
``terminate_on_success`` (``metaworld.evaluation.evaluation`` turns it on); ours run to the time limit.
``family_weighted_means``: a mean over tasks is the mean over families of their tasks' means, as Meta-World+'s
(``mean_success_rate`` is over families); ours weight every task alike (the same when each family has as many)."""
METAWORLD_PLUS_EPISODES = {"adaptation_episodes": 10, "evaluation_episodes": 3}
"""``metaworld.evaluation.metalearning_evaluation``'s defaults: episodes per inner step, episodes reported."""
EVALUATION_SEED_OFFSET = PHASE_SEED_STRIDE // 2
"""The reported episodes of phase k under ``"metaworld_plus"`` seed with ``phase_seed(seed, k) + this``, so
they are not replays of the episodes the step adapted on."""


@dataclass
class Columns:
    """What an evaluation collected for its columns 0..K (column k: after k inner steps).

    :param reported: each column's reported episodes: sampled, or acting with the mean when deterministic.
    :param params: the parameters each column acted with, batched over the tasks.
    :param mean_action: each column's policy acting with its mean from the reset of the column's reported episodes
        (in evaluations, one episode per task; for a deterministic one, ``reported`` itself); None if not collected.
    """

    reported: list[Rollouts]
    params: list[Params]
    mean_action: list[Rollouts] | None = None


def inner_step(model: MAMLTRPO, support: Rollouts, params: Params, step: int) -> Params:
    """Inner step number ``step`` (from 0) of an evaluation, on ``support`` collected with ``params``
    (:meth:`MAMLTRPO.adapt <sb3_maml.MAMLTRPO.adapt>`): where every evaluation protocol adapts."""
    return model.adapt(support, params, step=step)


def metaworld_plus_rollouts(
    model: MAMLTRPO,
    tasks: Sequence[Any],
    vec_env: VecEnv,
    num_steps: int,
    seed: int,
    deterministic: bool = False,
    adaptation_episodes: int = METAWORLD_PLUS_EPISODES["adaptation_episodes"],
    evaluation_episodes: int = METAWORLD_PLUS_EPISODES["evaluation_episodes"],
    mean_action_episodes: bool = False,
) -> Columns:
    """Meta-World+'s protocol without its bias: per task, adapt on ``adaptation_episodes`` episodes per inner
    step, and report ``evaluation_episodes`` separate episodes of the policy after 0..``num_steps`` steps.

    ``metaworld.evaluation.metalearning_evaluation`` does the same per held-out goal but tallies successes
    per family until every family has its episodes, so envs that finish early and reset are counted again.
    Here each task (one VecEnv column) contributes exactly its own complete episodes, from a fixed number of
    steps. As there, a reported episode ends at its first success (:func:`first_success_episodes`); the
    episodes adapted on run to the time limit. Column 0 (no step) is not in Meta-World+'s number; it is
    reported so the gain can be read.

    :param deterministic: report one episode per task acting with the mean (from a reset that is a function of
        the task, more would repeat it); the inner steps always adapt on sampled episodes.
    :param mean_action_episodes: also collect, per column, one episode per task acting with the mean from the
        reported episodes' reset (:attr:`Columns.mean_action`).
    """
    sampler = VecEnvSampler(vec_env, model.policy)
    limit = episode_limit(vec_env)
    params = model.initial_parameters(len(tasks))
    columns = Columns([], [], [] if mean_action_episodes or deterministic else None)
    for step in range(num_steps + 1):
        reset_seed = phase_seed(seed, step) + EVALUATION_SEED_OFFSET
        episodes = 1 if deterministic else evaluation_episodes
        reported = first_success_episodes(sampler, tasks, params, episodes, limit, reset_seed, deterministic)
        columns.reported.append(reported)
        columns.params.append(params)
        if columns.mean_action is not None:
            columns.mean_action.append(
                reported
                if deterministic
                else sampler.collect(tasks, params, limit, keep_going, reset_seed, deterministic=True)
            )
        if step < num_steps:
            support = sampler.collect(tasks, params, adaptation_episodes * limit, keep_going, phase_seed(seed, step))
            params = inner_step(model, support, params, step)
    return columns


class StepSuccesses:
    """A step hook that records ``info["success"]`` of every task and step of one collection by a
    :class:`~sb3_maml.sampling.VecEnvSampler` (whose waves of ``num_envs`` tasks run one after another)."""

    def __init__(self, n_tasks: int, n_steps: int) -> None:
        self.success = np.zeros((n_tasks, n_steps), dtype=bool)
        self._n_steps, self._calls = n_steps, 0

    def __call__(self, n_envs: int, infos: list[dict[str, Any]], dones: np.ndarray, *_: np.ndarray) -> bool:
        wave, step = divmod(self._calls, self._n_steps)
        for j, info in enumerate(infos):
            self.success[wave * n_envs + j, step] = float(info.get("success", 0.0)) > 0
        self._calls += 1
        return True


def first_success_episodes(
    sampler: VecEnvSampler,
    tasks: Sequence[Any],
    params: Params,
    n_episodes: int,
    limit: int,
    seed: int,
    deterministic: bool = False,
) -> Rollouts:
    """``n_episodes`` episodes per task whose returns end at their first success, as Metaworld's evaluator counts
    them (it turns ``terminate_on_success`` on): the return is the sum of the rewards up to and including the
    first step whose ``info["success"]`` is set, or of the whole episode without one.

    The episodes are collected to the time limit and cut afterwards: the steps after a success change none
    before it. The episodes that follow a success then start later than they would have, from the same reset
    when a reset is a function of the task (ML10's, MAML-PointNav's), so they are distributed alike.
    """
    n_steps = n_episodes * limit
    successes = StepSuccesses(len(tasks), n_steps)
    rollouts = sampler.collect(tasks, params, n_steps, successes, seed, deterministic=deterministic)
    returns = []
    for t, complete in enumerate(map(len, rollouts.episode_returns)):
        bounds = [*np.flatnonzero(rollouts.episode_starts[t]), n_steps]
        ends = []
        for first, stop in itertools.pairwise(bounds[: complete + 1]):
            hits = np.flatnonzero(successes.success[t, first:stop])
            ends.append((first, first + int(hits[0]) + 1 if hits.size else stop))
        # Summed in order in float64, as the samplers sum episode returns.
        returns.append([float(np.cumsum(rollouts.rewards[t, a:b], dtype=np.float64)[-1]) for a, b in ends])
    return dataclasses.replace(
        rollouts,
        episode_returns=[r[:n_episodes] for r in returns],
        episode_successes=[s[:n_episodes] for s in rollouts.episode_successes],
    )


def benchmark_facts(env: gym.Env | VecEnv | str, protocol: str = "ours") -> dict[str, Any]:
    """What users mix up when comparing numbers (Metaworld #436): the protocol and how it counts
    (:data:`PROTOCOL_FACTS`), the episode length, and for an ML10 meta-env its benchmark seed and reward function
    version (from its spec's kwargs; ML10's defaults 0 and ``"v2"``; None for another meta-env).

    :raises ValueError: for an unknown protocol, naming the known ones.
    """
    if protocol not in PROTOCOL_FACTS:
        raise ValueError(f"protocol must be one of {', '.join(map(repr, PROTOCOLS))}, got {protocol!r}")
    if isinstance(env, str):
        spec: EnvSpec | None = gym.spec(env)
        length = spec.max_episode_steps if spec is not None else None
    else:
        spec = getattr(env.envs[0] if hasattr(env, "envs") else env, "spec", None)
        try:
            length = episode_limit(env)  # its TimeLimit, also one added by hand (no spec says it)
        except ValueError:
            length = None
    kwargs = dict(spec.kwargs) if spec is not None else {}
    ml10 = spec is not None and str(spec.entry_point).startswith("ml10_gym.")  # ml10_gym's registration table
    return {
        "protocol": protocol,
        **PROTOCOL_FACTS[protocol],
        "max_episode_steps": length,
        "benchmark_seed": kwargs.get("benchmark_seed", 0) if ml10 else None,
        "reward_function_version": kwargs.get("reward_function_version", "v2") if ml10 else None,
    }
