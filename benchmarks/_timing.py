"""Shared measurements of the benchmark scripts (run them from the repository root)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

import ml10_gym
from ml10_gym.fast import fast_env_class, stock_env_class


def metaworld_steps_per_second(env_cls: type, family: str, steps: int, seed: int = 0) -> float:
    """Random-action steps/s of one Metaworld env of ``env_cls``, resetting every 500 steps."""
    env = env_cls()
    env.set_task(ml10_gym.get_task(family, 0).to_metaworld())
    env.reset()
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 4)).astype(np.float32)
    start = time.perf_counter()
    for i, action in enumerate(actions):
        if i % 500 == 499:
            env.reset()
        else:
            env.step(action)
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def stock_rate(family: str, steps: int) -> float:
    return metaworld_steps_per_second(stock_env_class(family), family, steps)


def fast_rate(family: str, steps: int) -> float:
    return metaworld_steps_per_second(fast_env_class(family), family, steps)


def interleaved(measures: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Median of ``repeats`` rounds, the measures taken in turn within each round (fair on a noisy machine)."""
    results: dict[str, list[float]] = {name: [] for name in measures}
    for _ in range(repeats):
        for name, measure in measures.items():
            results[name].append(measure())
    return {name: float(np.median(values)) for name, values in results.items()}


def harmonic_mean(rates: list[float]) -> float:
    """The rate of doing equal work at each of ``rates`` in turn."""
    return len(rates) / sum(1.0 / r for r in rates)


def geometric_mean(ratios: list[float]) -> float:
    """The mean of ratios that treats a gain and the same loss alike."""
    return float(np.exp(np.mean(np.log(ratios))))
