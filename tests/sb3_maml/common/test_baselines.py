"""Returns-to-go, episode clocks, the linear feature baseline and the fitted value MLP on hand-checked cases."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_maml.common.baselines import (
    BASELINES,
    discounted_returns,
    episode_clock,
    fit_linear_baseline,
    fit_value_mlp,
    linear_features,
    standardise,
    time_features,
)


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


def test_time_features_are_the_linear_baselines_time_terms() -> None:
    expected = [[0, 0, 0], [0.5, 0.25, 0.125], [2, 4, 8]]
    np.testing.assert_allclose(time_features(np.array([[0.0, 50.0, 200.0]]))[0], expected)


def test_standardise_maps_back_and_leaves_constant_columns_finite() -> None:
    x = np.array([[1.0, 5.0], [3.0, 5.0], [8.0, 5.0]])
    z, mean, std = standardise(x, axis=0)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z[:, 0].std(), 1.0)
    np.testing.assert_array_equal(z[:, 1], 0.0)  # a constant column: std taken as 1, no division by 0
    np.testing.assert_allclose(z * std + mean, x)


def episodic_returns(n_tasks: int = 3, length: int = 50, episodes: int = 4) -> tuple[np.ndarray, ...]:
    """Returns of a reward of 1 per step, undiscounted: they fall with the clock and ignore the observations."""
    starts = np.zeros((n_tasks, length * episodes))
    starts[:, ::length] = 1.0
    obs = np.random.default_rng(0).normal(size=(n_tasks, length * episodes, 2))
    returns = discounted_returns(np.ones(starts.shape) * 5.0, starts, gamma=1.0)  # 250 down to 5
    return obs, episode_clock(starts), returns


def test_fitted_value_mlp_predicts_the_return_from_the_time_feature_when_returns_are_large() -> None:
    obs, clock, returns = episodic_returns()
    values = fit_value_mlp(obs, clock, returns, epochs=200, batch_size=64)
    # returns up to 250: raw targets would leave a tanh MLP far off in 200 short epochs; standardised, it fits
    assert np.sqrt(np.mean((values - returns) ** 2)) < 0.1 * returns.std()


def test_fitted_value_mlp_is_deterministic_and_leaves_the_global_torch_stream_alone() -> None:
    obs, clock, returns = episodic_returns()
    th.manual_seed(123)
    expected_next = th.rand(3)
    th.manual_seed(123)
    first = fit_value_mlp(obs, clock, returns, epochs=2)
    assert th.equal(th.rand(3), expected_next)
    np.testing.assert_array_equal(fit_value_mlp(obs, clock, returns, epochs=2), first)
    assert not np.array_equal(fit_value_mlp(obs, clock, returns, epochs=2, seed=1), first)


def test_baselines_list_names_all_three_when_read_by_the_cli_and_the_algorithm() -> None:
    from sb3_maml.app.cli import build_parser

    assert BASELINES == ("value", "linear", "fitted_value")
    args = build_parser().parse_args(["train", "--out", "x", "--baseline", "fitted_value"])
    assert args.baseline == "fitted_value"
