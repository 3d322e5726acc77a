"""make_phase_batch: GAE within each episode of each task, per-task normalisation, and which baseline values."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.common.baselines import discounted_returns, episode_clock, fit_linear_baseline, fit_value_mlp
from sb3_maml.maml_trpo.advantages import make_phase_batch
from sb3_maml.sampling import Rollouts
from tests.helpers import TINY, point_nav

EPISODES = [[6, 9, 5], [12, 8]]
"""Episode lengths of each of two tasks over 20 steps: task 0 has 3 episodes, task 1 has 2 (more steps than
the linear baseline's 8 features, so its fit does not just reproduce the returns)."""
N_STEPS = 20


def rollouts(reward_scale: tuple[float, float] = (1.0, 1.0)) -> Rollouts:
    rng = np.random.default_rng(0)
    starts = np.zeros((2, N_STEPS), dtype=np.float32)
    for task, lengths in enumerate(EPISODES):
        starts[task, np.cumsum([0, *lengths[:-1]])] = 1.0
    rewards = rng.normal(size=(2, N_STEPS)).astype(np.float32) * np.array(reward_scale, dtype=np.float32)[:, None]
    return Rollouts(
        observations=rng.normal(size=(2, N_STEPS, 2)).astype(np.float32),
        actions=rng.normal(size=(2, N_STEPS, 2)).astype(np.float32),
        rewards=rewards,
        episode_starts=starts,
        log_probs=np.zeros((2, N_STEPS), dtype=np.float32),
    )


def hand_gae(rewards: np.ndarray, values: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns of each task, one episode at a time, nothing bootstrapped past an episode's end."""
    advantages = np.zeros_like(rewards, dtype=np.float64)
    for task, lengths in enumerate(EPISODES):
        start = 0
        for length in lengths:
            following = 0.0
            for t in reversed(range(start, start + length)):
                next_value = values[task, t + 1] if t + 1 < start + length else 0.0
                delta = rewards[task, t] + gamma * next_value - values[task, t]
                following = delta + gamma * lam * following
                advantages[task, t] = following
            start += length
    return advantages, advantages + values


def hand_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    out = np.zeros_like(rewards, dtype=np.float64)
    for task, lengths in enumerate(EPISODES):
        start = 0
        for length in lengths:
            for t in range(start, start + length):
                out[task, t] = sum(gamma ** (j - t) * rewards[task, j] for j in range(t, start + length))
            start += length
    return out


@pytest.fixture
def model() -> MAMLTRPO:
    return MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)


def value_of(model: MAMLTRPO, data: Rollouts) -> np.ndarray:
    with th.no_grad():
        values = model.policy.predict_values(th.as_tensor(data.observations).reshape(2 * N_STEPS, 2))
    return values.reshape(2, N_STEPS).numpy()


@pytest.mark.parametrize("lam", [1.0, 0.8])
def test_gae_stays_within_each_episode_of_each_task_when_tasks_have_several_episodes(
    model: MAMLTRPO, lam: float
) -> None:
    data = rollouts()
    batch = make_phase_batch(data, model.policy, "value", gamma=0.9, gae_lambda=lam, normalize_advantage=False)
    advantages, returns = hand_gae(data.rewards, value_of(model, data), gamma=0.9, lam=lam)
    np.testing.assert_allclose(batch.advantages.numpy(), advantages, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(batch.returns.numpy(), returns, rtol=1e-5, atol=1e-5)
    if lam == 1.0:  # GAE(1) returns are the discounted returns-to-go of each episode, whatever the values
        np.testing.assert_allclose(batch.returns.numpy(), hand_returns(data.rewards, 0.9), rtol=1e-5, atol=1e-5)


def test_advantages_are_normalised_per_task_when_tasks_differ_in_scale(model: MAMLTRPO) -> None:
    data = rollouts(reward_scale=(1.0, 100.0))
    raw = make_phase_batch(data, model.policy, "value", 0.9, 1.0, normalize_advantage=False).advantages.numpy()
    normalised = make_phase_batch(data, model.policy, "value", 0.9, 1.0, normalize_advantage=True).advantages.numpy()
    expected = (raw - raw.mean(axis=1, keepdims=True)) / (raw.std(axis=1, ddof=1, keepdims=True) + 1e-8)
    np.testing.assert_allclose(normalised, expected, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(normalised.mean(axis=1), 0.0, atol=1e-5)
    np.testing.assert_allclose(normalised.std(axis=1, ddof=1), 1.0, rtol=1e-4)  # the small task is not squashed


def test_value_baseline_uses_the_policys_current_value_network(model: MAMLTRPO) -> None:
    data = rollouts()
    with th.no_grad():
        model.policy.value_net.weight.zero_()
        model.policy.value_net.bias.fill_(2.5)  # every state is worth 2.5 now
    batch = make_phase_batch(data, model.policy, "value", 0.9, 1.0, normalize_advantage=False)
    np.testing.assert_allclose(batch.advantages.numpy(), hand_returns(data.rewards, 0.9) - 2.5, rtol=1e-5, atol=1e-5)
    with th.no_grad():
        for name, param in model.policy.named_parameters():
            if name in model.actor_parameter_names:
                param.add_(1.0)  # the actor does not enter the baseline
    again = make_phase_batch(data, model.policy, "value", 0.9, 1.0, normalize_advantage=False)
    assert th.equal(again.advantages, batch.advantages)


def test_linear_baseline_ignores_the_value_network_and_is_fitted_to_each_task_alone(model: MAMLTRPO) -> None:
    data = rollouts()
    batch = make_phase_batch(data, model.policy, "linear", 0.9, 1.0, normalize_advantage=False)
    returns = hand_returns(data.rewards, 0.9)
    for task in range(2):
        alone = fit_linear_baseline(
            data.observations[task : task + 1],
            episode_clock(data.episode_starts[task : task + 1]),
            returns[task : task + 1],
        )[0]
        np.testing.assert_allclose(batch.advantages[task].numpy(), returns[task] - alone, rtol=1e-4, atol=1e-4)
        assert np.abs(returns[task] - alone).max() > 0.1  # a fit, not an interpolation of the returns
    with th.no_grad():
        model.policy.value_net.bias.add_(10.0)
    again = make_phase_batch(data, model.policy, "linear", 0.9, 1.0, normalize_advantage=False)
    assert th.equal(again.advantages, batch.advantages)


def test_fitted_value_baseline_is_fitted_on_the_phase_itself_when_its_advantages_are_computed(model: MAMLTRPO) -> None:
    data = rollouts(reward_scale=(100.0, 100.0))
    batch = make_phase_batch(data, model.policy, "fitted_value", 0.9, 1.0, normalize_advantage=False)
    returns = hand_returns(data.rewards, 0.9)
    values = fit_value_mlp(data.observations, episode_clock(data.episode_starts), returns)
    np.testing.assert_allclose(batch.advantages.numpy(), returns - values, rtol=1e-4, atol=1e-3)
    assert np.abs(values).max() > 1.0  # mapped back from standardised targets to the returns' scale
    with th.no_grad():
        model.policy.value_net.bias.add_(10.0)  # the policy's value network plays no part
    again = make_phase_batch(data, model.policy, "fitted_value", 0.9, 1.0, normalize_advantage=False)
    assert th.equal(again.advantages, batch.advantages)
    np.testing.assert_allclose(discounted_returns(data.rewards, data.episode_starts, 0.9), returns, rtol=1e-5)
