"""MAMLTRPO as an SB3 algorithm: configuration, the outer step's guarantees, callbacks, logs, save/load."""

from __future__ import annotations

import copy
import pickle
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation
from sb3_maml.maml_trpo import trust_region
from tests.helpers import TINY, point_nav


def point_nav_vec_env(n_envs: int) -> DummyVecEnv:
    return DummyVecEnv([lambda: Monitor(point_nav())] * n_envs)


def tiny_model(**overrides: Any) -> MAMLTRPO:
    kwargs = {**TINY, "seed": 0, **overrides}
    env = kwargs.pop("env", None) or point_nav()
    return MAMLTRPO("MlpPolicy", env, **kwargs)


def actor_state(model: MAMLTRPO) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def test_paper_defaults() -> None:
    model = MAMLTRPO("MlpPolicy", "ML10-door-close-v0")
    assert (model.meta_batch_size, model.episodes_per_task, model.n_steps) == (20, 10, 1500)
    assert (model.inner_lr, model.num_inner_steps, model.target_kl, model.gamma, model.gae_lambda) == (
        0.1,
        1,
        0.01,
        0.99,
        1.0,
    )
    assert (model.cg_max_steps, model.line_search_shrinking_factor, model.line_search_max_iter) == (
        10,
        0.8,
        15,
    )
    assert model.steps_per_iteration * 300 == 18_000_000
    assert model.env.num_envs == 1  # the user's env only: the sampler builds the 20 task envs where it steps them
    pi = model.policy.mlp_extractor.policy_net
    vf = model.policy.mlp_extractor.value_net
    assert [m.out_features for m in pi if isinstance(m, th.nn.Linear)] == [100, 100]
    assert [m.out_features for m in vf if isinstance(m, th.nn.Linear)] == [32, 32]
    assert all(isinstance(m, th.nn.Tanh) for m in list(pi)[1::2])
    assert model.policy.log_std.shape == (4,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"meta_batch_size": 0}, "meta_batch_size"),
        ({"episodes_per_task": 0}, "episodes_per_task"),
        ({"num_inner_steps": -1}, "num_inner_steps"),
        ({"num_inner_steps": 0, "learn_inner_lr": True}, "learn_inner_lr"),
        ({"inner_lr": 0.0}, "inner_lr"),
        ({"inner_lr": -0.1}, "inner_lr"),
        ({"target_kl": 0.0}, "target_kl"),
        ({"use_sde": True}, "use_sde"),
        ({"baseline": "critic"}, "baseline"),
        ({"n_steps": 0}, "n_steps"),
        ({"line_search_shrinking_factor": 1.0}, "line_search_shrinking_factor"),
        ({"gamma": 1.5}, "gamma"),
        ({"fisher_subsample": 0}, "fisher_subsample"),
        ({"meta_batch_size": 2.5}, "meta_batch_size"),
        ({"first_order": "no"}, "first_order must be True or False, got 'no'"),  # a truthy string turned it on
        ({"learn_inner_lr": 1}, "learn_inner_lr must be True or False"),
        ({"adapt_log_std": "x"}, "adapt_log_std must be True or False"),
        ({"inner_lr": True}, r"inner_lr must be a finite number > 0, got True"),
        ({"gamma": "0.99"}, r"gamma must be a finite number in \[0, 1\], got '0.99'"),
        ({"line_search_shrinking_factor": "0.8"}, r"in \(0, 1\), got '0.8'"),
        ({"cg_damping": float("inf")}, "cg_damping must be a finite number >= 0, got inf"),  # skipped every step
        ({"normalize_advantage": 1}, "normalize_advantage must be True"),
        ({"learning_rate": -1e-3}, "learning_rate must be a finite number > 0"),
        ({"seed": 1.5}, "seed must be None"),
    ],
)
def test_bad_hyperparameters_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MAMLTRPO("MlpPolicy", point_nav(), **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"target_kl": -1.0}, "target_kl must be a finite number > 0"),
        ({"gamma": 2.0}, "gamma"),
        ({"n_steps": 0}, "n_steps"),
    ],
)
def test_bad_hyperparameters_given_to_load_are_refused_as_the_constructor_refuses_them(
    tmp_path: Path, kwargs: dict, match: str
) -> None:
    tiny_model().save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=match):
        MAMLTRPO.load(tmp_path / "model.zip", env=point_nav(), **kwargs)
    if "n_steps" not in kwargs:  # (a file's n_steps=None follows the env, so a custom 0 means that there)
        with pytest.raises(ValueError, match=match):
            MAMLTRPO.load(tmp_path / "model.zip", custom_objects=kwargs)  # SB3's other door, and without an env


