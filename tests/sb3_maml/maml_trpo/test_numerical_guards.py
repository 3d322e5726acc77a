"""Non-finite numbers never reach the parameters: skipped updates, kept parameters, handled envs."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.envs import PointNavEnv
from sb3_maml.maml_trpo.outer_step import trpo_outer_step
from tests.helpers import TINY, point_nav


def collected(model: MAMLTRPO) -> None:
    assert model.collect_meta_batch()


def state(model: MAMLTRPO) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_a_non_finite_outer_step_is_skipped_and_the_parameters_stay() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    collected(model)
    model.phases[-1].advantages[0, 0] = float("nan")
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


def test_a_mujoco_warning_in_a_step_of_the_envs_second_family_ends_the_episode_as_unstable(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The warning counters are read from the Metaworld env of the current episode, not the first one it had."""
    env = gym.make("ML10-train-v0")
    tasks = env.unwrapped.sample_tasks(20)
    first, second = tasks[0], next(t for t in tasks if t.family != tasks[0].family)
    env.reset(seed=0, options={"task": first})
    env.step(np.zeros(4, dtype=np.float32))
    last, _ = env.reset(seed=0, options={"task": second})
    inner = env.unwrapped._active
    original = type(inner).step

    def warns(self: Any, action: Any) -> Any:
        out = original(self, action)
        self.data.warning.number[0] += 1  # as MuJoCo counts a bad contact or an unstable integration
        return out

    monkeypatch.setattr(type(inner), "step", warns)
    obs, reward, _, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    np.testing.assert_array_equal(obs, last)
    assert reward == 0.0 and truncated and info["sim_unstable"] == 1.0
    env.close()


def test_a_task_whose_recomputed_adaptation_is_not_finite_is_left_out_of_the_outer_step() -> None:
    """One task's non-finite inner step no longer skips the whole outer step: the step equals one on the others."""
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)
    collected(model)
    phases = model.phases
    reference = copy.deepcopy(model.policy)  # the same step taken by hand on the three other tasks' data
    keep = th.tensor([0, 2, 3])
    others = [
        dataclasses.replace(p, **{f: getattr(p, f)[keep] for f in ("observations", "actions", "advantages")})
        for p in phases
    ]
    phases[0].advantages[1, 0] = float("inf")  # task 1's inner gradient, hence its adapted policy, is not finite
    rng = th.get_rng_state()  # conjugate gradient starts from a random vector: the same one for both
    with pytest.warns(RuntimeWarning, match="1 task.*left out of the outer step"):
        model.train()
    th.set_rng_state(rng)
    trpo_outer_step(
        reference,
        model.actor_parameter_names,
        model.adapted_parameter_names,
        others,
        inner_lr=model.inner_lr,
        second_order=True,
        target_kl=model.target_kl,
        cg_max_steps=model.cg_max_steps,
        cg_damping=model.cg_damping,
        shrink=model.line_search_shrinking_factor,
        max_candidates=model.line_search_max_iter,
    )
    assert model.logger.name_to_value["train/line_search_success"] == 1.0
    assert model.skipped_updates == 1
    for key, value in model.policy.state_dict().items():
        if not key.startswith(("value_net", "mlp_extractor.value_net")):
            assert th.equal(value, reference.state_dict()[key]), key
