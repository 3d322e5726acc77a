"""The RL Baselines3 Zoo launcher: a real rl_zoo3 run through ``python -m sb3_maml.app.zoo``, and the zoo's enjoy and
record_video acting with a maml_trpo model after adaptation."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from sb3_maml import MAMLTRPO
from sb3_maml.app.config import CONFIGS, Sampling
from sb3_maml.evaluation import adaptation_rollouts
from tests.fresh_home import new_user_environment

pytest.importorskip("rl_zoo3", reason="the 'zoo' extra is not installed")

from sb3_maml.app.zoo import CONFIG, main, zoo_arguments

pytestmark = pytest.mark.subprocess

ROOT = Path(__file__).parents[3]


@pytest.mark.slow  # rl_zoo3 imports optuna and more: about 40 s on 2 busy cores
def test_zoo_trains_maml_trpo_and_the_saved_model_loads_with_maml_trpo_load(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "sb3_maml.app.zoo", "--algo", "maml_trpo", "--env", "MAML-PointNav-v0"]
    command += ["-n", "1600", "--seed", "0", "-f", str(tmp_path / "logs")]  # one iteration: 4 x 2 x 100 x 2
    command += ["-params", "meta_batch_size:4", "episodes_per_task:2", "n_workers:1", f"callback:{[SMALL_EVALUATION]}"]
    env = new_user_environment(tmp_path / "home")
    out = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    saved = tmp_path / "logs" / "maml_trpo" / "MAML-PointNav-v0_1" / "MAML-PointNav-v0.zip"
    model = MAMLTRPO.load(saved)
    assert model.num_timesteps == 1600 and model.iterations_done == 1
    assert (model.meta_batch_size, model.episodes_per_task) == (4, 2)  # the -params overrides
    assert model.inner_lr == 0.1 and model.baseline == "linear"  # from maml_trpo.yml
    assert (
        "sb3_maml.evaluation.callbacks.MetaEvalCallback"
        in (saved.parent / "MAML-PointNav-v0" / "config.yml").read_text()
    )
    history = json.loads((tmp_path / "eval.json").read_text())
    assert [h["iteration"] for h in history] == [0, 1]  # evaluated before training and at its end


SMALL_EVALUATION = {  # the config's PointNav evaluation (20 tasks x 20 episodes, twice) on 2 tasks x 1 episode
    "sb3_maml.evaluation.callbacks.MetaEvalCallback": {
        "eval_env": "MAML-PointNav-v0",
        "eval_freq": 25,
        "n_tasks": 2,
        "episodes_per_step": 1,
        "history_path": "eval.json",
    }
}


def test_the_zoo_config_builds_its_callbacks_without_a_deprecated_keyword() -> None:
    import warnings

    from rl_zoo3.utils import get_callback_list  # how the zoo builds them

    for hyperparameters in yaml.safe_load(CONFIG.read_text()).values():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert get_callback_list(hyperparameters)


def test_launcher_turns_the_zoos_unadapted_eval_off_and_reads_its_config_only_for_maml_trpo() -> None:
    assert zoo_arguments(["--algo", "maml_trpo", "--env", "ML10-train-v0"]) == [
        "--algo",
        "maml_trpo",
        "--env",
        "ML10-train-v0",
        "--conf-file",
        str(CONFIG),
        "--eval-freq",
        "-1",
    ]
    given = ["--algo=maml_trpo", "-conf", "mine.yml", "--eval-freq", "5000"]
    assert zoo_arguments(given) == given
    assert zoo_arguments(["--algo", "ppo", "--env", "CartPole-v1"]) == ["--algo", "ppo", "--env", "CartPole-v1"]


def test_ml10_zoo_config_is_the_papers_configuration() -> None:
    ml10 = yaml.safe_load(CONFIG.read_text())["ML10-train-v0"]
    paper = CONFIGS["paper"]
    assert {k: ml10[k] for k in paper.model_kwargs()} == paper.model_kwargs()
    steps_per_iteration = paper.meta_batch_size * paper.episodes_per_task * paper.max_episode_steps * 2
    assert ml10["n_timesteps"] == paper.iterations * steps_per_iteration
    (callback,) = ml10["callback"]
    assert callback["sb3_maml.evaluation.callbacks.MetaEvalCallback"]["eval_env"] == paper.eval_env


def zoo_folder(tmp_path: Path, env_id: str, **kwargs: object) -> Path:
    """A zoo log folder holding an (untrained) maml_trpo model of ``env_id`` where the zoo's train saves one."""
    run = tmp_path / "logs" / "maml_trpo" / f"{env_id}_1"
    run.mkdir(parents=True)
    MAMLTRPO("MlpPolicy", env_id, seed=0, n_workers=1, **kwargs).save(run / f"{env_id}.zip")  # type: ignore[arg-type]
    return tmp_path / "logs"


