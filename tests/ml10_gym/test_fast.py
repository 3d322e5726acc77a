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


def trajectory(env_cls: type, family: str, policy: str, steps: int = 500) -> list:
    env = env_cls()
    env.set_task(ml10_gym.get_task(family, 7).to_metaworld())
    env.seed(3)
    obs, _ = env.reset()
    out = [obs]
    rng = np.random.default_rng(11)
    for i in range(steps):
        if i in (150, 300, 450):  # resets to another task, then twice to the same one
            if i == 150:
                env.set_task(ml10_gym.get_task(family, 8).to_metaworld())
            obs, _ = env.reset()
            out.append(obs)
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
def test_identical_to_stock_metaworld(family: str, policy: str) -> None:
    stock = trajectory(stock_env_class(family), family, policy)
    fast = trajectory(fast_env_class(family), family, policy)
    np.testing.assert_array_equal(fast[0], stock[0])
    for i, (ours, theirs) in enumerate(zip(fast[1:], stock[1:], strict=True)):
        if isinstance(ours, np.ndarray):  # the observation of a reset
            np.testing.assert_array_equal(ours, theirs, err_msg=f"reset observation at {i}")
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
