"""``ml10-maml``: train, evaluate, reproduce the paper's experiment, and plot a run.

ml10-maml reproduce --out runs/paper            # the whole experiment (paper configuration)
ml10-maml reproduce --out runs/smoke --smoke    # the same pipeline in a few minutes
ml10-maml train --out runs/a --iterations 50 --inner-lr 0.05
ml10-maml evaluate runs/a/model.zip --out runs/a
ml10-maml plot runs/a
ml10-maml study --seeds 0 1 2 --out runs/study  # reproduce per seed, then IQM/mean with 95% intervals
ml10-maml study --aggregate runs/study          # aggregate again (also of runs made elsewhere)
ml10-maml video runs/a/model.zip --family door-close --out runs/a/videos
ml10-maml compare runs/study runs/control --reference multitask --out runs/compared  # studies side by side
ml10-maml campaign plan.toml --out runs/c --stop-after 2h40m  # arms x seeds, resumable; exit 3: run it again
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

from ml10_gym import MAX_EPISODE_STEPS
from sb3_maml.app.cli.campaign import add_campaign_command, run_campaign_command
from sb3_maml.app.cli.compare import add_compare_command, run_compare
from sb3_maml.app.cli.options import (
    POSITIVE_FLOAT,
    POSITIVE_INT,
    SEED,
    check_env_fits,
    evaluation_mode_options,
    given_overrides,
    no_video_option,
    output_directory,
    protocol_option,
    run_config,
    run_directory_options,
    sampling_of,
    sampling_options,
    saved_model,
    training_options,
)
from sb3_maml.app.cli.study import add_study_command, run_study
from sb3_maml.app.cli.video import add_video_command, run_video
from sb3_maml.app.config import CONFIGS
from sb3_maml.app.provenance import package_version
from sb3_maml.app.reporting.run_figures import RUN_FIGURES, figure_lines

EXAMPLES = __doc__.split("\n\n", 1)[1] if __doc__ else ""
FIGURES_EPILOG = "figures of a run directory (each drawn where its data is there):\n" + "\n".join(
    textwrap.fill(line, 100, initial_indent="  ", subsequent_indent="      ", break_on_hyphens=False)
    for line in figure_lines()
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ml10-maml",
        description="MAML-TRPO on Meta-World ML10: the paper's experiment and its parts.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    train = commands.add_parser(
        "train",
        help="meta-train, with held-out evaluations, checkpoints and logs in --out",
        description="Meta-train MAML-TRPO on ML10's training families.",
    )
    run_directory_options(train, "run directory (logs, checkpoints, model.zip)")
    training_options(train)
    sampling_options(train)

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
    run_directory_options(reproduce, "run directory")
    reproduce.add_argument("--smoke", action="store_true", help="the same pipeline on a tiny budget (a few minutes)")
    training_options(reproduce)
    sampling_options(reproduce)
    no_video_option(reproduce)

    evaluate = commands.add_parser(
        "evaluate",
        help="held-out (and training, --train-env) adaptation of a saved model over 0-3 steps, with the untrained "
        "baseline",
        description=textwrap.fill(
            "Adapt a saved model to held-out tasks (and with --train-env to training tasks) for 0..K steps, beside "
            "an untrained baseline of the same architecture; write final_evaluation.json and the figures below that "
            "it allows into --out.",
            100,
        ),
        epilog=FIGURES_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _evaluate_options(evaluate)
    sampling_options(evaluate, resumable=False)
    protocol_option(evaluate, default="ours")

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
    add_study_command(commands)
    add_compare_command(commands)
    add_campaign_command(commands)
    add_video_command(commands)
    return parser


def _evaluate_options(evaluate: argparse.ArgumentParser) -> None:
    """``ml10-maml evaluate``'s options; their defaults are the paper configuration's final evaluation."""
    paper = CONFIGS["paper"]
    evaluate.add_argument("model", type=Path, help="a model saved by MAMLTRPO.save (e.g. runs/a/model.zip)")
    evaluate.add_argument(
        "--out", type=output_directory, required=True, help="directory for final_evaluation.json and figures"
    )
    evaluate.add_argument(
        "--env",
        default=paper.eval_env,
        help=f"held-out meta-env id, recorded as the held-out split (default {paper.eval_env}, the paper's; the "
        "meta-env the model's run trained on goes to --train-env)",
    )
    evaluate.add_argument(
        "--train-env",
        metavar="ID",
        help="also adapt on this meta-env's tasks, recorded as the training split as reproduce's final evaluation "
        f"records it (e.g. {paper.env}), so that the directory aggregates with ml10-maml study --aggregate into a "
        "study of both splits (default: held-out tasks only)",
    )
    for flag, default, what in (
        ("--num-inner-steps", paper.final_num_inner_steps, "inner steps"),
        ("--episodes-per-step", paper.eval_episodes_per_step, "episodes per task and step"),
        ("--tasks", paper.final_test_tasks, "held-out tasks"),
    ):
        evaluate.add_argument(flag, type=POSITIVE_INT, default=default, help=f"{what} (default {default}, the paper's)")
    evaluate.add_argument(
        "--train-tasks",
        type=POSITIVE_INT,
        help=f"training tasks, with --train-env (default {paper.final_train_tasks}, the paper's)",
    )
    evaluate.add_argument(
        "--max-episode-steps",
        type=POSITIVE_INT,
        help=f"episode length, 1-{MAX_EPISODE_STEPS} on ML10's meta-envs (Metaworld's limit), any length >= 1 on "
        f"a meta-env of your own (default: --env's registered one, {paper.max_episode_steps} for ML10's ids, the "
        "paper's)",
    )
    evaluate.add_argument("--seed", type=SEED, default=0, help="evaluation seed (default 0)")
    evaluate.add_argument(
        "--inner-lr",
        type=POSITIVE_FLOAT,
        help="adapt with inner steps of this fixed size instead of the one the model was trained with (and the "
        "untrained baseline too), e.g. to give the multi-task control a step size of its own, chosen on training "
        "tasks (--train-env); not for a model that learned its step sizes (default: the model's)",
    )
    evaluation_mode_options(evaluate, default=paper.deterministic_eval)
    evaluate.add_argument(
        "--metaworld-evaluator",
        action="store_true",
        help="also score the model with Metaworld's own metalearning_evaluation with Meta-World+'s settings "
        "(sb3_maml.app.metaworld_evaluator.META_WORLD_PLUS: its envs, goals and episodes; mean actions; after the "
        "model's trained steps, at --inner-lr if given) on episodes of --max-episode-steps (Meta-World+'s: 500), "
        "into metaworld_evaluation.json and results.md beside the evaluation's own count",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``ml10-maml``: the exit status (0 done, 2 an error it explains, 3 a campaign left unfinished, 1 a reader of
    its output that went away, as ``ml10-maml campaign ... --dry-run | head`` does)."""
    try:
        status = _main(argv)
        sys.stdout.flush()  # what is still buffered for a reader that went away fails here, not at exit
        return status
    except BrokenPipeError:  # the reader of stdout closed it: stop quietly, as shell tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's flush at exit would fail again
        return 1


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's INFO at import: "No OpenGL_accelerate"
    log = logging.getLogger("ml10-maml")
    try:
        if args.command == "plot":
            from sb3_maml.app.reporting.report import make_report

            results = make_report(args.run_dir)
            log.info("wrote %s and results.md/json in %s", ", ".join(results["figures"]), args.run_dir)
        elif args.command == "evaluate":
            _evaluate(args)
        elif args.command == "study":
            run_study(args)
        elif args.command == "video":
            run_video(args)
        elif args.command == "compare":
            run_compare(args)
        elif args.command == "campaign":
            return run_campaign_command(args)
        else:
            from sb3_maml.app import experiment

            resume = args.resume is not None
            overrides = given_overrides(args)
            fixed = [k for k in overrides if k != "iterations"]
            if resume and (fixed or getattr(args, "smoke", False)):
                raise ValueError(
                    f"--resume continues a run with the configuration it was started with (--iterations may "
                    f"change its length); drop {', '.join('--' + k.replace('_', '-') for k in fixed) or '--smoke'}"
                )
            if resume:
                config, seed = experiment.load_run(args.resume)
                if args.iterations is not None:
                    config = dataclasses.replace(config, iterations=args.iterations)
                out = args.resume
            else:
                config, seed, out = run_config(args), args.seed, args.out
                experiment.refuse_a_run_directory(out)
            progress, sampling = not args.no_progress_bar, sampling_of(args)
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
    import gymnasium as gym

    from sb3_maml.app.experiment import evaluated_model, final_evaluation
    from sb3_maml.app.metaworld_evaluator import OUR_ENVS, write_metaworld_evaluation
    from sb3_maml.app.reporting.report import make_report

    if args.train_tasks is not None and args.train_env is None:
        raise ValueError("--train-tasks goes with --train-env (the training tasks' meta-env); give both or neither")

    model = saved_model(args.model, args.inner_lr)
    record = evaluated_model(model, args.model)
    trained = (record["run"] or {}).get("config", {})
    if trained.get("env") not in (None, trained.get("eval_env")) and args.env == trained["env"]:
        raise ValueError(
            f"--env {args.env} is the meta-env this model was trained on (its run's config.json), and --env's tasks "
            f"are recorded as the held-out split; adapt on training tasks with --train-env {args.env}, beside the "
            f"held-out --env (its run held out {trained.get('eval_env')})"
        )
    sampling_of(args).apply(model)
    metaworld_split = OUR_ENVS["test"] if args.metaworld_evaluator else None  # the families Metaworld's evaluator uses
    for flag, env_id in (
        ("--env", args.env),
        ("--train-env", args.train_env),
        ("--metaworld-evaluator", metaworld_split),
    ):
        if env_id is not None:
            check_env_fits(model, env_id, flag)  # before the first evaluation, which the second's error would lose
    registered = gym.spec(args.env.split(":")[-1]).max_episode_steps  # "module:id": check_env_fits imported it
    length = args.max_episode_steps or registered or CONFIGS["paper"].max_episode_steps
    config = dataclasses.replace(
        CONFIGS["paper"],
        eval_env=args.env,
        env=args.train_env or args.env,
        final_num_inner_steps=args.num_inner_steps,
        eval_episodes_per_step=args.episodes_per_step,
        final_test_tasks=args.tasks,
        final_train_tasks=args.train_tasks or CONFIGS["paper"].final_train_tasks,
        max_episode_steps=length,
        num_inner_steps=model.num_inner_steps,
        deterministic_eval=args.deterministic_eval,
        protocol=args.protocol,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    if args.metaworld_evaluator:
        write_metaworld_evaluation(model, args.out, length, args.seed)
    final_evaluation(model, args.out, config, args.seed, args.train_env is not None, model_record=record)
    make_report(args.out)
