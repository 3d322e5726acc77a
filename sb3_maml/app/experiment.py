"""The paper's experiment as functions: train with held-out evaluations, evaluate the result, report it.

``ml10-maml`` (:mod:`sb3_maml.app.cli`) is a thin layer over these; they can be called from Python too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import CallbackList

from sb3_maml.app.config import ExperimentConfig, Sampling
from sb3_maml.app.metaworld_evaluator import is_current, write_metaworld_evaluation
from sb3_maml.app.provenance import provenance, record_resume
from sb3_maml.app.reporting.report import make_report
from sb3_maml.app.reporting.run_figures import lists_figures
from sb3_maml.app.reporting.training_gap import CHECKPOINT_RULE, CHOICE, CHOSEN_CHECKPOINT
from sb3_maml.app.run_directory import (
    CHECKPOINTS,
    CONFIG,
    EVAL_HISTORY,
    FINAL_EVALUATION,
    MODEL,
    RESULTS,
    RESULTS_MARKDOWN,
    VIDEOS,
    run_logger,
    truncated_history,
)
from sb3_maml.common.files import (
    checkpoint_iterations,
    checkpoint_path,
    checkpoints,
    newest_checkpoint,
    save_atomically,
    write_json_atomic,
)
from sb3_maml.evaluation import evaluate_adaptation, evaluate_untrained, evaluation_sampler
from sb3_maml.evaluation.callbacks import IterationCheckpoint, IterationHook, MetaEvalCallback
from sb3_maml.evaluation.protocols import benchmark_facts
from sb3_maml.maml_trpo import MAMLTRPO

logger = logging.getLogger(__name__)


class RunStopped(Exception):  # an outcome, not an error
    """:func:`train` (or :func:`reproduce`) ended before the run's iterations because its ``on_iteration`` raised
    :class:`~sb3_maml.maml_trpo.StopTraining`: the run directory holds a checkpoint of the iteration it stopped at,
    and ``resume=True`` continues it exactly as if it had not stopped."""

    def __init__(self, out: Path, iterations_done: int, iterations: int) -> None:
        super().__init__(f"{out} stopped after {iterations_done} of {iterations} iterations (resume it to go on)")
        self.out, self.iterations_done, self.iterations = out, iterations_done, iterations


def train(
    out: Path,
    config: ExperimentConfig,
    seed: int = 0,
    progress_bar: bool = True,
    resume: bool = False,
    sampling: Sampling = Sampling(),  # frozen: safe as a default
    on_iteration: Callable[[MAMLTRPO], None] | None = None,
) -> MAMLTRPO:
    """Meta-train with held-out evaluations every ``eval_freq`` iterations; logs and checkpoints go to ``out``.

    With ``resume``, continue ``out`` from its newest checkpoint (with the configuration and seed it was
    started with): the result is the same as that of an uninterrupted run. ``config`` may then differ from the
    run's in ``iterations`` alone, which continues the run to that length (:func:`check_extension`): the first
    iterations of a longer run are those of the shorter one. ``sampling`` chooses the backend (recorded in
    config.json; a resume may use another). ``on_iteration(model)`` is called as each iteration starts
    (:class:`~sb3_maml.evaluation.callbacks.IterationHook`): raising :class:`~sb3_maml.maml_trpo.StopTraining` there
    stops the
    run at a checkpoint of that iteration, and :class:`RunStopped` is raised.
    """
    # One thread outside the outer step: small networks gain nothing from more, and a fixed count keeps
    # float reductions, hence results, the same on every machine and across a resume.
    th.set_num_threads(1)
    if resume:
        check_extension(out, config)  # before any set-up
    env = gym.make(config.env, max_episode_steps=config.max_episode_steps)
    history_path = out / EVAL_HISTORY
    if resume:
        checkpoint = newest_checkpoint(out / CHECKPOINTS)
        model = MAMLTRPO.load(checkpoint, env=env)
        sampling.apply(model)
        done = model.iterations_done
        history = truncated_history(history_path, done)
        model.set_logger(run_logger(out, iteration=done, purge_step=model.num_timesteps + 1))
        record_resume(out / CONFIG, iterations=config.iterations)
        logger.info("resuming %s from %s (%d iterations done)", out, checkpoint.name, done)
    else:
        model = MAMLTRPO(config.policy, env, seed=seed, **config.model_kwargs(), **sampling.model_kwargs())  # checks
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(
            out / CONFIG,
            {
                "config": dataclasses.asdict(config),
                "seed": seed,
                "sampling": dataclasses.asdict(sampling),
                **provenance(),
                "started": time.ctime(),
            },
        )
        model.set_logger(run_logger(out))
        history = []
    evaluations = MetaEvalCallback(
        gym.make(config.eval_env, max_episode_steps=config.max_episode_steps),
        eval_freq=config.eval_freq,
        n_tasks=config.eval_tasks,
        num_inner_steps=config.reported_steps,
        episodes_per_step=config.eval_episodes_per_step,
        seed=seed,
        deterministic=config.deterministic_eval,
        history_path=history_path,
        # No best_model.zip: these evaluations are on the held-out split that is reported, and choosing a model
        # there would be early stopping on the test set.
    )
    evaluations.history = history
    evaluations.best_success = max(
        (float(np.mean(np.asarray(h["result"]["success"])[:, -1])) for h in history), default=-1.0
    )
    hooks = [] if on_iteration is None else [IterationHook(on_iteration)]  # first: before the evaluation
    callbacks = CallbackList(
        [*hooks, evaluations, IterationCheckpoint(out / CHECKPOINTS, every=config.checkpoint_freq)]
    )
    total = config.iterations * model.steps_per_iteration
    logger.info("training to %d iterations (%s env steps) in %s", config.iterations, f"{total:,}", out)
    model.learn(
        total - model.num_timesteps, callback=callbacks, progress_bar=progress_bar, reset_num_timesteps=not resume
    )
    if model.iterations_done < config.iterations:
        raise RunStopped(out, model.iterations_done, config.iterations)
    save_atomically(model, out / MODEL)
    return model


def final_evaluation(
    model: MAMLTRPO,
    out: Path,
    config: ExperimentConfig,
    seed: int = 0,
    include_train: bool = True,
    model_record: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Held-out adaptation over 0..``final_num_inner_steps`` steps, MAML and the untrained baseline, and
    adaptation on training tasks; written to ``out/final_evaluation.json``.

    :param model_record: what to record as ``model`` there, for a model evaluated outside its run directory
        (:func:`evaluated_model`)."""
    test_env = gym.make(config.eval_env, max_episode_steps=config.max_episode_steps)
    common: dict[str, Any] = {
        "num_inner_steps": config.final_num_inner_steps,
        "episodes_per_step": config.eval_episodes_per_step,
        "n_tasks": config.final_test_tasks,
        "seed": seed,
        "deterministic": config.deterministic_eval,
        "protocol": config.protocol,
        "mean_action_episodes": True,  # sampled vs mean-action success, paired (AdaptationResult.mean_action_success)
    }
    results: dict[str, Any] = {
        "test": {},
        "seed": seed,
        "deterministic": config.deterministic_eval,
        "protocol": config.protocol,
        # The inner step it adapted with: the learned per-step sizes, or this fixed size (``evaluate --inner-lr``
        # may set another than the model was trained with).
        "inner_lr": None if model.learn_inner_lr else model.inner_lr,
        **benchmark_facts(test_env, config.protocol),
        **({"model": model_record} if model_record is not None else {}),
    }
    logger.info(
        "final evaluation on %d held-out tasks, 0-%d steps",
        config.final_test_tasks,
        config.final_num_inner_steps,
    )
    results["test"] = _maml_and_baseline(model, test_env, common)
    if include_train:
        # Training tasks over the same 0..K steps as the held-out ones, with the baseline, so a study can
        # report both splits alike.
        train_env = gym.make(config.env, max_episode_steps=config.max_episode_steps)
        results["train"] = _maml_and_baseline(model, train_env, {**common, "n_tasks": config.final_train_tasks})
    write_json_atomic(out / FINAL_EVALUATION, results)
    return results


