"""The options that several ``ml10-maml`` subcommands share, and reading them back into a configuration."""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ml10_gym import MAX_EPISODE_STEPS
from sb3_maml.app.config import CONFIGS, PRESETS, SAMPLERS, ExperimentConfig, Sampling, with_preset
from sb3_maml.common.adaptation import ADAPTED_TENSORS, INNER_OBJECTIVES
from sb3_maml.common.baselines import BASELINES
from sb3_maml.evaluation.protocols import PROTOCOLS

if TYPE_CHECKING:
    from sb3_maml.maml_trpo import MAMLTRPO


def number(kind: type, low: float, high: float | None = None, above_low: bool = False) -> Callable[[str], float]:
    """An argparse type: ``kind`` in [low, high] (or (low, high] with ``above_low``), with a clear message."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        if (value <= low if above_low else value < low) or (high is not None and value > high):
            bound = f"> {low}" if above_low else f">= {low}"
            raise argparse.ArgumentTypeError(f"must be {bound}{'' if high is None else f' and <= {high}'}, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


POSITIVE_INT = number(int, 1)
NON_NEGATIVE_INT = number(int, 0)
POSITIVE_FLOAT = number(float, 0.0, above_low=True)
NON_NEGATIVE_FLOAT = number(float, 0.0)
EPISODE_STEPS = number(int, 1, MAX_EPISODE_STEPS)
SEED = number(int, 0, 2**32 - 1)  # numpy's and Gymnasium's range


def output_directory(text: str) -> Path:
    """An argparse type: a directory to write into, refused if it (or a folder it would be made in) is a file."""
    path = Path(text)
    for place in (path, *path.parents):
        if place.exists() and not place.is_dir():
            where = "" if place == path else f" (in the path {text})"
            raise argparse.ArgumentTypeError(f"{place} is a file, not a directory{where}")
    return path


def training_options(
    parser: argparse.ArgumentParser, seed_help: str = "seed of training and evaluation (default 0)"
) -> None:
    """``--config``, ``--preset``, ``--seed`` and options for the fields of :class:`ExperimentConfig`, whose defaults
    are None so that :func:`given_overrides` sees only those given.

    :param seed_help: the help of ``--seed`` (a study refuses it and says so there)."""
    paper = CONFIGS["paper"]
    group = parser.add_argument_group("training (defaults: the paper's configuration)")
    group.add_argument(
        "--config",
        choices=sorted(CONFIGS),
        default="paper",
        help="base configuration: 'paper' (300 iterations, ~18M env steps) or 'smoke' (minutes)",
    )
    group.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        help="named changes over --config: 'paper' (default) keeps the paper's configuration exactly; 'tuned' is "
        f"what the comparisons of baselines and adaptation levers chose "
        f"({', '.join(f'{k}={v}' for k, v in PRESETS['tuned'].items())}); 'multitask' is its multi-task control "
        "(no inner step in training); 'metaworld_plus' is Meta-World+'s MAML-TRPO configuration (500-step episodes, "
        "a 2x512 policy, 100 iterations, their protocol; docs/guide/metaworld_plus.md); options given as well "
        "override a preset",
    )
    group.add_argument("--seed", type=SEED, default=0, help=seed_help)
    group.add_argument("--iterations", type=POSITIVE_INT, help=f"meta-iterations (paper: {paper.iterations})")
    group.add_argument(
        "--meta-batch-size", type=POSITIVE_INT, help=f"tasks per iteration (paper: {paper.meta_batch_size})"
    )
    group.add_argument(
        "--episodes-per-task",
        type=POSITIVE_INT,
        help=f"episodes per task before and after adaptation (paper: {paper.episodes_per_task})",
    )
    group.add_argument(
        "--max-episode-steps",
        type=EPISODE_STEPS,
        help=f"episode length, 1-{MAX_EPISODE_STEPS} (paper: {paper.max_episode_steps})",
    )
    group.add_argument("--inner-lr", type=POSITIVE_FLOAT, help=f"inner step size (paper: {paper.inner_lr})")
    group.add_argument(
        "--num-inner-steps",
        type=NON_NEGATIVE_INT,
        help=f"inner steps in training (paper: {paper.num_inner_steps}); 0 trains the multi-task control (TRPO on "
        "the tasks' data without an inner step), reported after one inner step of --inner-lr like the paper's MAML "
        "(its final evaluation goes through 0-3 steps, as MAML's does)",
    )
    step_sizes = group.add_mutually_exclusive_group()
    step_sizes.add_argument(
        "--learn-inner-lr",
        action="store_true",
        default=None,
        help="meta-learn one inner step size per adapted parameter tensor and inner step, starting at --inner-lr "
        "(Meta-SGD / MAML++'s per-layer per-step rates; paper: one fixed size)",
    )
    step_sizes.add_argument(
        "--fixed-inner-lr",
        dest="learn_inner_lr",
        action="store_const",
        const=False,
        default=None,
        help="one fixed inner step size, --inner-lr (the paper's), also over a preset that learns them",
    )
    group.add_argument(
        "--no-adapt-log-std",
        dest="adapt_log_std",
        action="store_const",
        const=False,
        default=None,
        help="keep the Gaussian's log_std out of the inner step (the outer step still trains it; paper: adapted)",
    )
    group.add_argument(
        "--inner-objective",
        choices=INNER_OBJECTIVES,
        help="the inner loss the outer step differentiates through: 'reinforce' (log pi * A, the paper's) or 'lvc' "
        "(ProMP's pi / stop(pi) * A: the same inner step, with the meta-gradient term of the inner data's sampling)",
    )
    group.add_argument(
        "--adapted-tensors",
        choices=ADAPTED_TENSORS,
        help="which actor tensors the inner step adapts: 'all' (paper), 'head' (the action head and log_std, as ANIL) "
        "or 'body' (the policy MLP, the head frozen, as BOIL)",
    )
    group.add_argument(
        "--inequality-coef",
        type=NON_NEGATIVE_FLOAT,
        metavar="C",
        help="TAML's inequality penalty: subtract C times the spread of the pre-update per-task returns from the "
        "outer objective, so the initialisation does not solve some tasks alone (paper: 0, none)",
    )
    group.add_argument("--target-kl", type=POSITIVE_FLOAT, help=f"outer KL bound (paper: {paper.target_kl})")
    group.add_argument(
        "--fisher-subsample",
        type=POSITIVE_INT,
        metavar="K",
        help="the outer step's Fisher-vector products on every K-th sample of each task in every phase (the inner "
        "steps' Hessians too, at the adapted parameters of all samples), as OpenAI Baselines' TRPO uses every 5th "
        f"(the gradient and line search use all; paper: {paper.fisher_subsample})",
    )
    group.add_argument(
        "--first-order", action="store_true", default=None, help="first-order MAML (paper: second order)"
    )
    group.add_argument(
        "--baseline",
        choices=BASELINES,
        help="advantage baseline: 'value' the policy's (32, 32) value net fitted after each outer step (paper), "
        "'linear' a per-task linear feature baseline, 'fitted_value' a value MLP with a time feature fitted on "
        "each phase's data before its advantages",
    )
    group.add_argument(
        "--eval-freq",
        type=POSITIVE_INT,
        help=f"held-out evaluation every N iterations (default {paper.eval_freq})",
    )
    group.add_argument(
        "--eval-tasks", type=POSITIVE_INT, help=f"held-out tasks per evaluation (default {paper.eval_tasks})"
    )
    group.add_argument(
        "--eval-episodes-per-step",
        type=POSITIVE_INT,
        help="episodes per held-out task before each inner step and after the last in those evaluations "
        f"(default {paper.eval_episodes_per_step})",
    )
    evaluation_mode_options(group, default=None)
    protocol_option(group, default=None)
    group.add_argument(
        "--checkpoint-freq",
        type=POSITIVE_INT,
        help=f"checkpoint every N iterations (default {paper.checkpoint_freq})",
    )
    group.add_argument("--no-progress-bar", action="store_true", help="no progress bar (e.g. for batch jobs)")


def evaluation_mode_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: bool | None) -> None:
    """``--deterministic`` / ``--stochastic``: how evaluations act (into ``ExperimentConfig.deterministic_eval``)."""
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--deterministic",
        dest="deterministic_eval",
        action="store_const",
        const=True,
        default=default,
        help="evaluations report episodes acting with the adapted policies' means (the inner steps still adapt "
        "on sampled episodes)",
    )
    mode.add_argument(
        "--stochastic",
        dest="deterministic_eval",
        action="store_const",
        const=False,
        help="evaluations report the sampled episodes, as the paper's protocol does (default)",
    )


def sampling_options(parser: argparse.ArgumentParser, ray_address: bool = True, resumable: bool = True) -> None:
    """``--sampler``, ``--n-workers``, ``--ray-address``: how meta-batches are collected (never the results).

    :param ray_address: whether to add ``--ray-address`` (``campaign`` has its own: where its runs go).
    :param resumable: whether the command has a ``--resume``, with which these options may change."""
    resumes = "; allowed with --resume" if resumable else ""
    group = parser.add_argument_group(f"sampling (changes speed, never results{resumes})")
    group.add_argument(
        "--sampler",
        choices=SAMPLERS,
        default="auto",
        help="auto: worker processes with more than one worker, else in this process (default); process: worker "
        "processes; ray: Ray actors on a local Ray or a cluster (needs the 'ray' extra)",
    )
    group.add_argument(
        "--n-workers", type=POSITIVE_INT, help="worker processes or Ray actors (default: the usable cores)"
    )
    if not ray_address:
        return
    group.add_argument(
        "--ray-address",
        help="with --sampler ray: 'auto' joins the cluster `ray start` runs here, 'ray://host:port' a remote one; "
        "default: start a local Ray",
    )


def sampling_of(args: argparse.Namespace) -> Sampling:
    """The sampling that :func:`sampling_options` asked for."""
    return Sampling(args.sampler, args.n_workers, args.ray_address)


def protocol_option(parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: str | None) -> None:
    """``--protocol``: the final evaluation's protocol (into ``ExperimentConfig.protocol``)."""
    parser.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default=default,
        help="final evaluation protocol: 'ours' (each task's episodes of each step, the paper's; default) or "
        "'metaworld_plus' (adapt on 10 episodes per step, report 3 separate ones, per held-out goal, as "
        "metaworld.evaluation does but counting each task's own episodes once)",
    )


