"""The multi-process sampler: worker processes that each step a share of the meta-batch's tasks.

How workers start, and why. Each worker is a fresh interpreter running ``python -m sb3_maml.sampling.worker``
(:mod:`sb3_maml.sampling.worker`), connected to this process by a socket pair. Multiprocessing's
``spawn`` and ``forkserver`` start methods re-import the user's ``__main__`` in every child: a script without an
``if __name__ == "__main__":`` guard then fails in the child's bootstrapping phase (and ``python -c``,
``python - < file`` and notebooks behave differently again). ``fork`` avoids that but copies a process that
may hold threads and locks (torch's pool, a tensorboard writer, a progress bar), which can deadlock the child and
is deprecated for multi-threaded processes from Python 3.12. Our own entry point imports only this package, so the
same code path works in a guarded or unguarded script, ``python -c``, stdin, pytest and Jupyter/IPython kernels.
What the workers need of the user's code travels in the pickled env factory: cloudpickle sends classes and
functions of ``__main__`` by value, and the parent's ``sys.path`` is installed before unpickling, so modules next
to the script import as they do in the parent. The workers get their own session, so a Ctrl-C in a terminal
reaches only the parent, which stops them.

Workers start on the first ``collect`` and live across iterations. Each builds its envs from the factory and holds
a copy of the policy architecture; per call only the tasks, the per-task parameters and a seed travel, and the
rollouts come back. Inside a worker, tasks are stepped together by :class:`~sb3_maml.sampling.local.LocalSampler`
(one env per task, the policy batched over them), the same code as the in-process sampler.

Task i of a call draws from streams seeded ``seed + i`` wherever it runs, so the rollouts do not depend on the
number of workers. SB3 callbacks see the same sequence of ``on_step`` calls as with the in-process sampler (one
per vectorised step of ``len(tasks)`` envs, with the infos the envs gave), recorded in the workers and replayed
once the phase's rollouts have arrived (:class:`~sb3_maml.sampling.base.RecordedSteps`).

Faults: a worker that cannot start (its bootstrapping raises, its factory cannot be unpickled, imported or
called, or it dies as it is sent its payload) is tried ``start_tries`` times, then :class:`SamplerError` carries its
own traceback. A worker that dies or hangs (no reply within ``timeout``) mid-collection, or that died while idle
between two collections (its connection is closed when its next request is sent), is restarted and its tasks
collected again from the same streams, at most ``max_restarts`` times per call. An exception in the parent during a
collection (Ctrl-C, even in the middle of sending a request) stops the workers it was talking to, whose connection
may hold half a message; the next ``collect`` starts them afresh (not counted as restarts), without waiting for a
timeout.
"""

from __future__ import annotations

import contextlib
import copy
import enum
import logging
import os
import socket
import subprocess
import sys
import tempfile
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import IO, Any, cast

import cloudpickle
import gymnasium as gym
import numpy as np
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.common.adaptation import Params
from sb3_maml.common.validation import check_int
from sb3_maml.sampling.base import RecordedSteps, Rollouts, StepHook
from sb3_maml.sampling.worker import FAILED, HELLO, READY

EnvFactory = Callable[[], gym.Env]
logger = logging.getLogger(__name__)


class SamplerError(RuntimeError):
    """A sampler could not collect: a worker failed in a way a restart does not fix, with the worker's own error."""


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class _State(enum.Enum):
    BOOTING = "importing"  # launched; says hello once its imports are done
    STARTING = "starting"  # has its payload; builds its first env
    IDLE = "idle"
    BUSY = "collecting"


@dataclass
class _Worker:
    """One worker process, its connection, and the file its output goes to."""

    process: subprocess.Popen[bytes]
    conn: Connection
    output: IO[bytes]
    state: _State = _State.BOOTING
    since: float = field(default_factory=time.monotonic)

    def output_tail(self, limit: int = 4000) -> str:
        self.output.seek(0)
        return self.output.read().decode(errors="replace")[-limit:].strip()

    def ask_to_close(self) -> None:
        """Ask the process to close its envs and exit; :meth:`stop` waits for it."""
        if self.process.poll() is None:
            with contextlib.suppress(BrokenPipeError, OSError):
                self.conn.send(("close", None))

    def stop(self, grace: float = 0.0) -> None:
        """End the process (waiting up to ``grace`` s for it to exit, if asked to) and release its connection and
        output file."""
        if grace > 0:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(grace)
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.conn.close()
        self.output.close()


