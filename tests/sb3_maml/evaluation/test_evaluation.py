"""evaluate_adaptation and the untrained baseline: shapes, determinism, column 0, counting, adaptation helps,
deterministic columns, seeds of its own when given none, the action std and mean-action success beside the sampled
success, and a baseline that differs from MAML only in the actor's initialisation."""

from __future__ import annotations

import io
import json
import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation
from sb3_maml.evaluation import (
    AdaptationResult,
    adaptation_rollouts,
    evaluate_adaptation,
    evaluate_untrained,
    untrained_model,
)
from sb3_maml.maml_trpo.task_stream import TaskStream
from tests.helpers import TINY, point_nav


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
    result = evaluate_adaptation(trained, point_nav(), num_inner_steps=3, episodes_per_step=2, n_tasks=5, seed=3)
    assert result.returns.shape == result.success.shape == result.episodes.shape == (5, 4)
    assert result.task_names == ["point-nav"] * 5
    assert (result.episodes == 2).all()  # every task counts exactly its own episodes
    unadapted = evaluate_adaptation(trained, point_nav(), num_inner_steps=0, episodes_per_step=2, n_tasks=5, seed=3)
    np.testing.assert_array_equal(unadapted.returns[:, 0], result.returns[:, 0])


def test_three_steps_raise_the_return_when_the_inner_step_descends_the_loss(trained: MAMLTRPO) -> None:
    # 16 tasks x 8 episodes: the gain of 3 steps (0.7-1.2 over seeds 3-10) stands well above the noise; an
    # inner step of the wrong sign loses 0.9-1.4 on the same seeds.
    result = evaluate_adaptation(trained, point_nav(), num_inner_steps=3, episodes_per_step=8, n_tasks=16, seed=3)
    assert result.mean_return(3) > result.mean_return(0) + 0.3
    assert (result.returns[:, 3] > result.returns[:, 0]).mean() >= 0.75  # most tasks gain, not a few outliers


def test_deterministic_columns_act_with_the_mean_while_the_steps_adapt_on_sampled_episodes(trained: MAMLTRPO) -> None:
    tasks = point_nav().unwrapped.sample_tasks(3)
    sampled, params = adaptation_rollouts(trained, tasks, point_nav(), num_inner_steps=2, n_steps=20, seed=5)
    greedy, greedy_params = adaptation_rollouts(
        trained, tasks, point_nav(), num_inner_steps=2, n_steps=20, seed=5, deterministic=True
    )
    for name, value in params.items():  # the same sampled data, hence the same adapted parameters
        assert th.equal(greedy_params[name], value), name
    assert len(greedy) == 3
    initial = trained.initial_parameters(3)
    one_step = trained.adapt(sampled[0], initial)
    for phase, acting in ((greedy[0], initial), (greedy[1], one_step), (greedy[2], params)):
        obs = th.as_tensor(phase.observations)
        mean = adaptation.actor_outputs(trained.policy, acting, obs)
        np.testing.assert_allclose(phase.actions, mean.detach().numpy(), rtol=1e-5, atol=1e-6)
    assert not np.allclose(sampled[1].actions, greedy[1].actions)
    np.testing.assert_array_equal(sampled[0].observations[:, 0], greedy[0].observations[:, 0])  # same resets

    result = evaluate_adaptation(
        trained, point_nav(), num_inner_steps=2, episodes_per_step=2, n_tasks=3, seed=5, deterministic=True
    )
    stochastic = evaluate_adaptation(trained, point_nav(), num_inner_steps=2, episodes_per_step=2, n_tasks=3, seed=5)
    assert result.deterministic and not stochastic.deterministic
    assert not np.allclose(result.returns, stochastic.returns)
    assert AdaptationResult.from_dict(json.loads(json.dumps(result.to_dict()))).deterministic


