"""Which worker steps which tasks: shares balanced by the measured cost of each task's family.

A worker steps its share of a meta-batch's tasks side by side, so a collection lasts as long as the slowest
share. ML10's families cost up to 2.6x one another per step, and a meta-batch lists its tasks family by family,
so equal contiguous halves leave one worker waiting for the other. :class:`StepCosts` keeps each family's
measured seconds per env step (from :attr:`~sb3_maml.sampling.base.Rollouts.task_seconds`) and
:func:`balanced_shares` hands the tasks out longest first to the least loaded worker.

Balancing changes no result: task i of a call draws its resets and action noise from ``seed + i`` wherever it
runs, and the rollouts come back in task order (:meth:`~sb3_maml.sampling.base.Rollouts.gather`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from typing import Any


def task_family(task: Any) -> Hashable:
    """The group whose tasks cost alike per step: a task's ``family`` attribute (an
    :class:`~ml10_gym.tasks.ML10Task`'s), or None (one group) for tasks without one.

    >>> from ml10_gym.tasks import get_task
    >>> task_family(get_task("door-close", 3)), task_family((0.1, 0.2))
    ('door-close', None)
    """
    family = getattr(task, "family", None)
    return family if isinstance(family, Hashable) else None


def balanced_shares(costs: Sequence[float], n_workers: int) -> list[list[int]]:
    """Task indices for each of ``n_workers`` workers, by longest processing time first: the tasks, dearest
    first (ties by index), each to the worker with the least cost so far (ties: the lowest rank). Each share is
    in ascending order; workers beyond the number of tasks get empty shares.

    >>> balanced_shares([3.0, 3.0, 1.0, 1.0, 2.0, 2.0], 2)  # two tasks per family: each worker one of each
    [[0, 2, 4], [1, 3, 5]]
    >>> balanced_shares([3.0, 1.0, 1.0, 1.0], 2)
    [[0], [1, 2, 3]]
    >>> balanced_shares([1.0] * 5, 2)  # equal costs: dealt in turn
    [[0, 2, 4], [1, 3]]

    :raises ValueError: for fewer than one worker or a negative or non-finite cost.
    """
    if n_workers < 1:
        raise ValueError(f"n_workers must be >= 1, got {n_workers}")
    bad = [c for c in costs if not (math.isfinite(c) and c >= 0)]
    if bad:
        raise ValueError(f"task costs must be finite and >= 0, got {bad[:3]}")
    loads = [0.0] * n_workers
    shares: list[list[int]] = [[] for _ in range(n_workers)]
    for index in sorted(range(len(costs)), key=lambda i: (-costs[i], i)):
        rank = min(range(n_workers), key=lambda r: (loads[r], r))
        shares[rank].append(index)
        loads[rank] += costs[index]
    return [sorted(share) for share in shares]


class StepCosts:
    """Seconds per env step of each task family, measured in the collections so far (a running mean with
    weight ``decay`` on the past), and the shares they balance.

    A family not measured yet costs the mean of those measured (1.0 when none is): the first collection of a
    sampler is dealt in turn.

    :param group: the key whose tasks cost alike (default :func:`task_family`).
    :param decay: weight of the earlier estimate when a new measurement arrives, in [0, 1).
    """

    def __init__(self, group: Callable[[Any], Hashable] = task_family, decay: float = 0.5) -> None:
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay}")
        self.group, self.decay = group, decay
        self.seconds_per_step: dict[Hashable, float] = {}

    def estimate(self, tasks: Sequence[Any]) -> list[float]:
        """Each task's expected seconds per step."""
        known = self.seconds_per_step
        default = sum(known.values()) / len(known) if known else 1.0
        return [known.get(self.group(task), default) for task in tasks]

    def shares(self, tasks: Sequence[Any], n_workers: int) -> list[list[int]]:
        """:func:`balanced_shares` of ``tasks`` over ``n_workers`` by their estimated costs."""
        return balanced_shares(self.estimate(tasks), n_workers)

    def record(self, tasks: Sequence[Any], task_seconds: Sequence[float], n_steps: int) -> None:
        """Fold in a collection's seconds per task (NaN where a VecEnv did not time its columns: ignored)."""
        measured: dict[Hashable, list[float]] = {}
        for task, seconds in zip(tasks, task_seconds, strict=True):
            if math.isfinite(seconds) and n_steps > 0:
                measured.setdefault(self.group(task), []).append(seconds / n_steps)
        for key, values in measured.items():
            value = sum(values) / len(values)
            old = self.seconds_per_step.get(key)
            self.seconds_per_step[key] = value if old is None else self.decay * old + (1 - self.decay) * value
