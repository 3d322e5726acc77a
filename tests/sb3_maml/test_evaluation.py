"""evaluate_adaptation and the untrained baseline: shapes, determinism, column 0, counting."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.evaluation import AdaptationResult, evaluate_adaptation, evaluate_untrained_baseline, untrained_model
from tests.sb3_maml.conftest import TINY, point_nav


@pytest.fixture(scope="module")
def trained() -> MAMLTRPO:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    model.learn(3 * model.steps_per_iteration)
    return model


def test_shapes_and_column_zero_is_before_adaptation(trained: MAMLTRPO) -> None:
    result = evaluate_adaptation(trained, point_nav(), adaptation_steps=3, episodes_per_step=2, n_tasks=5, seed=3)
    assert result.returns.shape == result.success.shape == result.episodes.shape == (5, 4)
    assert result.task_names == ["point-nav"] * 5
    assert (result.episodes == 2).all()  # every task counts exactly its own episodes
    unadapted = evaluate_adaptation(trained, point_nav(), adaptation_steps=0, episodes_per_step=2, n_tasks=5, seed=3)
    np.testing.assert_array_equal(unadapted.returns[:, 0], result.returns[:, 0])
    assert not np.allclose(result.returns[:, 0], result.returns[:, 3])


def test_deterministic_for_a_seed_and_leaves_training_rngs_alone(trained: MAMLTRPO) -> None:
    state = th.get_rng_state()
    np_state = np.random.get_state()[1].copy()  # noqa: NPY002  # the global SB3 seeds
    a = evaluate_adaptation(trained, point_nav(), adaptation_steps=1, episodes_per_step=2, n_tasks=4, seed=7)
    b = evaluate_adaptation(trained, point_nav(), adaptation_steps=1, episodes_per_step=2, n_tasks=4, seed=7)
    c = evaluate_adaptation(trained, point_nav(), adaptation_steps=1, episodes_per_step=2, n_tasks=4, seed=8)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.array_equal(a.returns, c.returns)
    assert th.equal(th.get_rng_state(), state)
    np.testing.assert_array_equal(np.random.get_state()[1], np_state)  # noqa: NPY002


def test_result_round_trips_through_json(trained: MAMLTRPO) -> None:
    result = evaluate_adaptation(trained, point_nav(), adaptation_steps=1, episodes_per_step=1, n_tasks=3, seed=0)
    again = AdaptationResult.from_dict(json.loads(json.dumps(result.to_dict())))
    np.testing.assert_array_equal(again.returns, result.returns)
    assert again.task_names == result.task_names and again.adaptation_steps == 1
    assert result.by_family()["point-nav"]["returns"] == pytest.approx(result.returns.mean(axis=0).tolist())


def test_untrained_baseline_is_the_initialisation_of_the_same_architecture(trained: MAMLTRPO) -> None:
    baseline = untrained_model(trained)
    fresh = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    for key, value in fresh.policy.state_dict().items():
        assert th.equal(baseline.policy.state_dict()[key], value), key
    assert not th.equal(baseline.policy.log_std, trained.policy.log_std)
    assert (baseline.inner_lr, baseline.baseline) == (trained.inner_lr, trained.baseline)
    result = evaluate_untrained_baseline(trained, point_nav(), adaptation_steps=1, episodes_per_step=1, n_tasks=3)
    assert result.returns.shape == (3, 2)


def test_real_ml10_family_tiny_budget() -> None:
    model = MAMLTRPO(
        "MlpPolicy", gym.make("ML10-reach-v0", max_episode_steps=5), meta_batch_size=2, episodes_per_task=1
    )
    env = gym.make("ML10-door-close-v0", max_episode_steps=5)
    result = evaluate_adaptation(model, env, adaptation_steps=2, episodes_per_step=1, n_tasks=2, seed=0)
    assert result.task_names == ["door-close", "door-close"] and result.returns.shape == (2, 3)
    again = evaluate_adaptation(model, env, adaptation_steps=2, episodes_per_step=1, n_tasks=2, seed=0)
    np.testing.assert_array_equal(result.returns, again.returns)


@pytest.mark.parametrize("kwargs", [{"adaptation_steps": -1}, {"episodes_per_step": 0}, {"n_tasks": 0}])
def test_bad_arguments(trained: MAMLTRPO, kwargs: dict) -> None:
    with pytest.raises(ValueError, match="need adaptation_steps"):
        evaluate_adaptation(trained, point_nav(), **kwargs)


def test_env_without_protocol_is_refused(trained: MAMLTRPO) -> None:
    with pytest.raises(TypeError, match="sample_tasks"):
        evaluate_adaptation(trained, "Pendulum-v1")