def evaluated_model(model: MAMLTRPO, path: Path) -> dict[str, Any]:
    """What ``ml10-maml evaluate`` records of the model saved at ``path``: the path, its meta-iterations, and the
    configuration and seed of the run that trained it (``run``: its config.json, if one lies beside the model;
    else ``None``), so that evaluations of a study's models aggregate as that study's seeds."""
    beside = Path(path).parent / CONFIG
    run = json.loads(beside.read_text()) if beside.is_file() else None
    return {
        "path": str(path),
        "iterations": model.iterations_done,
        "run": None if run is None else {"config": run.get("config", {}), "seed": run.get("seed")},
    }


def _maml_and_baseline(model: MAMLTRPO, env: gym.Env, kwargs: dict[str, Any]) -> dict[str, Any]:
    """:func:`evaluate_adaptation` of the model and of its untrained baseline on ``env``, on one sampler: its
    workers start once, not once per evaluation (the results do not depend on the sampler)."""
    with contextlib.closing(evaluation_sampler(model, env)) as sampler:
        return {
            "maml": evaluate_adaptation(model, env, sampler=sampler, **kwargs).to_dict(),
            "baseline": evaluate_untrained(model, env, sampler=sampler, **kwargs).to_dict(),
        }


@lists_figures
def reproduce(
    out: Path,
    config: ExperimentConfig,
    seed: int = 0,
    progress_bar: bool = True,
    resume: bool = False,
    video: bool = True,
    sampling: Sampling = Sampling(),  # frozen: safe as a default
    on_iteration: Callable[[MAMLTRPO], None] | None = None,
) -> dict[str, Any]:
    """The paper's whole experiment: train, evaluate, draw the figures and write the tables in ``out``.

    With ``video``, it ends with an adaptation video per held-out family in ``out/videos``
    (:func:`adaptation_videos`). ``on_iteration`` is :func:`train`'s (a stop raises :class:`RunStopped` before the
    final evaluation). With ``resume``, a run stopped after its final evaluation (during the chosen checkpoint's,
    the videos or the report) is not trained or evaluated again: it goes on from there
    (:func:`run_is_finished` says when nothing is left). results.json's ``total_wall_clock_s`` is the training's
    seconds over every pass (progress.csv) plus those after training of the pass that finished the run.
    """
    finishing = time.perf_counter()
    if resume and is_evaluated(out):
        check_extension(out, config)  # the same length: a final evaluation of another is refused
        record_resume(out / CONFIG, iterations=config.iterations)
        model = MAMLTRPO.load(out / MODEL)
        sampling.apply(model)
        logger.info("%s: trained and evaluated already; writing what it has not", out)
    else:
        model = train(out, config, seed, progress_bar, resume, sampling, on_iteration)
        finishing = time.perf_counter()
        if config.metaworld_evaluator and not is_current(out, model):
            write_metaworld_evaluation(model, out, config.max_episode_steps, seed)  # before final_evaluation.json
        final_evaluation(model, out, config, seed)
    if config.checkpoint_choice and not (out / CHOSEN_CHECKPOINT / CHOICE).is_file():
        evaluate_chosen_checkpoint(out, config, seed, sampling)
    if video:
        adaptation_videos(model, out, config, seed)
    results = make_report(out)
    results["total_wall_clock_s"] = (results["training_wall_clock_s"] or 0.0) + time.perf_counter() - finishing
    write_json_atomic(out / RESULTS, results)
    logger.info("done in %.0f s; results in %s", results["total_wall_clock_s"], out / RESULTS_MARKDOWN)
    return results