def test_deterministic_for_a_seed_and_leaves_training_rngs_alone(trained: MAMLTRPO) -> None:
    state = th.get_rng_state()
    np_state = np.random.get_state()[1].copy()  # noqa: NPY002  # the global SB3 seeds
    a = evaluate_adaptation(trained, point_nav(), num_inner_steps=1, episodes_per_step=2, n_tasks=4, seed=7)
    b = evaluate_adaptation(trained, point_nav(), num_inner_steps=1, episodes_per_step=2, n_tasks=4, seed=7)
    c = evaluate_adaptation(trained, point_nav(), num_inner_steps=1, episodes_per_step=2, n_tasks=4, seed=8)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.array_equal(a.returns, c.returns)
    assert th.equal(th.get_rng_state(), state)
    np.testing.assert_array_equal(np.random.get_state()[1], np_state)  # noqa: NPY002


def test_result_round_trips_through_json(trained: MAMLTRPO) -> None:
    result = evaluate_adaptation(trained, point_nav(), num_inner_steps=1, episodes_per_step=1, n_tasks=3, seed=0)
    again = AdaptationResult.from_dict(json.loads(json.dumps(result.to_dict())))
    np.testing.assert_array_equal(again.returns, result.returns)
    assert again.task_names == result.task_names and again.num_inner_steps == 1
    assert result.by_family()["point-nav"]["returns"] == pytest.approx(result.returns.mean(axis=0).tolist())


def test_untrained_baseline_differs_from_maml_only_in_the_actors_initialisation_when_a_value_net_is_used(
    trained_with_value_net: MAMLTRPO,
) -> None:
    trained = trained_with_value_net
    baseline = untrained_model(trained)
    fresh = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="value", **TINY)
    actor = set(trained.actor_parameter_names)
    for key, value in baseline.policy.state_dict().items():
        expected = fresh.policy if key in actor else trained.policy  # actor: initialisation; critic: trained
        assert th.equal(value, expected.state_dict()[key]), key
    assert not th.equal(fresh.policy.value_net.weight, trained.policy.value_net.weight)  # the critic did train
    assert not th.equal(baseline.policy.log_std, trained.policy.log_std)
    assert (baseline.inner_lr, baseline.baseline) == (trained.inner_lr, trained.baseline)
    untrained_critic = untrained_model(trained, keep_value_network=False)
    for key, value in fresh.policy.state_dict().items():
        assert th.equal(untrained_critic.policy.state_dict()[key], value), key
    result = evaluate_untrained(trained, point_nav(), num_inner_steps=1, episodes_per_step=1, n_tasks=3)
    assert result.returns.shape == (3, 2)
    assert "meta-trained value network" in result.to_dict()["untrained_baseline"]


def test_real_ml10_family_tiny_budget() -> None:
    model = MAMLTRPO(
        "MlpPolicy", gym.make("ML10-reach-v0", max_episode_steps=5), meta_batch_size=2, episodes_per_task=1
    )
    env = gym.make("ML10-door-close-v0", max_episode_steps=5)
    result = evaluate_adaptation(model, env, num_inner_steps=2, episodes_per_step=1, n_tasks=2, seed=0)
    assert result.task_names == ["door-close", "door-close"] and result.returns.shape == (2, 3)
    again = evaluate_adaptation(model, env, num_inner_steps=2, episodes_per_step=1, n_tasks=2, seed=0)
    np.testing.assert_array_equal(result.returns, again.returns)


@pytest.mark.parametrize("kwargs", [{"num_inner_steps": -1}, {"episodes_per_step": 0}, {"n_tasks": 0}])
def test_bad_arguments(trained: MAMLTRPO, kwargs: dict) -> None:
    with pytest.raises(ValueError, match=f"{next(iter(kwargs))} must be an integer >= "):
        evaluate_adaptation(trained, point_nav(), **kwargs)


def test_env_without_protocol_is_refused(trained: MAMLTRPO) -> None:
    with pytest.raises(TypeError, match="sample_tasks"):
        evaluate_adaptation(trained, "Pendulum-v1")


def test_an_evaluation_in_worker_processes_gives_the_in_process_numbers(trained: MAMLTRPO) -> None:
    from sb3_maml.common.meta_env import meta_vec_env
    from sb3_maml.evaluation import evaluation_sampler
    from sb3_maml.sampling import ProcessSampler

    kwargs = {"num_inner_steps": 2, "episodes_per_step": 2, "n_tasks": 4, "seed": 5}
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