def zoo(command: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    out = subprocess.run(
        [sys.executable, "-m", "sb3_maml.app.zoo", command, "--algo", "maml_trpo", *args],
        cwd=cwd,
        env=new_user_environment(cwd / "home"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out


def deterministic_return(policy: object, task: object) -> float:
    env = gym.make("MAML-PointNav-v0")
    env.unwrapped.set_task(task)  # type: ignore[attr-defined]
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)  # type: ignore[attr-defined]
        obs, reward, terminated, truncated, _ = env.step(action)
        total, done = total + float(reward), terminated or truncated
    return total


@pytest.mark.slow  # two zoo processes (rl_zoo3 imports optuna and more)
def test_zoo_enjoy_acts_with_the_policy_adapted_to_its_envs_task_or_before_adaptation_when_asked(
    tmp_path: Path,
) -> None:
    logs = zoo_folder(tmp_path, "MAML-PointNav-v0", meta_batch_size=2, episodes_per_task=2)
    model = MAMLTRPO.load(logs / "maml_trpo" / "MAML-PointNav-v0_1" / "MAML-PointNav-v0.zip")
    Sampling(n_workers=1).apply(model)
    tasks_env = gym.make("MAML-PointNav-v0")
    tasks_env.reset(seed=0)
    tasks = tasks_env.unwrapped.sample_tasks(1)  # type: ignore[attr-defined]  # the zoo's env's task, seed 0
    _, params = adaptation_rollouts(model, tasks, env=gym.make("MAML-PointNav-v0"), num_inner_steps=1, seed=0)
    expected = {
        "after": deterministic_return(model.adapted_policy(params, task_index=0), tasks[0]),
        "before": deterministic_return(model.policy, tasks[0]),
    }
    assert not np.isclose(expected["after"], expected["before"])  # the inner step changes what is shown

    for when, extra in (("after", []), ("before", ["--num-inner-steps", "0"])):
        args = ["--env", "MAML-PointNav-v0", "-f", str(logs), "-n", "100", "--no-render", *extra]
        out = zoo("enjoy", *args, cwd=tmp_path)
        assert f"maml_trpo acts {when}" in out.stderr
        (shown,) = re.findall(r"Episode Reward: (\S+)", out.stdout)
        assert shown == f"{expected[when]:.2f}", when


@pytest.mark.slow  # a zoo process, an ML10 adaptation and offscreen rendering
def test_zoo_record_video_films_a_maml_trpo_model_after_adaptation(tmp_path: Path) -> None:
    pytest.importorskip("moviepy", reason="the 'video' extra is not installed")
    from ml10_gym.rendering import ensure_gl_backend

    try:
        ensure_gl_backend()
    except RuntimeError as error:
        pytest.skip(str(error))
    logs = zoo_folder(tmp_path, "ML10-door-close-v0", meta_batch_size=1, episodes_per_task=1)
    videos = tmp_path / "videos"
    args = ["--env", "ML10-door-close-v0", "-f", str(logs), "-n", "20", "-o", str(videos)]
    out = zoo("record_video", *args, cwd=tmp_path)
    assert "maml_trpo acts after 1 inner step(s) on each env's task (door-close goal " in out.stderr
    (video,) = videos.glob("*.mp4")
    assert video.name.startswith("final-model-maml_trpo-ML10-door-close-v0") and video.stat().st_size > 0


def test_a_negative_number_of_adaptation_steps_is_refused_with_the_reason(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["enjoy", "--algo", "maml_trpo", "--env", "ML10-train-v0", "--num-inner-steps", "-1"])
    assert exited.value.code == 2
    assert "--num-inner-steps: must be >= 0, got -1" in capsys.readouterr().err