def is_evaluated(out: Path) -> bool:
    """Whether the run in ``out`` is trained to its length and evaluated: its final model and final evaluation."""
    return (out / FINAL_EVALUATION).is_file() and (out / MODEL).is_file()


def run_is_finished(out: Path, config: ExperimentConfig) -> bool:
    """Whether :func:`reproduce` has written every result of the run in ``out``: its final evaluation, the chosen
    checkpoint's (with ``checkpoint_choice``) and, last, results.json. A run stopped after its final evaluation is
    not finished: ``reproduce(..., resume=True)`` writes the rest.
    """
    return (
        (out / FINAL_EVALUATION).is_file()
        and (not config.checkpoint_choice or (out / CHOSEN_CHECKPOINT / CHOICE).is_file())
        and (out / RESULTS).is_file()
    )


def evaluate_chosen_checkpoint(out: Path, config: ExperimentConfig, seed: int, sampling: Sampling) -> Path | None:
    """Choose a checkpoint of the finished run in ``out`` on its training-task gap
    (:func:`~sb3_maml.app.reporting.training_gap.chosen_checkpoint`) and give it the run's final evaluation, in
    ``out/chosen-checkpoint/``, then write ``choice.json`` there; None (and a warning, and a choice.json whose
    ``iteration`` is None) if no checkpoint qualifies.

    The choice reads training tasks only; the evaluation is the final model's (both splits, the same tasks and
    resets), so the two are compared on equal terms."""
    from sb3_maml.app.reporting.run_logs import RunLogs
    from sb3_maml.app.reporting.training_gap import chosen_checkpoint

    found = checkpoints(out / CHECKPOINTS)
    iterations = [checkpoint_iterations(p) for p in found]
    choice = chosen_checkpoint(RunLogs.read(out).progress, iterations, config.iterations, config.checkpoint_freq)
    where = out / CHOSEN_CHECKPOINT
    if choice is None:
        logger.warning("%s: no checkpoint of its second half to choose (checkpoints: %d)", out, len(found))
        shutil.rmtree(where, ignore_errors=True)  # nor the evaluation of an earlier choice
        where.mkdir()
        write_json_atomic(where / CHOICE, {"iteration": None, "rule": CHECKPOINT_RULE, "scores": {}})
        return None
    where.mkdir(exist_ok=True)
    evaluated = where / FINAL_EVALUATION
    if not evaluated.is_file() or json.loads(evaluated.read_text())["model"]["iterations"] != choice["iteration"]:
        path = checkpoint_path(out / CHECKPOINTS, choice["iteration"])
        model = MAMLTRPO.load(path)
        sampling.apply(model)
        logger.info("%s: checkpoint %d chosen on training tasks; its final evaluation", out, choice["iteration"])
        record = {**evaluated_model(model, out / MODEL), "path": f"../{CHECKPOINTS}/{path.name}"}
        final_evaluation(model, where, config, seed, model_record=record)
    make_report(where)
    write_json_atomic(where / CHOICE, choice)  # last: the choice is done (run_is_finished)
    return where


