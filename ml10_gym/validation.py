"""Argument checks of ml10_gym, shared with sb3_maml (:mod:`sb3_maml.common.validation` re-exports them): one definition
each."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def check_int(name: str, value: Any, minimum: int = 1, none: str | None = None) -> None:
    """Raise ValueError unless ``value`` is an integer (not a bool) of at least ``minimum``, naming ``name``.

    :param none: if given, ``None`` is allowed too, and this says what it means.

    >>> check_int("n_workers", 2)
    >>> check_int("n_workers", True)
    Traceback (most recent call last):
    ...
    ValueError: n_workers must be an integer >= 1, got True
    >>> check_int("n_workers", 0, none="all usable cores")
    Traceback (most recent call last):
    ...
    ValueError: n_workers must be None (all usable cores) or an integer >= 1, got 0
    """
    if none is not None and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        allowed = f"None ({none}) or an integer" if none is not None else "an integer"
        raise ValueError(f"{name} must be {allowed} >= {minimum}, got {value!r}")


def all_finite(values: np.ndarray) -> bool:
    """``np.isfinite(values).all()``, about twice as fast for the short float vectors of a step (actions,
    observations): the elements' sum, in Python floats (which neither warn nor raise on overflow), is finite only
    if every element is; when it is not (a NaN, an infinity, or finite values whose sum overflows) the elements are
    checked one by one.

    >>> all_finite(np.array([0.5, -1.0], dtype=np.float32))
    True
    >>> all_finite(np.array([1e308, 1e308])), all_finite(np.array([0.0, np.nan]))
    (True, False)
    """
    if values.ndim == 1 and values.dtype.kind == "f" and math.isfinite(sum(values.tolist())):
        return True
    return bool(np.isfinite(values).all())
