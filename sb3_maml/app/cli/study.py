"""``ml10-maml study``: ``reproduce`` once per seed (resumable), then the aggregate over the seeds."""

from __future__ import annotations

import argparse
import functools
import logging
from pathlib import Path

from sb3_maml.app.cli.options import (
    POSITIVE_INT,
    given_overrides,
    no_video_option,
    number,
    output_directory,
    run_config,
    sampling_of,
    sampling_options,
    training_options,
)

NON_NEGATIVE_INT = number(int, 0)
DEFAULT_STUDY_SEEDS, SMOKE_STUDY_SEEDS = (0, 1, 2), (0, 1)


def add_study_command(commands: argparse._SubParsersAction) -> None:
    """The ``study`` subcommand's parser: the training and sampling options of ``reproduce``, and the seeds."""
    from sb3_maml.app.reporting.statistics import DEFAULT_REPS, DEFAULT_SEED

    study = commands.add_parser(
        "study",
        help="reproduce once per seed (resumable), then aggregate: mean and IQM with intervals over seeds",
        description="Run `reproduce` once per seed into OUT/seed-<k>/, one seed after another; running the same "
        "command again (or --resume OUT) keeps finished seeds and resumes an interrupted one from its checkpoint. "
        "Then aggregate the finished seeds into study.json, study.md and three figures: for training and held-out "
        "tasks after 0-3 adaptation steps, the mean success with a 95% t-interval over the seeds' means and the IQM "
        "with a 95% seed-level bootstrap (whole seeds resampled), the gain over no adaptation paired per seed, "
        "per-family means with the range over seeds (fewer than 5 seeds), the untrained baseline, the paper's "
        "numbers, and a figure of each seed's success before and after adaptation.",
    )
    where = study.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=output_directory, help="study directory (one seed-<k>/ run directory per seed)")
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
        help=f"seed-bootstrap replicates of the IQM's interval (default {DEFAULT_REPS}); with up to 4 seeds every "
        "ordered resample of the seeds is used instead (exact)",
    )
    study.add_argument(
        "--bootstrap-seed", type=int, default=DEFAULT_SEED, help=f"seed of the bootstrap (default {DEFAULT_SEED})"
    )
    training_options(study, seed_help="not for a study (refused): give its seeds with --seeds")
    sampling_options(study)
    no_video_option(study)
    study.set_defaults(seed=None)  # a study takes --seeds; --seed is refused in run_study


def run_study(args: argparse.Namespace) -> None:
    """Run, resume or only aggregate a study, as ``args`` say.

    :raises ValueError: for options that do not go together (``--seed``, or overrides with ``--aggregate`` or
        ``--resume``).
    """
    from sb3_maml.app import study
    from sb3_maml.app.reporting.study_report import aggregate

    log = logging.getLogger("ml10-maml")
    if args.seed is not None:
        raise ValueError(f"a study takes --seeds K [K ...], not --seed; got --seed {args.seed}")
    overrides = given_overrides(args)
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
        config, out = run_config(args), args.out
        seeds = args.seeds or list(SMOKE_STUDY_SEEDS if args.smoke else DEFAULT_STUDY_SEEDS)
    sampling = sampling_of(args)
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
