"""Baselines for the advantages: returns-to-go, episode clocks, and the linear feature baseline.

The linear feature baseline (Duan et al., 2016, "Benchmarking Deep RL for Continuous Control") is what
the public MAML-TRPO implementations use: per task, a ridge regression of the returns on
``[s, s^2, t, t^2, t^3, 1]`` with ``t`` the step within the episode divided by 100, refitted on every batch.
The default baseline is instead the paper's value network, held by the SB3 policy.
"""

from __future__ import annotations

import numpy as np


def discounted_returns(rewards: np.ndarray, episode_starts: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted return-to-go of every step, within its episode, for (T, N) arrays.

    An episode ends where the next step starts one, or at the end of the batch; nothing is bootstrapped
    past its end (episodes cut by a time limit are treated as over, as MAML-TRPO implementations do).
    """
    returns = np.zeros_like(rewards, dtype=np.float64)
    following = np.zeros(rewards.shape[0])
    for i in range(rewards.shape[1] - 1, -1, -1):
        continues = 1.0 - episode_starts[:, i + 1] if i + 1 < rewards.shape[1] else 0.0
        following = rewards[:, i] + gamma * following * continues
        returns[:, i] = following
    return returns


def episode_clock(episode_starts: np.ndarray) -> np.ndarray:
    """The index of every step within its episode, for (T, N) arrays (0 at each episode start)."""
    clock = np.zeros(episode_starts.shape, dtype=np.float64)
    for i in range(1, episode_starts.shape[1]):
        clock[:, i] = np.where(episode_starts[:, i] > 0, 0.0, clock[:, i - 1] + 1.0)
    return clock


def linear_features(observations: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """``[s, s^2, t, t^2, t^3, 1]`` with ``t = clock / 100`` and ``s`` clipped to [-10, 10], as in garage."""
    obs = np.clip(observations.reshape(*clock.shape, -1), -10.0, 10.0)
    t = (clock / 100.0)[..., None]
    return np.concatenate([obs, obs**2, t, t**2, t**3, np.ones_like(t)], axis=-1)


def fit_linear_baseline(
    observations: np.ndarray, clock: np.ndarray, returns: np.ndarray, reg_coeff: float = 1e-5
) -> np.ndarray:
    """Fit one linear feature baseline per task and return its predictions on the same steps.

    :param observations: (T, N, *obs_shape)
    :param clock: (T, N) step within the episode
    :param returns: (T, N) regression targets
    :return: (T, N) predicted values
    """
    features = linear_features(observations, clock)
    values = np.zeros_like(returns, dtype=np.float64)
    eye = np.eye(features.shape[-1])
    for task in range(features.shape[0]):
        x, y = features[task], returns[task]
        gram, target = x.T @ x, x.T @ y
        reg = reg_coeff
        for _ in range(5):  # raise the ridge until the solve is finite, as garage does
            coeffs = np.linalg.lstsq(gram + reg * eye, target, rcond=None)[0]
            if np.all(np.isfinite(coeffs)):
                break
            reg *= 10
        values[task] = x @ coeffs
    return values
