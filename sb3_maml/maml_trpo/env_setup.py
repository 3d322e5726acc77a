"""Turning the env a user passes into the VecEnv of task columns MAML samples on."""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from ml10_gym.protocol import META_ENV_METHODS, check_meta_env


def env_factory(env: gym.Env) -> Callable[[], gym.Env]:
    """A picklable function that builds fresh copies of ``env`` (without a Monitor wrapper).

    It remakes the env from its spec when the spec can be remade (then nothing of the instance travels),
    else it deep-copies the instance.
    """
    inner = env.env if isinstance(env, Monitor) else env
    if inner.spec is not None:
        try:
            gym.make(inner.spec).close()
            return functools.partial(gym.make, inner.spec)
        except (gym.error.Error, ValueError, TypeError, AttributeError):  # a spec that cannot be remade
            pass
    return functools.partial(copy.deepcopy, inner)


def task_vec_env(env: VecEnv, meta_batch_size: int) -> VecEnv:
    """One column per task: a single-env DummyVecEnv is widened to ``meta_batch_size`` copies of its env.

    Any other VecEnv is used as it is, running the meta-batch in waves of ``num_envs`` tasks.

    :raises ValueError: if ``num_envs`` does not divide ``meta_batch_size``.
    """
    if isinstance(env, DummyVecEnv) and env.num_envs == 1 and meta_batch_size > 1:
        first = env.envs[0]
        factory = env_factory(first)
        copies = [Monitor(factory()) if isinstance(first, Monitor) else factory() for _ in range(meta_batch_size - 1)]
        return DummyVecEnv([_returns(e) for e in [first, *copies]])
    if meta_batch_size % env.num_envs:
        raise ValueError(
            f"meta_batch_size={meta_batch_size} must be a multiple of the VecEnv's num_envs={env.num_envs} "
            "(tasks run in waves of num_envs)"
        )
    return env


def prepare_task_env(env: gym.Env | VecEnv | str, n_tasks: int) -> VecEnv:
    """A VecEnv of task columns for ``n_tasks`` tasks from an id, an env or a VecEnv of meta-envs.

    :raises TypeError: if the env does not follow the meta-env protocol, naming the missing methods.
    """
    if isinstance(env, str):
        env = gym.make(env)
    check_task_env(env)
    if not isinstance(env, VecEnv):
        env = DummyVecEnv([_returns(Monitor(env))])
    return task_vec_env(env, n_tasks)


def check_task_env(env: gym.Env | VecEnv) -> None:
    """Raise TypeError naming what is missing if ``env`` (or a VecEnv's sub-envs) is not a meta-env."""
    if isinstance(env, VecEnv):
        missing = [m for m in META_ENV_METHODS if not env.has_attr(m)]
        if missing:
            raise TypeError(f"the VecEnv's sub-envs are not meta-environments: they lack {', '.join(missing)}")
    else:
        check_meta_env(env)


def _returns(env: gym.Env) -> Any:
    def factory() -> gym.Env:
        return env

    return factory


def episode_limit(env: VecEnv) -> int:
    """The ``max_episode_steps`` of the sub-envs' TimeLimit.

    :raises ValueError: if the env has none, saying to pass ``n_steps``.
    """
    try:
        limit = env.get_attr("_max_episode_steps", indices=[0])[0]
    except AttributeError:
        limit = None
    if not isinstance(limit, int) or limit < 1:
        raise ValueError(
            "cannot tell the episode length: the env has no TimeLimit (make it with max_episode_steps, "
            "or pass n_steps, the steps per task and phase)"
        )
    return limit
