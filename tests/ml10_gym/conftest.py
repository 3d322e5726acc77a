"""Fixtures of the ml10_gym tests (shared helpers are in ``tests/helpers.py``)."""

from __future__ import annotations

from typing import Any

import pytest


@pytest.fixture(scope="session")
def metaworld_ml10() -> Any:
    """The reference benchmark, built once (about 10 s)."""
    import metaworld

    return metaworld.ML10(seed=0)
