"""What the portable numerics mode costs: training with and without it, side by side.

    python -m benchmarks.portable_numerics [--repeats 3] [--case second-order ML10 paper]

Runs each case named by ``--case`` in a fresh interpreter on one core and one torch thread, in turn with this
machine's own kernels and under :data:`sb3_maml.common.global_state.PORTABLE_NUMERICS`, ``--repeats`` times each way,
and prints the median seconds of ``learn`` each way and their ratio. ``second-order`` and ``ML10`` are cases of
``tests/sb3_maml/maml_trpo/test_pinned_results.py`` (3 PointNav iterations of 4 tasks x 2 episodes x 10 steps; 2 ML10
iterations of 2 tasks x 1 episode x 40 steps), printed with the final parameters' digests (the portable ones are
the pinned ones on every x86-64 CPU; the others are this CPU's). ``paper`` is one meta-iteration of the paper's
configuration (20 tasks x 10 episodes x 150 steps, two phases, the outer step) with one sampler worker.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Callable

from benchmarks._timing import interleaved
from tests.sb3_maml.maml_trpo.test_pinned_results import ROOT, child_environment, run_case

PAPER_ITERATION = """
import json, os, time
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
import torch as th
from sb3_maml import MAMLTRPO
th.set_num_threads(1)
model = MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0, n_workers=1)
start = time.perf_counter()
model.learn(model.steps_per_iteration)
print(json.dumps({"seconds": time.perf_counter() - start}))
"""


def paper_iteration(portable: bool) -> float:
    done = subprocess.run(
        [sys.executable, "-c", PAPER_ITERATION],
        cwd=ROOT,
        env=child_environment(portable),
        capture_output=True,
        text=True,
        timeout=3600,
        check=True,
    )
    return float(json.loads(done.stdout.splitlines()[-1])["seconds"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="runs each way (default 3)")
    choices = ["second-order", "ML10", "paper"]
    parser.add_argument("--case", nargs="+", choices=choices, default=["second-order"], help="what to train")
    args = parser.parse_args()
    pinned = {"second-order": "PointNav", "ML10": "ML10"}
    for name in args.case:
        digests: dict[bool, set[str]] = {False: set(), True: set()}

        def measure(portable: bool, name: str = name, digests: dict[bool, set[str]] = digests) -> float:
            if name == "paper":
                return paper_iteration(portable)
            result = run_case(pinned[name], {}, portable=portable)
            digests[portable].add(result["digest"])
            return float(result["seconds"])

        ways: dict[str, Callable[[], float]] = {"own": lambda: measure(False), "portable": lambda: measure(True)}
        seconds = interleaved(ways, args.repeats)
        line = (
            f"{name}: learn {seconds['own']:.2f} s with this CPU's kernels, {seconds['portable']:.2f} s portable: "
            f"{seconds['portable'] / seconds['own']:.2f}x (median of {args.repeats})"
        )
        if digests[False]:
            line += f"; digests: own {', '.join(sorted(digests[False]))}, portable {', '.join(sorted(digests[True]))}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
