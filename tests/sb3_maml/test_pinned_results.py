"""Refactors and speed work change no result: short training runs end with exactly the parameters they ended with
before (pinned as digests of the final ``state_dict``).

A change that alters the numbers on purpose updates these digests in its own commit, saying why. History:

- pinned on the code before issues 10 and 11 (main at f7df6f7);
- re-pinned when the inner step got one definition (``adaptation.adapt_parameters``): before it, the outer step
  recomputed the adapted ``log_std`` with a differently rounded Gaussian log-density than collection used, so the
  two disagreed in the last bits. Now both compute SB3's rounding exactly. The outer step amplifies last-bit
  differences (CG on a Fisher matrix damped by 1e-5, then the line search): on the old code, changing
  ``inner_lr`` by one part in 10^7 moves the first iteration's KL from 0.001818 to 0.001824 and its surrogate
  gain by 3%; the refactor moved them as much (0.001850).

The digests hold for this project's machines (CPU torch 2.13, one thread); another BLAS may round differently.
"""

from __future__ import annotations

import hashlib
from typing import Any

import gymnasium as gym
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.maml_trpo import fisher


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
        ({"n_workers": 1}, "d991d583ebc5a616"),
        ({"n_workers": 2}, "d991d583ebc5a616"),
        ({"n_workers": 1, "baseline": "linear"}, "f2e3ce968565ae14"),
        ({"n_workers": 1, "first_order": True}, "614ac0a70a65eecc"),
        ({"n_workers": 1, "num_inner_steps": 2}, "6e80192ca5856712"),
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
    assert digest(model) == "7c129858215ba54e"


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({}, "d991d583ebc5a616"),
        ({"first_order": True}, "614ac0a70a65eecc"),
        ({"num_inner_steps": 2}, "6e80192ca5856712"),
    ],
    ids=["second order", "first order", "two inner steps"],
)
def test_recorded_fisher_products_end_with_the_pinned_parameters(
    options: dict[str, Any], expected: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(fisher, "TRACE_MIN_SAMPLES", 0)  # record at any size: these runs are small
    th.set_num_threads(1)
    env = gym.make("MAML-PointNav-v0", max_episode_steps=10)
    model = MAMLTRPO("MlpPolicy", env, **POINT_NAV, n_workers=1, **options)
    model.learn(3 * model.steps_per_iteration)
    assert fisher.TangentMap._recordings.get(model.policy), "the run did not replay a recording"
    assert digest(model) == expected
