"""``ml10-maml compare``: studies side by side, each against a reference study, with intervals over seeds."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from sb3_maml.app.cli.options import output_directory


def add_compare_command(commands: argparse._SubParsersAction) -> None:
    """The ``compare`` subcommand's parser."""
    compare = commands.add_parser(
        "compare",
        help="studies side by side (success after 0-K steps, gains, differences from a reference study)",
        description="Read the study.json of each STUDY_DIR (written by ml10-maml study) and write comparison.json, "
        "comparison.md and comparison.png into --out: for training and held-out tasks, each study's success after "
        "0..K inner steps and the gains of the steps (t-intervals over its seeds), and with --reference each "
        "study's difference from that one (Welch intervals: the studies' models are independent). Needs the "
        "'plot' extra for the figure.",
    )
    compare.add_argument("studies", type=Path, nargs="+", metavar="STUDY_DIR", help="study directories (2 or more)")
    compare.add_argument(
        "--names",
        nargs="+",
        metavar="NAME",
        help="a name per study, in order (default: each study's preset); put it after the directories, as it takes "
        "every word that follows",
    )
    compare.add_argument(
        "--reference", metavar="NAME", help="the study the others are compared with (a name), e.g. the control"
    )
    compare.add_argument(
        "--out", type=output_directory, required=True, help="directory for comparison.json, .md and .png"
    )


def run_compare(args: argparse.Namespace) -> None:
    """Compare the studies ``args`` name and write the comparison into ``args.out``.

    :raises ValueError: if ``--names`` does not give one name per study, or for what
        :func:`~sb3_maml.app.reporting.study_comparison.compare` refuses.
    :raises FileNotFoundError: for a directory without ``study.json``.
    """
    from sb3_maml.app.reporting.study_comparison import FILES, load_study, write_comparison

    if args.names is not None and len(args.names) != len(args.studies):
        raise ValueError(f"--names gives {len(args.names)} names for {len(args.studies)} studies: give one per study")
    names = args.names or [None] * len(args.studies)
    studies = [load_study(directory, name) for directory, name in zip(args.studies, names, strict=True)]
    write_comparison(studies, args.out, args.reference)
    logging.getLogger("ml10-maml").info("wrote %s in %s", ", ".join(FILES), args.out)
    print((args.out / "comparison.md").read_text(), end="")
