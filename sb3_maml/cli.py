"""``ml10-maml``: train, evaluate, reproduce the paper's experiment, and plot a run.

ml10-maml reproduce --out runs/paper            # the whole experiment (paper configuration)
ml10-maml reproduce --out runs/smoke --smoke    # the same pipeline in a few minutes
ml10-maml train --out runs/a --iterations 50 --inner-lr 0.05
ml10-maml evaluate runs/a/model.zip --out runs/a
ml10-maml plot runs/a
ml10-maml study --seeds 0 1 2 --out runs/study  # reproduce per seed, then IQM/mean with 95% intervals
ml10-maml study --aggregate runs/study          # aggregate again (also of runs made elsewhere)
ml10-maml video runs/a/model.zip --family door-close --out runs/a/videos
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import logging
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

from ml10_gym import MAX_EPISODE_STEPS
from sb3_maml.baselines import BASELINES
from sb3_maml.evaluation import PROTOCOLS
from sb3_maml.experiment import CONFIGS, PRESETS, SAMPLERS, ExperimentConfig, Sampling, with_preset
from sb3_maml.reporting.run_figures import RUN_FIGURES, figure_lines

EXAMPLES = __doc__.split("\n\n", 1)[1] if __doc__ else ""
FIGURES_EPILOG = "figures of a run directory (each drawn where its data is there):\n" + "\n".join(
    textwrap.fill(line, 100, initial_indent="  ", subsequent_indent="      ", break_on_hyphens=False)
    for line in figure_lines()
)


def _number(kind: type, low: float, high: float | None = None, above_low: bool = False) -> Callable[[str], float]:
    """An argparse type: ``kind`` in [low, high] (or (low, high] with ``above_low``), with a clear message."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if (value <= low if above_low else value < low) or (high is not None and value > high):
            bound = f"> {low}" if above_low else f">= {low}"
            raise argparse.ArgumentTypeError(f"must be {bound}{'' if high is None else f' and <= {high}'}, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


POSITIVE_INT = _number(int, 1)
POSITIVE_FLOAT = _number(float, 0.0, above_low=True)
EPISODE_STEPS = _number(int, 1, MAX_EPISODE_STEPS)


def _training_options(parser: argparse.ArgumentParser) -> None:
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
        f"what won the baseline comparison ({', '.join(f'{k}={v}' for k, v in PRESETS['tuned'].items())}); "
        "options given as well override it",
    )
    group.add_argument("--seed", type=int, default=0, help="seed of training and evaluation (default 0)")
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
    group.add_argument("--num-inner-steps", type=POSITIVE_INT, help=f"inner steps (paper: {paper.num_inner_steps})")
    group.add_argument("--target-kl", type=POSITIVE_FLOAT, help=f"outer KL bound (paper: {paper.target_kl})")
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
        "--eval-episodes",
        type=POSITIVE_INT,
        help=f"episodes per held-out task and adaptation step in those evaluations (default {paper.eval_episodes})",
    )
    _evaluation_mode_options(group, default=None)
    _protocol_option(group, default=None)
    group.add_argument(
        "--checkpoint-freq",
        type=POSITIVE_INT,
        help=f"checkpoint every N iterations (default {paper.checkpoint_freq})",
    )
    group.add_argument("--no-progress-bar", action="store_true", help="no progress bar (e.g. for batch jobs)")


def _evaluation_mode_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: bool | None) -> None:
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


def _sampling_options(parser: argparse.ArgumentParser) -> None:
    """``--sampler``, ``--n-workers``, ``--ray-address``: how meta-batches are collected (never the results)."""
    group = parser.add_argument_group("sampling (changes speed, never results; allowed with --resume)")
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
    group.add_argument(
        "--ray-address",
        help="with --sampler ray: 'auto' joins the cluster `ray start` runs here, 'ray://host:port' a remote one; "
        "default: start a local Ray",
    )


def _sampling(args: argparse.Namespace) -> Sampling:
    return Sampling(args.sampler, args.n_workers, args.ray_address)


def _protocol_option(parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: str | None) -> None:
    """``--protocol``: the final evaluation's protocol (into ``ExperimentConfig.protocol``)."""
    parser.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default=default,
        help="final evaluation protocol: 'ours' (each task's episodes of each step, the paper's; default) or "
        "'metaworld_plus' (adapt on 10 episodes per step, report 3 separate ones, per held-out goal, as "
        "metaworld.evaluation does but counting each task's own episodes once)",
    )


def _run_directory_options(parser: argparse.ArgumentParser, what: str) -> None:
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=Path, help=what)
    where.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the run in DIR from its newest checkpoint, with the configuration and seed it was started with",
    )