def _deliver(worker: _Worker, message: Any) -> bool:
    """Send ``message`` to the worker; False if it is gone (its end of the connection is closed)."""
    try:
        worker.conn.send(message)
    except OSError:  # BrokenPipeError, ConnectionResetError: it died
        return False
    return True


def _stop_all(workers: list[_Worker | None], grace: float) -> None:
    """Ask every worker to close, then wait for each (they close their envs at the same time), within ``grace`` s."""
    for worker in workers:
        if worker is not None:
            worker.ask_to_close()
    deadline = time.monotonic() + grace
    for rank, worker in enumerate(workers):
        if worker is not None:
            worker.stop(max(deadline - time.monotonic(), 1e-3))
            workers[rank] = None


class ProcessSampler:
    """Collects a meta-batch in ``n_workers`` processes, each stepping a contiguous share of the tasks.

    See the module documentation for how the workers start and what happens on faults.

    :param env_factory: builds one fresh meta-env (pickled with cloudpickle, so closures and classes defined in
        ``__main__`` travel too).
    :param policy: the SB3 policy whose architecture the parameters fill.
    :param n_workers: worker processes (at least 1).
    :param timeout: seconds a worker may take for one request (its start-up not counted) before it counts as hung.
    :param start_timeout: seconds a worker may take to start (imports, unpickling, building its first env).
    :param start_tries: starts tried per worker and call before :class:`SamplerError` is raised.
    :param max_restarts: restarts per worker and call after deaths (mid-collection or while idle) or hangs, before
        :class:`SamplerError` is raised. :attr:`restarts` counts them over the sampler's life.
    """

    parallel = True

    def __init__(
        self,
        env_factory: EnvFactory,
        policy: ActorCriticPolicy,
        n_workers: int,
        timeout: float = 600.0,
        start_timeout: float = 300.0,
        start_tries: int = 2,
        max_restarts: int = 3,
    ) -> None:
        check_int("n_workers", n_workers)
        check_int("start_tries", start_tries)
        check_int("max_restarts", max_restarts, minimum=0)
        for name, value in (("timeout", timeout), ("start_timeout", start_timeout)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0 seconds, got {value}")
        self._init = (sys.path, cloudpickle.dumps((env_factory, copy.deepcopy(policy).cpu())))
        self.n_workers, self.timeout, self.start_timeout = n_workers, timeout, start_timeout
        self.start_tries, self.max_restarts, self.restarts = start_tries, max_restarts, 0
        self._workers: list[_Worker | None] = [None] * n_workers
        self._finalizer = weakref.finalize(self, _stop_all, self._workers, 5.0)

    @property
    def pids(self) -> list[int | None]:
        """The worker processes' ids (None for a worker not running)."""
        return [None if w is None else w.process.pid for w in self._workers]

    def collect(
        self,
        tasks: Sequence[Any],
        params: Params,
        n_steps: int,
        on_step: StepHook,
        seed: int = 0,
        deterministic: bool = False,
    ) -> Rollouts:
        requests = {}
        for rank, share in enumerate(np.array_split(np.arange(len(tasks)), self.n_workers)):
            if len(share):
                first, last = int(share[0]), int(share[-1]) + 1
                numpy_params = {k: v[first:last].detach().cpu().numpy() for k, v in params.items()}
                data = (list(tasks[first:last]), numpy_params, n_steps, seed + first, deterministic)
                requests[rank] = ("collect", data)
        try:
            results = self._run(requests)
        except BaseException:  # Ctrl-C or a failure: stop the workers mid-request; the next call restarts them
            for rank, worker in enumerate(self._workers):
                if worker is not None and worker.state is not _State.IDLE:
                    worker.stop()
                    self._workers[rank] = None
            raise
        parts = [results[rank] for rank in sorted(results)]
        joined = Rollouts.concatenate([rollouts for rollouts, _ in parts])
        RecordedSteps.concatenate([steps for _, steps in parts]).replay(on_step, joined)
        return joined

    def _run(self, requests: dict[int, tuple[str, Any]]) -> dict[int, Any]:
        """Send each worker its request (starting it first where needed) and gather the replies."""
        results: dict[int, Any] = {}
        start_failures = dict.fromkeys(requests, 0)
        restarts = dict.fromkeys(requests, 0)
        for rank in requests:
            if self._workers[rank] is None:
                self._launch(rank)
            self._send_if_idle(rank, requests[rank], restarts)
        while len(results) < len(requests):
            waiting = {self._worker(rank).conn: rank for rank in requests if rank not in results}
            for ready in wait(list(waiting), timeout=0.2):
                rank = waiting[cast(Connection, ready)]
                worker = self._worker(rank)
                conn = worker.conn
                try:
                    status, data = conn.recv()
                except (EOFError, OSError):  # it died; poll() tells how below
                    worker.process.wait()
                    continue
                if status == HELLO:
                    worker.state, worker.since = _State.STARTING, time.monotonic()
                    if not _deliver(worker, self._init):
                        self._failed_start(rank, start_failures, "it died as it was sent its payload")
                elif status == READY:
                    worker.state = _State.IDLE
                    self._send_if_idle(rank, requests[rank], restarts)
                elif status == FAILED:
                    worker.process.wait()
                    self._failed_start(rank, start_failures, str(data))
                elif status == "ok":
                    worker.state = _State.IDLE
                    results[rank] = data
                else:  # its env or policy raised; it keeps serving
                    worker.state = _State.IDLE
                    raise SamplerError(f"sampler worker {rank} failed: {data}")
            for rank in requests:
                if rank in results:
                    continue
                worker = self._worker(rank)
                starting = worker.state in (_State.BOOTING, _State.STARTING)
                if worker.process.poll() is not None:
                    why = f"exited with code {worker.process.returncode}"
                elif time.monotonic() - worker.since > (self.start_timeout if starting else self.timeout):
                    why = f"did not answer within {self.start_timeout if starting else self.timeout:.0f} s"
                else:
                    continue
                if starting:
                    self._failed_start(rank, start_failures, f"it {why} while {worker.state.value}")
                else:
                    self._restart(rank, restarts, why)
        return results

    def _worker(self, rank: int) -> _Worker:
        worker = self._workers[rank]
        assert worker is not None
        return worker

    def _launch(self, rank: int) -> None:
        parent, child = socket.socketpair()
        output = tempfile.TemporaryFile()  # noqa: SIM115  # the worker's output, kept while it runs
        with child:
            process = subprocess.Popen(
                [sys.executable, "-m", "sb3_maml.sampling.worker", str(child.fileno())],
                pass_fds=(child.fileno(),),
                stdin=subprocess.DEVNULL,
                stdout=output,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # Ctrl-C in a terminal reaches the parent only
            )
        self._workers[rank] = _Worker(process, Connection(parent.detach()), output)

    def _send_if_idle(self, rank: int, request: tuple[str, Any], restarts: dict[int, int]) -> None:
        """Send an idle worker its request; one that died while idle (its connection is closed) is restarted."""
        worker = self._worker(rank)
        if worker.state is _State.IDLE:
            worker.state, worker.since = _State.BUSY, time.monotonic()  # before: a send cut short stops it
            if not _deliver(worker, request):
                self._restart(rank, restarts, "died while idle")

    def _failed_start(self, rank: int, failures: dict[int, int], why: str) -> None:
        worker = self._worker(rank)
        output = worker.output_tail()
        worker.stop()
        self._workers[rank] = None
        failures[rank] += 1
        if failures[rank] >= self.start_tries:
            details = why if why.startswith("Traceback") or not output else f"{why}; its output:\n{output}"
            raise SamplerError(f"sampler worker {rank} could not start ({failures[rank]} tries): {details}")
        logger.warning("sampler worker %d could not start (%s): trying again", rank, why.strip().splitlines()[-1])
        self._launch(rank)

    def _restart(self, rank: int, restarts: dict[int, int], why: str) -> None:
        if restarts[rank] >= self.max_restarts:
            raise SamplerError(f"sampler worker {rank} {why}, after {restarts[rank]} restarts in this collection")
        logger.warning("sampler worker %d %s: restarting it and collecting its tasks again", rank, why)
        self._worker(rank).stop()
        restarts[rank] += 1
        self.restarts += 1
        self._launch(rank)

    def close(self) -> None:
        """Stop the workers (each is asked first, then killed after 5 s). ``collect`` starts them again."""
        self._finalizer()
        self._finalizer = weakref.finalize(self, _stop_all, self._workers, 5.0)