def test_an_evaluation_without_a_seed_leaves_the_training_that_follows_as_it_would_have_been() -> None:
    evaluated = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    kwargs = {"num_inner_steps": 1, "episodes_per_step": 1, "n_tasks": 2, "seed": None}
    evaluate_adaptation(evaluated, point_nav(), **kwargs)
    evaluate_adaptation(evaluated, point_nav(), protocol="metaworld_plus", **kwargs)
    evaluate_untrained(evaluated, point_nav(), **kwargs)
    adaptation_rollouts(evaluated, point_nav().unwrapped.sample_tasks(2), point_nav(), num_inner_steps=1, n_steps=10)
    evaluated.learn(2 * evaluated.steps_per_iteration)
    untouched = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)  # made after: it seeds the global generators
    untouched.learn(2 * untouched.steps_per_iteration)
    for name, value in untouched.policy.state_dict().items():
        assert th.equal(evaluated.policy.state_dict()[name], value), name


def test_a_model_not_trained_yet_scores_as_its_own_untrained_baseline_when_neither_is_given_a_seed() -> None:
    # Its untrained baseline is the same policy: only other tasks or seeds could tell the two arms apart.
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    kwargs = {"num_inner_steps": 1, "episodes_per_step": 2, "n_tasks": 3, "seed": None}
    results = []
    for _ in range(2):  # alternately, as one compares them: the n-th evaluation of each arm gets the same draw
        maml = evaluate_adaptation(model, point_nav(), **kwargs)
        baseline = evaluate_untrained(model, point_nav(), **kwargs)
        np.testing.assert_array_equal(maml.returns, baseline.returns)
        assert isinstance(maml.seed, int) and baseline.seed == maml.seed  # recorded, so it can be repeated
        results.append(maml)
    assert results[0].seed != results[1].seed  # each evaluation draws new tasks and seeds
    repeated = evaluate_adaptation(model, point_nav(), **{**kwargs, "seed": results[1].seed})
    np.testing.assert_array_equal(repeated.returns, results[1].returns)
    twin = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)  # deterministic for a given model
    np.testing.assert_array_equal(evaluate_adaptation(twin, point_nav(), **kwargs).returns, results[0].returns)
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    loaded = MAMLTRPO.load(buffer, env=point_nav())  # a loaded model continues its evaluations' draws
    next_seeds = [evaluate_adaptation(m, point_nav(), **kwargs).seed for m in (loaded, model)]
    assert next_seeds[0] == next_seeds[1]


def test_deterministic_evaluation_collects_one_episode_per_task_and_column_since_more_would_repeat_it(
    trained: MAMLTRPO,
) -> None:
    kwargs = {"num_inner_steps": 1, "n_tasks": 3, "seed": 5, "deterministic": True}
    result = evaluate_adaptation(trained, point_nav(), episodes_per_step=3, **kwargs)
    np.testing.assert_array_equal(result.episodes, 1)
    alone = evaluate_adaptation(trained, point_nav(), episodes_per_step=1, **kwargs)
    np.testing.assert_array_equal(result.returns[:, 0], alone.returns[:, 0])  # the initialisation on the same resets
    np.testing.assert_array_equal(result.mean_action_success, result.success)  # its columns act with the mean
    plus = evaluate_adaptation(trained, point_nav(), protocol="metaworld_plus", **kwargs)
    np.testing.assert_array_equal(plus.episodes, 1)


def test_action_std_is_that_of_the_parameters_each_column_acted_with(trained: MAMLTRPO) -> None:
    tasks = point_nav().unwrapped.sample_tasks(3)
    result = evaluate_adaptation(trained, point_nav(), num_inner_steps=1, episodes_per_step=2, tasks=tasks, seed=5)
    _, adapted = adaptation_rollouts(trained, tasks, point_nav(), num_inner_steps=1, n_steps=2 * 10, seed=5)
    assert result.action_std is not None and result.action_std.shape == result.success.shape
    np.testing.assert_allclose(result.action_std[:, 0], trained.policy.log_std.exp().mean().item(), rtol=1e-6)
    np.testing.assert_allclose(result.action_std[:, 1], adapted["log_std"].exp().mean(dim=-1).numpy(), rtol=1e-6)
    assert not np.allclose(result.action_std[:, 1], result.action_std[:, 0])  # the step moved log_std


