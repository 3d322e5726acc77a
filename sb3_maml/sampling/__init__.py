"""Collecting a meta-batch: the :class:`Sampler` interface and its in-process backend."""

from sb3_maml.sampling.base import Rollouts, Sampler, StepHook, StopCollection
from sb3_maml.sampling.local import VecEnvSampler

__all__ = ["Rollouts", "Sampler", "StepHook", "StopCollection", "VecEnvSampler"]
