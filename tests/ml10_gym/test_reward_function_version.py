"""``reward_function_version``: Metaworld 3.1's two reward functions, selected at make time and recorded."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ml10_gym
from ml10_gym.fast import stock_env_class


def rollout(env: gym.Env, task: ml10_gym.ML10Task, steps: int = 40) -> list[tuple]:
    env.unwrapped.set_task(task)
    env.reset(seed=4)
    rng = np.random.default_rng(2)
    out = []
    for i in range(steps):
        if i == 20:
            env.reset()  # a restored reset, too
        out.append(env.step(rng.uniform(-1, 1, 4).astype(np.float32))[:2])
    return out


def stock_rollout(family: str, task: ml10_gym.ML10Task, version: str, steps: int = 40) -> list[tuple]:
    env = stock_env_class(family)(reward_function_version=version)
    env.set_task(task.to_metaworld())
    env.seed(4)
    env.reset()
    rng = np.random.default_rng(2)
    out = []
    for i in range(steps):
        if i == 20:
            env.reset()
        obs, reward, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        out.append((obs, float(reward)))
    return out


@pytest.mark.parametrize("version", ["v1", "v2"])
@pytest.mark.parametrize("family", ml10_gym.ALL_TASKS)
def test_rewards_equal_stock_metaworld_when_a_reward_function_version_is_chosen(family: str, version: str) -> None:
    task = ml10_gym.get_task(family, 5)
    ours = rollout(gym.make(f"ML10-{family}-v0", reward_function_version=version), task)
    theirs = stock_rollout(family, task, version)
    for i, ((obs, reward), (stock_obs, stock_reward)) in enumerate(zip(ours, theirs, strict=True)):
        np.testing.assert_array_equal(obs, stock_obs, err_msg=f"observation at step {i}")
        assert reward == stock_reward, f"reward at step {i}"


def test_the_version_changes_the_rewards_and_is_recorded_when_v1_is_asked_for() -> None:
    task = ml10_gym.get_task("door-open", 0)
    v1 = gym.make("ML10-door-open-v0", reward_function_version="v1")
    v2 = gym.make("ML10-door-open-v0")
    assert [r for _, r in rollout(v1, task)] != [r for _, r in rollout(v2, task)]
    assert v1.unwrapped.reward_function_version == "v1" and v2.unwrapped.reward_function_version == "v2"
    assert v1.spec.kwargs["reward_function_version"] == "v1" and v2.spec.kwargs["reward_function_version"] == "v2"
    assert v1.reset()[1]["reward_function_version"] == "v1"
    assert v1.unwrapped._active.reward_function_version == "v1"  # what Metaworld's env computes with


def test_the_version_reaches_every_family_of_a_split_when_made_for_the_split() -> None:
    env = gym.make("ML10-test-v0", reward_function_version="v1")
    for task in env.unwrapped.sample_tasks(5):
        env.unwrapped.set_task(task)
        env.reset(seed=0)
        assert env.unwrapped._active.reward_function_version == "v1"
