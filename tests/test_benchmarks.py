"""The benchmark scripts still run against the code they measure (a renamed internal broke one unnoticed)."""

from __future__ import annotations

import pytest

from benchmarks.sampler_profile import profile_collection


@pytest.mark.slow
def test_the_sampler_profile_runs_and_its_rows_add_up_to_the_profiled_collection() -> None:
    rows, wall, _ = profile_collection(steps=20, n_envs=2)
    assert rows["physics (MuJoCo calls)"] > 0 and rows["reward (evaluate_state)"] > 0 and rows["policy (torch)"] > 0
    profiled = sum(rows.values())
    assert 0 < profiled <= wall * 1.05, (profiled, wall)
    assert all(seconds >= 0 for name, seconds in rows.items() if not name.startswith("bookkeeping")), rows
