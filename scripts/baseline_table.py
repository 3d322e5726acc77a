"""The baseline comparison table of issue 13 from run directories (finished or still running).

    python scripts/baseline_table.py ~/ml10-runs/baselines/{value,linear,fitted_value}-seed{0,1}

Per run and per baseline (the mean over its runs): post-adaptation return and success over the last
``--last`` iterations, post- minus pre-adaptation return over the same iterations, and held-out success
after one step at the run's last held-out evaluation. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from sb3_maml.reporting.report import RunLogs


def run_row(directory: Path, last: int) -> dict[str, float | int | str]:
    """The table's numbers for one run directory."""
    logs = RunLogs.read(directory)
    tail = logs.progress[-last:]

    def mean(key: str) -> float:
        return float(np.mean([float(row[key]) for row in tail])) if tail else float("nan")

    evaluation = logs.history[-1] if logs.history else None
    held_out = float(np.mean(np.asarray(evaluation["result"]["success"])[:, 1])) if evaluation else float("nan")
    return {
        "baseline": logs.config["config"]["baseline"],
        "seed": logs.config["seed"],
        "iterations": len(logs.progress),
        "post_return": mean("meta/post_adapt_return"),
        "post_success": 100 * mean("meta/post_adapt_success"),
        "gain_return": mean("meta/post_adapt_return") - mean("meta/pre_adapt_return"),
        "held_out_success": 100 * held_out,
        "held_out_at": evaluation["iteration"] if evaluation else -1,
    }


COLUMNS = ("post_return", "post_success", "gain_return", "held_out_success")


def table(rows: list[dict[str, float | int | str]], last: int) -> str:
    header = (
        f"| baseline | seed | iterations | post-adaptation return (last {last}) | post-adaptation success % "
        f"(last {last}) | post - pre return (last {last}) | held-out success % after 1 step (at iteration) |"
    )
    lines = [header, "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(
            f"| {r['baseline']} | {r['seed']} | {r['iterations']} | {r['post_return']:.1f} | {r['post_success']:.1f} "
            f"| {r['gain_return']:+.1f} | {r['held_out_success']:.1f} ({r['held_out_at']}) |"
        )
    by_baseline: dict[str, list[dict[str, float | int | str]]] = defaultdict(list)
    for r in rows:
        by_baseline[str(r["baseline"])].append(r)
    for name, group in by_baseline.items():
        means = {c: float(np.mean([float(r[c]) for r in group])) for c in COLUMNS}
        lines.append(
            f"| **{name}** (mean of {len(group)}) | | | {means['post_return']:.1f} | {means['post_success']:.1f} "
            f"| {means['gain_return']:+.1f} | {means['held_out_success']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+", help="run directories written by ml10-maml train")
    parser.add_argument("--last", type=int, default=10, help="iterations averaged at the end of each run (default 10)")
    args = parser.parse_args()
    print(table([run_row(d, args.last) for d in args.runs], args.last))


if __name__ == "__main__":
    main()
