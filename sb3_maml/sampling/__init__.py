"""Collecting a meta-batch: the :class:`Sampler` interface, in-process and multi-process backends."""

from sb3_maml.sampling.base import Rollouts, Sampler, StepHook, StopCollection
from sb3_maml.sampling.local import LocalSampler, VecEnvSampler
from sb3_maml.sampling.workers import ProcessSampler, SamplerError, usable_cores

__all__ = [
    "LocalSampler",
    "ProcessSampler",
    "Rollouts",
    "Sampler",
    "SamplerError",
    "StepHook",
    "StopCollection",
    "VecEnvSampler",
    "usable_cores",
]
