"""Time from ``MAMLTRPO(...)`` to the first env steps of the first collection, and from the last steps to the
end of the process: this checkout beside another.

    python -m benchmarks.first_step [--workers 1 2] [--against DIR]

Each measurement runs in a fresh interpreter (imports done first, not counted): ``MAMLTRPO("MlpPolicy",
"ML10-train-v0")`` at the paper's configuration, then two collections of one phase (20 tasks x 150 steps). The
start-up is the construction plus the first collection minus the second (which has its workers and envs up):
what a user waits before the first steps are taken. The stop is ``model.sampler.close()``; the exit is the time
from the end of the script to the end of its process, as this process sees it. ``--against DIR`` runs the same in
another checkout (e.g. a worktree of an older commit) in the same run, and prints the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

CHILD = """
import json, sys, time
import torch as th
from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation

def main():
    th.set_num_threads(1)
    start = time.perf_counter()
    model = MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0, n_workers=int(sys.argv[1]))
    built = time.perf_counter()
    tasks = model.sample_tasks()
    theta = adaptation.actor_parameters(model.policy, adaptation.actor_parameter_names(model.policy))
    params = adaptation.batch_parameters(theta, len(tasks))
    times = []
    for _ in range(2):
        t = time.perf_counter()
        model.sampler.collect(tasks, params, 150, lambda *_: True, 0)
        times.append(time.perf_counter() - t)
    t = time.perf_counter()
    model.sampler.close()
    stop = time.perf_counter() - t
    result = {"construct": built - start, "first": times[0], "steady": times[1], "stop": stop}
    print(json.dumps({**result, "end": time.time()}), flush=True)

if __name__ == "__main__":
    main()
"""


def measure(checkout: Path, workers: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(workers)], cwd=checkout, env=env, capture_output=True, text=True, check=True
    )
    ended = time.time()
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["startup"] = result["construct"] + result["first"] - result["steady"]
    result["exit"] = ended - result.pop("end")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="sampler workers to measure")
    parser.add_argument("--against", type=Path, help="another checkout to measure in the same run")
    args = parser.parse_args()
    here = Path(__file__).resolve().parents[1]
    header = ("checkout", "workers", "construct s", "1st phase s", "2nd phase s", "start-up s", "stop s", "exit s")
    print(f"{header[0]:<28} {header[1]:>7} " + " ".join(f"{h:>11}" for h in header[2:]))
    for workers in args.workers:
        rows = {"this checkout": measure(here, workers)}
        if args.against is not None:
            rows[str(args.against)] = measure(args.against, workers)
        for name, r in rows.items():
            columns = ("construct", "first", "steady", "startup", "stop", "exit")
            print(f"{name:<28} {workers:>7} " + " ".join(f"{r[c]:>11.2f}" for c in columns))
        if args.against is not None:
            for what, key in (("start-up", "startup"), ("stop", "stop"), ("exit", "exit")):
                if rows["this checkout"][key] < 0.01:  # the in-process sampler has no workers to stop
                    continue
                ratio = rows[str(args.against)][key] / rows["this checkout"][key]
                print(f"{'':<28} {workers:>7} {what} {ratio:.1f}x shorter than {args.against}")


if __name__ == "__main__":
    main()
