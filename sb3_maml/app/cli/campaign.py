"""``ml10-maml campaign``: run, resume, carry and publish a campaign's plan."""

from __future__ import annotations

import argparse
import contextlib
import logging
import re
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_maml.app.cli.options import POSITIVE_INT, output_directory, sampling_options

if TYPE_CHECKING:
    from sb3_maml.app.campaign.plan import Plan, RunSpec
    from sb3_maml.app.campaign.runner import Progress

DURATION = re.compile(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?")


def duration(text: str) -> float:
    """An argparse type: ``2h40m``, ``90m``, ``3600s`` or ``1h30m15s``, in seconds.

    >>> duration("2h40m")
    9600.0
    """
    match = DURATION.fullmatch(text.strip())
    if not text.strip() or match is None or not any(match.groups()):
        raise argparse.ArgumentTypeError(f"expected a duration such as 2h40m, 90m or 3600s, got {text!r}")
    hours, minutes, seconds = (int(g or 0) for g in match.groups())
    return float(3600 * hours + 60 * minutes + seconds)


def add_campaign_command(commands: argparse._SubParsersAction) -> None:
    """The ``campaign`` subcommand's parser."""
    from sb3_maml.app.campaign.runner import EXIT_UNFINISHED

    campaign = commands.add_parser(
        "campaign",
        help="a plan of arms x seeds as one resumable command (time budgets, carry folders, Ray, publishing)",
        description=textwrap.fill(
            "Run every run of PLAN (a TOML file of arms, each a preset with options over some seeds; guide: "
            "docs/guide/campaign.md) into OUT/<arm>/seed-<k>/, arms interleaved by seed. The same command again skips "
            "the finished runs and resumes each unfinished one from its newest checkpoint (or, stopped after its "
            "final evaluation, from there), bit for bit as an uninterrupted run on the same machine; a plan changed "
            "so that it would alter a started run is refused. "
            "A stop (--stop-after, --stop-at-iteration, Ctrl-C, SIGTERM) comes between two iterations of a run, "
            "with a checkpoint there.",
            100,
        ),
        epilog=textwrap.dedent(
            f"""\
            exit status: 0 every run is finished; {EXIT_UNFINISHED} stopped with runs left to do (run the same command
            again); 2 an error (said on the way out). A job scheduler's requeue or a shell loop finishes a campaign
            over many jobs:
              until ml10-maml campaign plan.toml --out runs/c --stop-after 2h40m; [ $? -ne {EXIT_UNFINISHED} ]
              do :; done
            """
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    campaign.add_argument("plan", type=Path, metavar="PLAN", help="the plan (TOML)")
    campaign.add_argument("--out", type=output_directory, required=True, help="campaign directory (one folder per arm)")
    campaign.add_argument(
        "--stop-after",
        type=duration,
        metavar="DURATION",
        help="stop at the last iteration boundary before the budget would be passed (e.g. 2h40m), exit "
        f"{EXIT_UNFINISHED} if runs are left; a run's final evaluation is not cut (leave it minutes)",
    )
    campaign.add_argument(
        "--stop-at-iteration",
        type=POSITIVE_INT,
        metavar="N",
        help="train each run to at most N iterations in this invocation (then the next run), exit "
        f"{EXIT_UNFINISHED} if runs are left",
    )
    campaign.add_argument(
        "--carry",
        type=Path,
        metavar="DIR",
        help="at the end, write into DIR what resumes the campaign on another machine (the plan, finished runs "
        "without checkpoints, each unfinished run's logs and newest checkpoint, or its results once evaluated)",
    )
    campaign.add_argument(
        "--from-carry",
        type=Path,
        metavar="DIR",
        help="first, restore into --out the runs a carry folder holds further along than --out (may be --carry's DIR)",
    )
    campaign.add_argument(
        "--publish",
        type=Path,
        metavar="PAGE",
        help="at the end, write the page of the finished runs into PAGE (e.g. docs/runs/NAME, from the repository's "
        "root): runs without checkpoints, each arm's aggregate, the arms compared, index.md",
    )
    campaign.add_argument(
        "--dry-run",
        action="store_true",
        help="check the plan and list its runs and their states; run nothing (--carry and --publish still write)",
    )
    campaign.add_argument(
        "--ray-address",
        metavar="ADDRESS",
        help="run the runs side by side as Ray tasks on this cluster ('auto': the one `ray start` runs here), each "
        "reserving --n-workers + 1 CPUs (1 with one worker) and sampling inside its task; --out must be shared "
        "storage across nodes",
    )
    campaign.add_argument("--no-progress-bar", action="store_true", help="no progress bar (e.g. for batch jobs)")
    sampling_options(campaign, ray_address=False, resumable=False)


@contextlib.contextmanager
def campaign_progress(plan: Plan, out: Path, enabled: bool) -> Iterator[Progress]:
    """A progress bar over the campaign's iterations (runs done in its postfix), and the progress function that
    moves it; logging goes above the bar."""
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    from sb3_maml.app.campaign.files import final_iterations
    from sb3_maml.app.campaign.runner import run_state

    runs = plan.runs()
    done = {spec.name: final_iterations(spec.directory(out)) for spec in runs}
    finished = {spec.name for spec in runs if run_state(spec, out) == "finished"}
    total = sum(spec.config.iterations for spec in runs)
    bar = tqdm(total=total, initial=sum(done.values()), unit="it", desc="campaign", disable=not enabled, smoothing=0)

    def progress(spec: RunSpec, iterations: int) -> None:
        name = spec.name
        bar.update(max(0, iterations - done.get(name, 0)))
        done[name] = max(iterations, done.get(name, 0))
        if iterations >= spec.config.iterations:
            finished.add(name)
        bar.set_postfix_str(f"runs {len(finished)}/{len(runs)}")

    bar.set_postfix_str(f"runs {len(finished)}/{len(runs)}")
    with logging_redirect_tqdm() if enabled else contextlib.nullcontext():
        try:
            yield progress
        finally:
            bar.close()


def run_campaign_command(args: argparse.Namespace) -> int:
    """Run the ``campaign`` subcommand; return its exit status."""
    from sb3_maml.app.campaign import carry as carrying
    from sb3_maml.app.campaign.plan import load_plan
    from sb3_maml.app.campaign.runner import Budget, check_started_runs, run_campaign, run_sequentially, run_state

    log = logging.getLogger("ml10-maml")
    if args.from_carry is not None and not args.plan.is_file():  # CARRY/plan.toml of a carry cut mid-write
        found = carrying.located_carry(args.from_carry)
        if args.plan.absolute().parent == args.from_carry.absolute():
            args.plan = found / args.plan.name
    plan = load_plan(args.plan)
    from sb3_maml.app.config import Sampling

    sampling = Sampling(args.sampler, args.n_workers)  # inside each run (--ray-address is where the runs go)
    if args.from_carry is not None:
        carrying.restore_carry(plan, args.from_carry, args.out)
    check_started_runs(plan, args.out)
    if args.dry_run:
        from sb3_maml.app.campaign.files import final_iterations

        for spec in plan.runs():
            state, length = run_state(spec, args.out), spec.config.iterations
            done = final_iterations(spec.directory(args.out)) if state == "interrupted" else length
            print(
                f"{spec.name}: {state} ({length} iterations)"
                if done == length
                else f"{spec.name}: {state} ({done} of {length} iterations)"
            )
        code = 0
    else:
        from sb3_maml.app.campaign.runner import stop_on_signals

        deadline = None if args.stop_after is None else time.monotonic() + args.stop_after
        budget = Budget(deadline, args.stop_at_iteration)
        if args.ray_address is not None:
            from sb3_maml.app.campaign.on_ray import ray_executor

            executor = ray_executor(args.ray_address)
        else:
            executor = run_sequentially
        with stop_on_signals(budget), campaign_progress(plan, args.out, not args.no_progress_bar) as progress:
            try:
                outcome = run_campaign(plan, args.out, sampling, budget, executor, progress)
            finally:
                if args.carry is not None:
                    carrying.write_carry(plan, args.out, args.carry)
        left = [name for name, state in outcome.states.items() if state != "finished"]
        log.info("campaign %s: %s", args.out, "every run finished" if not left else f"left to do: {', '.join(left)}")
        code = outcome.exit_code
    if args.dry_run and args.carry is not None:
        carrying.write_carry(plan, args.out, args.carry)
    if args.publish is not None:
        from sb3_maml.app.campaign.publish import publish

        publish(plan, args.out, args.publish)
    return code