def _overrides(args: argparse.Namespace) -> dict[str, object]:
    """The configuration fields given on the command line."""
    fields = dataclasses.fields(ExperimentConfig)
    return {f.name: getattr(args, f.name) for f in fields if getattr(args, f.name, None) is not None}


def _config(args: argparse.Namespace) -> ExperimentConfig:
    base = with_preset(CONFIGS["smoke" if getattr(args, "smoke", False) else args.config], args.preset or "paper")
    return dataclasses.replace(base, **_overrides(args))  # type: ignore[arg-type]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ml10-maml",
        description="MAML-TRPO on Meta-World ML10: the paper's experiment and its parts.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    train = commands.add_parser(
        "train",
        help="meta-train, with held-out evaluations, checkpoints and logs in --out",
        description="Meta-train MAML-TRPO on ML10's training families.",
    )
    _run_directory_options(train, "run directory (logs, checkpoints, model.zip)")
    _training_options(train)
    _sampling_options(train)

    reproduce = commands.add_parser(
        "reproduce",
        help=f"the paper's whole experiment: train, evaluate, {len(RUN_FIGURES)} figures, tables",
        description=textwrap.fill(
            "Train with the paper's configuration, evaluate held-out adaptation over 0-3 steps against an "
            "untrained baseline, and write the figures below, results.json and results.md into --out.",
            100,
        ),
        epilog=FIGURES_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _run_directory_options(reproduce, "run directory")
    reproduce.add_argument("--smoke", action="store_true", help="the same pipeline on a tiny budget (a few minutes)")
    _training_options(reproduce)
    _sampling_options(reproduce)
    _video_options_of_reproduce(reproduce)

    evaluate = commands.add_parser(
        "evaluate",
        help="held-out adaptation of a saved model over 0-3 steps, with the untrained baseline",
        description=textwrap.fill(
            "Adapt a saved model to held-out tasks for 0..K steps, beside an untrained baseline of the same "
            "architecture; write final_evaluation.json and the figures below that it allows into --out.",
            100,
        ),
        epilog=FIGURES_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _evaluate_options(evaluate)
    _sampling_options(evaluate)
    _protocol_option(evaluate, default="ours")

    plot = commands.add_parser(
        "plot",
        help="remake figures and tables from a run directory's logs",
        description=textwrap.fill(
            "Remake the figures below, results.json and results.md from the logs in RUN_DIR (a finished or an "
            "interrupted run: a figure whose data is missing is skipped, and results.md says so).",
            100,
        ),
        epilog=FIGURES_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    plot.add_argument("run_dir", type=Path, help="a directory written by train, reproduce or evaluate")
    _add_study_command(commands)
    _video_command(commands)
    return parser


def _video_options_of_reproduce(reproduce: argparse.ArgumentParser) -> None:
    reproduce.add_argument(
        "--no-video",
        action="store_true",
        help="skip the adaptation videos of the held-out families at the end (they need the 'video' extra and a "
        "GL backend)",
    )


def _video_command(commands: argparse._SubParsersAction) -> None:
    video = commands.add_parser(
        "video",
        help="render a held-out task's episode before and after adaptation, side by side (mp4 and gif)",
        description="Adapt a saved model to one held-out task and render the episode before adaptation and after K "
        "inner steps side by side, each under a caption (family, k, return, success and its first step); write "
        "<family>.mp4 and <family>.gif into --out. Needs the 'video' extra.",
    )
    video.add_argument("model", type=Path, help="a model saved by MAMLTRPO.save (e.g. runs/a/model.zip)")
    which = video.add_mutually_exclusive_group(required=True)
    which.add_argument("--family", help="an ML10 family, e.g. door-close")
    which.add_argument("--all-families", action="store_true", help="one video per held-out family")
    video.add_argument("--task", type=_number(int, 0, 49), default=0, help="goal variation 0-49 (default 0)")
    video.add_argument("--steps", type=POSITIVE_INT, help="inner steps of the adapted panel (default: the model's)")
    video.add_argument("--out", type=Path, required=True, help="directory for the mp4 and gif files")
    video.add_argument("--seed", type=int, default=0, help="seed of adaptation and rendered episodes (default 0)")
    video.add_argument(
        "--max-episode-steps", type=EPISODE_STEPS, default=150, help="episode length (default 150, the paper's)"
    )
    video.add_argument("--size", type=_number(int, 32, 1024), default=224, help="panel size in pixels (default 224)")


def _video(args: argparse.Namespace) -> None:
    from sb3_maml.maml_trpo import MAMLTRPO
    from sb3_maml.video import adaptation_video, held_out_videos

    if not args.model.is_file():
        raise FileNotFoundError(f"no model file at {args.model}")
    model = MAMLTRPO.load(args.model)
    options = {
        "task_index": args.task,
        "steps": args.steps,
        "seed": args.seed,
        "max_episode_steps": args.max_episode_steps,
        "size": args.size,
    }
    videos = (
        held_out_videos(model, args.out, **options)
        if args.all_families
        else [adaptation_video(model, args.family, args.out, **options)]
    )
    for video in videos:
        print(video.mp4, video.gif, "  ".join(" ".join(e.caption()) for e in video.episodes))


def _evaluate_options(evaluate: argparse.ArgumentParser) -> None:
    """``ml10-maml evaluate``'s options; their defaults are the paper configuration's final evaluation."""
    paper = CONFIGS["paper"]
    evaluate.add_argument("model", type=Path, help="a model saved by MAMLTRPO.save (e.g. runs/a/model.zip)")
    evaluate.add_argument("--out", type=Path, required=True, help="directory for final_evaluation.json and figures")
    evaluate.add_argument(
        "--env", default=paper.eval_env, help=f"held-out meta-env id (default {paper.eval_env}, the paper's)"
    )
    for flag, default, what in (
        ("--adaptation-steps", paper.final_adaptation_steps, "gradient steps"),
        ("--episodes", paper.eval_episodes, "episodes per task and step"),
        ("--tasks", paper.final_test_tasks, "held-out tasks"),
    ):
        evaluate.add_argument(flag, type=POSITIVE_INT, default=default, help=f"{what} (default {default}, the paper's)")
    evaluate.add_argument(
        "--max-episode-steps",
        type=EPISODE_STEPS,
        default=paper.max_episode_steps,
        help=f"episode length, 1-{MAX_EPISODE_STEPS} (default {paper.max_episode_steps}, the paper's)",
    )
    evaluate.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    _evaluation_mode_options(evaluate, default=paper.deterministic_eval)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    log = logging.getLogger("ml10-maml")
    try:
        if args.command == "plot":
            from sb3_maml.reporting.report import make_report

            results = make_report(args.run_dir)
            log.info("wrote %s and results.md/json in %s", ", ".join(results["figures"]), args.run_dir)
        elif args.command == "evaluate":
            _evaluate(args)
        elif args.command == "study":
            _study(args)
        elif args.command == "video":
            _video(args)
        else:
            from sb3_maml import experiment

            resume = args.resume is not None
            overrides = _overrides(args)
            if resume and (overrides or getattr(args, "smoke", False)):
                raise ValueError(
                    f"--resume continues a run with the configuration it was started with; drop "
                    f"{', '.join('--' + k.replace('_', '-') for k in overrides) or '--smoke'}"
                )
            if resume:
                config, seed = experiment.load_run(args.resume)
                experiment.newest_checkpoint(args.resume / "checkpoints")  # fail now, not after set-up
                out = args.resume
            else:
                config, seed, out = _config(args), args.seed, args.out
            progress, sampling = not args.no_progress_bar, _sampling(args)
            if args.command == "train":
                experiment.train(out, config, seed, progress_bar=progress, resume=resume, sampling=sampling)
            else:
                experiment.reproduce(
                    out, config, seed, progress, resume=resume, video=not args.no_video, sampling=sampling
                )
    except (FileNotFoundError, ValueError, TypeError, ImportError, RuntimeError) as error:
        log.error("%s", error)
        return 2
    return 0


def _evaluate(args: argparse.Namespace) -> None:
    from sb3_maml.experiment import final_evaluation
    from sb3_maml.maml_trpo import MAMLTRPO
    from sb3_maml.reporting.report import make_report

    if not args.model.is_file():
        raise FileNotFoundError(f"no model file at {args.model}")
    model = MAMLTRPO.load(args.model)
    _sampling(args).apply(model)
    config = dataclasses.replace(
        CONFIGS["paper"],
        eval_env=args.env,
        final_adaptation_steps=args.adaptation_steps,
        eval_episodes=args.episodes,
        final_test_tasks=args.tasks,
        max_episode_steps=args.max_episode_steps,
        num_inner_steps=model.num_inner_steps,
        deterministic_eval=args.deterministic_eval,
        protocol=args.protocol,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    final_evaluation(model, args.out, config, args.seed, include_train=False)
    make_report(args.out)


# ml10-maml study ---------------------------------------------------------------------------------------

NON_NEGATIVE_INT = _number(int, 0)
DEFAULT_STUDY_SEEDS, SMOKE_STUDY_SEEDS = (0, 1, 2), (0, 1)


def _add_study_command(commands: argparse._SubParsersAction) -> None:
    from sb3_maml.reporting.statistics import DEFAULT_REPS, DEFAULT_SEED

    study = commands.add_parser(
        "study",
        help="reproduce once per seed (resumable), then aggregate: IQM and mean with 95%% intervals",
        description="Run `reproduce` once per seed into OUT/seed-<k>/, one seed after another; running the same "
        "command again (or --resume OUT) keeps finished seeds and resumes an interrupted one from its checkpoint. "
        "Then aggregate the finished seeds into study.json, study.md and two figures: for training and held-out "
        "tasks after 0-3 adaptation steps, the IQM and mean success with 95% stratified-bootstrap intervals "
        "(rliable), the gain over no adaptation, per-family means, the untrained baseline and the paper's numbers.",
    )
    where = study.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=Path, help="study directory (one seed-<k>/ run directory per seed)")
    where.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the study in DIR with the configuration and seeds it was started with",
    )
    where.add_argument(
        "--aggregate",
        type=Path,
        nargs="+",
        metavar="DIR",
        help="only aggregate: study directories or run directories (finished runs count, others are listed)",
    )
    study.add_argument(
        "--seeds",
        type=NON_NEGATIVE_INT,
        nargs="+",
        metavar="K",
        help=f"seeds to run (default {' '.join(map(str, DEFAULT_STUDY_SEEDS))}; "
        f"with --smoke {' '.join(map(str, SMOKE_STUDY_SEEDS))})",
    )
    study.add_argument(
        "--into",
        type=Path,
        metavar="DIR",
        help="with --aggregate: where study.json, study.md and the figures go (default: the first DIR)",
    )
    study.add_argument(
        "--smoke", action="store_true", help="two seeds on the smoke budget (about a minute per seed on 2 cores)"
    )
    study.add_argument(
        "--bootstrap-reps",
        type=POSITIVE_INT,
        default=DEFAULT_REPS,
        help=f"bootstrap replications of the intervals (default {DEFAULT_REPS})",
    )
    study.add_argument(
        "--bootstrap-seed", type=int, default=DEFAULT_SEED, help=f"seed of the bootstrap (default {DEFAULT_SEED})"
    )
    _training_options(study)
    _sampling_options(study)
    _video_options_of_reproduce(study)
    study.set_defaults(seed=None)  # a study takes --seeds; --seed is refused in _study
    for action in study._actions:
        if action.dest == "seed":
            action.help = "not for a study (refused): give its seeds with --seeds"


def _study(args: argparse.Namespace) -> None:
    from sb3_maml import study
    from sb3_maml.reporting.study_report import aggregate

    log = logging.getLogger("ml10-maml")
    if args.seed is not None:
        raise ValueError(f"a study takes --seeds K [K ...], not --seed; got --seed {args.seed}")
    overrides = _overrides(args)
    if args.aggregate is not None:
        given = [f"--{k.replace('_', '-')}" for k in overrides] + (["--seeds"] if args.seeds else [])
        given += ["--smoke"] if args.smoke else []
        if given:
            raise ValueError(f"--aggregate only aggregates finished runs; drop {', '.join(given)}")
        into = args.into or args.aggregate[0]
        aggregate(args.aggregate, into, reps=args.bootstrap_reps, seed=args.bootstrap_seed)
        log.info("wrote study.json and study.md in %s", into)
        return
    if args.into is not None:
        raise ValueError("--into goes with --aggregate; a study writes its aggregate into --out")
    if args.resume is not None:
        if overrides or args.smoke or args.seeds:
            given = [f"--{k.replace('_', '-')}" for k in overrides] + (["--smoke"] if args.smoke else [])
            raise ValueError(
                "--resume continues a study with the configuration and seeds it was started with; drop "
                + ", ".join(given + (["--seeds"] if args.seeds else []))
            )
        config, seeds = study.load_study(args.resume)
        out = args.resume
    else:
        config, out = _config(args), args.out
        seeds = args.seeds or list(SMOKE_STUDY_SEEDS if args.smoke else DEFAULT_STUDY_SEEDS)
    sampling = _sampling(args)
    if sampling.backend == "ray":
        # The hook for side-by-side seeds is study.run_study's executor; until a Ray executor exists the
        # seeds run one after another (each one's sampling on Ray).
        log.info("--sampler ray: seeds run one after another; each seed samples on Ray")
    study.run_study(
        out,
        seeds,
        config,
        progress_bar=not args.no_progress_bar,
        executor=functools.partial(study.run_sequentially, sampling=sampling, video=not args.no_video),
        reps=args.bootstrap_reps,
        bootstrap_seed=args.bootstrap_seed,
    )
    log.info("wrote study.json and study.md in %s", out)


if __name__ == "__main__":
    sys.exit(main())
