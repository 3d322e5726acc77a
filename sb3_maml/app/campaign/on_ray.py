"""A campaign's runs side by side on a Ray cluster: each run is one Ray task that reserves its own CPUs.

A task reserves ``n_workers + 1`` CPUs (the learner and its sampling workers; 1 with ``n_workers=1``, which samples
in the task's own process) and runs :func:`~sb3_maml.app.campaign.runner.execute_run` there, with the existing
samplers. Its results land in the campaign's ``--out``, which must be a folder that every node sees (shared
storage) for more than one node: each run writes only into its own directory, so the runs are exactly those of
the same campaign run on one machine. A run that continues another waits for that run's task. A time budget
travels with each task; Ctrl-C cancels the tasks, whose runs then resume from their newest checkpoints.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from sb3_maml.app.campaign.plan import RunSpec
from sb3_maml.app.campaign.runner import Budget, Executor, Progress, RunState, execute_run, run_state
from sb3_maml.app.config import Sampling

logger = logging.getLogger(__name__)


def run_cpus(sampling: Sampling) -> int:
    """The CPUs a run's task reserves: its sampling workers and the learner (1 when it samples in-process)."""
    workers = sampling.n_workers or 1
    return 1 if workers == 1 else workers + 1


def _run_task(
    spec: RunSpec,
    out: str,
    sampling: Sampling,
    deadline_epoch: float | None,
    stop_at_iteration: int | None,
    video: bool,
    *after: Any,  # the states of the runs this one waits for (Ray passes their results once they are done)
) -> RunState:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    deadline = None if deadline_epoch is None else time.monotonic() + (deadline_epoch - time.time())
    return execute_run(spec, Path(out), sampling, Budget(deadline, stop_at_iteration), video)


def ray_executor(address: str | None) -> Executor:
    """An executor that runs each run as a Ray task on the cluster at ``address`` (``"auto"``: the one ``ray start``
    runs here; None: a local Ray started for the campaign)."""

    def execute(
        runs: list[RunSpec], out: Path, sampling: Sampling, budget: Budget, video: bool, progress: Progress | None
    ) -> dict[str, RunState]:
        import ray

        if sampling.backend == "ray":
            raise ValueError("on Ray, each run samples inside its own task: give --sampler auto or process")
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, logging_level=logging.WARNING)
        task = ray.remote(_run_task)
        deadline = None if budget.deadline is None else time.time() + (budget.deadline - time.monotonic())
        refs: dict[str, Any] = {}
        for spec in runs:
            if run_state(spec, out) == "finished":
                continue
            source = refs.get(f"{spec.continue_from}/seed-{spec.seed}")
            waits = [] if source is None else [source]
            refs[spec.name] = task.options(num_cpus=run_cpus(sampling), name=spec.name).remote(
                spec, str(out.absolute()), sampling, deadline, budget.stop_at_iteration, video, *waits
            )
        logger.info("%d run(s) submitted to Ray, %d CPU(s) each", len(refs), run_cpus(sampling))
        states: dict[str, RunState] = {}
        try:
            for name, ref in refs.items():
                states[name] = ray.get(ref)
                logger.info("%s: %s (Ray)", name, states[name])
        except KeyboardInterrupt:
            for ref in refs.values():
                ray.cancel(ref)
            raise
        return states

    return execute
