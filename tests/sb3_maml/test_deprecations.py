"""Renamed public names keep working for one release, each with a DeprecationWarning that names its new home."""

from __future__ import annotations

import importlib
import sys

import pytest

RENAMED_MODULES = [
    ("sb3_maml.sampling.workers", "sb3_maml.sampling.process", "ProcessSampler"),
    ("sb3_maml.protocols", "sb3_maml.evaluation_protocols", "phase_seed"),
    ("sb3_maml.metaworld", "sb3_maml.metaworld_agent", "MetaWorldAgent"),
]


@pytest.mark.parametrize(("old", "new", "name"), RENAMED_MODULES, ids=[old for old, _, _ in RENAMED_MODULES])
def test_a_renamed_module_imports_with_a_warning_that_names_the_new_one_and_gives_the_same_objects(
    old: str, new: str, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delitem(sys.modules, old, raising=False)  # a first import, as in a user's program
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated: import from {new}"):
        alias = importlib.import_module(old)
    assert getattr(alias, name) is getattr(importlib.import_module(new), name)


def test_the_old_inner_step_keywords_still_work_with_a_warning_and_give_the_same_results() -> None:
    from sb3_maml import MAMLTRPO
    from sb3_maml.callbacks import MetaEvalCallback
    from sb3_maml.evaluation import adaptation_rollouts, evaluate_adaptation
    from tests.helpers import TINY, point_nav

    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    kwargs = {"episodes_per_step": 1, "n_tasks": 2, "seed": 3}
    with pytest.warns(DeprecationWarning, match="adaptation_steps= is deprecated: use num_inner_steps="):
        old = evaluate_adaptation(model, point_nav(), adaptation_steps=2, **kwargs)
    new = evaluate_adaptation(model, point_nav(), num_inner_steps=2, **kwargs)
    assert new.num_inner_steps == 2 and (old.returns == new.returns).all()
    with pytest.warns(DeprecationWarning, match="use num_inner_steps"):
        assert old.adaptation_steps == 2
    tasks = point_nav().unwrapped.sample_tasks(2)
    with pytest.warns(DeprecationWarning, match="num_steps= is deprecated: use num_inner_steps="):
        rollouts, _ = adaptation_rollouts(model, tasks, point_nav(), num_steps=2, n_steps=10, seed=1)
    assert len(rollouts) == 3
    with pytest.warns(DeprecationWarning, match="adaptation_steps= is deprecated"):
        assert MetaEvalCallback(point_nav(), adaptation_steps=2).num_inner_steps == 2


def test_the_untrained_baselines_old_names_still_work_with_a_warning() -> None:
    from sb3_maml import MAMLTRPO, evaluation
    from tests.helpers import TINY, point_nav

    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    with pytest.warns(DeprecationWarning, match="use describe_untrained"):
        assert evaluation.describe_untrained_baseline(model) == evaluation.describe_untrained(model)
    kwargs = {"num_inner_steps": 1, "episodes_per_step": 1, "n_tasks": 2, "seed": 4}
    with pytest.warns(DeprecationWarning, match="use evaluate_untrained"):
        old = evaluation.evaluate_untrained_baseline(model, point_nav(), **kwargs)
    assert (old.returns == evaluation.evaluate_untrained(model, point_nav(), **kwargs).returns).all()
