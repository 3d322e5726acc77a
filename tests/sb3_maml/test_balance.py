"""Balanced sampler shares: the pure assignment, the cost model, and results that do not depend on the shares."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from ml10_gym.tasks import TRAIN_TASKS, get_task
from sb3_maml.sampling.balance import StepCosts, balanced_shares, task_family
from sb3_maml.sampling.base import RecordedSteps, Rollouts, task_order


@pytest.mark.parametrize("n_workers", [1, 2, 3, 7])
def test_balanced_shares_list_each_task_once_and_stay_within_the_longest_first_bound(n_workers: int) -> None:
    rng = np.random.default_rng(0)
    costs = rng.uniform(0.2, 2.6, size=17).tolist()
    shares = balanced_shares(costs, n_workers)
    assert len(shares) == n_workers
    assert sorted(itertools.chain(*shares)) == list(range(17))
    assert all(share == sorted(share) for share in shares)
    loads = [sum(costs[i] for i in share) for share in shares]
    best_possible = max(sum(costs) / n_workers, max(costs))
    assert max(loads) <= (4 / 3 - 1 / (3 * n_workers)) * best_possible + 1e-12  # Graham's bound


def test_an_ml10_meta_batch_of_two_tasks_per_family_gives_each_worker_one_task_of_every_family() -> None:
    tasks = [get_task(family, goal) for family in TRAIN_TASKS for goal in (0, 1)]
    costs = StepCosts()
    costs.seconds_per_step = {family: 1.0 + 0.3 * k for k, family in enumerate(TRAIN_TASKS)}
    for share in costs.shares(tasks, 2):
        assert sorted(task_family(tasks[i]) for i in share) == sorted(TRAIN_TASKS)


def test_the_contiguous_halves_of_the_old_split_are_what_balancing_improves_on() -> None:
    """Families listed in order with costs rising: equal contiguous halves load one worker 2.2x the other."""
    costs = [1.0, 1.0, 1.2, 1.2, 1.5, 1.5, 2.0, 2.0, 2.6, 2.6]
    halves = [sum(costs[:5]), sum(costs[5:])]
    loads = [sum(costs[i] for i in share) for share in balanced_shares(costs, 2)]
    assert max(halves) / min(halves) > 1.5
    assert max(loads) == pytest.approx(min(loads))


def test_step_costs_learn_each_family_and_price_an_unseen_one_at_the_mean() -> None:
    costs = StepCosts(decay=0.5)
    tasks = [get_task("reach", 0), get_task("door-open", 0), get_task("door-open", 1)]
    costs.record(tasks, [1.0, 3.0, 5.0], n_steps=10)
    assert costs.seconds_per_step == {"reach": 0.1, "door-open": 0.4}
    costs.record(tasks[:1], [2.0], n_steps=10)
    assert costs.seconds_per_step["reach"] == pytest.approx(0.15)  # half the old estimate, half the new
    costs.record(tasks[:1], [math.nan], n_steps=10)  # a VecEnv that did not time its columns: ignored
    assert costs.estimate([get_task("basketball", 0)]) == [pytest.approx((0.15 + 0.4) / 2)]


def test_a_bad_cost_or_worker_count_is_refused_with_what_is_allowed() -> None:
    with pytest.raises(ValueError, match="n_workers must be >= 1"):
        balanced_shares([1.0], 0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        balanced_shares([1.0, math.inf], 2)
    with pytest.raises(ValueError, match=r"decay must be in \[0, 1\)"):
        StepCosts(decay=1.0)


def test_shares_that_miss_or_repeat_a_task_are_refused_before_anything_is_joined() -> None:
    with pytest.raises(ValueError, match="each of the 3 tasks once"):
        task_order([[0, 2], [2]], [2, 1])


def _rollouts(rows: list[int]) -> Rollouts:
    n = len(rows)
    values = np.array(rows, dtype=np.float32)[:, None].repeat(3, axis=1)
    return Rollouts(
        observations=values[..., None],
        actions=values[..., None],
        rewards=values,
        episode_starts=values,
        log_probs=values,
        episode_returns=[[float(r)] for r in rows],
        episode_successes=[[0.0] for _ in rows],
        task_names=[f"t{r}" for r in rows],
        unstable_steps=n,
        task_seconds=[float(r) for r in rows],
    )


def test_gathered_rollouts_and_recorded_steps_are_in_task_order_whatever_the_shares() -> None:
    shares = [[0, 3, 4], [1], [2, 5]]
    joined = Rollouts.gather([_rollouts(s) for s in shares], shares)
    np.testing.assert_array_equal(joined.rewards[:, 0], np.arange(6))
    assert joined.task_names == [f"t{i}" for i in range(6)] and joined.task_seconds == list(map(float, range(6)))
    assert joined.unstable_steps == 6
    parts = []
    for share in shares:
        steps = RecordedSteps()
        steps(len(share), [{"task": i} for i in share], np.array([i % 2 == 0 for i in share]))
        parts.append(steps)
    [(infos, dones)] = RecordedSteps.gather(parts, shares).steps
    assert [info["task"] for info in infos] == list(range(6))
    np.testing.assert_array_equal(dones, [True, False, True, False, True, False])
