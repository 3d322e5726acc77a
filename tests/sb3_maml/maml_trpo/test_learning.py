"""MAML-TRPO learns to adapt: on point navigation, one inner step beats every task-agnostic policy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from sb3_maml import MAMLTRPO
from sb3_maml.evaluation import adaptation_rollouts
from tests.helpers import point_nav

HORIZON = 20


def best_task_agnostic_return(goals: np.ndarray) -> float:
    """An upper bound on the mean return of any policy that ignores the task.

    Observations are positions only, so without adapting, the point's trajectory cannot depend on the goal:
    at every step it stands at one point p for all tasks, at mean distance at least that of the goals'
    geometric median. So no task-agnostic policy beats ``-HORIZON * min_p mean_i |p - g_i|``.
    """
    cost = minimize(lambda p: np.linalg.norm(goals - p, axis=1).mean(), goals.mean(axis=0), method="Nelder-Mead")
    return -HORIZON * float(cost.fun)


def mean_return(rollouts) -> float:  # type: ignore[no-untyped-def]
    return float(np.mean([r for task in rollouts.episode_returns for r in task]))


@pytest.mark.slow
def test_point_navigation_adapts_in_one_step() -> None:
    model = MAMLTRPO(
        "MlpPolicy",
        point_nav(HORIZON),
        meta_batch_size=20,
        episodes_per_task=10,
        baseline="linear",
        seed=0,
        n_workers=1,  # in this process: a PointNav step costs less than sending it to a worker process
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [32, 32]}},
    )
    model.learn(15 * model.steps_per_iteration)

    eval_env = point_nav(HORIZON)
    eval_env.reset(seed=123)
    tasks = eval_env.unwrapped.sample_tasks(40)
    (before, after), _ = adaptation_rollouts(model, tasks, env=eval_env)
    pre, post = mean_return(before), mean_return(after)
    agnostic = best_task_agnostic_return(np.asarray(tasks))
    print(f"pre-adaptation {pre:.2f}, post-adaptation {post:.2f}, best task-agnostic bound {agnostic:.2f}")
    assert post > pre + 2.0
    assert post > agnostic + 1.5
