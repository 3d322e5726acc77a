from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

import sb3_maml  # noqa: F401  # registers MAML-PointNav-v0
from sb3_maml.app.experiment import ExperimentConfig


class BanditMetaEnv(gym.Env):
    """A test-only Discrete meta-env: the task is the rewarding arm; observations are constant."""

    def __init__(self, n_arms: int = 3) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, (1,), dtype=np.float32)
        self.action_space = spaces.Discrete(n_arms)
        self._arm: int | None = None

    def sample_tasks(self, n_tasks: int) -> list[int]:
        return [int(a) for a in self.np_random.integers(0, self.action_space.n, size=n_tasks)]

    def set_task(self, task: int) -> None:
        self._arm = int(task)

    def get_task(self) -> int:
        assert self._arm is not None
        return self._arm

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if self._arm is None:
            self._arm = self.sample_tasks(1)[0]
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict]:
        reward = float(int(action) == self._arm)
        return np.zeros(1, dtype=np.float32), reward, False, False, {"success": reward}


gym.register("TestBandit-v0", entry_point=BanditMetaEnv, max_episode_steps=5)


def point_nav(max_episode_steps: int = 10) -> gym.Env:
    return gym.make("MAML-PointNav-v0", max_episode_steps=max_episode_steps)


TINY = {
    "meta_batch_size": 4,
    "episodes_per_task": 2,
    "n_workers": 1,
    "policy_kwargs": {"net_arch": {"pi": [16, 16], "vf": [8]}},
}
"""A tiny configuration: one iteration is 4 tasks x 2 episodes x 10 steps x 2 phases = 160 steps."""

POINT_NAV_RUN = ExperimentConfig(
    env="MAML-PointNav-v0",
    eval_env="MAML-PointNav-v0",
    iterations=1,
    meta_batch_size=2,
    episodes_per_task=1,
    max_episode_steps=10,
    eval_freq=1,
    eval_tasks=2,
    eval_episodes=1,
    checkpoint_freq=1,
)
"""An experiment of seconds: one iteration of 2 PointNav tasks x 1 episode of 10 steps."""


@pytest.fixture(autouse=True)
def _one_torch_thread() -> None:
    th.set_num_threads(1)