def test_env_without_the_protocol_is_refused_naming_the_methods() -> None:
    with pytest.raises(TypeError, match="sample_tasks, set_task, get_task"):
        MAMLTRPO("MlpPolicy", "Pendulum-v1")
    with pytest.raises(TypeError, match="sample_tasks"):
        MAMLTRPO("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=2))


def test_vec_env_waves_must_divide_the_meta_batch() -> None:
    env = point_nav_vec_env(2)
    with pytest.raises(ValueError, match="multiple"):
        tiny_model(env=env, meta_batch_size=3, n_steps=10)


def test_env_without_time_limit_needs_n_steps() -> None:
    from sb3_maml.envs import PointNavEnv

    with pytest.raises(ValueError, match="n_steps"):
        MAMLTRPO("MlpPolicy", PointNavEnv())
    assert MAMLTRPO("MlpPolicy", PointNavEnv(), n_steps=7, meta_batch_size=2).n_steps == 7


def test_n_steps_that_cut_the_envs_episodes_are_warned_of_and_whole_ones_are_not() -> None:
    with pytest.warns(UserWarning, match="n_steps=15 is not a whole number of the env's 10-step episodes"):
        tiny_model(n_steps=15)
    with pytest.warns(UserWarning, match="no episode completes"):
        tiny_model(n_steps=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        tiny_model(n_steps=20)
        tiny_model()


def run_one_iteration(model: MAMLTRPO) -> None:
    assert len(model.collect_meta_batch()) == model.num_inner_steps + 1


def test_accepted_outer_step_improves_the_surrogate_within_the_kl_bound() -> None:
    model = tiny_model(target_kl=0.02)
    run_one_iteration(model)
    phases = list(model.phases)
    names = model.actor_parameter_names

    def inner_step(batched: dict[str, th.Tensor]) -> dict[str, th.Tensor]:  # on the collected advantages
        return adaptation.adapt_parameters(
            model.policy, batched, [phases[0]], model.inner_lr, False, model.adapted_parameter_names
        )[0]

    def surrogate_and_kl(params: dict[str, th.Tensor], old: Any, old_log_prob: th.Tensor) -> tuple[float, float]:
        batched = adaptation.batch_parameters(params, 4)
        adapted = inner_step(batched)
        dist = adaptation.distribution(model.policy, adapted, phases[-1].observations)
        ratio = th.exp(adaptation.log_prob(dist, phases[-1].actions) - old_log_prob)
        return float((ratio * phases[-1].advantages).mean()), float(adaptation.kl_per_sample(old, dist).mean())

    before = adaptation.actor_parameters(model.policy, names)
    with th.no_grad():
        old = adaptation.distribution(
            model.policy,
            inner_step(adaptation.batch_parameters(before, 4)),
            phases[-1].observations,
        )
        old_log_prob = adaptation.log_prob(old, phases[-1].actions)
    surrogate_before, _ = surrogate_and_kl(before, old, old_log_prob)
    model.train()
    assert model.logger.name_to_value["train/line_search_success"] == 1.0
    surrogate_after, kl = surrogate_and_kl(adaptation.actor_parameters(model.policy, names), old, old_log_prob)
    assert surrogate_after > surrogate_before
    assert 0 < kl <= 0.02
    assert kl == pytest.approx(model.logger.name_to_value["train/kl"], rel=1e-4)


def test_rejected_line_search_leaves_every_parameter_bit_identical(monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny_model(baseline="linear")  # no value fit either, so the whole policy must stay as it was
    run_one_iteration(model)
    real = trust_region.backtracking_line_search

    def rejecting(evaluate: Any, *args: Any, **kwargs: Any) -> Any:
        return real(lambda candidate: (float("-inf"), float("inf")), *args, **kwargs)

    monkeypatch.setattr(trust_region, "backtracking_line_search", rejecting)
    before = actor_state(model)
    model.train()
    assert model.logger.name_to_value["train/line_search_success"] == 0.0
    for key, value in model.policy.state_dict().items():
        assert th.equal(value, before[key]), key


def test_a_subsampled_fisher_changes_the_step_but_keeps_it_within_the_kl_bound_on_every_sample() -> None:
    steps = {}
    for k in (1, 2):  # 10 of each task's 20 samples (with 4 of them, K=5, this tiny problem's line search fails)
        model = tiny_model(target_kl=0.02, fisher_subsample=k)
        run_one_iteration(model)
        model.train()
        assert model.logger.name_to_value["train/line_search_success"] == 1.0
        assert 0 < model.logger.name_to_value["train/kl"] <= 0.02  # the line search's KL, on all samples
        steps[k] = actor_state(model)
    assert any(not th.equal(steps[1][key], steps[2][key]) for key in steps[1])


def test_policy_holds_no_graph_after_train() -> None:
    model = tiny_model()
    model.learn(model.steps_per_iteration)
    assert all(p.grad is None or not p.grad.requires_grad for p in model.policy.parameters())
    copy.deepcopy(model.policy)
    pickle.dumps(model.policy)
    assert model.phases == ()


@pytest.mark.parametrize("share_features_extractor", [True, False])
def test_a_features_extractor_of_the_users_own_trains_as_part_of_the_actor(share_features_extractor: bool) -> None:
    from tests.sb3_maml.common.test_adaptation import LinearFeatures

    kwargs = {"features_extractor_class": LinearFeatures, "share_features_extractor": share_features_extractor}
    model = tiny_model(policy_kwargs={**TINY["policy_kwargs"], **kwargs})  # type: ignore[dict-item]
    extractor = "features_extractor"  # SB3's name of the actor's (or the shared) one; the critic's own is vf_...
    assert f"{extractor}.linear.weight" in model.actor_parameter_names
    assert not any(name.startswith("vf_features_extractor") for name in model.actor_parameter_names)
    before = actor_state(model)
    model.learn(2 * model.steps_per_iteration)
    assert all(isinstance(p, th.nn.Parameter) for p in model.policy.parameters())
    assert not th.equal(model.policy.state_dict()[f"{extractor}.linear.weight"], before[f"{extractor}.linear.weight"])
    model.policy.predict_values(th.zeros(1, 2))  # the value path still runs on the module's own parameters


def test_n_steps_left_to_the_env_follows_the_episode_limit_of_an_env_given_later(tmp_path: Path) -> None:
    model = tiny_model()  # n_steps=None: 2 episodes per task of PointNav's 10 steps
    assert model.n_steps == 20
    model.save(tmp_path / "model.zip")
    assert MAMLTRPO.load(tmp_path / "model.zip", env=point_nav(25)).n_steps == 50  # whole episodes of the new env
    assert MAMLTRPO.load(tmp_path / "model.zip").n_steps == 20  # no env: as it was saved
    assert MAMLTRPO.load(tmp_path / "model.zip", env=point_nav(25), n_steps=30).n_steps == 30  # given: kept
    model.set_env(point_nav(25))
    assert model.n_steps == 50
    fixed = tiny_model(n_steps=30)
    fixed.set_env(point_nav(25))
    assert fixed.n_steps == 30


def test_two_runs_with_one_seed_are_identical() -> None:
    # As in SB3, the seed is applied at construction and torch's generator is global: build, then learn.
    a = tiny_model()
    a.learn(2 * a.steps_per_iteration)
    b = tiny_model()
    b.learn(2 * b.steps_per_iteration)
    for key, value in a.policy.state_dict().items():
        assert th.equal(value, b.policy.state_dict()[key]), key
    c = tiny_model(seed=1)
    c.learn(2 * c.steps_per_iteration)
    assert not th.equal(c.policy.log_std, a.policy.log_std)


class RecordingCallback(BaseCallback):
    def __init__(self, stop_after_steps: int | None = None) -> None:
        super().__init__()
        self.events: list[str] = []
        self.timesteps: list[int] = []
        self.stop_after_steps = stop_after_steps

    def _on_training_start(self) -> None:
        self.events.append("training_start")

    def _on_rollout_start(self) -> None:
        self.events.append("rollout_start")

    def _on_step(self) -> bool:
        self.timesteps.append(self.num_timesteps)
        return self.stop_after_steps is None or len(self.timesteps) < self.stop_after_steps

    def _on_rollout_end(self) -> None:
        self.events.append("rollout_end")

    def _on_training_end(self) -> None:
        self.events.append("training_end")


def test_callbacks_see_every_vectorised_step_and_phase() -> None:
    model = tiny_model(num_inner_steps=2)  # 3 phases of 10 steps per task
    callback = RecordingCallback()
    model.learn(2 * model.steps_per_iteration, callback=callback)
    assert callback.events == ["training_start", *(["rollout_start", "rollout_end"] * 6), "training_end"]
    assert callback.timesteps == [4 * (i + 1) for i in range(2 * 3 * 20)]  # 4 envs stepped each time
    assert model.num_timesteps == 2 * model.steps_per_iteration == 2 * 4 * 20 * 3


def test_callback_returning_false_stops_cleanly() -> None:
    model = tiny_model()
    before = actor_state(model)
    callback = RecordingCallback(stop_after_steps=5)
    model.learn(10 * model.steps_per_iteration, callback=callback)
    assert model.num_timesteps == 5 * 4
    assert callback.events[-2:] == ["rollout_end", "training_end"]
    for key, value in model.policy.state_dict().items():
        assert th.equal(value, before[key])  # no outer step on a partial meta-batch


def test_checkpoints_progress_bar_and_logs(tmp_path: Path) -> None:
    model = tiny_model()
    model.set_logger(configure(str(tmp_path), ["csv", "tensorboard"]))
    checkpoints = CheckpointCallback(save_freq=20, save_path=str(tmp_path / "ckpt"), name_prefix="maml")
    model.learn(2 * model.steps_per_iteration, callback=checkpoints, progress_bar=True)
    assert len(list((tmp_path / "ckpt").glob("maml_*_steps.zip"))) == 4
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        "meta/pre_adapt_return",
        "meta/post_adapt_return",
        "meta/pre_adapt_success",
        "meta/post_adapt_success",
        "meta/pre_adapt_loss",
        "meta/post_adapt_loss",
        "meta/post_adapt_success/point-nav",
        "train/kl",
        "train/surrogate_improvement",
        "train/line_search_steps",
        "train/line_search_success",
        "train/value_loss",
        "time/sample_s",
        "time/optimize_s",
    ):
        assert key in header, key
    assert len((tmp_path / "progress.csv").read_text().splitlines()) == 3  # one row per meta-iteration
    assert list(tmp_path.glob("events.out.tfevents.*"))


def test_logged_returns_are_the_episodes_own() -> None:
    model = tiny_model()
    run_one_iteration(model)
    phase = model.phases[0]
    # Point-nav episodes run to the limit, so each task's 20 steps are 2 whole episodes.
    sums = phase.rollouts.rewards.reshape(4, 2, 10).sum(axis=2)
    np.testing.assert_allclose(np.array(phase.rollouts.episode_returns), sums, rtol=1e-5)


def test_save_load_round_trip(tmp_path: Path) -> None:
    model = tiny_model()
    model.learn(model.steps_per_iteration)
    model.save(tmp_path / "maml.zip")
    loaded = MAMLTRPO.load(tmp_path / "maml.zip", env=point_nav())
    probe = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    np.testing.assert_array_equal(
        model.predict(probe, deterministic=True)[0], loaded.predict(probe, deterministic=True)[0]
    )
    assert (loaded.meta_batch_size, loaded.n_steps, loaded.env.num_envs) == (4, 20, 1)
    loaded.learn(loaded.steps_per_iteration, reset_num_timesteps=False)
    assert loaded.num_timesteps == 2 * model.steps_per_iteration
    without_env = MAMLTRPO.load(tmp_path / "maml.zip")
    np.testing.assert_array_equal(
        without_env.predict(probe, deterministic=True)[0], model.predict(probe, deterministic=True)[0]
    )


def test_load_by_registered_id(tmp_path: Path) -> None:
    model = MAMLTRPO(
        "MlpPolicy", gym.make("ML10-reach-v0", max_episode_steps=5), meta_batch_size=2, episodes_per_task=1
    )
    model.save(tmp_path / "m.zip")
    loaded = MAMLTRPO.load(tmp_path / "m.zip", env="ML10-reach-v0")
    assert loaded.env.num_envs == 1 and loaded.env.envs[0].unwrapped.families == ("reach",)


def test_adapt_public_api_returns_policies_one_can_predict_with() -> None:
    model = tiny_model()
    tasks = model.sample_tasks(4)
    params = model.initial_parameters(4)
    rollouts = model.sampler.collect(tasks, params, model.n_steps, lambda *_: True, 0)
    adapted = model.adapt(rollouts)
    assert adapted["action_net.weight"].shape[0] == 4
    policy = model.adapted_policy(adapted, task_index=2)
    action, _ = policy.predict(np.zeros(2, dtype=np.float32), deterministic=True)
    assert action.shape == (2,)
    assert not np.allclose(action, model.predict(np.zeros(2, dtype=np.float32), deterministic=True)[0])


def test_discrete_actions_and_a_users_registered_env() -> None:
    # In worker processes: the env registered in the test's own module travels as a pickled spec.
    model = MAMLTRPO("MlpPolicy", "TestBandit-v0", meta_batch_size=4, episodes_per_task=4, seed=0, n_workers=2)
    model.learn(3 * model.steps_per_iteration)
    assert model.num_timesteps == 3 * 4 * 20 * 2


def test_vec_env_runs_tasks_in_waves() -> None:
    env = point_nav_vec_env(2)
    model = tiny_model(env=env, n_steps=10)
    callback = RecordingCallback()
    model.learn(model.steps_per_iteration, callback=callback)
    assert model.env is env
    assert callback.timesteps[-1] == model.steps_per_iteration == 4 * 10 * 2
    assert callback.timesteps[:2] == [2, 4]


def test_tiny_budget_on_real_ml10_updates_the_policy_and_first_order_differs_from_second(tmp_path: Path) -> None:
    final: dict[bool, dict[str, th.Tensor]] = {}
    for first_order in (False, True):
        env = gym.make("ML10-train-v0", max_episode_steps=10)
        model = MAMLTRPO(
            "MlpPolicy", env, meta_batch_size=2, episodes_per_task=1, first_order=first_order, seed=0, n_workers=1
        )
        initial = actor_state(model)
        logs = tmp_path / str(first_order)
        model.set_logger(configure(str(logs), ["csv"]))
        model.learn(model.steps_per_iteration)
        header, row = (logs / "progress.csv").read_text().splitlines()[:2]
        values = dict(zip(header.split(","), row.split(","), strict=True))
        families = [k.split("/")[-1] for k in values if k.startswith("meta/post_adapt_success/")]
        sampled = {env.unwrapped.get_task().family for env in model.sampler.envs}  # type: ignore[attr-defined]
        assert sorted(families) == sorted(sampled) and len(families) == 2
        assert np.isfinite(float(values["meta/post_adapt_return"]))
        # An outer step was accepted within the trust region, and it moved every actor parameter.
        assert float(values["train/line_search_success"]) == 1.0 and float(values["train/surrogate_improvement"]) > 0
        assert 0.0 < float(values["train/kl"]) <= model.target_kl
        final[first_order] = actor_state(model)
        for name in model.actor_parameter_names:
            assert not th.equal(final[first_order][name], initial[name]), (first_order, name)
    # Same seed, same data: only the meta-gradient differs, so FOMAML must land elsewhere than MAML.
    for name in model.actor_parameter_names:
        assert not th.allclose(final[True][name], final[False][name]), name
