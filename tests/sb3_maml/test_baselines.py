"""Returns-to-go, episode clocks and the linear feature baseline on hand-checked cases."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_maml.baselines import discounted_returns, episode_clock, fit_linear_baseline, linear_features


def test_discounted_returns_stop_at_episode_boundaries() -> None:
    rewards = np.array([[1.0, 1.0, 1.0, 2.0, 2.0]])
    starts = np.array([[1.0, 0.0, 0.0, 1.0, 0.0]])
    expected = [1 + 0.5 + 0.25, 1 + 0.5, 1.0, 2 + 1.0, 2.0]
    np.testing.assert_allclose(discounted_returns(rewards, starts, gamma=0.5)[0], expected)


def test_episode_clock_restarts_with_each_episode() -> None:
    starts = np.array([[1, 0, 0, 1, 0], [1, 0, 1, 0, 0]], dtype=float)
    np.testing.assert_array_equal(episode_clock(starts), [[0, 1, 2, 0, 1], [0, 1, 0, 1, 2]])


def test_linear_features_are_garages() -> None:
    obs = np.array([[[0.5, -20.0]]])
    features = linear_features(obs, np.array([[50.0]]))
    np.testing.assert_allclose(features[0, 0], [0.5, -10.0, 0.25, 100.0, 0.5, 0.25, 0.125, 1.0])


def test_linear_baseline_recovers_a_linear_target_per_task() -> None:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2, 200, 3))
    clock = np.tile(np.arange(200.0), (2, 1))
    targets = np.stack([obs[0] @ [1.0, 2.0, 3.0] + 0.01 * clock[0], -(obs[1] ** 2).sum(-1)])
    values = fit_linear_baseline(obs, clock, targets)
    np.testing.assert_allclose(values, targets, atol=1e-3)


def test_linear_baseline_survives_constant_observations() -> None:
    values = fit_linear_baseline(np.zeros((1, 10, 2)), np.zeros((1, 10)), np.full((1, 10), 3.0))
    assert values == pytest.approx(np.full((1, 10), 3.0), abs=1e-3)