def run_directory_options(parser: argparse.ArgumentParser, what: str) -> None:
    """``--out`` (a new run directory, helped as ``what``) or ``--resume DIR``, one of them required."""
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=output_directory, help=what)
    where.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the run in DIR from its newest checkpoint, with the configuration and seed it was started "
        "with; --iterations N as well continues it to N iterations (its first iterations are those of the run so far)",
    )


def given_overrides(args: argparse.Namespace) -> dict[str, object]:
    """The configuration fields given on the command line."""
    fields = dataclasses.fields(ExperimentConfig)
    return {f.name: getattr(args, f.name) for f in fields if getattr(args, f.name, None) is not None}


def run_config(args: argparse.Namespace) -> ExperimentConfig:
    """The configuration asked for: ``--config`` (or ``--smoke``), then ``--preset``, then the options given."""
    base = with_preset(CONFIGS["smoke" if getattr(args, "smoke", False) else args.config], args.preset or "paper")
    return dataclasses.replace(base, **given_overrides(args))  # type: ignore[arg-type]


def no_video_option(parser: argparse.ArgumentParser) -> None:
    """``--no-video``: skip the adaptation videos that ``reproduce`` (and each seed of a study) renders at the end."""
    parser.add_argument(
        "--no-video",
        action="store_true",
        help="skip the adaptation videos of the held-out families at the end (they need the 'video' extra and a "
        "GL backend)",
    )


