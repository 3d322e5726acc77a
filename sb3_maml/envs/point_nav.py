"""2-D point navigation (Finn et al., 2017, section 5.3): a fast, MuJoCo-free meta-env for tests and trials.

A point starts at the origin and moves by ``0.1 * clip(action, -1, 1)`` each step; the task is a goal
drawn uniformly from [-0.5, 0.5]^2 that the agent does not observe (it sees only its position) and the
reward is minus the distance to the goal. Episodes last ``max_episode_steps`` (100, as in the MAML paper)
and never terminate early. ``info["success"]`` is 1.0 within 0.05 of the goal.

Because the goal is hidden, the best policy that ignores the task stays at the origin (the centre of the
goal distribution); a policy can only do better by adapting to rewards.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

GOAL_LOW, GOAL_HIGH = -0.5, 0.5
STEP_SCALE = 0.1
SUCCESS_RADIUS = 0.05


class PointNavEnv(gym.Env[npt.NDArray[np.float32], npt.NDArray[np.float32]]):
    """The point-navigation meta-env. Tasks are goals, ``(x, y)`` tuples of floats."""

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._goal: tuple[float, float] | None = None
        self._position = np.zeros(2)

    def sample_tasks(self, n_tasks: int) -> list[tuple[float, float]]:
        if isinstance(n_tasks, bool) or not isinstance(n_tasks, (int, np.integer)) or n_tasks < 1:
            raise ValueError(f"n_tasks must be a positive integer, got {n_tasks!r}")
        goals = self.np_random.uniform(GOAL_LOW, GOAL_HIGH, size=(n_tasks, 2))
        return [(float(x), float(y)) for x, y in goals]

    def set_task(self, task: tuple[float, float]) -> None:
        try:
            goal = np.asarray(task, dtype=np.float64)
        except (TypeError, ValueError):
            goal = np.full(1, np.nan)
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"a point-navigation task is a finite (x, y) goal, got {task!r}")
        self._goal = (float(goal[0]), float(goal[1]))

    def get_task(self) -> tuple[float, float]:
        if self._goal is None:
            raise RuntimeError("no task yet: call set_task(task) or reset() first")
        return self._goal

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options and "task" in options:
            self.set_task(options["task"])
        if self._goal is None:  # drawn apart from np_random, so that sample_tasks after reset(seed) repeats
            x, y = np.random.default_rng(seed).uniform(GOAL_LOW, GOAL_HIGH, size=2)
            self._goal = (float(x), float(y))
        self._position = np.zeros(2)
        return self._position.astype(np.float32), {"task_name": "point-nav"}

    def step(
        self, action: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be a finite array of shape (2,), got {action!r}")
        self._position = self._position + STEP_SCALE * np.clip(action, -1.0, 1.0)
        distance = float(np.linalg.norm(self._position - np.asarray(self.get_task())))
        info = {"success": float(distance < SUCCESS_RADIUS), "task_name": "point-nav", "distance": distance}
        return self._position.astype(np.float32), -distance, False, False, info
