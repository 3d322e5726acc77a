"""Studies side by side (``ml10-maml compare``): ``comparison.json``, ``comparison.md`` and ``comparison.png``.

For training and held-out tasks, each study's success over seeds before and after 1..K inner steps, the gain of
the steps, and each study's difference from a reference study (the multi-task control, say), all read from the
studies' ``study.json``. Every interval is over seeds, as on a study's own page:

- a study's success after k steps: the t-interval on its seeds' means (:func:`~.statistics.t_interval`);
- the gain of k steps: the t-interval on the seeds' own gains, paired within the study (:func:`~.statistics.gains`);
- a study minus the reference: the Welch interval (:func:`~.statistics.welch_interval`), since the two studies'
  models were trained independently, and studies of different seed counts (3 tuned seeds, 2 control ones) cannot
  be paired seed by seed. Seed k of both is scored on the same tasks, which the Welch interval does not use. It is
  not the cautious choice in general: with 2-3 seeds it has more degrees of freedom than a paired interval, so it
  is the narrower one unless the seeds' scores are clearly positively correlated across the two studies.

What some studies lack is left out for all of them, and said so in ``comparison.json`` (``left_out``) and
``comparison.md``: a split not every study has, and steps beyond the fewest a study evaluated.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_maml.app.reporting import figures
from sb3_maml.app.reporting.statistics import CONFIDENCE, Estimate, estimates, gains, t_interval, welch_interval
from sb3_maml.app.reporting.study_markdown import SPLITS, cell

FILES = ("comparison.json", "comparison.md", "comparison.png")
"""What :func:`write_comparison` writes."""


@dataclass(frozen=True)
class StudyScores:
    """One study's scores as a comparison needs them: each seed's mean success (%) over a split's families after
    0..K inner steps, ``per_seed[split]`` shaped (seeds, K + 1)."""

    name: str
    directory: Path
    preset: str | None
    iterations: int | None
    per_seed: dict[str, np.ndarray]

    @property
    def n_seeds(self) -> int:
        return min(len(v) for v in self.per_seed.values())


def load_study(directory: Path, name: str | None = None) -> StudyScores:
    """The scores of the study whose aggregate is ``directory/study.json``, named ``name`` (default: its preset).

    :raises FileNotFoundError: if there is no ``study.json`` there.
    :raises ValueError: if it holds no per-seed success of the MAML models, or one that is not a (seeds, steps)
        table with at least one seed and one step.
    """
    path = Path(directory) / "study.json"
    if not path.is_file():
        raise FileNotFoundError(
            f"no study.json in {directory}: aggregate the study first (ml10-maml study --aggregate)"
        )
    study = json.loads(path.read_text())
    per_seed = {
        split: np.asarray(summary["maml"]["success_percent"]["per_seed"], dtype=np.float64)
        for split, summary in (study.get("splits") or {}).items()
        if summary and summary.get("maml") and "per_seed" in (summary["maml"].get("success_percent") or {})
    }
    if not per_seed:
        raise ValueError(f"{path} holds no per-seed success of the MAML models: aggregate it again with this version")
    for split, scores in per_seed.items():
        if scores.ndim != 2 or 0 in scores.shape:
            raise ValueError(
                f"{path}: the {split} split's per-seed success has shape {scores.shape}; a study's is (seeds, steps) "
                "with at least one seed and one step (k=0)"
            )
    config = study.get("config", {})
    preset = config.get("preset")
    return StudyScores(
        name or preset or Path(directory).name, Path(directory), preset, config.get("iterations"), per_seed
    )


def _dicts(values: list[Estimate]) -> list[dict[str, float | None]]:
    return [e.to_dict() for e in values]


def compare(studies: Sequence[StudyScores], reference: str | None = None) -> dict[str, Any]:
    """Each study's success and gains per split, and its difference from the study named ``reference``.

    Steps beyond the fewest any study evaluated are left out, so that every column holds every study.

    :raises ValueError: for fewer than 2 studies, two of one name, or a ``reference`` that is none of them.
    """
    names = [s.name for s in studies]
    if len(studies) < 2:
        raise ValueError(f"a comparison needs at least 2 studies, got {len(studies)}")
    if len(set(names)) < len(names):
        raise ValueError(f"two studies have one name ({', '.join(names)}): give each its own with --names")
    if reference is not None and reference not in names:
        raise ValueError(f"reference {reference!r} is none of the studies: {', '.join(names)}")
    splits = [split for split in SPLITS if all(split in s.per_seed for s in studies)]
    if not splits:
        raise ValueError("the studies share no split (training or held-out tasks)")
    left_out = [
        f"{SPLITS[split]}: only in {', '.join(s.name for s in studies if split in s.per_seed)}"
        for split in SPLITS
        if split not in splits and any(split in s.per_seed for s in studies)
    ]
    by_name = {s.name: s for s in studies}
    out: dict[str, Any] = {
        "studies": [
            {
                "name": s.name,
                "directory": str(s.directory),
                "preset": s.preset,
                "seeds": s.n_seeds,
                "iterations": s.iterations,
            }
            for s in studies
        ],
        "reference": reference,
        "intervals": {
            "success": f"{100 * CONFIDENCE:.0f}% t-interval over each study's seeds' means",
            "gain": f"{100 * CONFIDENCE:.0f}% t-interval over each study's seeds' own gains (paired per seed)",
            "difference": f"{100 * CONFIDENCE:.0f}% Welch interval: the two studies' seeds as independent samples",
        },
        "splits": {},
        "left_out": left_out,
    }
    for split in splits:
        n_steps = min(s.per_seed[split].shape[1] for s in studies)
        longer = [s.name for s in studies if s.per_seed[split].shape[1] > n_steps]
        if longer:
            left_out.append(
                f"{SPLITS[split]}: k > {n_steps - 1} of {', '.join(longer)} (not every study was evaluated after them)"
            )
        rows: dict[str, Any] = {}
        for s in studies:
            scores = s.per_seed[split][:, :n_steps]
            rows[s.name] = {
                "success": _dicts(estimates(*t_interval(scores))),
                "gain": _dicts(estimates(*t_interval(gains(scores)))),
                "per_seed": scores.tolist(),
                "difference": None
                if reference is None or s.name == reference
                else _dicts(estimates(*welch_interval(scores, by_name[reference].per_seed[split][:, :n_steps]))),
            }
        out["splits"][split] = {"steps": list(range(n_steps)), "studies": rows}
    return out


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"] + [
        "| " + " | ".join(row) + " |" for row in rows
    ]


def comparison_markdown(comparison: dict[str, Any]) -> str:
    """``comparison.md``: per split, success after 0..K steps, the gains, and the differences from the reference."""
    studies, reference = comparison["studies"], comparison["reference"]
    lines = ["# Studies side by side", ""]
    lines += _table(
        ["study", "preset", "seeds", "iterations", "directory"],
        [[s["name"], str(s["preset"]), str(s["seeds"]), str(s["iterations"]), f"`{s['directory']}`"] for s in studies],
    )
    intervals = comparison["intervals"]
    lines += ["", f"Brackets: success, {intervals['success']}; gains, {intervals['gain']}"]
    lines[-1] += f"; differences from {reference}, {intervals['difference']}." if reference else "."
    if comparison["left_out"]:
        lines += ["", "Left out, as not every study has it: " + "; ".join(comparison["left_out"]) + "."]
    for split, table in comparison["splits"].items():
        steps, rows = table["steps"], table["studies"]
        lines += ["", f"## {SPLITS[split].capitalize()}", "", "Success (%) after k inner steps:", ""]
        lines += _table(
            ["study", *(f"k={k}" for k in steps)], [[n, *(cell(e) for e in r["success"])] for n, r in rows.items()]
        )
        lines += ["", "Gain over k=0 (points):", ""]
        lines += _table(
            ["study", *(f"k={k}" for k in steps[1:])],
            [[n, *(cell(e, signed=True) for e in r["gain"][1:])] for n, r in rows.items()],
        )
        if reference:
            lines += ["", f"Difference from {reference} (points):", ""]
            lines += _table(
                ["study", *(f"k={k}" for k in steps)],
                [
                    [n, *(cell(e, signed=True) for e in r["difference"])]
                    for n, r in rows.items()
                    if r["difference"] is not None
                ],
            )
    return "\n".join(lines) + "\n"


def comparison_figure(comparison: dict[str, Any], path: Path) -> Path:
    """``comparison.png``: per split, each study's success against the inner steps, its seeds as dots and the mean
    with its t-interval as a line and a band."""
    plt = figures.pyplot()
    splits = comparison["splits"]
    fig, axes = plt.subplots(1, len(splits), figsize=(5.2 * len(splits), 3.8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (split, table) in zip(axes[0], splits.items(), strict=True):
        steps = np.asarray(table["steps"], dtype=float)
        for i, (name, row) in enumerate(table["studies"].items()):
            colour, offset = colours[i % len(colours)], (i - (len(table["studies"]) - 1) / 2) * 0.06
            mean = np.array([e["value"] for e in row["success"]])
            ax.plot(steps, mean, "o-", color=colour, label=f"{name} ({len(row['per_seed'])} seeds)")
            if row["success"][0]["low"] is not None:
                low = np.array([e["low"] for e in row["success"]])
                high = np.array([e["high"] for e in row["success"]])
                ax.fill_between(steps, low, high, color=colour, alpha=0.15, linewidth=0)
            for seed_scores in row["per_seed"]:
                ax.plot(steps + offset, seed_scores, ".", color=colour, alpha=0.5, markersize=5)
        ax.set_ylim(0, min(100.0, ax.get_ylim()[1]))  # success is a share: bands of few seeds reach past it
        ax.set_xticks(steps)
        ax.set_xlabel("inner steps k")
        ax.set_ylabel("success (%)")
        ax.set_title(SPLITS[split])
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Success after k steps: means with {100 * CONFIDENCE:.0f}% t-intervals over seeds, seeds as dots")
    return figures.save(fig, path)


def write_comparison(studies: Sequence[StudyScores], out: Path, reference: str | None = None) -> dict[str, Any]:
    """Compare ``studies`` (:func:`compare`) and write :data:`FILES` into ``out``.

    :raises ImportError: before anything is written, if matplotlib (the plot extra, for the figure) is missing.
    """
    figures.pyplot()
    comparison = compare(studies, reference)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.json").write_text(json.dumps(comparison, indent=1) + "\n")
    (out / "comparison.md").write_text(comparison_markdown(comparison))
    comparison_figure(comparison, out / "comparison.png")
    return comparison
