"""Fixtures of the sb3_maml tests (shared helpers are in ``tests/helpers.py``)."""

from __future__ import annotations

import pytest
import torch as th

import tests.helpers  # noqa: F401  # registers TestBandit-v0


@pytest.fixture(autouse=True)
def _one_torch_thread() -> None:
    th.set_num_threads(1)
