"""The paper's experiment as functions: train with held-out evaluations, evaluate the result, report it.

``ml10-maml`` (:mod:`sb3_maml.cli`) is a thin layer over these; they can be called from Python too.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import platform
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure

from sb3_maml.callbacks import MetaEvalCallback, write_json_atomic
from sb3_maml.evaluation import evaluate_adaptation, evaluate_untrained_baseline
from sb3_maml.maml_trpo import MAMLTRPO
from sb3_maml.reporting.report import make_report

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that decides a run. The defaults are the paper's configuration."""

    env: str = "ML10-train-v0"
    eval_env: str = "ML10-test-v0"
    iterations: int = 300
    meta_batch_size: int = 20
    episodes_per_task: int = 10
    max_episode_steps: int = 150
    inner_lr: float = 0.1
    num_inner_steps: int = 1
    target_kl: float = 0.01
    first_order: bool = False
    baseline: str = "value"
    eval_freq: int = 10
    eval_tasks: int = 10
    eval_episodes: int = 10
    final_adaptation_steps: int = 3
    final_test_tasks: int = 20
    final_train_tasks: int = 20
    checkpoint_freq: int = 10

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "int" and (not isinstance(value, int) or value < 1):
                raise ValueError(f"{f.name} must be an integer >= 1, got {value!r}")
        if not 1 <= self.max_episode_steps <= 500:
            raise ValueError(f"max_episode_steps must be between 1 and 500, got {self.max_episode_steps}")

    def model_kwargs(self) -> dict[str, Any]:
        return {
            "meta_batch_size": self.meta_batch_size,
            "episodes_per_task": self.episodes_per_task,
            "inner_lr": self.inner_lr,
            "num_inner_steps": self.num_inner_steps,
            "target_kl": self.target_kl,
            "first_order": self.first_order,
            "baseline": self.baseline,
        }


CONFIGS: dict[str, ExperimentConfig] = {
    "paper": ExperimentConfig(),
    # The same pipeline on a budget of a few minutes on 2 cores: every family, tiny episodes.
    "smoke": ExperimentConfig(
        iterations=2,
        meta_batch_size=10,
        episodes_per_task=1,
        max_episode_steps=20,
        eval_freq=1,
        eval_tasks=5,
        eval_episodes=1,
        final_test_tasks=5,
        final_train_tasks=10,
        checkpoint_freq=1,
    ),
}


def _versions() -> dict[str, str]:
    packages = ("ml10-maml", "metaworld", "mujoco", "gymnasium", "stable-baselines3", "sb3-contrib", "torch")
    return {p: metadata.version(p) for p in packages} | {"python": platform.python_version()}


def train(out: Path, config: ExperimentConfig, seed: int = 0, progress_bar: bool = True) -> MAMLTRPO:
    """Meta-train with held-out evaluations every ``eval_freq`` iterations; logs and checkpoints go to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(
        out / "config.json",
        {
            "config": dataclasses.asdict(config),
            "seed": seed,
            "versions": _versions(),
            "started": time.ctime(),
        },
    )
    env = gym.make(config.env, max_episode_steps=config.max_episode_steps)
    model = MAMLTRPO("MlpPolicy", env, seed=seed, **config.model_kwargs())
    model.set_logger(configure(str(out), ["csv", "tensorboard"]))
    calls_per_iteration = model.steps_per_iteration // model.n_envs  # callbacks run once per VecEnv step
    callbacks = CallbackList(
        [
            MetaEvalCallback(
                gym.make(config.eval_env, max_episode_steps=config.max_episode_steps),
                eval_freq=config.eval_freq,
                n_tasks=config.eval_tasks,
                adaptation_steps=config.num_inner_steps,
                episodes_per_step=config.eval_episodes,
                seed=seed,
                history_path=out / "eval_history.json",
                best_model_save_path=out,
            ),
            CheckpointCallback(
                config.checkpoint_freq * calls_per_iteration, str(out / "checkpoints"), name_prefix="maml"
            ),
        ]
    )
    logger.info(
        "training %d iterations (%s env steps) into %s",
        config.iterations,
        f"{config.iterations * model.steps_per_iteration:,}",
        out,
    )
    model.learn(config.iterations * model.steps_per_iteration, callback=callbacks, progress_bar=progress_bar)
    model.save(out / "model.zip")
    return model


def final_evaluation(
    model: MAMLTRPO, out: Path, config: ExperimentConfig, seed: int = 0, include_train: bool = True
) -> dict[str, Any]:
    """Held-out adaptation over 0..``final_adaptation_steps`` steps, MAML and the untrained baseline, and
    adaptation on training tasks; written to ``out/final_evaluation.json``."""
    test_env = gym.make(config.eval_env, max_episode_steps=config.max_episode_steps)
    common: dict[str, Any] = {
        "adaptation_steps": config.final_adaptation_steps,
        "episodes_per_step": config.eval_episodes,
        "n_tasks": config.final_test_tasks,
        "seed": seed,
    }
    results: dict[str, Any] = {"test": {}, "seed": seed}
    logger.info(
        "final evaluation on %d held-out tasks, 0-%d steps",
        config.final_test_tasks,
        config.final_adaptation_steps,
    )
    results["test"]["maml"] = evaluate_adaptation(model, test_env, **common).to_dict()
    results["test"]["baseline"] = evaluate_untrained_baseline(model, test_env, **common).to_dict()
    if include_train:
        train_env = gym.make(config.env, max_episode_steps=config.max_episode_steps)
        results["train"] = {
            "maml": evaluate_adaptation(
                model,
                train_env,
                adaptation_steps=config.num_inner_steps,
                episodes_per_step=config.eval_episodes,
                n_tasks=config.final_train_tasks,
                seed=seed,
            ).to_dict()
        }
    write_json_atomic(out / "final_evaluation.json", results)
    return results


def reproduce(out: Path, config: ExperimentConfig, seed: int = 0, progress_bar: bool = True) -> dict[str, Any]:
    """The paper's whole experiment: train, evaluate, draw the five figures, write the tables."""
    th.set_num_threads(1)  # small networks: more threads cost more than they give on a loaded machine
    start = time.perf_counter()
    model = train(out, config, seed, progress_bar)
    final_evaluation(model, out, config, seed)
    results = make_report(out)
    results["total_wall_clock_s"] = time.perf_counter() - start
    write_json_atomic(out / "results.json", results)
    logger.info("done in %.0f s; results in %s", results["total_wall_clock_s"], out / "results.md")
    return results


def load_config(out: Path) -> ExperimentConfig:
    """The configuration a run directory was trained with."""
    data = json.loads((out / "config.json").read_text())["config"]
    return ExperimentConfig(**data)