def adaptation_videos(model: MAMLTRPO, out: Path, config: ExperimentConfig, seed: int = 0) -> list[dict[str, Any]]:
    """One video per family of ``config.video_families`` in ``out/videos`` (see :mod:`sb3_maml.app.video`), if the
    env is ML10's.

    A missing ``video`` extra or GL backend is logged, not raised: the run's results are already written.
    """
    if not config.eval_env.startswith("ML10-"):
        return []
    from sb3_maml.app.video import held_out_videos

    try:
        videos = held_out_videos(
            model,
            out / VIDEOS,
            families=config.video_families,
            steps=config.reported_steps,
            seed=seed,
            max_episode_steps=config.max_episode_steps,
        )
    except (ImportError, RuntimeError) as error:
        logger.warning("no adaptation videos: %s", error)
        return []
    return [v.summary() for v in videos]


def check_extension(out: Path, config: ExperimentConfig) -> None:
    """Check that resuming the run in ``out`` with ``config`` changes at most its length, to no fewer iterations
    than its newest checkpoint has done, and that no final evaluation of the old length would be left beside it.

    :raises ValueError: saying what differs and what is allowed.
    :raises FileNotFoundError: if ``out`` is not a run directory, or has neither a checkpoint nor its final model
        and evaluation.
    """
    started, _ = load_run(out)
    evaluated = is_evaluated(out)  # trained to its length: its checkpoints may have been left
    done = started.iterations if evaluated else checkpoint_iterations(newest_checkpoint(out / CHECKPOINTS))
    others = config_differences(started, dataclasses.replace(config, iterations=started.iterations))
    if others:
        raise ValueError(
            f"{out} was started with another configuration ({'; '.join(others)}): a resume may change only "
            "--iterations (the run's length)"
        )
    if config.iterations == started.iterations:
        return
    if config.iterations < done:
        raise ValueError(f"{out} has done {done} iterations: --iterations {config.iterations} must be at least {done}")
    if evaluated:
        raise ValueError(
            f"{out} holds the final evaluation of its {started.iterations} iterations: continue a copy of the "
            f"directory without final_evaluation.json to {config.iterations} iterations, so that it is not left "
            "beside a longer run"
        )


def config_differences(there: ExperimentConfig, asked: ExperimentConfig) -> list[str]:
    """Each field in which two configurations differ, as ``"name: <there> there, <asked> asked"``.

    >>> from sb3_maml.app.config import CONFIGS
    >>> config_differences(CONFIGS["paper"], dataclasses.replace(CONFIGS["paper"], iterations=40))
    ['iterations: 300 there, 40 asked']
    """
    a, b = dataclasses.asdict(there), dataclasses.asdict(asked)
    return [f"{key}: {a[key]!r} there, {b[key]!r} asked" for key in a if a[key] != b[key]]


def load_run(out: Path) -> tuple[ExperimentConfig, int]:
    """The configuration and seed a run directory was started with.

    :raises FileNotFoundError: if ``out`` is not a run directory.
    """
    if not (out / CONFIG).is_file():
        raise FileNotFoundError(f"{out} is not a run directory (no config.json): nothing to resume")
    data = json.loads((out / CONFIG).read_text())
    return ExperimentConfig.from_record(data["config"]), int(data["seed"])


def refuse_a_run_directory(out: Path) -> None:
    """Refuse to start a new run in ``out`` if it holds one already (its config.json, model or checkpoints), which
    the new run would overwrite in part: its final evaluation and report would stay beside another model, and a
    later resume would continue its checkpoints under the new configuration.

    :raises ValueError: naming what ``out`` holds, ``--resume`` and another ``--out``.
    """
    held = [name for name in (CONFIG, MODEL, CHECKPOINTS) if (out / name).exists()]
    if held:
        raise ValueError(
            f"{out} holds a run already ({', '.join(held)}): continue it with --resume {out}, or give another --out "
            "(nothing was written)"
        )
