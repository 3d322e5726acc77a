"""Metaworld's own evaluator runs on our models through MetaWorldAgent."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from metaworld.evaluation import MetaLearningAgent, Timestep, metalearning_evaluation

from sb3_maml import MAMLTRPO
from sb3_maml.metaworld import MetaWorldAgent


@pytest.fixture(scope="module")
def model() -> MAMLTRPO:
    return MAMLTRPO(
        "MlpPolicy", gym.make("ML10-train-v0", max_episode_steps=10), meta_batch_size=2, episodes_per_task=1
    )


def test_satisfies_the_protocol(model: MAMLTRPO) -> None:
    agent = MetaWorldAgent(model)
    members = [m for m in dir(MetaLearningAgent) if not m.startswith("_") and callable(getattr(MetaLearningAgent, m))]
    assert sorted(members) == ["adapt", "adapt_action", "eval_action", "init", "reset", "step"]
    for name in members:  # the protocol is not runtime-checkable: compare the signatures' parameters
        expected = list(inspect.signature(getattr(MetaLearningAgent, name)).parameters)[1:]
        assert list(inspect.signature(getattr(agent, name)).parameters) == expected, name


def test_adapt_moves_each_env_to_its_own_parameters(model: MAMLTRPO) -> None:
    agent = MetaWorldAgent(model, deterministic=True)
    agent.init()
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(3, 39))
    before = agent.eval_action(obs)
    for step in range(6):
        actions, aux = agent.adapt_action(obs)
        assert actions.shape == (3, 4) and aux["log_probs"].shape == (3,)
        done = np.full(3, step == 2)
        agent.step(Timestep(obs, actions, rng.normal(size=3), np.zeros(3, bool), done, aux))
    agent.adapt()
    after = agent.eval_action(obs)
    assert not np.allclose(before, after)
    assert not np.allclose(after[0], after[1])  # different data, different adapted policies
    agent.init()
    np.testing.assert_allclose(agent.eval_action(obs), before)
    with pytest.raises(RuntimeError, match="transitions"):
        agent.adapt()


@pytest.mark.slow
def test_metaworlds_metalearning_evaluation_runs(model: MAMLTRPO) -> None:
    th.manual_seed(0)
    envs = gym.make_vec("Meta-World/ML10-test", seed=0, meta_batch_size=5, max_episode_steps=10)
    success, mean_return, per_family = metalearning_evaluation(
        MetaWorldAgent(model), envs, num_evals=1, adaptation_steps=1, adaptation_episodes=1, evaluation_episodes=1
    )
    assert 0.0 <= success <= 1.0 and np.isfinite(mean_return)
    assert sorted(per_family) == sorted(
        f"{f}-v3" for f in ("drawer-open", "door-close", "shelf-place", "sweep-into", "lever-pull")
    )
    envs.close()
