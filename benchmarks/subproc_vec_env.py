"""SB3's SubprocVecEnv with 20 ML10 training envs (2 per family, stock Metaworld), as users run it today.

    python benchmarks/subproc_vec_env.py [--steps 3000]

Prints its start-up time, its env steps/s with random actions, and the ratio to one stock env's steps/s
on the same families (their harmonic mean, measured in the same run).
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv

import ml10_gym
from benchmarks._timing import harmonic_mean, stock_rate


def make(family: str) -> gym.Env:
    return gym.make(f"ML10-{family}-v0", max_episode_steps=500, fast=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000, help="vectorised steps (default 3000: 60,000 env steps)")
    args = parser.parse_args()
    one_env = harmonic_mean([stock_rate(f, 2000) for f in ml10_gym.TRAIN_TASKS])
    start = time.perf_counter()
    envs = SubprocVecEnv([partial(make, f) for f in ml10_gym.TRAIN_TASKS for _ in range(2)])
    envs.reset()
    started = time.perf_counter() - start
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, envs.num_envs, 4)).astype(np.float32)
    start = time.perf_counter()
    for action in actions:
        envs.step(action)
    rate = args.steps * envs.num_envs / (time.perf_counter() - start)
    envs.close()
    print(f"one stock env (harmonic mean over the training families): {one_env:,.0f} steps/s")
    print(f"SubprocVecEnv x 20: start-up {started:.1f} s, {rate:,.0f} env steps/s, x{rate / one_env:.2f} one env")


if __name__ == "__main__":
    main()
