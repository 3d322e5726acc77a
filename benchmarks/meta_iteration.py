"""One MAML-TRPO meta-iteration at the paper's configuration: sampling and outer step, timed apart.

    python benchmarks/meta_iteration.py [--env ML10-train-v0] [--threads 1] [--first-order]

Paper configuration: 20 tasks x 10 episodes x 150 steps, before and after one inner step (60,000 env
steps), second-order outer step with 10 conjugate-gradient iterations. Prints the seconds of each part,
the env steps per second of sampling, and the learner's share of the iteration.
"""

from __future__ import annotations

import argparse
import time

import torch as th

from sb3_maml import MAMLTRPO


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="ML10-train-v0", help="meta-env id (default ML10-train-v0)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: one core)")
    parser.add_argument("--first-order", action="store_true", help="time first-order MAML instead")
    parser.add_argument("--iterations", type=int, default=1, help="meta-iterations to time (default 1)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    start = time.perf_counter()
    model = MAMLTRPO("MlpPolicy", args.env, seed=0, first_order=args.first_order)
    _, callback = model._setup_learn(model.steps_per_iteration * args.iterations, None)
    setup = time.perf_counter() - start
    print(f"set-up (model, {model.env.num_envs} envs, first reset): {setup:.2f} s")
    for iteration in range(args.iterations):
        start = time.perf_counter()
        model.collect_rollouts(model.env, callback, None, model.n_steps)
        sampled = time.perf_counter() - start
        start = time.perf_counter()
        model.train()
        trained = time.perf_counter() - start
        steps = model.steps_per_iteration
        print(
            f"iteration {iteration + 1}: sampling {sampled:.2f} s ({steps / sampled:,.0f} env steps/s), "
            f"train() {trained:.2f} s, learner share {trained / (sampled + trained):.1%}"
        )


if __name__ == "__main__":
    main()
