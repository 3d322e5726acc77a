"""Argument checks shared by the algorithm, the samplers, the evaluation and the experiment: one definition each
(:func:`check_int` is ml10_gym's, which checks its env arguments with it too)."""

from __future__ import annotations

from ml10_gym.validation import check_int

__all__ = ["check_int"]
