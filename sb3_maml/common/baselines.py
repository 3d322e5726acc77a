"""Baselines for the advantages: returns-to-go, episode clocks, the linear feature baseline and a fitted value MLP.

The three baselines (:data:`BASELINES`, the one list MAMLTRPO, the CLI and the experiment config read):

- ``"value"``: the paper's, the SB3 policy's (32, 32) value network, regressed on raw returns after each
  outer step, so an iteration's advantages use the network as fitted on the previous iteration's data.
- ``"linear"``: the linear feature baseline (Duan et al., 2016, "Benchmarking Deep RL for Continuous
  Control") that the public MAML-TRPO implementations use: per task, a ridge regression of the returns on
  ``[s, s^2, t, t^2, t^3, 1]`` with ``t`` the step within the episode divided by 100, refitted on every batch.
- ``"fitted_value"``: a (32, 32) value MLP on ``[s, t, t^2, t^3]`` fitted to the standardised returns of the
  current phase (all its tasks) *before* that phase's advantages are computed, as garage orders it.
"""

from __future__ import annotations

import itertools
from typing import Literal, get_args

import numpy as np
import torch as th

Baseline = Literal["value", "linear", "fitted_value"]
"""The advantage baselines; see the module docstring."""
BASELINES: tuple[Baseline, ...] = get_args(Baseline)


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
    t = time_features(clock)
    return np.concatenate([obs, obs**2, t, np.ones_like(t[..., :1])], axis=-1)


def time_features(clock: np.ndarray) -> np.ndarray:
    """``[t, t^2, t^3]`` with ``t = clock / 100``: the linear feature baseline's time terms, (*clock.shape, 3)."""
    t = (clock / 100.0)[..., None]
    return np.concatenate([t, t**2, t**3], axis=-1)


def standardise(x: np.ndarray, axis: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x - mean) / std`` over ``axis``, with the mean and std used (a std below 1e-8 counts as 1).

    :return: the standardised array, the mean and the std (broadcastable back: ``z * std + mean == x``).
    """
    mean = x.mean(axis=axis, keepdims=True)
    std = x.std(axis=axis, keepdims=True)
    std = np.where(std < 1e-8, 1.0, std)
    return (x - mean) / std, mean, std


def fit_value_mlp(
    observations: np.ndarray,
    clock: np.ndarray,
    returns: np.ndarray,
    hidden: tuple[int, ...] = (32, 32),
    epochs: int = 10,
    batch_size: int = 1024,
    learning_rate: float = 3e-3,
    seed: int = 0,
) -> np.ndarray:
    """Fit a fresh value MLP to ``returns`` on these steps and return its predictions on the same steps.

    The inputs are the observations (clipped to [-10, 10]) with :func:`time_features`, standardised over
    the batch; the targets are the returns standardised over the batch, and the predictions are mapped
    back. One network serves all tasks (rows). Its initialisation and minibatch order come from ``seed``
    alone, in a forked torch generator, so the global torch stream (and so training elsewhere) is untouched
    and the same data always give the same values.

    :param observations: (T, N, *obs_shape)
    :param clock: (T, N) step within the episode (:func:`episode_clock`)
    :param returns: (T, N) regression targets (discounted returns-to-go)
    :param hidden: hidden layer sizes (tanh)
    :param epochs: passes of Adam over the shuffled steps
    :param batch_size: minibatch size
    :param learning_rate: Adam's step size
    :param seed: seed of the initialisation and the minibatch order
    :return: (T, N) predicted values
    """
    obs = np.clip(observations.reshape(*clock.shape, -1), -10.0, 10.0)
    inputs, _, _ = standardise(np.concatenate([obs, time_features(clock)], axis=-1).reshape(returns.size, -1), axis=0)
    targets, mean, std = standardise(returns.reshape(-1).astype(np.float64))
    x = th.as_tensor(inputs, dtype=th.float32)
    y = th.as_tensor(targets, dtype=th.float32)
    with th.random.fork_rng(devices=[]):
        th.manual_seed(seed)
        sizes = [x.shape[1], *hidden]
        layers: list[th.nn.Module] = []
        for n_in, n_out in itertools.pairwise(sizes):
            layers += [th.nn.Linear(n_in, n_out), th.nn.Tanh()]
        net = th.nn.Sequential(*layers, th.nn.Linear(sizes[-1], 1))
        optimizer = th.optim.Adam(net.parameters(), lr=learning_rate)
        for _ in range(epochs):
            for batch in th.randperm(len(y)).split(batch_size):
                loss = th.nn.functional.mse_loss(net(x[batch]).flatten(), y[batch])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        with th.no_grad():
            predicted = net(x).flatten().double().numpy()
    values = predicted * std + mean
    return values.reshape(returns.shape)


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
