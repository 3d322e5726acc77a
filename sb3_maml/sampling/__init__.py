"""Collecting a meta-batch: the :class:`Sampler` interface, an in-process, a multi-process and a Ray backend
(:class:`RaySampler` imports Ray only when it is built)."""

from sb3_maml.sampling.base import Rollouts, Sampler, StepHook, StopCollection
from sb3_maml.sampling.choice import make_sampler, training_sampler, vec_env_factory
from sb3_maml.sampling.local import LocalSampler, VecEnvSampler
from sb3_maml.sampling.process import ProcessSampler, SamplerError, usable_cores
from sb3_maml.sampling.ray import RaySampler

__all__ = [
    "LocalSampler",
    "ProcessSampler",
    "RaySampler",
    "Rollouts",
    "Sampler",
    "SamplerError",
    "StepHook",
    "StopCollection",
    "VecEnvSampler",
    "make_sampler",
    "training_sampler",
    "usable_cores",
    "vec_env_factory",
]
