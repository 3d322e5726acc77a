"""Collecting a meta-batch: the :class:`Sampler` interface, an in-process and a multi-process backend."""

from sb3_maml.sampling.base import Rollouts, Sampler, StepHook, StopCollection
from sb3_maml.sampling.local import VecEnvSampler
from sb3_maml.sampling.workers import ProcessSampler, usable_cores

__all__ = ["ProcessSampler", "Rollouts", "Sampler", "StepHook", "StopCollection", "VecEnvSampler", "usable_cores"]
