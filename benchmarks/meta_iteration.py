"""MAML-TRPO meta-iterations at the paper's configuration, with 1 and N sampler workers, side by side.

    python benchmarks/meta_iteration.py [--workers 1 2] [--iterations 1] [--env ML10-train-v0]

Paper configuration: 20 tasks x 10 episodes x 150 steps, before and after one inner step (60,000 env steps
per iteration), second-order outer step with 10 conjugate-gradient iterations. Each worker count runs in a
fresh process; start-up (model, envs, workers) is included in the iteration's time. Printed: the split
between sampling and learner, env steps/s with its ratio to one stock Metaworld env on the same families
(harmonic mean over the families, measured in the same run), and peak memory (main process plus
workers, from /proc's VmHWM).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import ml10_gym
from benchmarks._timing import harmonic_mean, stock_rate


def peak_rss_mb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def child(workers: int, iterations: int, env_id: str) -> None:
    import torch as th

    from sb3_maml import MAMLTRPO
    from sb3_maml.sampling import ProcessSampler

    th.set_num_threads(1)
    start = time.perf_counter()
    model = MAMLTRPO("MlpPolicy", env_id, seed=0, n_workers=workers)
    _, callback = model._setup_learn(model.steps_per_iteration * iterations, None)
    model.sampler  # noqa: B018  # starts the workers: part of start-up
    startup = time.perf_counter() - start
    sampling, learner = [], []
    for _ in range(iterations):
        t = time.perf_counter()
        model.collect_rollouts(model.env, callback, None, model.n_steps)
        sampling.append(time.perf_counter() - t)
        t = time.perf_counter()
        model.train()
        learner.append(time.perf_counter() - t)
    memory = peak_rss_mb()
    if isinstance(model.sampler, ProcessSampler):
        memory += sum(peak_rss_mb(p.pid) for p in model.sampler._processes if p.pid)
    steps = model.steps_per_iteration * iterations
    print(
        json.dumps(
            {
                "workers": workers,
                "startup_s": startup,
                "sampling_s": sum(sampling),
                "learner_s": sum(learner),
                "steps": steps,
                "peak_memory_mb": memory,
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts to compare (default 1 2)")
    parser.add_argument("--iterations", type=int, default=1, help="meta-iterations per run (default 1)")
    parser.add_argument("--env", default="ML10-train-v0", help="meta-env id (default ML10-train-v0)")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child, args.iterations, args.env)
        return
    one_env = harmonic_mean([stock_rate(f, 2000) for f in ml10_gym.TRAIN_TASKS])
    print(f"one stock env, training families (harmonic mean): {one_env:,.0f} steps/s")
    print(
        f"{'workers':>7}{'start-up s':>11}{'sampling s':>11}{'learner s':>10}{'learner %':>10}"
        f"{'steps/s':>9}{'x one env':>10}{'peak MB':>9}"
    )
    for workers in args.workers:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "benchmarks.meta_iteration",
                "--child",
                str(workers),
                "--iterations",
                str(args.iterations),
                "--env",
                args.env,
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        total = r["startup_s"] + r["sampling_s"] + r["learner_s"]
        rate = r["steps"] / total
        print(
            f"{workers:>7}{r['startup_s']:>11.1f}{r['sampling_s']:>11.1f}{r['learner_s']:>10.1f}"
            f"{100 * r['learner_s'] / total:>9.0f}%{rate:>9,.0f}{rate / one_env:>10.2f}{r['peak_memory_mb']:>9.0f}"
        )


if __name__ == "__main__":
    main()
