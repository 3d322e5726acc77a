"""The result of a meta-evaluation: per task and column (after 0..K inner steps), returns, success and what tells
adapting from exploring less (:class:`AdaptationResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class AdaptationResult:
    """Returns and success of each task after 0..K inner steps (column k: after k steps).

    :param task_names: the family (``info["task_name"]``) of each task, or the task's repr.
    :param returns: (n_tasks, K + 1) mean undiscounted episode return.
    :param success: (n_tasks, K + 1) fraction of episodes that succeeded at some step.
    :param episodes: (n_tasks, K + 1) complete episodes each mean is over.
    :param seed: the evaluation's seed; one drawn for an evaluation given none (see :func:`evaluate_adaptation`).
    :param action_std: (n_tasks, K + 1) mean over action dimensions of ``exp(log_std)`` of the parameters column k
        acted with (the initialisation, then the task's adapted ones); None for a policy without ``log_std``
        (Discrete actions) and in results written before it was recorded.
    :param mean_action_success: (n_tasks, K + 1) success of column k's policy acting with its mean action, one
        episode per task from the reset of the column's reported episodes (the same seed), so that sampled and
        mean-action success are paired; a sampled success that rises while this does not is less exploration,
        not adaptation to the task. For a deterministic result, ``success`` itself. None when not collected
        (``evaluate_adaptation(mean_action_episodes=False)``, results written before it was recorded).
    """

    task_names: list[str]
    returns: np.ndarray
    success: np.ndarray
    episodes: np.ndarray
    episodes_per_step: int
    seed: int | None = None
    deterministic: bool = False  # columns from episodes acting with the mean (True) or sampled (False)
    extra: dict[str, Any] = field(default_factory=dict)
    action_std: np.ndarray | None = None
    mean_action_success: np.ndarray | None = None

    @property
    def num_inner_steps(self) -> int:
        """K: the inner steps evaluated (columns 0..K)."""
        return int(self.returns.shape[1]) - 1

    def column_mean(self, values: np.ndarray, step: int = -1) -> float:
        """The mean of column ``step`` of a (n_tasks, K + 1) array over the tasks, or, where the protocol says so
        (``extra["family_weighted_means"]``, Meta-World+'s), over the families of their tasks' means."""
        if self.extra.get("family_weighted_means"):
            return float(np.mean([values[rows, step].mean() for rows in self._family_rows().values()]))
        return float(values[:, step].mean())

    def mean_success(self, step: int = -1) -> float:
        return self.column_mean(self.success, step)

    def mean_return(self, step: int = -1) -> float:
        return self.column_mean(self.returns, step)

    def _family_rows(self) -> dict[str, list[int]]:
        return {name: [i for i, n in enumerate(self.task_names) if n == name] for name in sorted(set(self.task_names))}

    def by_family(self) -> dict[str, dict[str, list[float]]]:
        """Per family, the mean return and success of each column, and where recorded its mean ``action_std`` and
        ``mean_action_success``."""
        out = {}
        for name, rows in self._family_rows().items():
            out[name] = {
                "returns": self.returns[rows].mean(axis=0).tolist(),
                "success": self.success[rows].mean(axis=0).tolist(),
                "n_tasks": [float(len(rows))],
            }
            for key, values in (("action_std", self.action_std), ("mean_action_success", self.mean_action_success)):
                if values is not None:
                    out[name][key] = values[rows].mean(axis=0).tolist()
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "task_names": list(self.task_names),
            "returns": self.returns.tolist(),
            "success": self.success.tolist(),
            "episodes": self.episodes.tolist(),
            "episodes_per_step": self.episodes_per_step,
            "num_inner_steps": self.num_inner_steps,
            "seed": self.seed,
            "deterministic": self.deterministic,
            "action_std": None if self.action_std is None else self.action_std.tolist(),
            "mean_action_success": None if self.mean_action_success is None else self.mean_action_success.tolist(),
            "mean_action_episodes": self.mean_action_success is not None,
            "by_family": self.by_family(),
            **self.extra,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AdaptationResult:
        known = {
            "task_names",
            "returns",
            "success",
            "episodes",
            "episodes_per_step",
            "seed",
            "deterministic",
            "num_inner_steps",
            "adaptation_steps",  # the same, in results written before 2026-12-22
            "by_family",
            "action_std",
            "mean_action_success",
            "mean_action_episodes",
        }
        return cls(
            task_names=list(data["task_names"]),
            returns=np.asarray(data["returns"], dtype=np.float64),
            success=np.asarray(data["success"], dtype=np.float64),
            # Results written before episode counts were recorded: every task had its episodes_per_step.
            episodes=np.asarray(data.get("episodes", np.full(np.shape(data["returns"]), data["episodes_per_step"]))),
            episodes_per_step=int(data["episodes_per_step"]),
            seed=data.get("seed"),
            deterministic=bool(data.get("deterministic", False)),  # earlier results were all sampled
            extra={k: v for k, v in data.items() if k not in known},
            action_std=_optional_array(data.get("action_std")),  # absent from results written before them
            mean_action_success=_optional_array(data.get("mean_action_success")),
        )


def _optional_array(values: Any) -> np.ndarray | None:
    return None if values is None else np.asarray(values, dtype=np.float64)