def test_a_step_that_only_shrinks_log_std_raises_sampled_success_but_not_mean_action_success(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)  # not trained: its mean actions stay near the origin

    def shrink_log_std(rollouts: object, params: dict, step: int = 0) -> dict:
        return {**params, "log_std": params["log_std"] - 3.0}

    monkeypatch.setattr(model, "adapt", shrink_log_std)
    near_start = [(0.0, 0.0), (0.02, 0.0), (0.0, -0.02), (-0.01, 0.01)]  # goals close to where the point starts
    kwargs = {"num_inner_steps": 1, "episodes_per_step": 4, "tasks": near_start, "seed": 0}
    result = evaluate_adaptation(model, point_nav(), **kwargs)
    assert result.mean_success(1) > result.mean_success(0) + 0.25  # less exploration, no identification
    assert result.mean_action_success is not None and result.mean_action_success.shape == result.success.shape
    np.testing.assert_array_equal(result.mean_action_success[:, 1], result.mean_action_success[:, 0])
    assert result.action_std is not None and (result.action_std[:, 1] < result.action_std[:, 0]).all()
    family = result.by_family()["point-nav"]
    assert family["action_std"] == pytest.approx(result.action_std.mean(axis=0).tolist())
    assert family["mean_action_success"] == pytest.approx(result.mean_action_success.mean(axis=0).tolist())
    again = AdaptationResult.from_dict(json.loads(json.dumps(result.to_dict())))
    np.testing.assert_array_equal(again.action_std, result.action_std)
    np.testing.assert_array_equal(again.mean_action_success, result.mean_action_success)
    without = evaluate_adaptation(model, point_nav(), mean_action_episodes=False, **kwargs)
    assert without.mean_action_success is None and not without.to_dict()["mean_action_episodes"]
    np.testing.assert_array_equal(without.returns, result.returns)  # the extra episodes change no sampled one
    np.testing.assert_array_equal(without.action_std, result.action_std)  # free: no episode needed


def test_a_discrete_policy_reports_mean_action_success_and_no_action_std() -> None:
    model = MAMLTRPO("MlpPolicy", "TestBandit-v0", seed=0, **TINY)
    result = evaluate_adaptation(model, "TestBandit-v0", num_inner_steps=1, episodes_per_step=2, n_tasks=2, seed=0)
    assert result.action_std is None and "action_std" not in next(iter(result.by_family().values()))
    assert result.mean_action_success is not None and result.mean_action_success.shape == (2, 2)
    assert AdaptationResult.from_dict(json.loads(json.dumps(result.to_dict()))).action_std is None


def test_results_written_before_action_std_and_mean_action_success_load_without_them(trained: MAMLTRPO) -> None:
    result = evaluate_adaptation(trained, point_nav(), num_inner_steps=1, episodes_per_step=1, n_tasks=2, seed=0)
    data = result.to_dict()
    for key in ("action_std", "mean_action_success", "mean_action_episodes"):
        data.pop(key, None)
    old = AdaptationResult.from_dict(data)
    assert old.action_std is None and old.mean_action_success is None
    assert set(old.by_family()["point-nav"]) == {"returns", "success", "n_tasks"}
    assert old.to_dict()["mean_action_success"] is None and not old.to_dict()["mean_action_episodes"]


def test_a_task_stream_saved_before_evaluation_seeds_existed_loads_with_them_from_its_seed() -> None:
    old = TaskStream(4)
    del old._evaluations, old._evaluation_entropy  # what a model saved by an earlier version holds
    loaded = pickle.loads(pickle.dumps(old))
    assert loaded.evaluation_seed() == TaskStream(4).evaluation_seed()
    assert loaded.evaluation_seed("untrained_baseline") == TaskStream(4).evaluation_seed("untrained_baseline")
    with pytest.raises(ValueError, match="arm must be one of 'model', 'untrained_baseline', got 'maml'"):
        loaded.evaluation_seed("maml")
