"""Steps/s of one env per ML10 family: stock Metaworld, ml10_gym's fast classes, and ml10_gym as users make it.

    python benchmarks/stepping.py [--steps 3000] [--repeats 3]

Per family, the three are measured in turn, ``--repeats`` rounds, medians shown, random actions:

- stock: Metaworld's class, ``set_task`` + ``step`` (reset every 500 steps);
- fast: ``ml10_gym.fast``'s subclass, same calls (identical results, see tests/ml10_gym/test_fast.py);
- gym.make: ``gym.make("ML10-<family>-v0", max_episode_steps=500)`` with its wrappers (TimeLimit,
  OrderEnforcing, EpisodeSuccess) over the fast class.

Ratios are to stock, with their geometric mean over the 15 families.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import ml10_gym
from benchmarks._timing import fast_rate, geometric_mean, interleaved, stock_rate


def gym_make_rate(family: str, steps: int) -> float:
    env = gym.make(f"ML10-{family}-v0", max_episode_steps=500)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 4)).astype(np.float32)
    start = time.perf_counter()
    for action in actions:
        if env.step(action)[3]:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000, help="steps per measurement (default 3000)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; medians are shown (default 3)")
    args = parser.parse_args()
    print(f"{'family':22}{'stock/s':>9}{'fast/s':>9}{'x stock':>9}{'gym.make/s':>12}{'x stock':>9}")
    fast_ratios, make_ratios = [], []
    for family in ml10_gym.ALL_TASKS:
        rates = interleaved(
            {
                "stock": lambda f=family: stock_rate(f, args.steps),
                "fast": lambda f=family: fast_rate(f, args.steps),
                "make": lambda f=family: gym_make_rate(f, args.steps),
            },
            args.repeats,
        )
        fast_ratios.append(rates["fast"] / rates["stock"])
        make_ratios.append(rates["make"] / rates["stock"])
        print(
            f"{family:22}{rates['stock']:>9.0f}{rates['fast']:>9.0f}{fast_ratios[-1]:>9.2f}"
            f"{rates['make']:>12.0f}{make_ratios[-1]:>9.2f}"
        )
    fast_mean, make_mean = geometric_mean(fast_ratios), geometric_mean(make_ratios)
    print(f"{'geometric mean':22}{'':>9}{'':>9}{fast_mean:>9.2f}{'':>12}{make_mean:>9.2f}")


if __name__ == "__main__":
    main()
