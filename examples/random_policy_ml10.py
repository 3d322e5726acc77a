"""Roll a uniformly random policy through every ML10 family and print returns and success rates.

    python examples/random_policy_ml10.py --episodes 5

A sanity check of the install and a floor for every learned result: what does doing nothing useful score?
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from rich.console import Console
from rich.table import Table
from tqdm import tqdm

import ml10_gym


def evaluate_random(env_id: str, episodes: int, seed: int) -> tuple[float, float]:
    """Mean undiscounted return and success rate of random actions over ``episodes`` sampled tasks."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    returns, successes = [], []
    for task in env.unwrapped.sample_tasks(episodes):
        env.unwrapped.set_task(task)
        env.reset()
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
        successes.append(info["is_success"])
    env.close()
    return float(np.mean(returns)), float(np.mean(successes))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=5, help="episodes (one sampled task each) per family")
    parser.add_argument("--seed", type=int, default=0, help="seed of task sampling and actions")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")

    table = Table(title=f"Random policy on ML10 ({args.episodes} episodes of 150 steps per family)")
    for column in ("split", "family", "mean return", "success rate"):
        table.add_column(column, justify="right" if "mean" in column or "rate" in column else "left")
    families = [("train", f) for f in ml10_gym.TRAIN_TASKS] + [("test", f) for f in ml10_gym.TEST_TASKS]
    for split, family in tqdm(families, desc="families", unit="family"):
        mean_return, success = evaluate_random(f"ML10-{family}-v0", args.episodes, args.seed)
        table.add_row(split, family, f"{mean_return:.1f}", f"{100 * success:.0f}%")
    Console().print(table)


if __name__ == "__main__":
    main()
