"""The multi-process sampler: worker processes that each step a share of the meta-batch's tasks.

Workers start once and live across iterations. Each builds its envs from a pickled factory (so a meta-env
registered in the user's script, or passed as an instance, works without the registry) and holds a copy
of the policy architecture; per call only the tasks, the per-task parameters and a seed travel, and the
rollouts come back. Inside a worker, tasks are stepped together with :class:`VecEnvSampler`, one env per
task and the policy batched over them, so a worker is not one process per env.

Task i of a call draws from streams seeded ``seed + i`` wherever it runs, so the rollouts do not depend
on the number of workers. SB3 callbacks see the same sequence of ``on_step`` calls as with the
in-process sampler (one per vectorised step of ``len(tasks)`` envs), replayed once the phase's rollouts
have arrived.

The interface is :class:`~sb3_maml.sampling.base.Sampler`'s: construct (start), ``collect``, ``close``; a
backend on a distributed engine only needs those three.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from multiprocessing.connection import Connection
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_maml.adaptation import Params
from sb3_maml.sampling.base import Rollouts, StepHook, StopCollection
from sb3_maml.sampling.local import VecEnvSampler

EnvFactory = Callable[[], gym.Env]
logger = logging.getLogger(__name__)


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _worker(conn: Connection, payload: bytes) -> None:
    """A worker's loop: build envs on demand, collect what it is asked, until told to stop."""
    th.set_num_threads(1)
    factory, policy = cloudpickle.loads(payload)
    conn.send(("ready", None))  # start-up (imports, unpickling) does not count against the timeout
    envs: list[gym.Env] = []
    sampler: VecEnvSampler | None = None
    while True:
        try:
            command, data = conn.recv()
        except (EOFError, OSError):  # the main process is gone
            return
        if command == "close":
            for env in envs:
                env.close()
            conn.close()
            return
        tasks, params, n_steps, seed = data
        try:
            while len(envs) < len(tasks):
                envs.append(Monitor(factory()))
            if sampler is None or sampler.env.num_envs != len(tasks):
                sampler = VecEnvSampler(DummyVecEnv([_returns(e) for e in envs[: len(tasks)]]), policy)
            torch_params = {k: th.as_tensor(v) for k, v in params.items()}
            reply: tuple[str, Any] = ("ok", sampler.collect(tasks, torch_params, n_steps, lambda *_: True, seed))
        except Exception as error:  # report, keep serving: the main process decides
            reply = ("error", f"{type(error).__name__}: {error}")
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):  # the main process is gone
            return


def _returns(env: gym.Env) -> Callable[[], gym.Env]:
    return lambda: env


