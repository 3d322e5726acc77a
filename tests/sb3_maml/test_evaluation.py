"""evaluate_adaptation and the untrained baseline: shapes, determinism, column 0, counting, adaptation helps,
deterministic columns, and a baseline that differs from MAML only in the actor's initialisation."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO, adaptation
from sb3_maml.evaluation import (
    AdaptationResult,
    adaptation_rollouts,
    evaluate_adaptation,
    evaluate_untrained_baseline,
    untrained_model,
)
from tests.sb3_maml.conftest import TINY, point_nav


@pytest.fixture(scope="module")
def trained() -> MAMLTRPO:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    model.learn(3 * model.steps_per_iteration)
    return model


@pytest.fixture(scope="module")
def trained_with_value_net() -> MAMLTRPO:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="value", **TINY)
    model.learn(3 * model.steps_per_iteration)
    return model


def test_shapes_and_column_zero_is_before_adaptation(trained: MAMLTRPO) -> None:
    result = evaluate_adaptation(trained, point_nav(), adaptation_steps=3, episodes_per_step=2, n_tasks=5, seed=3)
    assert result.returns.shape == result.success.shape == result.episodes.shape == (5, 4)
    assert result.task_names == ["point-nav"] * 5
    assert (result.episodes == 2).all()  # every task counts exactly its own episodes
    unadapted = evaluate_adaptation(trained, point_nav(), adaptation_steps=0, episodes_per_step=2, n_tasks=5, seed=3)
    np.testing.assert_array_equal(unadapted.returns[:, 0], result.returns[:, 0])


def test_three_steps_raise_the_return_when_the_inner_step_descends_the_loss(trained: MAMLTRPO) -> None:
    # 16 tasks x 8 episodes: the gain of 3 steps (0.7-1.2 over seeds 3-10) stands well above the noise; an
    # inner step of the wrong sign loses 0.9-1.4 on the same seeds.
    result = evaluate_adaptation(trained, point_nav(), adaptation_steps=3, episodes_per_step=8, n_tasks=16, seed=3)
    assert result.mean_return(3) > result.mean_return(0) + 0.3
    assert (result.returns[:, 3] > result.returns[:, 0]).mean() >= 0.75  # most tasks gain, not a few outliers


def test_deterministic_columns_act_with_the_mean_while_the_steps_adapt_on_sampled_episodes(trained: MAMLTRPO) -> None:
    tasks = point_nav().unwrapped.sample_tasks(3)
    sampled, params = adaptation_rollouts(trained, tasks, point_nav(), num_steps=2, n_steps=20, seed=5)
    greedy, greedy_params = adaptation_rollouts(
        trained, tasks, point_nav(), num_steps=2, n_steps=20, seed=5, deterministic=True
    )
    for name, value in params.items():  # the same sampled data, hence the same adapted parameters
        assert th.equal(greedy_params[name], value), name
    assert len(greedy) == 3
    initial = adaptation.batch_parameters(adaptation.actor_parameters(trained.policy, trained._actor_names), 3)
    one_step = trained.adapt(sampled[0], initial)
    for phase, acting in ((greedy[0], initial), (greedy[1], one_step), (greedy[2], params)):
        obs = th.as_tensor(phase.observations)
        mean = adaptation.actor_outputs(trained.policy, acting, obs)
        np.testing.assert_allclose(phase.actions, mean.detach().numpy(), rtol=1e-5, atol=1e-6)
    assert not np.allclose(sampled[1].actions, greedy[1].actions)
    np.testing.assert_array_equal(sampled[0].observations[:, 0], greedy[0].observations[:, 0])  # same resets

    result = evaluate_adaptation(
        trained, point_nav(), adaptation_steps=2, episodes_per_step=2, n_tasks=3, seed=5, deterministic=True
    )
    stochastic = evaluate_adaptation(trained, point_nav(), adaptation_steps=2, episodes_per_step=2, n_tasks=3, seed=5)
    assert result.deterministic and not stochastic.deterministic
    assert not np.allclose(result.returns, stochastic.returns)
    assert AdaptationResult.from_dict(json.loads(json.dumps(result.to_dict()))).deterministic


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


def test_untrained_baseline_differs_from_maml_only_in_the_actors_initialisation_when_a_value_net_is_used(
    trained_with_value_net: MAMLTRPO,
) -> None:
    trained = trained_with_value_net
    baseline = untrained_model(trained)
    fresh = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="value", **TINY)
    actor = set(trained._actor_names)
    for key, value in baseline.policy.state_dict().items():
        expected = fresh.policy if key in actor else trained.policy  # actor: initialisation; critic: trained
        assert th.equal(value, expected.state_dict()[key]), key
    assert not th.equal(fresh.policy.value_net.weight, trained.policy.value_net.weight)  # the critic did train
    assert not th.equal(baseline.policy.log_std, trained.policy.log_std)
    assert (baseline.inner_lr, baseline.baseline) == (trained.inner_lr, trained.baseline)
    untrained_critic = untrained_model(trained, keep_value_network=False)
    for key, value in fresh.policy.state_dict().items():
        assert th.equal(untrained_critic.policy.state_dict()[key], value), key
    result = evaluate_untrained_baseline(trained, point_nav(), adaptation_steps=1, episodes_per_step=1, n_tasks=3)
    assert result.returns.shape == (3, 2)
    assert "meta-trained value network" in result.to_dict()["untrained_baseline"]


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
    with pytest.raises(ValueError, match=f"{next(iter(kwargs))} must be an integer >= "):
        evaluate_adaptation(trained, point_nav(), **kwargs)


def test_env_without_protocol_is_refused(trained: MAMLTRPO) -> None:
    with pytest.raises(TypeError, match="sample_tasks"):
        evaluate_adaptation(trained, "Pendulum-v1")


def test_an_evaluation_in_worker_processes_gives_the_in_process_numbers(trained: MAMLTRPO) -> None:
    from sb3_maml.evaluation import evaluation_sampler
    from sb3_maml.meta_env import meta_vec_env
    from sb3_maml.sampling import ProcessSampler

    kwargs = {"adaptation_steps": 2, "episodes_per_step": 2, "n_tasks": 4, "seed": 5}
    in_process = evaluate_adaptation(trained, meta_vec_env(point_nav(), 4), **kwargs)  # a VecEnv: this process
    trained.n_workers = 2
    try:
        env = point_nav()
        sampler = evaluation_sampler(trained, env)
        assert isinstance(sampler, ProcessSampler)
        distributed = evaluate_adaptation(trained, env, sampler=sampler, **kwargs)
        assert sampler.pids[0] is not None  # the workers stepped it
        sampler.close()
        by_id = evaluate_adaptation(trained, "MAML-PointNav-v0", **{**kwargs, "n_tasks": 4})  # its own sampler
    finally:
        trained.n_workers = 1
    np.testing.assert_array_equal(distributed.returns, in_process.returns)
    np.testing.assert_array_equal(distributed.success, in_process.success)
    assert distributed.task_names == in_process.task_names
    assert by_id.returns.shape == in_process.returns.shape
