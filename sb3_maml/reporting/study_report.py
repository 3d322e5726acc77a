"""The aggregate of a study over seeds: ``study.json``, ``study.md`` and two figures.

A study directory holds one run directory per seed, ``seed-<k>/`` (written by ``ml10-maml study``); any run
directories written by ``ml10-maml reproduce`` can be aggregated too. A run counts once it has its
``final_evaluation.json`` (training and the final evaluation are over); others are listed as skipped.

Every success number is a family's mean success over that family's evaluation tasks, per seed; the
IQM and mean are over seeds x families and each family's mean is over seeds, all with 95%
stratified-bootstrap intervals (:mod:`sb3_maml.reporting.statistics`). The adaptation gain after k steps
is the same seed's success after k steps minus before any step (k = 0), formed per seed and family before
the bootstrap.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_maml.checkpoints import write_json_atomic
from sb3_maml.reporting import figures
from sb3_maml.reporting.report import TRAIN_SMOOTHING, RunLogs, paper_results
from sb3_maml.reporting.statistics import (
    CONFIDENCE,
    DEFAULT_REPS,
    DEFAULT_SEED,
    gains,
    mean_curve,
    summarise_steps,
)

logger = logging.getLogger(__name__)

STUDY_FIGURES = ("study_learning_curves.png", "study_family_success.png")
SEED_DIRECTORY = re.compile(r"seed-(\d+)")
SPLITS = {"train": "training tasks", "test": "held-out tasks"}
WHO = {"maml": "MAML-TRPO", "baseline": "untrained baseline"}


def seed_directory(study: Path, seed: int) -> Path:
    """Where a study keeps the run of ``seed``."""
    return study / f"seed-{seed}"


def is_finished(run: Path) -> bool:
    """A run is finished once its final evaluation is written (training and evaluation are over)."""
    return (run / "final_evaluation.json").is_file()


def find_runs(directories: Sequence[Path]) -> tuple[list[RunLogs], list[dict[str, str]]]:
    """The finished runs in ``directories`` (each a run directory or a study directory of ``seed-<k>/`` runs)
    and the unfinished ones skipped.

    :raises FileNotFoundError: if a directory is neither, or no run is finished.
    :raises ValueError: if the runs differ in configuration or repeat a seed.
    """
    runs, skipped = [], []
    for directory in map(Path, directories):
        if not directory.is_dir():
            raise FileNotFoundError(f"no directory at {directory}")
        seeds = sorted(
            (int(m.group(1)), path)
            for path in directory.iterdir()
            if path.is_dir() and (m := SEED_DIRECTORY.fullmatch(path.name))
        )
        for run in [path for _, path in seeds] or [directory]:
            if is_finished(run):
                runs.append(RunLogs.read(run))
            elif (run / "config.json").is_file():
                skipped.append({"directory": str(run), "reason": "unfinished (no final_evaluation.json yet)"})
            else:
                raise FileNotFoundError(
                    f"{run} is neither a run directory (config.json, final_evaluation.json) nor a study directory "
                    "(seed-<k>/ run directories)"
                )
    if not runs:
        raise FileNotFoundError(
            f"no finished run (one with final_evaluation.json) in {', '.join(map(str, directories))}"
            + (f"; unfinished: {', '.join(s['directory'] for s in skipped)}" if skipped else "")
        )
    check_one_configuration(runs)
    return runs, skipped


def run_seed(run: RunLogs) -> int | None:
    seed = run.config.get("seed", run.final.get("seed"))
    return None if seed is None else int(seed)


def check_one_configuration(runs: Sequence[RunLogs]) -> None:
    """Refuse to aggregate runs of different configurations or of the same seed, naming the difference.

    Each configuration is read as a resume reads it (:meth:`~sb3_maml.experiment.ExperimentConfig.from_record`),
    so a run started before a field existed has that field's default.
    """
    from sb3_maml.experiment import ExperimentConfig  # torch and SB3: only for aggregating

    configs = [dataclasses.asdict(ExperimentConfig.from_record(run.config.get("config", {}))) for run in runs]
    for key in sorted({k for config in configs for k in config}):
        values = [config.get(key) for config in configs]
        if any(v != values[0] for v in values):
            where = ", ".join(f"{v!r} in {run.directory}" for v, run in zip(values, runs, strict=True))
            raise ValueError(f"the runs differ in {key} ({where}); aggregate runs of one configuration only")
    seeds = [run_seed(run) for run in runs]
    repeated = sorted({s for s in seeds if s is not None and seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"seed(s) {repeated} appear in more than one run directory; give each run once")


def score_matrices(runs: Sequence[RunLogs], split: str, who: str) -> dict[str, Any] | None:
    """Success (percent) and return of each run on each family after 0..K steps, (runs, families, K + 1);
    ``None`` if a run has no such result."""
    results = [run.result(split, who) for run in runs]
    if any(result is None for result in results):
        return None
    by_family = [result.by_family() for result in results if result is not None]
    families = sorted(by_family[0])
    for run, table in zip(runs, by_family, strict=True):
        if sorted(table) != families:
            raise ValueError(
                f"{run.directory} evaluated the families {sorted(table)} on {split}, another run {families}"
            )
    steps = min(len(table[f]["success"]) for table in by_family for f in families)
    success = np.array([[table[f]["success"][:steps] for f in families] for table in by_family])
    returns = np.array([[table[f]["returns"][:steps] for f in families] for table in by_family])
    tasks = min(int(table[f]["n_tasks"][0]) for table in by_family for f in families)
    return {"families": families, "success": 100 * success, "returns": returns, "tasks_per_family": tasks}


def _as_dicts(summary: dict[str, Any]) -> dict[str, Any]:
    return {
        "iqm": [e.to_dict() for e in summary["iqm"]],
        "mean": [e.to_dict() for e in summary["mean"]],
        "families": [[e.to_dict() for e in row] for row in summary["families"]],
    }


def summarise(runs: Sequence[RunLogs], reps: int, seed: int) -> dict[str, Any]:
    """For each split and each of MAML and the baseline: success, return and their gains after 0..K steps."""
    out: dict[str, Any] = {}
    for split in SPLITS:
        for who in WHO:
            matrices = score_matrices(runs, split, who)
            if matrices is None:
                continue
            success, returns = matrices["success"], matrices["returns"]
            out.setdefault(split, {})[who] = {
                "families": matrices["families"],
                "tasks_per_family": matrices["tasks_per_family"],
                "steps": list(range(success.shape[2])),
                "success_percent": _as_dicts(summarise_steps(success, reps, seed)),
                "success_gain_points": _as_dicts(summarise_steps(gains(success), reps, seed)),
                "return": _as_dicts(summarise_steps(returns, reps, seed)),
                "return_gain": _as_dicts(summarise_steps(gains(returns), reps, seed)),
            }
    return out


def trailing_mean(values: np.ndarray, window: int) -> np.ndarray:
    """The mean of each point and the ``window - 1`` before it (fewer at the start)."""
    sums = np.cumsum(np.insert(np.asarray(values, dtype=np.float64), 0, 0.0))
    ends = np.arange(1, len(values) + 1)
    starts = np.maximum(ends - window, 0)
    return (sums[ends] - sums[starts]) / (ends - starts)


def _progress_column(run: RunLogs, key: str, length: int) -> np.ndarray:
    return np.array([float(row[key]) for row in run.progress[:length]])


def learning_curves(runs: Sequence[RunLogs], reps: int, seed: int) -> dict[str, Any]:
    """Success before and after adaptation over meta-training, mean over seeds with intervals.

    Held-out: the evaluations during training, at the iterations every run evaluated. Training: the
    sampled tasks of each iteration (``progress.csv``), a trailing mean over ``TRAIN_SMOOTHING``
    iterations per seed, up to the shortest run.
    """
    curves: dict[str, Any] = {}
    common = set.intersection(*({h["iteration"] for h in run.history} for run in runs))
    if common:
        iterations = sorted(common)
        pre, post = [], []
        for run in runs:
            at = {h["iteration"]: np.asarray(h["result"]["success"]) for h in run.history}
            pre.append([100 * at[i][:, 0].mean() for i in iterations])
            post.append([100 * at[i][:, -1].mean() for i in iterations])
        curves["test"] = {"iterations": iterations, "smoothing": 1}
        for name, values in (("pre", pre), ("post", post)):
            curves["test"][name] = [e.to_dict() for e in mean_curve(np.array(values), reps, seed)]
    length = min(len(run.progress) for run in runs)
    keys = ("meta/pre_adapt_success", "meta/post_adapt_success")
    if length and all(key in run.progress[0] for run in runs for key in keys):
        # Row r of progress.csv was collected after r - 1 outer steps.
        curves["train"] = {
            "iterations": [int(float(row["time/iterations"])) - 1 for row in runs[0].progress[:length]],
            "smoothing": TRAIN_SMOOTHING,
        }
        for name, key in zip(("pre", "post"), keys, strict=True):
            smoothed = [trailing_mean(100 * _progress_column(run, key, length), TRAIN_SMOOTHING) for run in runs]
            curves["train"][name] = [e.to_dict() for e in mean_curve(np.array(smoothed), reps, seed)]
    return curves


def _band(estimates: Sequence[dict[str, float | None]]) -> figures.Band:
    value = np.array([e["value"] for e in estimates], dtype=np.float64)
    if any(e["low"] is None for e in estimates):
        return figures.Band(value, None, None)
    low = np.array([e["low"] for e in estimates], dtype=np.float64)
    high = np.array([e["high"] for e in estimates], dtype=np.float64)
    return figures.Band(value, low, high)


def draw_figures(study: dict[str, Any], out: Path) -> list[str]:
    """The study's figures (:data:`STUDY_FIGURES`) from its summary; returns the names drawn."""
    made = []
    titles = {
        "test": "held-out tasks (evaluations during training)",
        "train": "training tasks (sampled each iteration)",
    }
    panels = {
        titles[split]: {
            "before adaptation": (np.array(c["iterations"]), _band(c["pre"])),
            f"after {study['inner_steps']} step(s)": (np.array(c["iterations"]), _band(c["post"])),
        }
        for split, c in study["curves"].items()
    }
    if panels:
        made.append(figures.study_learning_curves(panels, len(study["runs"]), out / STUDY_FIGURES[0]).name)
    bars = {}
    paper = study["paper"]
    for split, by_who in study["splits"].items():
        maml = by_who["maml"]
        k = min(study["inner_steps"], maml["steps"][-1])
        families = maml["families"]
        series = {
            "MAML-TRPO, before adaptation": _band([row[0] for row in maml["success_percent"]["families"]]),
            f"MAML-TRPO, after {k} step(s)": _band([row[k] for row in maml["success_percent"]["families"]]),
        }
        if "baseline" in by_who:
            rows = by_who["baseline"]["success_percent"]["families"]
            series[f"untrained baseline, after {k} step(s)"] = _band([row[k] for row in rows])
        reference = paper.get(f"{split}_families_percent", {})
        bars[SPLITS[split]] = (families, series, [reference.get(f, np.nan) for f in families])
    if bars:
        made.append(figures.study_family_success(bars, len(study["runs"]), out / STUDY_FIGURES[1]).name)
    return made


