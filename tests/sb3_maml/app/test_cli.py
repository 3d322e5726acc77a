"""ml10-maml end to end: reproduce --smoke, plot (also of an interrupted run), evaluate, and bad flags."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ml10_gym
from sb3_maml.app.cli import build_parser, main
from sb3_maml.app.cli.options import run_config
from sb3_maml.app.config import ExperimentConfig
from sb3_maml.app.reporting.report import FIGURES
from tests.fresh_home import new_user_environment

OUTPUTS = (*FIGURES, "results.json", "results.md")


@pytest.fixture(scope="module")
def smoke_run(smoke_study: Path) -> Path:
    """``reproduce --smoke`` of seed 0, as the smoke study ran it (conftest's ``smoke_study``)."""
    return smoke_study / "seed-0"


def test_reproduce_smoke_writes_every_output(smoke_run: Path) -> None:
    for name in OUTPUTS:
        assert (smoke_run / name).is_file() and (smoke_run / name).stat().st_size > 0, name
    results = json.loads((smoke_run / "results.json").read_text())
    assert sorted(results["ours"]["train_families_percent"]) == sorted(ml10_gym.TRAIN_TASKS)
    assert sorted(results["ours"]["test_families_percent"]) == sorted(ml10_gym.TEST_TASKS)
    assert sorted(results["adaptation_steps"]["maml"]) == sorted(ml10_gym.TEST_TASKS)
    assert sorted(results["adaptation_steps"]["baseline"]) == sorted(ml10_gym.TEST_TASKS)
    assert results["paper"]["final_success_percent"] == {"train": 21.0, "test": 13.2}
    assert results["iterations"] == 2 and results["env_steps"] == 2 * 10 * 20 * 2
    assert results["missing"] == []
    markdown = (smoke_run / "results.md").read_text()
    assert "| test | " in markdown and "omits push and pick-place" in markdown
    assert results["evaluation"]["deterministic"] is False and "Stochastic evaluation" in markdown
    assert "meta-trained value network" in results["evaluation"]["untrained_baseline"]
    assert f"- The untrained baseline is {results['evaluation']['untrained_baseline']}." in markdown
    # which protocol, episode length, benchmark seed and reward version produced the numbers, and the preset
    evaluation = results["evaluation"]
    assert evaluation["protocol"] == "ours" and evaluation["max_episode_steps"] == 20
    assert evaluation["benchmark_seed"] == 0 and evaluation["reward_function_version"] == "v2"
    assert results["config"]["preset"] == "paper" and "Protocol `ours`, episodes of 20 steps" in markdown
    assert (smoke_run / "model.zip").is_file() and list((smoke_run / "checkpoints").glob("*.zip"))
    assert not (smoke_run / "best_model.zip").exists()  # no model chosen on the held-out split that is reported
    # the smoke configuration renders one family's adaptation video (the paper's renders the 5 held-out ones)
    assert sorted(p.name for p in (smoke_run / "videos").iterdir()) == ["door-close.gif", "door-close.mp4"]


def test_plot_remakes_the_figures(smoke_run: Path, tmp_path: Path) -> None:
    copy = tmp_path / "run"
    shutil.copytree(smoke_run, copy)
    for name in OUTPUTS:
        (copy / name).unlink()
    assert main(["plot", str(copy)]) == 0
    assert all((copy / name).is_file() for name in OUTPUTS)


def test_plot_an_interrupted_run(smoke_run: Path, tmp_path: Path) -> None:
    copy = tmp_path / "interrupted"
    copy.mkdir()
    for name in ("config.json", "progress.csv", "eval_history.json"):
        shutil.copy(smoke_run / name, copy / name)
    assert main(["plot", str(copy)]) == 0
    results = json.loads((copy / "results.json").read_text())
    assert results["missing"] == ["fig2_adaptation_steps.png (needs final_evaluation.json (run `ml10-maml evaluate`))"]
    assert "training logs" in results["ours"]["sources"]["train"]
    assert "last evaluation during training" in results["ours"]["sources"]["test"]


def test_evaluate_a_saved_model(smoke_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    args = [
        "evaluate",
        str(smoke_run / "model.zip"),
        "--out",
        str(out),
        "--num-inner-steps",
        "1",
        "--episodes-per-step",
        "1",
        "--tasks",
        "5",
        "--max-episode-steps",
        "10",
        "--deterministic",
    ]
    assert main(args) == 0
    final = json.loads((out / "final_evaluation.json").read_text())
    assert len(final["test"]["maml"]["returns"]) == 5 and len(final["test"]["maml"]["returns"][0]) == 2
    assert final["deterministic"] and all(final["test"][who]["deterministic"] for who in ("maml", "baseline"))
    results = json.loads((out / "results.json").read_text())
    assert results["evaluation"]["deterministic"] is True
    assert "Deterministic evaluation" in (out / "results.md").read_text()
    assert (out / "fig2_adaptation_steps.png").is_file() and (out / "fig5_test_tasks.png").is_file()


def test_evaluate_with_inner_lr_adapts_with_that_fixed_step_and_records_it(smoke_run: Path, tmp_path: Path) -> None:
    common = ["--num-inner-steps", "1", "--episodes-per-step", "1", "--tasks", "2", "--max-episode-steps", "10"]
    finals = {}
    for inner_lr in (None, "0.1", "0.001"):
        out = tmp_path / f"eval-{inner_lr}"
        extra = [] if inner_lr is None else ["--inner-lr", inner_lr]
        assert main(["evaluate", str(smoke_run / "model.zip"), "--out", str(out), *common, *extra]) == 0
        finals[inner_lr] = json.loads((out / "final_evaluation.json").read_text())
    assert finals[None]["inner_lr"] == finals["0.1"]["inner_lr"] == 0.1  # the smoke run's own step
    assert finals[None]["test"]["maml"]["returns"] == finals["0.1"]["test"]["maml"]["returns"]
    assert finals["0.001"]["inner_lr"] == 0.001
    before, after = (np.asarray(finals["0.001"]["test"]["maml"]["returns"])[:, k] for k in (0, 1))
    assert np.array_equal(before, np.asarray(finals["0.1"]["test"]["maml"]["returns"])[:, 0])  # same start
    assert not np.array_equal(after, np.asarray(finals["0.1"]["test"]["maml"]["returns"])[:, 1])  # another step


SMOKE_EVALUATION = ["--num-inner-steps", "3", "--episodes-per-step", "1", "--tasks", "5", "--max-episode-steps", "20"]
"""``ml10-maml evaluate``'s options for the smoke configuration's final evaluation (CONFIGS["smoke"])."""


def test_evaluations_of_a_studys_models_with_train_env_aggregate_into_that_study_and_compare(
    smoke_study: Path, tmp_path: Path
) -> None:
    evaluated = tmp_path / "evaluated"
    for seed in (0, 1):  # each model with the run's own seed and the smoke configuration's evaluation
        model, out = smoke_study / f"seed-{seed}" / "model.zip", evaluated / f"seed-{seed}"
        argv = ["evaluate", str(model), "--out", str(out), "--seed", str(seed), *SMOKE_EVALUATION]
        assert main([*argv, "--train-env", "ML10-train-v0", "--train-tasks", "10"]) == 0
    final = json.loads((evaluated / "seed-1" / "final_evaluation.json").read_text())
    reproduced = json.loads((smoke_study / "seed-1" / "final_evaluation.json").read_text())
    assert final["train"] == reproduced["train"] and final["test"] == reproduced["test"]  # as reproduce records it
    assert final["model"]["iterations"] == 2 and final["model"]["run"]["seed"] == 1  # the run that trained it
    assert main(["study", "--aggregate", str(evaluated), "--bootstrap-reps", "200"]) == 0
    study, original = (json.loads((d / "study.json").read_text()) for d in (evaluated, smoke_study))
    assert study["splits"] == original["splits"] and study["config"] == original["config"]
    assert [(run["seed"], run["iterations"], run["inner_lr"]) for run in study["runs"]] == [(0, 2, 0.1), (1, 2, 0.1)]
    out = tmp_path / "compared"
    assert main(["compare", str(smoke_study), str(evaluated), "--names", "study", "evaluated", "--out", str(out)]) == 0
    comparison = json.loads((out / "comparison.json").read_text())
    assert sorted(comparison["splits"]) == ["test", "train"] and comparison["left_out"] == []
    assert [s["iterations"] for s in comparison["studies"]] == [2, 2]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--out", "x", "--iterations", "0"], "must be >= 1"),
        (["train", "--out", "x", "--inner-lr", "-1"], "must be > 0.0"),
        (["train", "--out", "x", "--max-episode-steps", "501"], "<= 500"),
        (["train", "--out", "x", "--meta-batch-size", "two"], "expected an integer"),
        (["train", "--out", "x", "--baseline", "critic"], "invalid choice"),
        (["train", "--out", "x", "--num-inner-steps", "-1"], "must be >= 0"),
        (["train"], "--out"),
        (["evaluate", "m.zip", "--out", "x", "--deterministic", "--stochastic"], "not allowed with argument"),
    ],
)
def test_bad_flags_are_refused_with_the_reason(argv: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as excinfo:
        build_parser().parse_args(argv)
    assert excinfo.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("command", ["train", "reproduce"])
def test_deterministic_flag_reaches_the_configuration_when_given(command: str) -> None:
    def config(*flags: str) -> ExperimentConfig:
        return run_config(build_parser().parse_args([command, "--out", "x", *flags]))

    assert config().deterministic_eval is False  # the paper's protocol
    assert config("--deterministic").deterministic_eval is True
    assert config("--stochastic").deterministic_eval is False


@pytest.mark.parametrize("command", ["train", "reproduce", "study"])
def test_the_adaptation_levers_reach_the_configuration_when_given(command: str) -> None:
    def config(*flags: str) -> ExperimentConfig:
        return run_config(build_parser().parse_args([command, "--out", "x", *flags]))

    default = config()
    assert (default.learn_inner_lr, default.adapt_log_std, default.num_inner_steps) == (False, True, 1)
    levers = config("--learn-inner-lr", "--no-adapt-log-std", "--num-inner-steps", "2")
    assert (levers.learn_inner_lr, levers.adapt_log_std, levers.num_inner_steps) == (True, False, 2)
    assert levers.model_kwargs()["learn_inner_lr"] is True and levers.model_kwargs()["adapt_log_std"] is False
    control = config("--preset", "multitask")
    assert (control.num_inner_steps, control.baseline, control.reported_steps) == (0, "linear", 1)


def test_a_subsampled_fisher_reaches_the_model_when_given() -> None:
    def config(*flags: str) -> ExperimentConfig:
        return run_config(build_parser().parse_args(["train", "--out", "x", *flags]))

    assert config().model_kwargs()["fisher_subsample"] == 1  # the paper's: every sample
    assert config("--fisher-subsample", "5").model_kwargs()["fisher_subsample"] == 5
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--out", "x", "--fisher-subsample", "0"])


def test_plot_of_a_missing_directory_is_a_clear_error(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    assert main(["plot", str(tmp_path / "nope")]) == 2
    assert "no run directory" in caplog.text


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Every (sub)command's parser, by its ``prog`` (``ml10-maml``, ``ml10-maml train``, ...)."""
    found = {parser.prog: parser}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found |= subcommands(sub)
    return found


COMMANDS = subcommands(build_parser())


@pytest.mark.parametrize("prog", sorted(COMMANDS))
def test_help_explains_every_option(prog: str, capsys: pytest.CaptureFixture) -> None:
    parser = COMMANDS[prog]
    actions = [  # a command's list of commands is explained command by command
        *(a for a in parser._actions if not isinstance(a, argparse._SubParsersAction)),
        *(c for a in parser._actions if isinstance(a, argparse._SubParsersAction) for c in a._choices_actions),
    ]
    unexplained = [
        "/".join(action.option_strings) or action.metavar or action.dest
        for action in actions
        if action.help != argparse.SUPPRESS and not (action.help or "").strip()
    ]
    assert not unexplained, f"{prog}: options without an explanation in --help: {unexplained}"
    with pytest.raises(SystemExit) as exited:
        main([*prog.split()[1:], "--help"])
    assert exited.value.code == 0 and capsys.readouterr().out.startswith(f"usage: {prog}")


@pytest.mark.subprocess
def test_the_ml10_maml_command_prints_its_help_with_every_command_in_a_new_users_home(tmp_path: Path) -> None:
    argv = [sys.executable, "-m", "sb3_maml.app.cli", "--help"]
    out = subprocess.run(argv, capture_output=True, text=True, env=new_user_environment(tmp_path / "home"))
    assert out.returncode == 0 and out.stderr == ""
    assert out.stdout.startswith("usage: ml10-maml")
    assert all(f"    {prog.split()[1]} " in out.stdout for prog in COMMANDS if prog.count(" ") == 1)


def test_evaluate_defaults_are_the_paper_configuration_when_no_option_is_given() -> None:
    from sb3_maml.app.config import CONFIGS

    paper = CONFIGS["paper"]
    args = build_parser().parse_args(["evaluate", "m.zip", "--out", "x"])
    assert (args.env, args.num_inner_steps, args.episodes_per_step, args.tasks) == (
        paper.eval_env,
        paper.final_num_inner_steps,
        paper.eval_episodes_per_step,
        paper.final_test_tasks,
    )
    assert args.max_episode_steps is None  # --env's registered length: the paper's for ML10's held-out split
    assert gym.spec(paper.eval_env).max_episode_steps == paper.max_episode_steps
    assert args.deterministic_eval is paper.deterministic_eval


def test_evaluate_on_another_meta_env_keeps_its_registered_episode_length_unless_told(tmp_path: Path) -> None:
    from sb3_maml import MAMLTRPO
    from tests.helpers import TINY, point_nav

    MAMLTRPO("MlpPolicy", point_nav(), **TINY).save(tmp_path / "model.zip")  # type: ignore[arg-type]
    common = ["--env", "MAML-PointNav-v0", "--tasks", "1", "--episodes-per-step", "1", "--num-inner-steps", "1"]
    assert gym.spec("MAML-PointNav-v0").max_episode_steps == 100
    for given, length in ((None, 100), ("7", 7), ("600", 600)):  # Metaworld's 500-step horizon is ML10's alone
        out = tmp_path / f"eval-{given}"
        extra = [] if given is None else ["--max-episode-steps", given]
        assert main(["evaluate", str(tmp_path / "model.zip"), "--out", str(out), *common, *extra]) == 0
        final = json.loads((out / "final_evaluation.json").read_text())
        assert final["max_episode_steps"] == length, given


def test_episode_length_flag_allows_metaworld_limit_when_given_it() -> None:
    args = build_parser().parse_args(["train", "--out", "x", "--max-episode-steps", str(ml10_gym.MAX_EPISODE_STEPS)])
    assert run_config(args).max_episode_steps == ml10_gym.MAX_EPISODE_STEPS


def test_the_sampler_options_are_recorded_and_refused_when_they_do_not_fit(tmp_path: Path) -> None:
    from sb3_maml.app.cli import main

    out = tmp_path / "run"
    argv = ["train", "--out", str(out), "--config", "smoke", "--iterations", "1", "--no-progress-bar"]
    assert main([*argv, "--sampler", "process", "--n-workers", "1"]) == 0
    assert json.loads((out / "config.json").read_text())["sampling"] == {
        "backend": "process",
        "n_workers": 1,
        "ray_address": None,
    }
    assert main(["train", "--out", str(tmp_path / "b"), "--ray-address", "auto"]) == 2  # an address needs ray
