"""Argument checks shared by the algorithm, the samplers, the evaluation and the experiment: one definition each
(:func:`check_int` is ml10_gym's, which checks its env arguments with it too)."""

from __future__ import annotations

import warnings
from typing import Any

from ml10_gym.validation import check_int

__all__ = ["check_int", "renamed_keyword"]


def renamed_keyword(old: str, value: Any, new: str, current: Any) -> Any:
    """The value of a keyword argument renamed from ``old`` to ``new``: ``value`` if the caller still passed it by
    its old name (with a DeprecationWarning that names the new one), else ``current``; for one release.

    >>> renamed_keyword("adaptation_steps", None, "num_inner_steps", 3)
    3
    """
    if value is None:
        return current
    warnings.warn(f"{old}= is deprecated: use {new}=", DeprecationWarning, stacklevel=3)
    return value
