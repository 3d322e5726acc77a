"""Which backend samples: one rule for training (:attr:`MAMLTRPO.sampler`) and evaluation."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.sampling.base import Sampler
from sb3_maml.sampling.local import LocalSampler
from sb3_maml.sampling.workers import EnvFactory, ProcessSampler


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
