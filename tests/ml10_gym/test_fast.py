"""The fast Metaworld subclasses give exactly the stock classes' results, family by family."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ml10_gym
from ml10_gym.fast import fast_env_class, quat_from_matrix, stock_env_class

# When trajectory() resets, switches tasks or reseeds: every reset after the first of a task is restored from
# the fast class's snapshot, so these cover a restored reset after an episode, after a task change, after a
# set_task in the middle of an episode, after reseeding, and after setting the same task again.
RESETS = (100, 150, 250, 300, 350, 400, 450)
TASK_CHANGES = {150: 8, 200: 9, 350: 7, 450: 7}  # step -> task index; 200 is mid-episode (no reset there)
RESEEDS = {300: 5}


def python_fields(env: object) -> dict:
    """The env's Python-side attributes that a user or a step could read, in comparable form."""
    out = {}
    for key, value in vars(env).items():
        if key in ("model", "data", "mujoco_renderer") or key.startswith(("_reset_", "_model_set_", "_pad_ids")):
            continue
        if isinstance(value, (np.ndarray, int, float, bool, str, type(None), tuple, list)):
            out[key] = value
        elif isinstance(value, np.random.Generator):
            out[key] = str(value.bit_generator.state)
    return out


def trajectory(env_cls: type, family: str, policy: str, steps: int = 500) -> list:
    env = env_cls()
    env.set_task(ml10_gym.get_task(family, 7).to_metaworld())
    env.seed(3)
    obs, _ = env.reset()
    out = [obs]
    rng = np.random.default_rng(11)
    for i in range(steps):
        if i in TASK_CHANGES:
            env.set_task(ml10_gym.get_task(family, TASK_CHANGES[i]).to_metaworld())
        if i in RESEEDS:
            env.seed(RESEEDS[i])
        if i in RESETS:
            obs, _ = env.reset()
            out.append(obs)
            out.append(python_fields(env))
        if policy == "random":
            action = rng.uniform(-1, 1, 4).astype(np.float32)
        else:
            action = scripted_action_for(env, family, obs)
        step = env.step(action)
        out.append(step)
        obs = step[0]
    return out


def scripted_action_for(env: object, family: str, obs: np.ndarray) -> np.ndarray:
    from metaworld.policies import ENV_POLICY_MAP

    revealed = obs.copy()
    revealed[-3:] = env._target_pos  # type: ignore[attr-defined]  # the experts read the hidden goal
    return np.clip(ENV_POLICY_MAP[f"{family}-v3"]().get_action(revealed), -1, 1).astype(np.float32)


@pytest.mark.parametrize("policy", ["random", "scripted"])
@pytest.mark.parametrize("family", ml10_gym.ALL_TASKS)
def test_fast_env_is_identical_to_stock_when_resets_are_restored_across_tasks(family: str, policy: str) -> None:
    stock = trajectory(stock_env_class(family), family, policy)
    fast = trajectory(fast_env_class(family), family, policy)
    np.testing.assert_array_equal(fast[0], stock[0])
    for i, (ours, theirs) in enumerate(zip(fast[1:], stock[1:], strict=True)):
        if isinstance(ours, np.ndarray):  # the observation of a reset
            np.testing.assert_array_equal(ours, theirs, err_msg=f"reset observation at {i}")
            continue
        if isinstance(ours, dict):  # the env's Python-side state after a reset
            assert ours.keys() == theirs.keys(), f"attributes after the reset at {i}"
            for key in ours:
                np.testing.assert_equal(ours[key], theirs[key], err_msg=f"attribute {key!r} after the reset at {i}")
            continue
        np.testing.assert_array_equal(ours[0], theirs[0], err_msg=f"observation at step {i}")
        assert ours[1:4] == theirs[1:4], f"reward/terminated/truncated at step {i}"
        assert ours[4].keys() == theirs[4].keys()
        for key in ours[4]:
            np.testing.assert_array_equal(ours[4][key], theirs[4][key], err_msg=f"info[{key!r}] at step {i}")
    if policy == "scripted":
        assert (
            max(step[4]["success"] for step in fast[1:] if isinstance(step, tuple)) == 1.0
        )  # the comparison covered contact and success


