"""The figures of a run, drawn from its logs, and a study's figures over seeds (matplotlib, PNG; a study's
figures are put together in :mod:`sb3_maml.app.reporting.study_figures`).

Which of these a run directory gets, and from what data, is listed once, in
:data:`~sb3_maml.app.reporting.run_figures.RUN_FIGURES`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sb3_maml.evaluation import AdaptationResult

PAPER_COLOUR, OURS_COLOUR, BASELINE_COLOUR = "#9e9e9e", "#1f77b4", "#ff7f0e"
PRE_COLOUR, POST_COLOUR = "#d62728", "#2ca02c"
GAP_WINDOW = 10
"""Iterations of the running mean drawn over the per-iteration adaptation gap in figure 1."""


class Band(NamedTuple):
    """A mean over seeds and its interval (``low``/``high`` ``None``: no interval, e.g. one seed)."""

    mean: np.ndarray
    low: np.ndarray | None
    high: np.ndarray | None


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (files, no display).

    :raises ImportError: saying which extra to install, if matplotlib is missing.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:  # the plot extra is optional for training
        raise ImportError("figures need matplotlib: pip install 'ml10-maml[plot]'") from error
    return plt


def _column(rows: Sequence[Mapping[str, str]], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(iteration, value) pairs of a progress.csv column, skipping rows where it is empty."""
    pairs = [(float(r["time/iterations"]), float(r[key])) for r in rows if r.get(key) not in (None, "")]
    if not pairs:
        return np.zeros(0), np.zeros(0)
    x, y = np.array(pairs).T
    return x, y


def adaptation_gap(rows: Sequence[Mapping[str, str]], path: Path) -> Path:
    """Figure 1: what one inner step does on the sampled training tasks, per meta-iteration.

    Top: the mean episode return before and after adaptation. Middle and bottom: the gap, return and
    success after minus before, with a running mean over :data:`GAP_WINDOW` iterations. The paper's
    figure 1 shows the policy loss before and after adaptation for this purpose, but with per-task
    normalised advantages that loss is about 0 by construction (:func:`policy_loss` still draws it);
    the gap in return and success on the same tasks is what adaptation is meant to deliver.
    """
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    x_pre, pre = _column(rows, "meta/pre_adapt_return")
    x_post, post = _column(rows, "meta/post_adapt_return")
    axes[0].plot(x_pre, pre, color=PRE_COLOUR, label="before adaptation", linewidth=1.2)
    axes[0].plot(x_post, post, color=POST_COLOUR, label="after adaptation", linewidth=1.2)
    axes[0].set_ylabel("mean episode return")
    axes[0].set_title("Sampled training tasks, before and after the inner step(s)")
    axes[0].legend(fontsize=8)
    for ax, (key, scale, label) in zip(
        axes[1:],
        (("return", 1.0, "return gain (after - before)"), ("success", 100.0, "success gain (points)")),
        strict=True,
    ):
        x, before = _column(rows, f"meta/pre_adapt_{key}")
        _, after = _column(rows, f"meta/post_adapt_{key}")
        if len(before) and len(before) == len(after):
            gap = scale * (after - before)
            ax.plot(x, gap, color=OURS_COLOUR, alpha=0.35, linewidth=1.0, label="per iteration")
            window = max(1, min(GAP_WINDOW, len(gap)))
            smooth = np.convolve(gap, np.ones(window) / window, mode="valid")
            ax.plot(x[window - 1 :], smooth, color=OURS_COLOUR, linewidth=2.0, label=f"running mean of {window}")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "not logged", transform=ax.transAxes, ha="center", va="center", color="grey")
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_ylabel(label)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(integer_ticks())
    axes[-1].set_xlabel("meta-training iteration")
    return save(fig, path)


