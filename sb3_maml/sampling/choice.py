"""Which backend samples: one rule for training (:attr:`MAMLTRPO.sampler`) and evaluation."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_maml.common.meta_env import env_factory
from sb3_maml.sampling.base import Sampler
from sb3_maml.sampling.local import LocalSampler, VecEnvSampler
from sb3_maml.sampling.process import EnvFactory, ProcessSampler


def make_sampler(
    env_factory: EnvFactory,
    policy: ActorCriticPolicy,
    n_workers: int,
    sampler_class: type[Sampler] | None = None,
    sampler_kwargs: dict[str, Any] | None = None,
) -> Sampler:
    """``sampler_class(env_factory, policy, n_workers, **sampler_kwargs)``; without a class, worker processes
    (:class:`ProcessSampler`) for ``n_workers`` > 1 and this process (:class:`LocalSampler`) for 1."""
    if sampler_class is None:
        sampler_class = ProcessSampler if n_workers > 1 else LocalSampler
    return sampler_class(env_factory, policy, n_workers, **(sampler_kwargs or {}))  # type: ignore[call-arg]


def vec_env_factory(env: VecEnv) -> EnvFactory:
    """A factory of fresh copies of a VecEnv's sub-envs: from its first env (a DummyVecEnv), else from the sub-envs'
    spec (:func:`~sb3_maml.common.meta_env.env_factory`).

    :raises ValueError: if the sub-envs cannot be rebuilt (no spec), saying what can be.
    """
    if isinstance(env, DummyVecEnv):
        return env_factory(env.envs[0])
    spec = env.get_attr("spec", indices=[0])[0]
    if spec is None:
        raise ValueError(
            "sampler_class needs an env it can rebuild: pass an id, an env, a DummyVecEnv, or a VecEnv whose "
            "sub-envs were made with gym.make"
        )
    return functools.partial(gym.make, spec)


def training_sampler(
    env: VecEnv,
    policy: ActorCriticPolicy,
    n_workers: int,
    sampler_class: type[Sampler] | None = None,
    sampler_kwargs: dict[str, Any] | None = None,
) -> Sampler:
    """The sampler of a model's training env: :func:`make_sampler` on a factory of the env's copies, for a
    ``sampler_class``, a single env (a one-env DummyVecEnv) or ``n_workers`` > 1 with a DummyVecEnv; otherwise
    :class:`VecEnvSampler` over the user's VecEnv itself, in waves of its ``num_envs`` tasks."""
    dummy = isinstance(env, DummyVecEnv)
    if sampler_class is not None or (dummy and (n_workers > 1 or env.num_envs == 1)):
        return make_sampler(vec_env_factory(env), policy, n_workers, sampler_class, sampler_kwargs)
    return VecEnvSampler(env, policy)
