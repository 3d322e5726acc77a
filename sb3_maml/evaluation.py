"""Meta-evaluation: adapt a model to tasks for 0..K inner steps and measure returns and success after each.

This is the protocol of the paper's held-out evaluation: for each task, collect ``episodes_per_step``
episodes with the meta-learned initialisation (column 0), take an inner step on them, collect again
(column 1), and so on. The untrained baseline is the same procedure from a freshly initialised policy of
the same architecture.

Counting differs from ``metaworld.evaluation.metalearning_evaluation`` (see :mod:`sb3_maml.metaworld`):
there, success is tallied per family until each family has its episodes, so envs whose episodes end
early (it turns on ``terminate_on_success``) reset and are counted again, biasing success upwards. Here
every task contributes exactly its own episodes: one column of the VecEnv per task, a fixed number of
steps, and only complete episodes counted.
"""

from __future__ import annotations

import contextlib
import io
import random
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.utils import check_for_correct_spaces
from stable_baselines3.common.vec_env import VecEnv

from sb3_maml.meta_env import episode_limit, meta_vec_env

if TYPE_CHECKING:
    from sb3_maml.maml_trpo import MAMLTRPO


@dataclass
class AdaptationResult:
    """Returns and success of each task after 0..K inner steps (column k: after k steps).

    :param task_names: the family (``info["task_name"]``) of each task, or the task's repr.
    :param returns: (n_tasks, K + 1) mean undiscounted episode return.
    :param success: (n_tasks, K + 1) fraction of episodes that succeeded at some step.
    :param episodes: (n_tasks, K + 1) complete episodes each mean is over.
    """

    task_names: list[str]
    returns: np.ndarray
    success: np.ndarray
    episodes: np.ndarray
    episodes_per_step: int
    seed: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def adaptation_steps(self) -> int:
        return int(self.returns.shape[1]) - 1

    def mean_success(self, step: int = -1) -> float:
        return float(self.success[:, step].mean())

    def mean_return(self, step: int = -1) -> float:
        return float(self.returns[:, step].mean())

    def by_family(self) -> dict[str, dict[str, list[float]]]:
        """Per family, the mean return and success of each column."""
        out = {}
        for name in sorted(set(self.task_names)):
            rows = [i for i, n in enumerate(self.task_names) if n == name]
            out[name] = {
                "returns": self.returns[rows].mean(axis=0).tolist(),
                "success": self.success[rows].mean(axis=0).tolist(),
                "n_tasks": [float(len(rows))],
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "task_names": list(self.task_names),
            "returns": self.returns.tolist(),
            "success": self.success.tolist(),
            "episodes": self.episodes.tolist(),
            "episodes_per_step": self.episodes_per_step,
            "adaptation_steps": self.adaptation_steps,
            "seed": self.seed,
            "by_family": self.by_family(),
            **self.extra,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AdaptationResult:
        known = {
            "task_names",
            "returns",
            "success",
            "episodes",
            "episodes_per_step",
            "seed",
            "adaptation_steps",
            "by_family",
        }
        return cls(
            task_names=list(data["task_names"]),
            returns=np.asarray(data["returns"], dtype=np.float64),
            success=np.asarray(data["success"], dtype=np.float64),
            # Results written before episode counts were recorded: every task had its episodes_per_step.
            episodes=np.asarray(data.get("episodes", np.full(np.shape(data["returns"]), data["episodes_per_step"]))),
            episodes_per_step=int(data["episodes_per_step"]),
            seed=data.get("seed"),
            extra={k: v for k, v in data.items() if k not in known},
        )


@contextlib.contextmanager
def preserved_global_rngs() -> Iterator[None]:
    """Run a block without disturbing the global RNGs training draws from (torch, numpy, random)."""
    py_state, np_state = random.getstate(), np.random.get_state()  # noqa: NPY002  # the legacy global is what SB3 seeds
    with th.random.fork_rng(devices=[]):
        try:
            yield
        finally:
            random.setstate(py_state)
            np.random.set_state(np_state)  # noqa: NPY002


def sample_eval_tasks(env: VecEnv, n_tasks: int, seed: int | None) -> list[Any]:
    """``n_tasks`` tasks from the first sub-env, reproducibly for a seed."""
    if seed is not None:
        env.seed(seed)
        env.reset()  # applies the seed to the sub-envs' np_random
    return list(env.env_method("sample_tasks", n_tasks, indices=[0])[0])


def evaluate_adaptation(
    model: MAMLTRPO,
    env: gym.Env | VecEnv | str,
    adaptation_steps: int = 3,
    episodes_per_step: int = 10,
    n_tasks: int = 10,
    seed: int | None = 0,
    tasks: Sequence[Any] | None = None,
) -> AdaptationResult:
    """Adapt ``model`` to ``n_tasks`` tasks of ``env`` for 0..``adaptation_steps`` inner steps.

    Deterministic for a seed (tasks, env resets and action sampling); training's global RNGs are left as
    they were. The model's inner step (``inner_lr``, baseline, normalisation) is used unchanged.

    :param env: a meta-env id, env or VecEnv (for repeated evaluations, pass a VecEnv built once with
        ``meta_vec_env`` to avoid rebuilding the envs).
    :param episodes_per_step: episodes per task collected before each inner step and after the last; the
        steps per phase are this times the env's ``max_episode_steps``.
    :param tasks: evaluate these tasks instead of sampling ``n_tasks``.
    """
    if adaptation_steps < 0 or episodes_per_step < 1 or n_tasks < 1:
        raise ValueError(
            f"need adaptation_steps >= 0, episodes_per_step >= 1 and n_tasks >= 1; got {adaptation_steps}, "
            f"{episodes_per_step}, {n_tasks}"
        )
    n_tasks = len(tasks) if tasks is not None else n_tasks
    vec_env = env if isinstance(env, VecEnv) else meta_vec_env(env, n_tasks)
    check_for_correct_spaces(vec_env, model.observation_space, model.action_space)
    n_steps = episodes_per_step * episode_limit(vec_env)
    with preserved_global_rngs():  # envs of users' may draw from the global generators
        chosen = list(tasks) if tasks is not None else sample_eval_tasks(vec_env, n_tasks, seed)
        phases, _ = model.adaptation_rollouts(
            chosen, env=vec_env, num_steps=adaptation_steps, n_steps=n_steps, seed=seed
        )
    returns = np.array([[np.mean(r) for r in phase.episode_returns] for phase in phases]).T
    success = np.array([[np.mean(s) for s in phase.episode_successes] for phase in phases]).T
    episodes = np.array([[len(r) for r in phase.episode_returns] for phase in phases]).T
    names = [name if name is not None else repr(task) for name, task in zip(phases[0].task_names, chosen, strict=True)]
    return AdaptationResult(names, returns, success, episodes, episodes_per_step, seed)


def untrained_model(model: MAMLTRPO, init_seed: int | None = None) -> MAMLTRPO:
    """A copy of ``model``'s configuration with a freshly initialised policy (the paper's baseline).

    :param init_seed: seed of the initialisation; default the model's own seed, which rebuilds exactly the
        network meta-training started from.
    """
    init_seed = (model.seed if model.seed is not None else 0) if init_seed is None else init_seed
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    with preserved_global_rngs():
        clone = type(model).load(buffer, device=model.device)
        clone.seed = init_seed
        clone._setup_model()  # a new policy of the same architecture, from init_seed
    return clone


def evaluate_untrained_baseline(
    model: MAMLTRPO, env: gym.Env | VecEnv | str, init_seed: int | None = None, **kwargs: Any
) -> AdaptationResult:
    """:func:`evaluate_adaptation` of :func:`untrained_model`: same architecture, same adaptation."""
    return evaluate_adaptation(untrained_model(model, init_seed), env, **kwargs)
