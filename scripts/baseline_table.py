"""The comparison table of runs that differ in their configuration (issue 13's baselines, issue 21's levers), from
run directories (finished or still running).

    python scripts/baseline_table.py runs/baselines/{value,linear,fitted_value}-seed{0,1}
    python scripts/baseline_table.py --upto 50 runs/study/seed-0 runs/compare/linear-seed0

Per run and per arm (the configuration's fields that differ from the paper's, e.g. ``baseline=linear
learn_inner_lr=True``; the mean over its runs): post-adaptation return and success over the last
``--last`` iterations, post- minus pre-adaptation return and success over the same iterations, and held-out success
before and after one step at the run's last ``--evals`` held-out evaluations (their mean). ``--upto N``
reads a longer run as if it had stopped after N iterations (its rows and evaluations up to N), so that a
300-iteration run of the paper's configuration serves as the ``value`` arm of a comparison at N iterations
with the same seed. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from sb3_maml.app.config import CONFIGS
from sb3_maml.app.reporting.run_logs import RunLogs

NOT_AN_ARM = {"iterations", "preset", "video_families", "eval_freq", "eval_tasks", "eval_episodes", "checkpoint_freq"}
"""Configuration fields that do not make runs different arms (budget, bookkeeping, evaluation schedule)."""


def arm(config: dict[str, object]) -> str:
    """The fields of a recorded configuration that differ from the paper's, as ``name=value`` words.

    >>> arm({"baseline": "linear", "iterations": 40, "inner_lr": 0.1})
    'baseline=linear'
    >>> arm({})
    'paper'
    """
    paper = CONFIGS["paper"]
    changed = [
        f"{name}={value}"
        for name, value in sorted(config.items())
        if name not in NOT_AN_ARM and hasattr(paper, name) and getattr(paper, name) != value
    ]
    return " ".join(changed) or "paper"


def run_row(directory: Path, last: int, upto: int | None = None, evals: int = 1) -> dict[str, float | int | str]:
    """The table's numbers for one run directory, read as if it had stopped after ``upto`` iterations."""
    logs = RunLogs.read(directory)
    progress = [row for row in logs.progress if upto is None or float(row["time/iterations"]) <= upto]
    history = [entry for entry in logs.history if upto is None or entry["iteration"] <= upto]
    if upto is not None and len(progress) < upto:
        raise SystemExit(f"{directory} has {len(progress)} iterations, fewer than --upto {upto}")
    tail = progress[-last:]

    def mean(key: str) -> float:
        return float(np.mean([float(row[key]) for row in tail])) if tail else float("nan")

    evaluations = history[-evals:]
    success = (
        np.concatenate([np.asarray(e["result"]["success"])[:, [0, -1]] for e in evaluations])
        if evaluations
        else np.full((1, 2), np.nan)
    )
    return {
        "arm": arm(logs.config["config"]),
        "seed": logs.config["seed"],
        "iterations": len(progress),
        "post_return": mean("meta/post_adapt_return"),
        "post_success": 100 * mean("meta/post_adapt_success"),
        "gain_return": mean("meta/post_adapt_return") - mean("meta/pre_adapt_return"),
        "gain_success": 100 * (mean("meta/post_adapt_success") - mean("meta/pre_adapt_success")),
        "held_out_before": 100 * float(np.mean(success[:, 0])),
        "held_out_success": 100 * float(np.mean(success[:, 1])),
        "held_out_at": ", ".join(str(e["iteration"]) for e in evaluations) or "-",
    }


COLUMNS = ("post_return", "post_success", "gain_return", "gain_success", "held_out_before", "held_out_success")


def table(rows: list[dict[str, float | int | str]], last: int) -> str:
    header = (
        f"| arm | seed | iterations | post-adaptation return (last {last}) | post-adaptation success % "
        f"(last {last}) | post - pre return (last {last}) | post - pre success, points (last {last}) "
        "| held-out success % before -> after the trained inner steps (1 for the multi-task control; at iterations) |"
    )
    lines = [header, "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(
            f"| {r['arm']} | {r['seed']} | {r['iterations']} | {r['post_return']:.1f} | {r['post_success']:.1f} "
            f"| {r['gain_return']:+.1f} | {r['gain_success']:+.1f} | {r['held_out_before']:.1f} -> "
            f"{r['held_out_success']:.1f} "
            f"({r['held_out_at']}) |"
        )
    by_arm: dict[str, list[dict[str, float | int | str]]] = defaultdict(list)
    for r in rows:
        by_arm[str(r["arm"])].append(r)
    for name, group in by_arm.items():
        means = {c: float(np.mean([float(r[c]) for r in group])) for c in COLUMNS}
        lines.append(
            f"| **{name}** (mean of {len(group)}) | | | {means['post_return']:.1f} | {means['post_success']:.1f} "
            f"| {means['gain_return']:+.1f} | {means['gain_success']:+.1f} | {means['held_out_before']:.1f} -> "
            f"{means['held_out_success']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+", help="run directories written by ml10-maml train")
    parser.add_argument("--last", type=int, default=10, help="iterations averaged at the end of each run (default 10)")
    parser.add_argument(
        "--upto", type=int, default=None, help="read each run as if it had stopped after this many iterations"
    )
    parser.add_argument(
        "--evals", type=int, default=1, help="held-out evaluations averaged at the end of each run (default 1)"
    )
    args = parser.parse_args()
    print(table([run_row(d, args.last, args.upto, args.evals) for d in args.runs], args.last))


if __name__ == "__main__":
    main()