def aggregate(
    directories: Sequence[Path], out: Path, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
) -> dict[str, Any]:
    """Aggregate the finished runs in ``directories`` into ``out/study.json``, ``out/study.md`` and the figures.

    :param reps: bootstrap replications.
    :param seed: seed of the bootstrap (the intervals are reproducible for it).
    """
    runs, skipped = find_runs(directories)
    out.mkdir(parents=True, exist_ok=True)
    logger.info("aggregating %d finished run(s) (%d skipped) into %s", len(runs), len(skipped), out)
    config = runs[0].config.get("config", {})
    study: dict[str, Any] = {
        "runs": [
            {
                "directory": str(run.directory),
                "seed": run_seed(run),
                "iterations": int(float(run.progress[-1]["time/iterations"])) if run.progress else 0,
            }
            for run in runs
        ],
        "skipped": skipped,
        "config": config,
        "inner_steps": runs[0].inner_steps,
        "bootstrap": {
            "method": "stratified percentile bootstrap over seeds within each family (rliable 1.2)",
            "confidence": CONFIDENCE,
            "reps": reps,
            "seed": seed,
            "unit": "one seed's mean success (or return) on one family",
        },
        "splits": summarise(runs, reps, seed),
        "curves": learning_curves(runs, reps, seed),
        "paper": paper_results(),
    }
    study["figures"] = draw_figures(study, out)
    write_json_atomic(out / "study.json", study)
    (out / "study.md").write_text(study_markdown(study))
    return study


