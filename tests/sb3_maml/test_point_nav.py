"""The MuJoCo-free point-navigation meta-env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from ml10_gym import missing_meta_env_methods
from sb3_maml.envs import PointNavEnv


@pytest.mark.filterwarnings("ignore:.*Box observation space.*")  # positions are unbounded
def test_registered_and_checked() -> None:
    env = gym.make("MAML-PointNav-v0")
    assert env.spec is not None and env.spec.max_episode_steps == 100
    assert missing_meta_env_methods(env) == []
    check_env(env.unwrapped)
    sb3_check_env(env)


def test_reward_is_minus_the_distance_to_the_hidden_goal() -> None:
    env = PointNavEnv()
    env.set_task((0.3, -0.4))
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == [0.0, 0.0]
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, -1.0], dtype=np.float32))
    np.testing.assert_allclose(obs, [0.1, -0.1])
    assert reward == pytest.approx(-np.hypot(0.2, 0.3))
    assert not terminated and not truncated and info["success"] == 0.0
    for _ in range(2):
        obs, reward, *_, info = env.step(np.array([1.0, -1.0], dtype=np.float32))
    env.step(np.array([0.0, -1.0], dtype=np.float32))
    assert env.step(np.zeros(2, dtype=np.float32))[4]["success"] == 1.0


def test_tasks_are_uniform_goals_reproducible_by_seed() -> None:
    env = PointNavEnv()
    env.reset(seed=4)
    goals = np.array(env.sample_tasks(500))
    assert goals.min() >= -0.5 and goals.max() <= 0.5 and abs(goals.mean()) < 0.05
    env.reset(seed=4)
    assert env.sample_tasks(3) == [tuple(g) for g in goals[:3].tolist()]


@pytest.mark.parametrize("task", [(1.0,), (np.nan, 0.0), "north"])
def test_bad_tasks_and_actions_are_refused(task: object) -> None:
    env = PointNavEnv()
    with pytest.raises(ValueError, match="goal"):
        env.set_task(task)  # type: ignore[arg-type]
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.inf, 0.0], dtype=np.float32))
