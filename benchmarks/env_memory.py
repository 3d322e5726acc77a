"""Memory of a sampler worker's envs over a run: this checkout beside another, in one run.

    python -m benchmarks.env_memory [--batches 30] [--against DIR]

Each measurement runs in a fresh interpreter. It steps what one of the paper run's 2 workers steps, 10 task
columns of ML10's training families (its share of a 20-task meta-batch), for ``--batches`` meta-batches of
one step per task (the resets and env builds are what matters here, not the steps), and prints the process's
peak RSS and the MuJoCo models it built. A paper run has 300 meta-batches, but after about 30 every column has
met every family. ``--against DIR`` runs the same in another checkout (e.g. a ``git worktree`` of an older
commit) and prints the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

CHILD = """
import json, resource, sys
import torch as th
import ml10_gym
from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation

def main():
    th.set_num_threads(1)
    batches = int(sys.argv[1])
    # one worker's share of the paper's 20-task meta-batch: 10 tasks, stepped in this process
    model = MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0, n_workers=1, meta_batch_size=10)
    theta = adaptation.actor_parameters(model.policy, adaptation.actor_parameter_names(model.policy))
    met = [set() for _ in range(10)]
    for batch in range(batches):
        tasks = model.sample_tasks()
        for j, task in enumerate(tasks):
            met[j].add(task.family)
        model.sampler.collect(tasks, adaptation.batch_parameters(theta, len(tasks)), 1, lambda *_: True, batch)
    pool = getattr(getattr(ml10_gym, "pool", None), "SHARED", None)
    print(json.dumps({
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "models": pool.built if pool is not None else sum(len(m) for m in met),
    }))
    model.sampler.close()

main()
"""


def measure(checkout: Path, batches: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(batches)], cwd=checkout, env=env, capture_output=True, text=True, check=True
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batches", type=int, default=30, help="meta-batches stepped (default 30)")
    parser.add_argument("--against", type=Path, help="another checkout to measure in the same run")
    args = parser.parse_args()
    here = measure(Path(__file__).resolve().parents[1], args.batches)
    print(f"this checkout: peak RSS {here['peak_rss_mb']:,.0f} MB, {here['models']} MuJoCo models")
    if args.against is not None:
        other = measure(args.against.resolve(), args.batches)
        print(f"{args.against}: peak RSS {other['peak_rss_mb']:,.0f} MB, {other['models']} MuJoCo models")
        print(f"ratio (other / this): RSS {other['peak_rss_mb'] / here['peak_rss_mb']:.2f}x")


if __name__ == "__main__":
    main()
