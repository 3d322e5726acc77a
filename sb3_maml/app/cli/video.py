"""``ml10-maml video``: a held-out task's episode before and after adaptation, side by side."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_maml.app.cli.options import EPISODE_STEPS, POSITIVE_INT, SEED, number, output_directory, saved_model


def add_video_command(commands: argparse._SubParsersAction) -> None:
    """The ``video`` subcommand's parser."""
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
    video.add_argument("--task", type=number(int, 0, 49), default=0, help="goal variation 0-49 (default 0)")
    video.add_argument("--steps", type=POSITIVE_INT, help="inner steps of the adapted panel (default: the model's)")
    video.add_argument("--out", type=output_directory, required=True, help="directory for the mp4 and gif files")
    video.add_argument("--seed", type=SEED, default=0, help="seed of adaptation and rendered episodes (default 0)")
    video.add_argument(
        "--max-episode-steps", type=EPISODE_STEPS, default=150, help="episode length (default 150, the paper's)"
    )
    video.add_argument("--size", type=number(int, 32, 1024), default=224, help="panel size in pixels (default 224)")


def run_video(args: argparse.Namespace) -> None:
    """Render the videos ``args`` ask for and list each file with its captions."""
    from sb3_maml.app.video import adaptation_video, held_out_videos

    model = saved_model(args.model)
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
