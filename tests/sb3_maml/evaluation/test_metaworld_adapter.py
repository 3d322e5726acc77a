"""Metaworld's own evaluator runs on our models through MetaWorldAgent, adapting as training does."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from metaworld.evaluation import MetaLearningAgent, Timestep, metalearning_evaluation

from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation
from sb3_maml.common.adaptation import Params
from sb3_maml.evaluation.metaworld_agent import MetaWorldAgent
from sb3_maml.sampling import Rollouts


@pytest.fixture(scope="module")
def model() -> MAMLTRPO:
    return MAMLTRPO(
        "MlpPolicy", gym.make("ML10-train-v0", max_episode_steps=10), meta_batch_size=2, episodes_per_task=1, seed=0
    )


def rollouts_from(transitions: list[Timestep], actions: str = "raw") -> Rollouts:
    """The transitions Metaworld's evaluator handed to ``step``, as task-major Rollouts, with the raw
    (unclipped, sampled) actions or the clipped ones the envs received."""

    def stacked(values: list[np.ndarray]) -> np.ndarray:
        return np.stack(values, axis=1).astype(np.float32)

    done = np.stack([np.logical_or(t.terminated, t.truncated) for t in transitions], axis=1)
    starts = np.zeros(done.shape, dtype=np.float32)
    starts[:, 0] = 1.0
    starts[:, 1:] = done[:, :-1]
    taken = [t.aux_policy_outputs["raw_actions"] if actions == "raw" else t.action for t in transitions]
    return Rollouts(
        observations=stacked([t.observation for t in transitions]),
        actions=stacked(taken),
        rewards=stacked([t.reward for t in transitions]),
        episode_starts=starts,
        log_probs=stacked([t.aux_policy_outputs["log_probs"] for t in transitions]),
    )


def initial_params(model: MAMLTRPO, n_envs: int) -> Params:
    return model.initial_parameters(n_envs)


def assert_params_equal(actual: Params | None, expected: Params) -> None:
    assert actual is not None and sorted(actual) == sorted(expected)
    for name, value in expected.items():
        th.testing.assert_close(actual[name], value, rtol=1e-6, atol=1e-7, msg=name)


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


def test_adapt_steps_on_the_raw_actions_when_the_envs_got_clipped_ones(model: MAMLTRPO) -> None:
    th.manual_seed(0)
    agent = MetaWorldAgent(model)
    agent.init()
    rng = np.random.default_rng(1)
    transitions = []
    for step in range(8):
        obs = rng.normal(size=(3, 39))
        actions, aux = agent.adapt_action(obs)
        transitions.append(Timestep(obs, actions, rng.normal(size=3), np.zeros(3, bool), np.full(3, step == 3), aux))
        agent.step(transitions[-1])
    clipped = np.stack([t.action != t.aux_policy_outputs["raw_actions"] for t in transitions])
    assert clipped.any(axis=-1).mean() > 0.3  # sigma = 1 at initialisation: most 4-d actions get clipped
    agent.adapt()
    expected = model.adapt(rollouts_from(transitions), initial_params(model, 3))
    assert_params_equal(agent.adapted_params, expected)
    on_clipped = model.adapt(rollouts_from(transitions, actions="clipped"), initial_params(model, 3))
    assert not th.allclose(on_clipped["action_net.weight"], expected["action_net.weight"])  # the bias it avoids


class RecordingAgent(MetaWorldAgent):
    """A MetaWorldAgent that keeps what each ``adapt`` saw and produced, and what ``eval_action`` did."""

    def __init__(self, model: MAMLTRPO) -> None:
        super().__init__(model, deterministic=True)
        self.adaptations: list[tuple[list[Timestep], Params]] = []
        self.evaluations: list[tuple[np.ndarray, np.ndarray, Params]] = []

    def adapt(self) -> None:
        transitions = list(self._transitions)
        super().adapt()
        assert self.adapted_params is not None
        self.adaptations.append((transitions, self.adapted_params))

    def eval_action(self, observations: np.ndarray) -> np.ndarray:
        actions = super().eval_action(observations)
        assert self.adapted_params is not None
        self.evaluations.append((np.array(observations), actions, self.adapted_params))
        return actions


@pytest.mark.slow
def test_metaworlds_evaluator_acts_with_parameters_adapted_on_the_raw_actions(model: MAMLTRPO) -> None:
    th.manual_seed(0)
    envs = gym.make_vec("Meta-World/ML10-test", seed=0, meta_batch_size=5, max_episode_steps=10)
    agent = RecordingAgent(model)
    success, mean_return, per_family = metalearning_evaluation(
        agent, envs, num_evals=1, adaptation_steps=1, adaptation_episodes=1, evaluation_episodes=1
    )
    envs.close()
    assert sorted(per_family) == sorted(
        f"{f}-v3" for f in ("drawer-open", "door-close", "shelf-place", "sweep-into", "lever-pull")
    )
    assert 0.0 <= success <= 1.0 and np.isfinite(mean_return)
    ((transitions, adapted),) = agent.adaptations
    assert len(transitions) == 10 and transitions[0].observation.shape == (5, 39)
    assert any((t.action != t.aux_policy_outputs["raw_actions"]).any() for t in transitions)
    assert_params_equal(adapted, model.adapt(rollouts_from(transitions), initial_params(model, 5)))
    assert agent.evaluations
    for observations, actions, params in agent.evaluations:  # the evaluation acts with those parameters
        assert params is adapted
        mean = adaptation.actor_outputs(model.policy, params, th.as_tensor(observations, dtype=th.float32)[:, None])
        np.testing.assert_allclose(actions, np.clip(mean[:, 0].detach().numpy(), -1, 1), rtol=1e-5, atol=1e-6)
