"""Behaviour of every registered ML10 id: the checks of Gymnasium and SB3, episodes, determinism, success."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ml10_gym
from tests.helpers import assert_bitwise_equal, scripted_action

IDS = ml10_gym.env_ids()


# Metaworld's space pins the goal slots to 0 and leaves object slots unbounded; the checker warns of both.
@pytest.mark.filterwarnings("ignore:.*Box observation space.*")
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id: str) -> None:
    env = gym.make(env_id)
    # Rendering is tested on its own (it needs an offscreen GL backend); "human" would need a display.
    gym_check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.filterwarnings("ignore:.*Box observation space.*")
@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id: str) -> None:
    env = gym.make(env_id)
    sb3_check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_spaces(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.observation_space.shape == (39,)
    assert env.observation_space.dtype == np.float64
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    obs, info = env.reset(seed=1)
    assert obs in env.observation_space
    assert np.all(obs[-3:] == 0), "the goal must be hidden, as in Metaworld's ML benchmarks"
    assert info["task_name"] in env.unwrapped.families


def test_observation_space_equals_metaworlds() -> None:
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    stock = ALL_V3_ENVIRONMENTS["door-close-v3"]()
    stock.set_task(ml10_gym.get_task("door-close", 0).to_metaworld())
    assert gym.make("ML10-door-close-v0").observation_space == stock.observation_space


@pytest.mark.parametrize("env_id", IDS)
def test_random_episode_truncates_at_150_with_is_success(env_id: str) -> None:
    env = gym.make(env_id)
    env.action_space.seed(0)
    env.reset(seed=0)
    for step in range(1, 151):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float)
        assert info["success"] in (0.0, 1.0) and isinstance(info["success"], float)
        assert info["task_name"] == env.unwrapped.get_task().family in ml10_gym.ALL_TASKS
        assert not terminated
        assert truncated == (step == 150)
        assert ("is_success" in info) == (step == 150)
    assert info["is_success"] in (0.0, 1.0)


@pytest.mark.parametrize("family", ml10_gym.ALL_TASKS)
def test_scripted_expert_succeeds_and_is_success_reports_it(family: str) -> None:
    env = gym.make(f"ML10-{family}-v0")
    obs, _ = env.reset(seed=0)
    successes = []
    truncated = False
    while not truncated:
        obs, _, terminated, truncated, info = env.step(scripted_action(env, obs))
        successes.append(info["success"])
        assert not terminated
    assert info["is_success"] == 1.0 == max(successes)


def test_terminate_on_success_ends_the_episode_at_the_first_success() -> None:
    env = gym.make("ML10-drawer-close-v0", terminate_on_success=True)
    obs, _ = env.reset(seed=0)
    for _ in range(150):
        obs, _, terminated, truncated, info = env.step(scripted_action(env, obs))
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["success"] == 1.0 and info["is_success"] == 1.0
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(4, dtype=np.float32))


def rollout(env: gym.Env, task: ml10_gym.ML10Task, seed: int, steps: int = 40) -> list:
    env.unwrapped.set_task(task)
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 4)).astype(np.float32)
    trajectory = [obs]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        trajectory += [obs, reward, terminated, truncated, info]
    return trajectory


@pytest.mark.parametrize("env_id", IDS)
def test_same_task_seed_and_actions_give_the_same_trajectory(env_id: str) -> None:
    env_a, env_b = gym.make(env_id), gym.make(env_id)
    task = env_a.unwrapped.sample_tasks(1)[0]
    first = rollout(env_a, task, seed=3)
    assert_bitwise_equal(first, rollout(env_b, task, seed=3))
    assert_bitwise_equal(first, rollout(env_a, task, seed=3))  # the same env again, after an episode


def test_reset_seed_matches_metaworld_seed_then_reset() -> None:
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    task = ml10_gym.get_task("sweep-into", 7)
    stock = ALL_V3_ENVIRONMENTS["sweep-into-v3"]()
    stock.set_task(task.to_metaworld())
    stock.seed(5)
    obs, _ = stock.reset()
    trajectory = [obs]
    for action in np.random.default_rng(5).uniform(-1, 1, (40, 4)).astype(np.float32):
        obs, reward, terminated, truncated, info = stock.step(action)
        trajectory += [obs, reward, terminated, truncated, info]
    ours = rollout(gym.make("ML10-sweep-into-v0"), task, seed=5)
    np.testing.assert_array_equal(ours[0], trajectory[0])
    for i in range(1, len(ours), 5):
        np.testing.assert_array_equal(ours[i], trajectory[i])  # observations
        assert ours[i + 1] == trajectory[i + 1]  # rewards
        assert ours[i + 4]["success"] == float(trajectory[i + 4]["success"])


def test_set_task_applies_at_next_reset_and_persists() -> None:
    env = gym.make("ML10-train-v0")
    reach, push = ml10_gym.get_task("reach", 3), ml10_gym.get_task("push", 4)
    env.unwrapped.set_task(reach)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.unwrapped.set_task(push)
    assert env.unwrapped.get_task() == push
    _, _, _, _, info = env.step(env.action_space.sample())
    assert info["task_name"] == "reach"  # the running episode keeps its task
    for _ in range(3):
        _, info = env.reset()
        assert info["task_name"] == "push"
        assert env.unwrapped.get_task() == push


def test_reset_options_task() -> None:
    env = gym.make("ML10-test-v0")
    task = ml10_gym.get_task("lever-pull", 9)
    _, info = env.reset(seed=0, options={"task": task})
    assert info["task_name"] == "lever-pull" and env.unwrapped.get_task() == task


def test_reset_without_task_samples_one_deterministically() -> None:
    a, b = gym.make("ML10-train-v0"), gym.make("ML10-train-v0")
    a.reset(seed=11)
    b.reset(seed=11)
    assert a.unwrapped.get_task() == b.unwrapped.get_task()


def test_a_seeded_reset_without_a_task_set_starts_the_same_episode_whatever_the_env_did_before() -> None:
    fresh, used = gym.make("ML10-train-v0"), gym.make("ML10-train-v0")
    first, _ = fresh.reset(seed=0)
    used.reset(seed=5)
    used.step(used.action_space.sample())
    again, info = used.reset(seed=0)
    assert used.unwrapped.get_task() == fresh.unwrapped.get_task()
    np.testing.assert_array_equal(again, first)
    drawn = used.unwrapped.get_task()
    assert used.reset()[1]["task_name"] == info["task_name"] and used.unwrapped.get_task() == drawn  # no seed: kept
    used.unwrapped.set_task(ml10_gym.get_task("reach", 3))
    used.reset(seed=7)
    assert used.unwrapped.get_task() == ml10_gym.get_task("reach", 3)  # a task set is never redrawn


def test_env_pickles_its_tasks_not_itself() -> None:
    env = gym.make("ML10-test-v0")
    tasks = env.unwrapped.sample_tasks(10)
    assert pickle.loads(pickle.dumps(tasks)) == tasks


def test_close_releases_metaworld_envs() -> None:
    env = gym.make("ML10-train-v0")
    env.reset(seed=0)
    held = env.unwrapped._active
    env.close()
    assert env.unwrapped._active is None and env.unwrapped._loan == []
    # back in the process's pool (closed there once no open meta-env is left: tests/ml10_gym/test_pool.py)
    pool = env.unwrapped._pool
    idle = [loan.env for loans in pool.idle.values() for loan in loans]
    assert (pool.members == 0 and idle == []) or any(held is e for e in idle)
