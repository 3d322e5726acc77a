"""What one remote worker does: step a contiguous block of a meta-batch's tasks on envs it keeps.

Shared by the backends whose workers live outside the main process, so that every backend collects a
block the same way and results do not depend on the backend: envs built once from the factory (Monitor
wrapped, one per task of the largest block seen), stepped together by a :class:`VecEnvSampler` over a
DummyVecEnv, with the block's seed ``seed + first``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_maml.sampling.base import Rollouts
from sb3_maml.sampling.local import VecEnvSampler

EnvFactory = Callable[[], gym.Env]


class TaskBlock:
    """A worker's envs and in-process sampler, kept across calls.

    :param env_factory: builds one fresh meta-env.
    :param policy: the policy whose architecture the parameters fill (a CPU copy).
    """

    def __init__(self, env_factory: EnvFactory, policy: ActorCriticPolicy) -> None:
        self.env_factory, self.policy = env_factory, policy
        self.envs: list[gym.Env] = []
        self.sampler: VecEnvSampler | None = None

    def collect(
        self,
        tasks: Sequence[Any],
        params: dict[str, np.ndarray],
        n_steps: int,
        seed: int,
        deterministic: bool = False,
    ) -> Rollouts:
        """Collect ``tasks`` (a block whose first task is task ``first`` of the call, ``seed`` being the
        call's seed plus ``first``) with their rows of ``params``."""
        while len(self.envs) < len(tasks):
            self.envs.append(Monitor(self.env_factory()))
        if self.sampler is None or self.sampler.env.num_envs != len(tasks):
            self.sampler = VecEnvSampler(DummyVecEnv([_returns(e) for e in self.envs[: len(tasks)]]), self.policy)
        torch_params = {k: th.from_numpy(np.array(v)) for k, v in params.items()}  # a writable copy
        # Forwarded only when set, so this works with VecEnvSampler.collect with and without the keyword.
        options = {"deterministic": True} if deterministic else {}
        return self.sampler.collect(tasks, torch_params, n_steps, _keep_going, seed, **options)

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.envs, self.sampler = [], None


def _keep_going(*_: Any) -> bool:
    return True


def _returns(env: gym.Env) -> Callable[[], gym.Env]:
    def factory() -> gym.Env:
        return env

    return factory
