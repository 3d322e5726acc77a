"""The RL Baselines3 Zoo launcher: a real rl_zoo3 run through ``python -m sb3_maml.zoo``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sb3_maml import MAMLTRPO
from sb3_maml.experiment import CONFIGS

pytest.importorskip("rl_zoo3", reason="the 'zoo' extra is not installed")

from sb3_maml.zoo import CONFIG, zoo_arguments

ROOT = Path(__file__).parents[2]


@pytest.mark.slow  # rl_zoo3 imports optuna and more: about 40 s on 2 busy cores
def test_zoo_trains_maml_trpo_and_the_saved_model_loads_with_maml_trpo_load(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "sb3_maml.zoo", "--algo", "maml_trpo", "--env", "MAML-PointNav-v0"]
    command += ["-n", "1600", "--seed", "0", "-f", str(tmp_path / "logs")]  # one iteration: 4 x 2 x 100 x 2
    command += ["-params", "meta_batch_size:4", "episodes_per_task:2", "n_workers:1"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    saved = tmp_path / "logs" / "maml_trpo" / "MAML-PointNav-v0_1" / "MAML-PointNav-v0.zip"
    model = MAMLTRPO.load(saved)
    assert model.num_timesteps == 1600 and model._n_updates == 1
    assert (model.meta_batch_size, model.episodes_per_task) == (4, 2)  # the -params overrides
    assert model.inner_lr == 0.1 and model.baseline == "linear"  # from maml_trpo.yml
    assert "sb3_maml.callbacks.MetaEvalCallback" in (saved.parent / "MAML-PointNav-v0" / "config.yml").read_text()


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


def test_ml10_zoo_config_is_the_papers_configuration_when_read_from_a_clone() -> None:
    in_clone = ROOT / "hyperparams" / "maml_trpo.yml"
    assert in_clone.read_text() == CONFIG.read_text()
    ml10 = yaml.safe_load(CONFIG.read_text())["ML10-train-v0"]
    paper = CONFIGS["paper"]
    assert {k: ml10[k] for k in paper.model_kwargs()} == paper.model_kwargs()
    steps_per_iteration = paper.meta_batch_size * paper.episodes_per_task * paper.max_episode_steps * 2
    assert ml10["n_timesteps"] == paper.iterations * steps_per_iteration
    (callback,) = ml10["callback"]
    assert callback["sb3_maml.callbacks.MetaEvalCallback"]["eval_env"] == paper.eval_env
