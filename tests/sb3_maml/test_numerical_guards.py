"""Non-finite numbers never reach the parameters: skipped updates, kept parameters, handled envs."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import Logger

from sb3_maml import MAMLTRPO
from sb3_maml.envs import PointNavEnv
from tests.sb3_maml.conftest import TINY, point_nav


def collected(model: MAMLTRPO) -> None:
    _, callback = model._setup_learn(model.steps_per_iteration, None)
    assert model.collect_rollouts(model.env, callback, None, model.n_steps)


def state(model: MAMLTRPO) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_a_non_finite_outer_step_is_skipped_and_the_parameters_stay() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    collected(model)
    model._phases[-1].advantages[0, 0] = float("nan")
    before = state(model)
    with pytest.warns(RuntimeWarning, match="skipped an outer step"):
        model.train()
    assert model.logger.name_to_value["train/skipped_updates"] == 1
    for key, value in model.policy.state_dict().items():
        assert th.equal(value, before[key]), key


def test_a_non_finite_value_target_does_not_reach_the_value_network() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, batch_size=10_000, **TINY)
    collected(model)
    for phase in model.phases:
        phase.returns[:] = float("nan")
    with pytest.warns(RuntimeWarning, match="value-network minibatches"):
        model.train()
    assert all(bool(th.isfinite(p).all()) for p in model.policy.parameters())
    assert model.skipped_updates >= 1


def test_non_finite_adapted_parameters_keep_the_previous_ones() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    tasks = model.sample_tasks(4)
    params = model.initial_parameters(4)
    rollouts = model.sampler.collect(tasks, params, model.n_steps, lambda *_: True, 0)
    rollouts.rewards[1, 3] = float("inf")  # task 1's advantages become non-finite
    with pytest.warns(RuntimeWarning, match="non-finite adapted parameters"):
        adapted = model.adapt(rollouts, params)
    for name in params:
        assert th.equal(adapted[name][1], params[name][1])
        assert not th.equal(adapted[name][0], params[name][0])
    assert model.skipped_updates == 1


class GoesNaN(PointNavEnv):
    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = super().step(action)
        if np.linalg.norm(obs) > 0.25:
            obs = np.full(2, np.nan, dtype=np.float32)
        return obs, reward, terminated, truncated, info


def test_non_finite_observations_of_a_users_env_are_counted_and_kept_out() -> None:
    env = gym.wrappers.TimeLimit(GoesNaN(), 10)
    model = MAMLTRPO("MlpPolicy", env, seed=0, **TINY)
    collected(model)
    assert model.logger.name_to_value["meta/pre_adapt_unstable_steps"] > 0
    assert all(bool(th.isfinite(p.observations).all()) for p in model.phases)
    model.train()
    assert all(bool(th.isfinite(p).all()) for p in model.policy.parameters())


def test_an_unstable_ml10_step_returns_the_last_stable_observation(monkeypatch: pytest.MonkeyPatch) -> None:
    env = gym.make("ML10-reach-v0")
    last, _ = env.reset(seed=0)
    inner = env.unwrapped._active
    original = type(inner).step

    def unstable(self: Any, action: Any) -> Any:
        obs, reward, terminated, truncated, info = original(self, action)
        return np.full_like(obs, np.nan), reward, terminated, truncated, info

    monkeypatch.setattr(type(inner), "step", unstable)
    obs, reward, _, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    np.testing.assert_array_equal(obs, last)
    assert reward == 0.0 and truncated and info["sim_unstable"] == 1.0 and "is_success" in info


def test_a_task_whose_recomputed_adaptation_is_not_finite_is_left_out_of_the_outer_step() -> None:
    """One task's non-finite inner step no longer skips the whole outer step: the step equals one on the others."""
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    collected(model)
    start = state(model)
    phases = model._phases
    reference = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    reference.policy.load_state_dict(start)
    reference.set_logger(Logger(None, []))
    keep = th.tensor([0, 2, 3])
    reference._phases = [
        dataclasses.replace(p, **{f: getattr(p, f)[keep] for f in ("observations", "actions", "advantages")})
        for p in phases
    ]
    phases[0].advantages[1, 0] = float("inf")  # task 1's inner gradient, hence its adapted policy, is not finite
    rng = th.get_rng_state()  # conjugate gradient starts from a random vector: the same one for both
    with pytest.warns(RuntimeWarning, match="1 task.*left out of the outer step"):
        model.train()
    th.set_rng_state(rng)
    reference.train()
    assert model.logger.name_to_value["train/line_search_success"] == 1.0
    assert model.skipped_updates == 1
    for key, value in model.policy.state_dict().items():
        if not key.startswith(("value_net", "mlp_extractor.value_net")):
            assert th.equal(value, reference.policy.state_dict()[key]), key
