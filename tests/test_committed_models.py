"""Every model committed under docs/runs loads with today's code: a move of a module must keep the paths their
pickles name (``sb3_maml.task_stream.TaskStream``, re-exported by ``sb3_maml/task_stream.py``)."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from sb3_maml import MAMLTRPO

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "docs" / "runs").rglob("model.zip"))


def test_there_are_committed_models_to_load() -> None:
    assert len(MODELS) >= 20, MODELS


@pytest.mark.parametrize("path", MODELS, ids=[str(p.relative_to(ROOT / "docs" / "runs").parent) for p in MODELS])
def test_a_committed_model_loads_with_its_task_stream(path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3 only warns when an attribute it saved cannot be unpickled
        model = MAMLTRPO.load(path, device="cpu")
    first, second = model.evaluation_seed(), model.evaluation_seed()  # drawn from the task stream it saved
    assert isinstance(first, int) and first != second
