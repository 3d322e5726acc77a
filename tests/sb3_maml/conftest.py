"""Fixtures of the sb3_maml tests (shared helpers are in ``tests/helpers.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch as th

import tests.helpers  # noqa: F401  # registers TestBandit-v0


@pytest.fixture(autouse=True)
def _one_torch_thread() -> None:
    th.set_num_threads(1)


@pytest.fixture(scope="session")
def smoke_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The one smoke run of the suite: ``ml10-maml study --smoke`` (seeds 0 and 1, each a whole
    ``reproduce --smoke`` with its video). ``seed-0/`` is the smoke run the CLI tests read; the modules that use
    this fixture run in one xdist worker (the root conftest), so it is made once."""
    from sb3_maml.app.cli import main

    out = tmp_path_factory.mktemp("study")
    argv = ["study", "--smoke", "--out", str(out), "--no-progress-bar", "--bootstrap-reps", "200", "--n-workers", "1"]
    assert main(argv) == 0  # sampled in this process: worker processes on ML10 are test_resume's and test_first_use's
    return out