def _cell(estimate: dict[str, float | None], signed: bool = False) -> str:
    value = f"{estimate['value']:+.1f}" if signed else f"{estimate['value']:.1f}"
    if estimate["low"] is None or estimate["high"] is None:
        return value
    return f"{value} [{estimate['low']:.1f}, {estimate['high']:.1f}]"


def study_markdown(study: dict[str, Any]) -> str:
    """``study.md``: the aggregate over seeds, gains beside every success number, the paper's numbers beside."""
    paper = study["paper"]
    seeds = ", ".join(str(run["seed"]) for run in study["runs"])
    iterations = sorted({run["iterations"] for run in study["runs"]})
    boot = study["bootstrap"]
    lines = [
        f"# MAML-TRPO on Meta-World ML10: {len(study['runs'])} seed(s)",
        "",
        f"Seeds {seeds}; {', '.join(map(str, iterations))} meta-iterations each. "
        f"Brackets: {100 * boot['confidence']:.0f}% {boot['method']}, {boot['reps']} replications, bootstrap seed "
        f"{boot['seed']}; one unit is {boot['unit']}. IQM: the mean of the middle 50% of the seed x family scores. "
        "Gain: success after k steps minus before any step (k=0), per seed, in percentage points.",
        "",
    ]
    if len(study["runs"]) < 2:
        lines += ["One seed: no intervals.", ""]
    elif len(study["runs"]) < 5:
        lines += [f"With {len(study['runs'])} seeds an interval is a rough guide, not a guarantee.", ""]
    lines += [
        "## Success after k adaptation steps (%)",
        "",
        "| split | who | k | IQM | gain (IQM) | mean | gain (mean) | paper (k=1) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for split, by_who in study["splits"].items():
        for who, summary in by_who.items():
            s, g = summary["success_percent"], summary["success_gain_points"]
            for k in summary["steps"]:
                reference = paper["final_success_percent"][split] if who == "maml" and k == 1 else None
                lines.append(
                    f"| {split} | {WHO[who]} | {k} | {_cell(s['iqm'][k])} | {_cell(g['iqm'][k], True)} | "
                    f"{_cell(s['mean'][k])} | {_cell(g['mean'][k], True)} | {'-' if reference is None else reference} |"
                )
    for split, by_who in study["splits"].items():
        for who, summary in by_who.items():
            steps = summary["steps"]
            lines += [
                "",
                f"## {SPLITS[split].capitalize()}, {WHO[who]}: success per family (%), mean over seeds, and gain",
                "",
                f"{summary['tasks_per_family']} task(s) per family and seed.",
                "",
                "| family | k=0 | " + " | ".join(f"k={k} | gain k={k}" for k in steps[1:]) + " | paper (k=1) |",
                "| --- | --- | " + " | ".join("--- | ---" for _ in steps[1:]) + " | --- |",
            ]
            reference = paper.get(f"{split}_families_percent", {}) if who == "maml" else {}
            for f, family in enumerate(summary["families"]):
                s = summary["success_percent"]["families"][f]
                g = summary["success_gain_points"]["families"][f]
                cells = [f"{_cell(s[k])} | {_cell(g[k], True)}" for k in steps[1:]]
                value = reference.get(family)
                lines.append(
                    f"| {family} | {_cell(s[0])} | " + " | ".join(cells) + f" | {'-' if value is None else value} |"
                )
    lines += ["", "## Return after k adaptation steps (mean over seeds x families) and gain", ""]
    lines += ["| split | who | k | return | gain |", "| --- | --- | --- | --- | --- |"]
    for split, by_who in study["splits"].items():
        for who, summary in by_who.items():
            for k in summary["steps"]:
                r, g = summary["return"]["mean"][k], summary["return_gain"]["mean"][k]
                lines.append(f"| {split} | {WHO[who]} | {k} | {_cell(r)} | {_cell(g, True)} |")
    lines += ["", "## Reading the numbers", ""]
    lines += _plain_findings(study)
    lines += ["", "## Notes", ""]
    lines += [
        "- The paper's numbers are its final success after 1 step, single numbers without intervals "
        "(it does not say over how many seeds).",
        *[f"- {note}" for note in paper.get("other_references", [])],
        *[f"- {note}" for note in paper["notes"]],
        "- Success is Metaworld's `success` at any step of an episode, averaged over a task's episodes, then over "
        "a family's tasks.",
    ]
    lines += [f"- Skipped: {s['directory']}: {s['reason']}" for s in study["skipped"]]
    lines += [f"- Figures: {', '.join(study['figures'])}", "", f"Paper numbers: {paper['source']}.", ""]
    return "\n".join(lines)


def _plain_findings(study: dict[str, Any]) -> list[str]:
    """Sentences that say what the numbers mean: how much of the success is there before any step."""
    lines = []
    for split, by_who in study["splits"].items():
        maml = by_who["maml"]
        k = min(study["inner_steps"], maml["steps"][-1])
        before, after = maml["success_percent"]["mean"][0], maml["success_percent"]["mean"][k]
        gain = maml["success_gain_points"]["mean"][k]
        lines.append(
            f"- {SPLITS[split].capitalize()}: mean success {_cell(before)}% before adaptation and {_cell(after)}% "
            f"after {k} step(s), a gain of {_cell(gain, True)} points"
            + (
                "; the interval includes 0, so these seeds do not show that adaptation helps."
                if gain["low"] is not None and gain["high"] is not None and gain["low"] <= 0 <= gain["high"]
                else "."
            )
        )
        families = maml["families"]
        zero_shot = [(maml["success_percent"]["families"][f][0]["value"], family) for f, family in enumerate(families)]
        best, family = max(zero_shot)
        if best >= 50:
            lines.append(
                f"  {family} succeeds {best:.0f}% of the time with no step at all: that part of the success is "
                "zero-shot generalisation, not adaptation."
            )
    return lines