class ProcessSampler:
    """Collects a meta-batch in ``n_workers`` processes, each stepping a contiguous share of the tasks.

    :param env_factory: builds one fresh meta-env (pickled with cloudpickle, so closures and classes
        defined in ``__main__`` travel too).
    :param policy: the SB3 policy whose architecture the parameters fill.
    :param n_workers: worker processes (at least 1).
    :param start_method: multiprocessing start method; ``forkserver`` (the default where available) is safe
        with torch. As with SB3's SubprocVecEnv, scripts must guard their entry point with
        ``if __name__ == "__main__":``.
    :param timeout: seconds a worker may take for one request (its start-up not counted) before it counts
        as hung. A worker that dies
        or hangs is restarted and its tasks are collected again from the same seeded streams, so the
        results are those of a run without the fault; :attr:`restarts` counts the restarts.
    """

    def __init__(
        self,
        env_factory: EnvFactory,
        policy: ActorCriticPolicy,
        n_workers: int,
        start_method: str | None = None,
        timeout: float = 600.0,
    ) -> None:
        if n_workers < 1:
            raise ValueError(f"n_workers must be >= 1, got {n_workers}")
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
        method = start_method or ("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        self._context: Any = mp.get_context(method)
        self._payload = cloudpickle.dumps((env_factory, copy.deepcopy(policy).cpu()))
        self.n_workers, self.timeout, self.restarts = n_workers, timeout, 0
        self._conns: list[Connection] = []
        self._processes: list[Any] = []
        for rank in range(n_workers):
            self._conns.append(None)  # type: ignore[arg-type]
            self._processes.append(None)
            self._start(rank)

    def _start(self, rank: int) -> None:
        parent, child = self._context.Pipe()
        process = self._context.Process(
            target=_worker, args=(child, self._payload), daemon=True, name=f"maml-sampler-{rank}"
        )
        process.start()
        child.close()
        self._conns[rank], self._processes[rank] = parent, process

    def _restart(self, rank: int, why: str) -> None:
        logger.warning("sampler worker %d %s: restarting it and collecting its tasks again", rank, why)
        old = self._processes[rank]
        if old.is_alive():
            old.kill()
        old.join(timeout=5)
        self._conns[rank].close()
        self._start(rank)
        self.restarts += 1

    def _request(self, rank: int, message: tuple[str, Any]) -> Any:
        """Send ``message`` to worker ``rank`` and wait for its reply, restarting it if it dies or hangs."""
        self._conns[rank].send(message)
        started = time.monotonic()
        while True:
            conn, process = self._conns[rank], self._processes[rank]
            if conn.poll(0.1):
                try:
                    status, result = conn.recv()
                except (EOFError, OSError):  # died while answering
                    self._restart(rank, "died")
                else:
                    if status == "ready":
                        started = time.monotonic()
                        continue
                    if status != "ok":
                        raise RuntimeError(f"a sampler worker failed: {result}")
                    return result
            elif not process.is_alive():
                self._restart(rank, f"died (exit code {process.exitcode})")
            elif time.monotonic() - started > self.timeout:
                self._restart(rank, f"did not answer within {self.timeout:.0f} s")
            else:
                continue
            self._conns[rank].send(message)
            started = time.monotonic()

    def collect(self, tasks: Sequence[Any], params: Params, n_steps: int, on_step: StepHook, seed: int = 0) -> Rollouts:
        shares = np.array_split(np.arange(len(tasks)), self.n_workers)
        messages = {}
        for rank, share in enumerate(shares):
            if len(share) == 0:
                continue
            first, last = int(share[0]), int(share[-1]) + 1
            numpy_params = {k: v[first:last].detach().cpu().numpy() for k, v in params.items()}
            messages[rank] = ("collect", (list(tasks[first:last]), numpy_params, n_steps, seed + first))
        with ThreadPoolExecutor(len(messages)) as pool:  # wait on every worker at once
            parts = list(pool.map(lambda item: self._request(*item), messages.items()))
        rollouts = Rollouts.concatenate(parts)
        replay_steps(rollouts, on_step)
        return rollouts

    def close(self) -> None:
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):  # a worker that is gone already
                conn.send(("close", None))
        for process in self._processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
        self._conns, self._processes = [], []

    def __del__(self) -> None:
        if self._processes:
            self.close()


def replay_steps(rollouts: Rollouts, on_step: StepHook) -> None:
    """Call ``on_step`` once per vectorised step of the collected rollouts, with the dones and the episode
    infos (``episode``, ``is_success``) a VecEnv would have given.

    :raises StopCollection: when ``on_step`` returns False.
    """
    n_tasks, n_steps = rollouts.rewards.shape
    ends = np.zeros((n_tasks, n_steps), dtype=bool)
    ends[:, :-1] = rollouts.episode_starts[:, 1:] > 0
    # An episode that ended on the last step is recorded, though no next step starts another.
    recorded = np.array([len(r) for r in rollouts.episode_returns])
    ends[:, -1] = recorded > ends[:, :-1].sum(axis=1)
    counters, starts = [0] * n_tasks, [0] * n_tasks
    for step in range(n_steps):
        infos: list[dict[str, Any]] = [{} for _ in range(n_tasks)]
        for task in np.flatnonzero(ends[:, step]):
            k = counters[task]
            infos[task] = {
                # As SB3's Monitor reports it (rounded); the wall-clock time is not known here.
                "episode": {"r": round(rollouts.episode_returns[task][k], 6), "l": step + 1 - starts[task], "t": 0.0},
                "is_success": rollouts.episode_successes[task][k],
            }
            counters[task] += 1
            starts[task] = step + 1
        if not on_step(n_tasks, infos, ends[:, step]):
            raise StopCollection
