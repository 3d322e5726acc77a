"""The paper's five figures, drawn from a run's logs (matplotlib, written as PNG)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_maml.evaluation import AdaptationResult

PAPER_COLOUR, OURS_COLOUR, BASELINE_COLOUR = "#9e9e9e", "#1f77b4", "#ff7f0e"


def _pyplot() -> Any:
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


def policy_loss(rows: Sequence[Mapping[str, str]], path: Path) -> Path:
    """Figure 1: the policy loss before and after the inner step, per meta-iteration."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for key, label, colour in (
        ("meta/pre_adapt_loss", "before adaptation", "#d62728"),
        ("meta/post_adapt_loss", "after one gradient step", "#2ca02c"),
    ):
        x, y = _column(rows, key)
        ax.plot(x, y, color=colour, label=label, linewidth=1.5)
    ax.axhline(0.0, color="black", linewidth=0.6)
    ax.xaxis.set_major_locator(_integer_ticks())
    ax.set_xlabel("meta-training iteration")
    ax.set_ylabel("policy loss  -mean(log pi(a|s) * A)")
    ax.set_title("Policy loss on the sampled training tasks, before and after adaptation")
    ax.legend()
    ax.grid(alpha=0.3)
    return _save(fig, path)


def adaptation_steps(maml: AdaptationResult, baseline: AdaptationResult | None, path: Path) -> Path:
    """Figure 2: average return after 0..K gradient steps, one panel per held-out family."""
    plt = _pyplot()
    families = sorted(maml.by_family())
    cols = min(3, len(families))
    rows = int(np.ceil(len(families) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    steps = np.arange(maml.adaptation_steps + 1)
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
    fig.suptitle(
        f"Held-out families: return after 0-{maml.adaptation_steps} adaptation steps (mean, s.e.m. over tasks)"
    )
    return _save(fig, path)


def train_test_success(rows: Sequence[Mapping[str, str]], history: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Figure 3: success after adaptation on training tasks (from training) and held-out tasks (evaluations)."""
    plt = _pyplot()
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
    ax.xaxis.set_major_locator(_integer_ticks())
    ax.legend()
    ax.grid(alpha=0.3)
    return _save(fig, path)


def family_success(
    ours: Mapping[str, float], paper: Mapping[str, float], families: Sequence[str], title: str, path: Path
) -> Path:
    """Figures 4 and 5: final success per family (percent), ours beside the paper's where it gives one."""
    plt = _pyplot()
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
    return _save(fig, path)


def _integer_ticks() -> Any:
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(integer=True)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path
