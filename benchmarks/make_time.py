"""Time to a first observation of one ML10 family: ml10_gym against the stock Metaworld ways, side by side.

    python benchmarks/make_time.py [--family door-close] [--repeats 3]

Each measurement runs in a fresh process, after the imports (which are timed apart), and the median of
``--repeats`` runs is printed with its ratio to ml10_gym's time:

- ml10_gym: ``gym.make("ML10-<family>-v0")`` + ``reset()``
- metaworld.ML10: ``metaworld.ML10(seed=0)``, then one env of the family + ``set_task`` + ``reset()``
  (how Metaworld gives ML10's goal variations)
- bare env: one Metaworld env + ``set_task`` + ``reset()`` with a task already in hand (the floor)
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

SETUP = "import time, gymnasium as gym, metaworld, ml10_gym\nfrom metaworld.env_dict import ALL_V3_ENVIRONMENTS\n"
CASES = {
    "ml10_gym": "env = gym.make('ML10-{family}-v0')\nenv.reset(seed=0)\n",
    "metaworld.ML10": (
        "bench = metaworld.ML10(seed=0)\n"
        "tasks = [t for t in bench.train_tasks + bench.test_tasks if t.env_name == '{family}-v3']\n"
        "env = ALL_V3_ENVIRONMENTS['{family}-v3']()\nenv.set_task(tasks[0])\nenv.reset()\n"
    ),
    "bare env": (
        "task = ml10_gym.get_task('{family}', 0).to_metaworld()\n"
        "start = time.perf_counter()\n"
        "env = ALL_V3_ENVIRONMENTS['{family}-v3']()\nenv.set_task(task)\nenv.reset()\n"
    ),
}


def measure(case: str, family: str) -> tuple[float, float]:
    """(import seconds, seconds to the first observation) in a fresh interpreter."""
    body = CASES[case].format(family=family)
    if "start = " not in body:
        body = "start = time.perf_counter()\n" + body
    code = (
        "import time\nt0 = time.perf_counter()\n"
        + SETUP
        + "t1 = time.perf_counter()\n"
        + body
        + "import json\nprint(json.dumps([t1 - t0, time.perf_counter() - start]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imported, first_obs = json.loads(out.stdout.strip().splitlines()[-1])
    return imported, first_obs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--family", default="door-close", help="ML10 family to make (default door-close)")
    parser.add_argument("--repeats", type=int, default=3, help="fresh processes per case; the median is shown")
    args = parser.parse_args()
    results = {}
    for case in CASES:  # interleaved repeats would be fairer still, but one case runs ~10 s
        runs = [measure(case, args.family) for _ in range(args.repeats)]
        results[case] = (statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs))
    ours = results["ml10_gym"][1]
    print(f"{'case':<16}{'imports s':>10}{'first obs s':>13}{'x ml10_gym':>12}")
    for case, (imported, first_obs) in results.items():
        print(f"{case:<16}{imported:>10.3f}{first_obs:>13.3f}{first_obs / ours:>12.2f}")


if __name__ == "__main__":
    main()
