"""Argument checks shared by the algorithm, the samplers, the evaluation and the experiment: one definition each."""

from __future__ import annotations

from typing import Any

import numpy as np


def check_int(name: str, value: Any, minimum: int = 1) -> None:
    """Raise ValueError unless ``value`` is an integer (not a bool) of at least ``minimum``, naming ``name``.

    >>> check_int("n_workers", 2)
    >>> check_int("n_workers", True)
    Traceback (most recent call last):
    ...
    ValueError: n_workers must be an integer >= 1, got True
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
