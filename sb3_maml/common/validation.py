"""Argument checks shared by the algorithm, the samplers, the evaluation and the experiment: one definition each
(:func:`check_int` is ml10_gym's, which checks its env arguments with it too)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ml10_gym.validation import check_int

__all__ = ["check_bool", "check_int", "check_number"]


def check_number(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """Raise ValueError unless ``value`` is a finite real number (not a bool, not a string) within the bounds, naming
    ``name`` and what is allowed.

    :param low_open: ``low`` itself is not allowed (``> low``); ``high_open`` likewise.

    >>> check_number("gamma", 0.99, 0, 1)
    >>> check_number("gamma", "0.99", 0, 1)
    Traceback (most recent call last):
    ...
    ValueError: gamma must be a finite number in [0, 1], got '0.99'
    >>> check_number("inner_lr", True, 0, low_open=True)
    Traceback (most recent call last):
    ...
    ValueError: inner_lr must be a finite number > 0, got True
    """
    real = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    below = low is not None and real and (value <= low if low_open else value < low)
    above = high is not None and real and (value >= high if high_open else value > high)
    if not real or not math.isfinite(value) or below or above:
        if low is not None and high is not None:
            bounds = f" in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        elif low is not None:
            bounds = f" {'>' if low_open else '>='} {low:g}"
        elif high is not None:
            bounds = f" {'<' if high_open else '<='} {high:g}"
        else:
            bounds = ""
        raise ValueError(f"{name} must be a finite number{bounds}, got {value!r}")


def check_bool(name: str, value: Any) -> None:
    """Raise ValueError unless ``value`` is True or False (a string such as ``"no"`` would be truthy).

    >>> check_bool("first_order", "no")
    Traceback (most recent call last):
    ...
    ValueError: first_order must be True or False, got 'no'
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
