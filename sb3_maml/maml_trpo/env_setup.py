"""Turning the env a user passes into the VecEnv of task columns MAML samples on."""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv


def clone_env(env: gym.Env) -> gym.Env:
    """A fresh copy of ``env``: remade from its spec when it has a usable one, else a deep copy."""
    inner = env.env if isinstance(env, Monitor) else env
    try:
        clone = gym.make(inner.spec) if inner.spec is not None else copy.deepcopy(inner)
    except (gym.error.Error, ValueError, TypeError, AttributeError):  # a spec that cannot be remade
        clone = copy.deepcopy(inner)
    return Monitor(clone) if isinstance(env, Monitor) else clone


def task_vec_env(env: VecEnv, meta_batch_size: int) -> VecEnv:
    """One column per task: a single-env DummyVecEnv is widened to ``meta_batch_size`` copies of its env.

    Any other VecEnv is used as it is, running the meta-batch in waves of ``num_envs`` tasks.

    :raises ValueError: if ``num_envs`` does not divide ``meta_batch_size``.
    """
    if isinstance(env, DummyVecEnv) and env.num_envs == 1 and meta_batch_size > 1:
        first = env.envs[0]
        envs = [first, *(clone_env(first) for _ in range(meta_batch_size - 1))]
        return DummyVecEnv([_returns(e) for e in envs])
    if meta_batch_size % env.num_envs:
        raise ValueError(
            f"meta_batch_size={meta_batch_size} must be a multiple of the VecEnv's num_envs={env.num_envs} "
            "(tasks run in waves of num_envs)"
        )
    return env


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