def check_env_fits(model: MAMLTRPO, env_id: str, flag: str) -> None:
    """Make the meta-env ``env_id`` (given as ``flag``) and check that ``model`` can act in it.

    :raises ValueError: naming ``flag`` and ``env_id``, if no such env is registered (with Gymnasium's nearest id
        where it finds one), or if its observation or action space is not the model's.
    :raises TypeError: if it is not a meta-env (:func:`ml10_gym.check_meta_env`).
    """
    import contextlib

    import gymnasium as gym
    from stable_baselines3.common.utils import check_for_correct_spaces

    from ml10_gym import check_meta_env

    try:
        env = gym.make(env_id)
    except gym.error.Error as error:
        raise ValueError(f"{flag} {env_id}: {error}") from error
    with contextlib.closing(env):
        try:
            check_meta_env(env)
        except TypeError as error:
            raise TypeError(f"{flag} {env_id}: {error}") from error
        try:
            check_for_correct_spaces(env, model.observation_space, model.action_space)
        except ValueError as error:
            raise ValueError(f"{flag} {env_id} does not fit the model: {error}") from error


def saved_model(path: Path, inner_lr: float | None = None) -> MAMLTRPO:
    """The model saved at ``path`` by :meth:`MAMLTRPO.save`, adapting with the fixed step size ``inner_lr`` instead of
    its own if that is given.

    :raises FileNotFoundError: if there is no file there.
    :raises ValueError: for an ``inner_lr`` with a model that learned its step sizes (it adapts with those).
    """
    from sb3_maml.maml_trpo import MAMLTRPO

    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    model = MAMLTRPO.load(path, custom_objects=None if inner_lr is None else {"inner_lr": inner_lr})
    if inner_lr is not None and model.learn_inner_lr:
        raise ValueError(
            f"{path} learned its inner step sizes (learn_inner_lr) and adapts with them: --inner-lr sets the step "
            "of a model trained with a fixed one (the paper preset's, or the multi-task control's)"
        )
    return model
