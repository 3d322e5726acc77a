"""Refactors and speed work change no result: short training runs end with exactly the parameters they ended with
before (pinned as digests of the final ``state_dict``, computed on the code before the refactor of issue 10 and
the speed work of issue 11).

A change that alters the algorithm on purpose updates these digests in its own commit, saying why. The digests
hold for this project's machines (CPU torch 2.13, one thread); another BLAS may round differently.
"""

from __future__ import annotations

import hashlib
from typing import Any

import gymnasium as gym
import pytest
import torch as th

from sb3_maml import MAMLTRPO


def digest(model: MAMLTRPO) -> str:
    h = hashlib.sha256()
    for name, value in sorted(model.policy.state_dict().items()):
        h.update(name.encode())
        h.update(value.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


POINT_NAV = {
    "seed": 3,
    "meta_batch_size": 4,
    "episodes_per_task": 2,
    "policy_kwargs": {"net_arch": {"pi": [16, 16], "vf": [8]}},
}


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({"n_workers": 1}, "aa115cc93c2c61b3"),
        ({"n_workers": 2}, "aa115cc93c2c61b3"),
        ({"n_workers": 1, "baseline": "linear"}, "8e4ba8a400ab6b57"),
        ({"n_workers": 1, "first_order": True}, "b77ed661531e7483"),
        ({"n_workers": 1, "num_inner_steps": 2}, "ed4ca89c12f0589f"),
    ],
    ids=["second order", "two workers", "linear baseline", "first order", "two inner steps"],
)
def test_three_point_nav_iterations_end_with_the_pinned_parameters(options: dict[str, Any], expected: str) -> None:
    th.set_num_threads(1)
    env = gym.make("MAML-PointNav-v0", max_episode_steps=10)
    model = MAMLTRPO("MlpPolicy", env, **POINT_NAV, **options)
    model.learn(3 * model.steps_per_iteration)
    assert digest(model) == expected


def test_two_ml10_iterations_end_with_the_pinned_parameters() -> None:
    th.set_num_threads(1)
    model = MAMLTRPO(
        "MlpPolicy", "ML10-train-v0", seed=1, meta_batch_size=2, episodes_per_task=1, n_steps=40, n_workers=1
    )
    model.learn(2 * model.steps_per_iteration)
    assert digest(model) == "dca48777fb27f83e"