def policy_loss(rows: Sequence[Mapping[str, str]], path: Path) -> Path:
    """The paper's figure 1 quantity: the policy loss before and after the inner step, per meta-iteration.

    With per-task normalised advantages it is noise around 0 by construction; :func:`adaptation_gap` is
    figure 1 now, and this one is kept for comparison with the paper.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for key, label, colour in (
        ("meta/pre_adapt_loss", "before adaptation", "#d62728"),
        ("meta/post_adapt_loss", "after one gradient step", "#2ca02c"),
    ):
        x, y = _column(rows, key)
        ax.plot(x, y, color=colour, label=label, linewidth=1.5)
    ax.axhline(0.0, color="black", linewidth=0.6)
    ax.xaxis.set_major_locator(integer_ticks())
    ax.set_xlabel("meta-training iteration")
    ax.set_ylabel("policy loss  -mean(log pi(a|s) * A)")
    ax.set_title("Policy loss before and after adaptation (about 0 by construction)")
    ax.legend()
    ax.grid(alpha=0.3)
    return save(fig, path)


def adaptation_steps(maml: AdaptationResult, baseline: AdaptationResult | None, path: Path) -> Path:
    """Figure 2: average return after 0..K gradient steps, one panel per held-out family."""
    plt = pyplot()
    families = sorted(maml.by_family())
    cols = min(3, len(families))
    rows = int(np.ceil(len(families) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    steps = np.arange(maml.num_inner_steps + 1)
    for ax, family in zip(axes.flat, families, strict=False):
        for result, label, colour in (
            (maml, "MAML-TRPO", OURS_COLOUR),
            (baseline, "untrained baseline", BASELINE_COLOUR),
        ):
            if result is None:
                continue
            rows_of = [i for i, n in enumerate(result.task_names) if n == family]
            returns = result.returns[rows_of]
            sem = returns.std(axis=0) / np.sqrt(max(len(rows_of), 1))
            ax.errorbar(steps, returns.mean(axis=0), yerr=sem, color=colour, label=label, marker="o", capsize=3)
        ax.set_title(family)
        ax.set_xticks(steps)
        ax.set_xlabel("gradient steps on the new task")
        ax.set_ylabel("average return")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(families) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"Held-out families: return after 0-{maml.num_inner_steps} adaptation steps (mean, s.e.m. over tasks)")
    return save(fig, path)


def train_test_success(rows: Sequence[Mapping[str, str]], history: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Figure 3: success after adaptation on training tasks (from training) and held-out tasks (evaluations)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    x, y = _column(rows, "meta/post_adapt_success")
    # Row k of progress.csv was collected after k - 1 outer steps; evaluations record the steps taken.
    ax.plot(x - 1, 100 * y, color=OURS_COLOUR, label="training tasks (sampled each iteration)", linewidth=1.2)
    hy: list[float] = []
    if history:
        hx = [h["iteration"] for h in history]
        hy = [100 * float(np.mean(np.asarray(h["result"]["success"])[:, -1])) for h in history]
        ax.plot(hx, hy, color=BASELINE_COLOUR, marker="o", label="held-out tasks (fixed evaluation set)")
    ax.set_xlabel("outer steps taken (meta-training iterations)")
    ax.set_ylabel("success rate after adaptation (%)")
    ax.set_title("Success on training and held-out tasks during meta-training")
    ax.set_ylim(0, max(5.0, 1.1 * max([*(100 * y).tolist(), *hy], default=0.0)))
    ax.xaxis.set_major_locator(integer_ticks())
    ax.legend()
    ax.grid(alpha=0.3)
    return save(fig, path)


def family_success(
    ours: Mapping[str, float], paper: Mapping[str, float], families: Sequence[str], title: str, path: Path
) -> Path:
    """Figures 4 and 5: final success per family (percent), ours beside the paper's where it gives one."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(families)), 4))
    x = np.arange(len(families))
    width = 0.38
    ours_values = [ours.get(f, np.nan) for f in families]
    paper_values = [paper.get(f, np.nan) for f in families]
    bars = ax.bar(x - width / 2, ours_values, width, color=OURS_COLOUR, label="this run")
    ax.bar(x + width / 2, paper_values, width, color=PAPER_COLOUR, label="paper")
    for bar, value in zip(bars, ours_values, strict=True):
        if np.isfinite(value):
            ax.annotate(
                f"{value:.0f}",
                (bar.get_x() + bar.get_width() / 2, value),
                ha="center",
                va="bottom",
                fontsize=8,
            )
    for i, value in enumerate(paper_values):
        if not np.isfinite(value):
            ax.annotate("n/a", (x[i] + width / 2, 0), ha="center", va="bottom", fontsize=7, color=PAPER_COLOUR)
    ax.set_xticks(x)
    ax.set_xticklabels(families, rotation=30, ha="right")
    ax.set_ylabel("success rate after adaptation (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    return save(fig, path)


def _draw_band(ax: Any, x: np.ndarray, band: Band, colour: str, label: str, linestyle: str = "-") -> None:
    ax.plot(x, band.mean, color=colour, linestyle=linestyle, label=label, linewidth=1.5)
    if band.low is not None and band.high is not None:
        ax.fill_between(x, band.low, band.high, color=colour, alpha=0.2, linewidth=0)


def study_learning_curves(
    panels: Mapping[str, Mapping[str, tuple[np.ndarray, Band]]], runs: int, path: Path, band_label: str
) -> Path:
    """A study's learning curves: one panel per split, each curve a mean over seeds with its band.

    :param panels: panel title -> curve label -> (iterations, band); the first curve of a panel is drawn
        dashed (before adaptation), the others solid.
    :param band_label: what the bands are, for the title (e.g. "95% t-interval over the 3 seeds' means").
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4), squeeze=False)
    for ax, (title, curves) in zip(axes.flat, panels.items(), strict=True):
        for i, (label, (x, band)) in enumerate(curves.items()):
            colour = PRE_COLOUR if i == 0 else POST_COLOUR
            _draw_band(ax, x, band, colour, label, linestyle="--" if i == 0 else "-")
        ax.set_title(title)
        ax.set_xlabel("outer steps taken (meta-training iterations)")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(bottom=0)
        ax.xaxis.set_major_locator(integer_ticks())
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Success during meta-training: mean over {runs} seed(s); band: {band_label}")
    return save(fig, path)


def study_family_success(
    panels: Mapping[str, tuple[Sequence[str], Mapping[str, Band], Sequence[float]]],
    runs: int,
    path: Path,
    bar_label: str,
) -> Path:
    """A study's final success per family: bars of the mean over seeds with their brackets, the paper's beside.

    :param panels: panel title -> (families, series label -> band over the families, the paper's values).
    :param bar_label: what the error bars are, for the title (e.g. "range over 3 seeds").
    """
    plt = pyplot()
    widest = max(len(families) for families, _, _ in panels.values())
    fig, axes = plt.subplots(len(panels), 1, figsize=(max(7.0, 1.2 * widest), 4 * len(panels)), squeeze=False)
    colours = (PRE_COLOUR, POST_COLOUR, BASELINE_COLOUR, OURS_COLOUR)
    for ax, (title, (families, series, paper)) in zip(axes.flat, panels.items(), strict=True):
        x = np.arange(len(families))
        width = 0.8 / (len(series) + 1)
        for i, (label, band) in enumerate(series.items()):
            errors = None
            if band.low is not None and band.high is not None:
                errors = np.vstack([band.mean - band.low, band.high - band.mean])
            ax.bar(
                x + (i - len(series) / 2) * width,
                band.mean,
                width,
                yerr=errors,
                capsize=2,
                label=label,
                color=colours[i % len(colours)],
            )
        ax.bar(x + (len(series) / 2) * width, paper, width, color=PAPER_COLOUR, label="paper (k=1)")
        ax.set_xticks(x)
        ax.set_xticklabels(families, rotation=30, ha="right")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(0, 100)
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"Final success per family: mean over {runs} seed(s); error bars: {bar_label}")
    return save(fig, path)


def integer_ticks() -> Any:
    """A tick locator for axes of whole numbers (iterations, steps)."""
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(integer=True)


def save(fig: Any, path: Path) -> Path:
    """Write ``fig`` to ``path`` (PNG, 120 dpi), close it, and return ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    pyplot().close(fig)
    return path
