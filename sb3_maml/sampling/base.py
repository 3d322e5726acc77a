"""What a sampler gives the algorithm, and the interface every backend implements."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sb3_maml.adaptation import Params

StepHook = Callable[[int, list[dict[str, Any]], np.ndarray], bool]
"""Called after every vectorised env step with (envs stepped, infos, dones); False stops collection."""


@dataclass
class Rollouts:
    """``n_steps`` transitions of each of T tasks, collected with each task's own parameters.

    Arrays are task-major: (T, n_steps, ...). ``episode_starts[t, i]`` is 1.0 where step i begins an
    episode. Episodes still running at the end of the budget are not in the episode statistics.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode_starts: np.ndarray
    log_probs: np.ndarray
    episode_returns: list[list[float]] = field(default_factory=list)  # undiscounted, per task
    episode_successes: list[list[float]] = field(default_factory=list)  # 1.0 if any step succeeded
    task_names: list[str | None] = field(default_factory=list)  # info["task_name"] where the env gives one

    @property
    def n_tasks(self) -> int:
        return int(self.observations.shape[0])


class StopCollection(Exception):
    """Raised by a sampler when the step hook asked to stop (a callback returned False)."""


class Sampler(Protocol):
    """Collects rollouts of a meta-batch: one interface for the in-process and multi-process backends.

    A backend owns its environments; tasks and parameters travel to it, environments never do.
    """

    def collect(self, tasks: Sequence[Any], params: Params, n_steps: int, on_step: StepHook) -> Rollouts:
        """Run each task for ``n_steps`` steps with its slice of the batched ``params`` (leading dim T)."""
        ...

    def close(self) -> None:
        """Release the backend's environments and processes."""
        ...