def test_quaternions_match_scipy_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    matrices = Rotation.random(5000, random_state=1).as_matrix() + rng.normal(scale=1e-17, size=(5000, 3, 3))
    special = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for m in [*matrices, *special]:
        np.testing.assert_array_equal(quat_from_matrix(m), Rotation.from_matrix(m).as_quat())
        np.testing.assert_array_equal(quat_from_matrix(m.reshape(9)), Rotation.from_matrix(m).as_quat())


def test_non_rotations_are_left_to_scipy() -> None:
    skewed = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(quat_from_matrix(skewed), Rotation.from_matrix(skewed).as_quat())
    with pytest.raises(ValueError, match="determinant"):
        quat_from_matrix(np.diag([1.0, 1.0, -1.0]))


def test_fast_envs_are_subclasses_that_pickle() -> None:
    cls = fast_env_class("sweep-into")
    assert issubclass(cls, stock_env_class("sweep-into")) and cls is fast_env_class("sweep-into")
    env = cls()
    env.set_task(ml10_gym.get_task("sweep-into", 0).to_metaworld())
    env.reset()
    assert type(pickle.loads(pickle.dumps(env))) is cls
    assert type(copy.deepcopy(env)) is cls


def test_the_flag_selects_stock_classes() -> None:
    fast = gym.make("ML10-sweep-into-v0")
    stock = gym.make("ML10-sweep-into-v0", fast=False)
    fast.reset(seed=0)
    stock.reset(seed=0)
    assert type(fast.unwrapped._active) is fast_env_class("sweep-into")
    assert type(stock.unwrapped._active) is stock_env_class("sweep-into")
    action = np.full(4, 0.3, dtype=np.float32)
    np.testing.assert_array_equal(fast.step(action)[0], stock.step(action)[0])


def test_resets_after_the_first_of_a_task_are_restored_when_the_task_stays() -> None:
    calls = []

    class Counting(fast_env_class("door-open")):  # type: ignore[misc, valid-type]
        def reset_model(self) -> np.ndarray:
            calls.append(1)
            return super().reset_model()

    env = Counting()
    env.set_task(ml10_gym.get_task("door-open", 0).to_metaworld())
    first, _ = env.reset()
    assert len(calls) == 2  # the stock reset: reset_model, mj_resetData, reset_model
    env.step(np.ones(4, dtype=np.float32))
    again, _ = env.reset()
    assert len(calls) == 2 and env.curr_path_length == 0  # restored, not simulated
    np.testing.assert_array_equal(again, first)
    env.set_task(ml10_gym.get_task("door-open", 1).to_metaworld())
    env.reset()
    assert len(calls) == 4  # a new task is simulated again


@pytest.mark.parametrize("family", ["reach", "sweep-into"])
def test_every_reset_is_simulated_when_the_random_vector_is_thawed(family: str) -> None:
    resets = []
    for env_cls in (stock_env_class(family), fast_env_class(family)):
        env = env_cls()
        env.set_task(ml10_gym.get_task(family, 0).to_metaworld())
        env._freeze_rand_vec, env.seeded_rand_vec = False, True  # Metaworld's own random goals per reset
        env.seed(1)
        observations = []
        for _ in range(3):
            observations.append(env.reset()[0])
            observations.append(env.step(np.full(4, 0.5, dtype=np.float32))[0])
        resets.append(observations)
    for ours, theirs in zip(resets[1], resets[0], strict=True):
        np.testing.assert_array_equal(ours, theirs)
    assert not np.array_equal(resets[1][0], resets[1][2])  # the goals did change between resets


@pytest.mark.parametrize("family", ["shelf-place", "door-open"])
def test_a_copied_env_resets_as_stock_does_when_pickled_after_resets(family: str) -> None:
    results = []
    for env_cls in (stock_env_class(family), fast_env_class(family)):
        env = env_cls()
        env.set_task(ml10_gym.get_task(family, 2).to_metaworld())
        env.reset()
        env.step(np.full(4, 0.5, dtype=np.float32))
        env.reset()  # the fast class now holds a snapshot
        out = []
        for twin in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
            out.append(twin.reset()[0])
            out.append(twin.step(np.full(4, -0.5, dtype=np.float32))[0])
            out.append(twin.reset()[0])
        results.append(out)
    for ours, theirs in zip(results[1], results[0], strict=True):
        np.testing.assert_array_equal(ours, theirs)
