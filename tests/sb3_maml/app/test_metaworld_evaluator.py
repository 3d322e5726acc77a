"""Metaworld's own evaluator beside the project's: ml10-maml evaluate --metaworld-evaluator on a real ML10 model,
through Metaworld's metalearning_evaluation (on fewer envs and goals than Meta-World+'s, whose settings are checked
as values: their run is minutes long)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest
import torch as th

from ml10_gym import TEST_TASKS
from sb3_maml import MAMLTRPO
from sb3_maml.app import metaworld_evaluator
from sb3_maml.app.cli import main
from sb3_maml.app.metaworld_evaluator import META_WORLD_PLUS, EvaluatorSettings, metaworld_evaluation

SMALL = EvaluatorSettings(meta_batch_size=5, goals_per_family=2, adaptation_episodes=1, evaluation_episodes=1)


def test_the_default_settings_are_meta_world_plus_s() -> None:
    assert (META_WORLD_PLUS.meta_batch_size, META_WORLD_PLUS.goals_per_family) == (20, 40)
    assert (META_WORLD_PLUS.adaptation_episodes, META_WORLD_PLUS.evaluation_episodes) == (10, 3)
    assert META_WORLD_PLUS.num_evals(5) == 10  # their 5 * 40 // 20: every held-out goal adapted to once


def test_evaluate_scores_with_metaworld_s_evaluator_after_the_trained_steps_seeded_beside_its_own_count(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = gym.make("ML10-train-v0", max_episode_steps=10)
    model = MAMLTRPO("MlpPolicy", env, meta_batch_size=2, episodes_per_task=1, num_inner_steps=2, seed=0)
    model.save(tmp_path / "model.zip")
    monkeypatch.setattr(metaworld_evaluator, "META_WORLD_PLUS", SMALL)
    flags = ("--tasks", "1", "--num-inner-steps", "1", "--episodes-per-step", "1", "--max-episode-steps", "10")
    assert (
        main(["evaluate", str(tmp_path / "model.zip"), "--out", str(tmp_path / "e"), "--metaworld-evaluator", *flags])
        == 0
    )

    record = json.loads((tmp_path / "e" / "metaworld_evaluation.json").read_text())
    assert record["env"] == "Meta-World/ML10-test" and record["num_evals"] == 2  # 5 families x 2 goals // 5 envs
    assert record["adaptation_steps"] == 2 and record["deterministic"]  # after the model's trained steps, mean actions
    assert (record["iterations"], record["inner_lr"]) == (0, 0.1)  # the model as saved, its fixed inner step
    assert sorted(record["success_by_family"]) == sorted(TEST_TASKS) and 0 <= record["success"] <= 1
    report = (tmp_path / "e" / "results.md").read_text()
    assert "## Metaworld's own evaluator" in report and "the first 1 episodes to end over its 1 envs" in report
    assert json.loads((tmp_path / "e" / "results.json").read_text())["metaworld_evaluator"] == record

    saved = MAMLTRPO.load(tmp_path / "model.zip")
    th.manual_seed(123)
    expected = th.rand(3)
    th.manual_seed(123)
    again = metaworld_evaluation(saved, max_episode_steps=10, seed=0)
    assert again == record  # seeded: the same numbers from the saved model
    assert th.equal(th.rand(3), expected)  # and training's generators as they were


def test_settings_that_cannot_split_the_envs_over_the_families_are_refused_before_any_env_is_made() -> None:
    with pytest.raises(ValueError, match=r"meta_batch_size must be a multiple of the split's 5 families .* got 7"):
        EvaluatorSettings(meta_batch_size=7).num_evals(5)
    with pytest.raises(ValueError, match=r"goals_per_family must be at most 50 and a multiple of the 4 envs .* got 42"):
        EvaluatorSettings(goals_per_family=42).num_evals(5)
    with pytest.raises(ValueError, match="evaluation_episodes must be an integer >= 1, got 0"):
        EvaluatorSettings(evaluation_episodes=0)


def test_a_record_of_the_model_at_fewer_iterations_is_not_current(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from sb3_maml.app.metaworld_evaluator import is_current

    model = SimpleNamespace(iterations_done=40)
    assert not is_current(tmp_path, model)  # type: ignore[arg-type]  # none yet
    (tmp_path / "metaworld_evaluation.json").write_text(json.dumps({"iterations": 20}))
    assert not is_current(tmp_path, model)  # type: ignore[arg-type]  # scored at 20, resumed to 40: score again
    (tmp_path / "metaworld_evaluation.json").write_text(json.dumps({"iterations": 40}))
    assert is_current(tmp_path, model)  # type: ignore[arg-type]


def test_a_study_reports_metaworld_s_evaluator_per_seed_with_intervals_over_seeds_only_when_every_seed_has_it(
    tmp_path: Path,
) -> None:
    from sb3_maml.app.reporting.run_logs import RunLogs
    from sb3_maml.app.reporting.study_markdown import metaworld_evaluator_table
    from sb3_maml.app.reporting.study_report import metaworld_evaluator_over_seeds

    record = {"evaluator": "metaworld.evaluation.metalearning_evaluation", "counts": "per family, the first 3"}
    runs = [
        RunLogs(tmp_path, config={"seed": seed}, metaworld_evaluator={**record, "success": success})
        for seed, success in ((0, 0.3), (1, 0.4), (2, 0.5), (3, 0.9))
    ]
    scored = metaworld_evaluator_over_seeds(runs, reps=1000, seed=0)
    assert scored is not None and [s["success_percent"] for s in scored["per_seed"]] == pytest.approx([30, 40, 50, 90])
    assert scored["mean"]["value"] == pytest.approx(52.5) and scored["mean"]["low"] < 52.5 < scored["mean"]["high"]
    assert scored["iqm"]["value"] == pytest.approx(45.0)  # the middle two seeds of four
    table = "\n".join(
        metaworld_evaluator_table({"metaworld_evaluator": scored, "intervals": {"mean": "t", "iqm": "b"}})
    )
    assert "| 3 | 90.0 |" in table and "| IQM over seeds | 45.0 [" in table
    runs[2].metaworld_evaluator = {**runs[2].metaworld_evaluator, "goals_per_family": 20}
    with pytest.raises(ValueError, match=r"scored the runs differently in goals_per_family \(20, None\)"):
        metaworld_evaluator_over_seeds(runs, reps=1000, seed=0)
    runs[1].metaworld_evaluator = {}
    assert metaworld_evaluator_over_seeds(runs, reps=1000, seed=0) is None  # one seed unscored: no aggregate
