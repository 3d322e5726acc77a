"""Aggregates over seeds with 95% stratified-bootstrap intervals, as Agarwal et al. (2021) advise.

The unit of data is one seed's score on one family (a "task" in rliable's words): a score matrix is
shaped (runs, families, ...). The interquartile mean (IQM) is the mean of the middle 50% of all
run x family scores (rliable's ``aggregate_iqm``); the intervals come from rliable's stratified
bootstrap, which resamples runs with replacement within each family.

Two facts about rliable 1.2.0 that this module works around (read from its source):

- it draws the resampling indices from numpy's *global* generator, not from the ``random_state`` it is
  given, so :func:`bootstrap` seeds the global generator for the call and restores it afterwards;
- it resamples every entry of a matrix independently past the family axis: the run picked for column
  k is not the run picked for column 0. Statistics per column (per adaptation step, per iteration) are
  right; a difference between columns (the adaptation gain) must be formed per run *before* the
  bootstrap, as its own matrix (see :func:`gains`).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_maml.global_state import preserved_global_rngs

CONFIDENCE = 0.95
DEFAULT_REPS = 2000
"""Bootstrap replications: rliable's default for curves; raise it (``--bootstrap-reps``) for publication."""
DEFAULT_SEED = 0


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its 95% interval (``None`` bounds with fewer than 2 runs: no interval)."""

    value: float
    low: float | None
    high: float | None

    def to_dict(self) -> dict[str, float | None]:
        return {"value": self.value, "low": self.low, "high": self.high}


def _rliable() -> Any:
    try:
        import rliable.library as rly
    except ImportError as error:
        raise ImportError("study aggregates need rliable: pip install 'ml10-maml[study]'") from error
    logging.getLogger("absl").setLevel(logging.WARNING)  # rliable logs every call at INFO through absl
    return rly


def iqm(scores: np.ndarray, axis: tuple[int, ...] | int | None = None) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50% of the scores (25% trimmed from each end).

    The same as rliable's ``aggregate_iqm`` (scipy's ``trim_mean(scores, 0.25)``: ``int(0.25 * n)`` scores
    cut from each end), vectorised over the axes not aggregated, since the bootstrap calls it thousands
    of times (scipy's wrapper costs milliseconds a call).

    :param axis: the axes to aggregate over; ``None``: all.
    """
    scores = np.asarray(scores, dtype=np.float64)
    axes = tuple(range(scores.ndim)) if axis is None else (axis,) if isinstance(axis, int) else tuple(axis)
    rest = [a for a in range(scores.ndim) if a not in axes]
    flat = np.sort(np.transpose(scores, (*axes, *rest)).reshape(-1, *[scores.shape[a] for a in rest]), axis=0)
    cut = int(0.25 * flat.shape[0])
    return np.asarray(flat[cut : flat.shape[0] - cut].mean(axis=0))


def bootstrap(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], np.ndarray],
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """``statistic`` of ``scores`` (runs, families, ...) and its stratified-bootstrap 95% interval.

    Reproducible for a ``seed``; numpy's global generator is left as it was.

    :param statistic: maps a (runs, families, ...) array to a 1-D array of statistics.
    :returns: the point estimates and the lower and upper bounds (``None`` with fewer than 2 runs).
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim < 2 or scores.shape[0] < 1 or scores.shape[1] < 1:
        raise ValueError(f"scores must be shaped (runs >= 1, families >= 1, ...), got {scores.shape}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    point = np.asarray(statistic(scores), dtype=np.float64)
    if scores.shape[0] < 2:
        return point, None, None
    rly = _rliable()
    with preserved_global_rngs(), warnings.catch_warnings():
        # arch deprecates the RandomState argument that rliable passes; the draws come from the global one.
        warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
        np.random.seed(seed)  # noqa: NPY002  # rliable draws from the global generator
        _, intervals = rly.get_interval_estimates(
            {"scores": scores}, statistic, reps=reps, confidence_interval_size=CONFIDENCE
        )
    low, high = np.asarray(intervals["scores"], dtype=np.float64)
    return point, low, high


def gains(scores: np.ndarray) -> np.ndarray:
    """Adaptation gain per run and family: column k minus column 0 (before adaptation), along the last axis."""
    scores = np.asarray(scores, dtype=np.float64)
    return scores - scores[..., :1]


def estimates(point: np.ndarray, low: np.ndarray | None, high: np.ndarray | None) -> list[Estimate]:
    """One :class:`Estimate` per entry of :func:`bootstrap`'s output."""
    return [
        Estimate(float(p), None if low is None else float(low[i]), None if high is None else float(high[i]))
        for i, p in enumerate(np.asarray(point).ravel())
    ]


def summarise_steps(scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> dict[str, Any]:
    """IQM and mean over runs x families, and each family's mean over runs, for every adaptation step.

    :param scores: (runs, families, K + 1): a score of each run on each family after 0..K steps.
    :returns: ``{"iqm": [Estimate per step], "mean": [...], "families": [[Estimate per step] per family]}``.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 3:
        raise ValueError(f"scores must be shaped (runs, families, steps), got {scores.shape}")
    n_families, n_steps = scores.shape[1], scores.shape[2]

    def statistic(x: np.ndarray) -> np.ndarray:
        return np.concatenate([iqm(x, axis=(0, 1)), x.mean(axis=(0, 1)), x.mean(axis=0).ravel()])

    found = estimates(*bootstrap(scores, statistic, reps, seed))
    return {
        "iqm": found[:n_steps],
        "mean": found[n_steps : 2 * n_steps],
        "families": [found[2 * n_steps + f * n_steps : 2 * n_steps + (f + 1) * n_steps] for f in range(n_families)],
    }


def mean_curve(curves: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> list[Estimate]:
    """The mean over runs of a curve (runs, points), with a bootstrap interval at every point."""
    curves = np.asarray(curves, dtype=np.float64)
    if curves.ndim != 2:
        raise ValueError(f"curves must be shaped (runs, points), got {curves.shape}")
    return estimates(*bootstrap(curves[:, None, :], lambda x: x.mean(axis=(0, 1)), reps, seed))
