"""Meta-train MAML-TRPO on ML10's 10 training families with the paper's configuration.

    python examples/train_ml10.py --iterations 300 --out runs/ml10

Logs go to OUT (stdout, csv, tensorboard) and a checkpoint every 10 iterations.
"""

from __future__ import annotations

import argparse

from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.logger import configure

from sb3_maml import MAMLTRPO


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=300, help="meta-iterations (60,000 env steps each)")
    parser.add_argument("--out", default="runs/ml10", help="directory for logs and checkpoints")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything")
    args = parser.parse_args()
    if args.iterations < 1:
        parser.error(f"--iterations must be at least 1, got {args.iterations}")

    model = MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=args.seed)
    model.set_logger(configure(args.out, ["stdout", "csv", "tensorboard"]))
    calls_per_iteration = model.steps_per_iteration // model.env.num_envs  # callbacks run once per VecEnv step
    checkpoints = CheckpointCallback(save_freq=10 * calls_per_iteration, save_path=args.out, name_prefix="maml")
    model.learn(total_timesteps=args.iterations * model.steps_per_iteration, callback=checkpoints, progress_bar=True)
    model.save(f"{args.out}/maml_final.zip")


if __name__ == "__main__":
    main()
