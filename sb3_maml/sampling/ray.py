"""Sampling on a Ray cluster: actors that each step a contiguous block of a meta-batch's tasks.

Ray core only, imported when a :class:`RaySampler` is built (``pip install "ml10-maml[ray]"``); nothing
else in the package needs it. The actors (one CPU each, spread over the nodes) build their envs once from
the pickled env factory and keep them across calls. The policy architecture travels once, to the object
store; per call the batched parameters are put there once and each actor reads its rows, steps its tasks
batched (:class:`~sb3_maml.sampling.local.LocalSampler`, as the worker processes do) and sends its rollouts
back. Task i of a call draws from streams seeded ``seed + i`` wherever it runs, so results are bitwise
those of :class:`~sb3_maml.sampling.local.VecEnvSampler` and :class:`~sb3_maml.sampling.workers.ProcessSampler`
for any number of actors; SB3 callbacks see the same ``on_step`` sequence, replayed once a call's rollouts
have arrived.

Faults: an actor that dies (killed, out of memory, its node lost) or does not answer within ``timeout``
is replaced by a fresh actor, placed wherever the cluster has a free CPU, and its block is collected
again from the same seeded streams, so the results equal those of a run without the fault;
:attr:`RaySampler.restarts` counts the replacements. After ``max_restarts`` failures of one block in one
call, ``collect`` raises.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import logging
import os
import time
from collections.abc import Sequence
from typing import Any

import cloudpickle
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.adaptation import Params
from sb3_maml.sampling.base import Rollouts, StepHook, keep_going
from sb3_maml.sampling.local import LocalSampler
from sb3_maml.sampling.workers import EnvFactory, replay_steps
from sb3_maml.validation import check_int

logger = logging.getLogger(__name__)

INSTALL_HINT = 'RaySampler needs Ray, which is an optional dependency: pip install "ml10-maml[ray]"'
DEFAULT_ACTOR_OPTIONS: dict[str, Any] = {"num_cpus": 1, "scheduling_strategy": "SPREAD"}

_started: dict[str, int] = {"users": 0}  # samplers using a Ray that a RaySampler started in this process


def import_ray() -> Any:
    """The ``ray`` module.

    :raises ImportError: naming the extra to install, when Ray is not installed.
    """
    try:
        return importlib.import_module("ray")
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error


class BlockActor:
    """The body of a sampler actor (wrapped with ``ray.remote`` by :class:`RaySampler`)."""

    def __init__(self, payload: bytes) -> None:
        th.set_num_threads(1)
        env_factory, policy = cloudpickle.loads(payload)
        self.block = LocalSampler(env_factory, policy)

    def ready(self) -> int:
        """The actor's process id, once it is constructed."""
        return os.getpid()

    def node_id(self) -> str:
        return str(import_ray().get_runtime_context().get_node_id())

    def collect(
        self,
        tasks: Sequence[Any],
        params: dict[str, np.ndarray],
        first: int,
        n_steps: int,
        seed: int,
        deterministic: bool,
    ) -> Rollouts:
        """Collect the block of ``tasks`` starting at task ``first`` of the call, with its rows of ``params``."""
        rows = slice(first, first + len(tasks))
        torch_params = {k: th.from_numpy(np.array(v[rows])) for k, v in params.items()}  # writable copies
        return self.block.collect(tasks, torch_params, n_steps, keep_going, seed, deterministic)

    def close(self) -> None:
        self.block.close()


class RaySampler:
    """Collects a meta-batch with ``n_workers`` Ray actors, each stepping a contiguous block of the tasks.

    :param env_factory: builds one fresh meta-env (pickled with cloudpickle; on a cluster, every node must
        have this package and the env's code installed).
    :param policy: the SB3 policy whose architecture the parameters fill.
    :param n_workers: actors (at least 1).
    :param address: ``None`` starts a local Ray with ``n_workers`` CPUs (no dashboard); ``"auto"`` joins
        the cluster ``ray start`` started on this machine, ``"ray://host:port"`` a remote one. If Ray is
        already initialised in this process, the sampler uses that connection. It shuts down only a Ray
        that a RaySampler started, when the last sampler using it closes.
    :param timeout: seconds an actor may take for one block before it counts as hung and is replaced (Ray
        never times out a task by itself).
    :param max_restarts: how many times one block may be collected again in one call (after its actor
        died or hung) before ``collect`` raises.
    :param startup_timeout: seconds an actor may take to start (placement, imports, unpickling).
    :param init_kwargs: extra keyword arguments for ``ray.init`` when the sampler initialises Ray (e.g.
        ``runtime_env``, ``_temp_dir``).
    :param actor_options: options of the actors (``.options(...)``), over ``{"num_cpus": 1,
        "scheduling_strategy": "SPREAD"}``.
    :raises ImportError: if Ray is not installed.
    """

    parallel = True

    def __init__(
        self,
        env_factory: EnvFactory,
        policy: ActorCriticPolicy,
        n_workers: int,
        address: str | None = None,
        timeout: float = 600.0,
        max_restarts: int = 3,
        startup_timeout: float = 300.0,
        init_kwargs: dict[str, Any] | None = None,
        actor_options: dict[str, Any] | None = None,
    ) -> None:
        check_int("RaySampler: n_workers", n_workers)
        for name, value in (("timeout", timeout), ("startup_timeout", startup_timeout)):
            if not value > 0:
                raise ValueError(f"RaySampler: {name} must be > 0 seconds, got {value!r}")
        check_int("RaySampler: max_restarts", max_restarts, minimum=0)
        ray = import_ray()
        self._ray = ray
        self.n_workers, self.timeout, self.startup_timeout = int(n_workers), timeout, startup_timeout
        self.max_restarts, self.restarts = max_restarts, 0
        self._uses_started_ray = False
        if not ray.is_initialized():
            # Ray's own INFO lines ("Started a local Ray instance") would print at every run: warnings only.
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "logging_level": logging.WARNING,
                **(init_kwargs or {}),
            }
            if address is None:  # "local": a new Ray even if one runs on this machine already
                kwargs = {"address": "local", "num_cpus": self.n_workers, **kwargs}
            else:
                kwargs["address"] = address
            ray.init(**kwargs)
            _started["users"] = 0
            self._uses_started_ray = True
        elif _started["users"] > 0:  # another sampler's Ray: the last one to close shuts it down
            self._uses_started_ray = True
        if self._uses_started_ray:
            _started["users"] += 1
        options = {**DEFAULT_ACTOR_OPTIONS, **(actor_options or {})}
        cpus = ray.cluster_resources().get("CPU", 0.0)
        if cpus < self.n_workers * options["num_cpus"]:
            logger.warning(
                "RaySampler: %d actors of %s CPU need more than the %s CPUs of the Ray cluster; they start only "
                "if it grows (else after startup_timeout=%.0f s, an error)",
                self.n_workers,
                options["num_cpus"],
                cpus,
                startup_timeout,
            )
        self._actor_class = ray.remote(BlockActor).options(**options)
        self._payload = ray.put(cloudpickle.dumps((env_factory, copy.deepcopy(policy).cpu())))
        self._actors: list[Any] = [self._actor_class.remote(self._payload) for _ in range(self.n_workers)]
        for rank, ref in enumerate([actor.ready.remote() for actor in self._actors]):
            self._wait_ready(rank, ref)

    def _wait_ready(self, rank: int, ref: Any) -> None:
        try:
            self._ray.get(ref, timeout=self.startup_timeout)
        except self._ray.exceptions.GetTimeoutError:
            raise RuntimeError(
                f"sampler actor {rank} did not start within startup_timeout={self.startup_timeout:.0f} s: "
                f"does the cluster have a free CPU for each of the {self.n_workers} actors? "
                "(`ray status` shows its resources)"
            ) from None
        except self._ray.exceptions.RayError as error:
            raise RuntimeError(f"sampler actor {rank} could not start: {error}") from error

    def _restart(self, rank: int, why: str) -> None:
        logger.warning("sampler actor %d %s: replacing it and collecting its tasks again", rank, why)
        with contextlib.suppress(Exception):  # an actor that is gone already
            self._ray.kill(self._actors[rank], no_restart=True)
        self._actors[rank] = self._actor_class.remote(self._payload)
        self._wait_ready(rank, self._actors[rank].ready.remote())
        self.restarts += 1

    def collect(
        self,
        tasks: Sequence[Any],
        params: Params,
        n_steps: int,
        on_step: StepHook,
        seed: int = 0,
        deterministic: bool = False,
    ) -> Rollouts:
        """Run each task for ``n_steps`` steps with its slice of the batched ``params`` (leading dim T).

        :raises RuntimeError: if an env raised in an actor, or a block failed more than ``max_restarts``
            times.
        :raises StopCollection: when ``on_step`` returns False.
        """
        ray = self._ray
        params_ref = ray.put({k: v.detach().cpu().numpy() for k, v in params.items()})
        blocks = {
            rank: (int(share[0]), int(share[-1]) + 1)
            for rank, share in enumerate(np.array_split(np.arange(len(tasks)), self.n_workers))
            if len(share)
        }
        pending: dict[Any, tuple[int, float]] = {}  # result ref -> (rank, submitted at)
        failures = dict.fromkeys(blocks, 0)

        def submit(rank: int) -> None:
            first, last = blocks[rank]
            ref = self._actors[rank].collect.remote(
                list(tasks[first:last]), params_ref, first, n_steps, seed + first, deterministic
            )
            pending[ref] = (rank, time.monotonic())

        def retry(rank: int, why: str) -> None:
            failures[rank] += 1
            if failures[rank] > self.max_restarts:
                first, last = blocks[rank]
                raise RuntimeError(
                    f"sampler actor {rank} failed {failures[rank]} times collecting tasks {first}-{last - 1} "
                    f"(last: {why}); giving up after max_restarts={self.max_restarts}"
                )
            self._restart(rank, why)
            submit(rank)

        for rank in blocks:
            submit(rank)
        parts: dict[int, Rollouts] = {}
        faults = (ray.exceptions.RayActorError, ray.exceptions.ObjectLostError, ray.exceptions.NodeDiedError)
        while pending:
            oldest = min(submitted for _, submitted in pending.values())
            wait_s = max(0.0, min(1.0, oldest + self.timeout - time.monotonic()))
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=wait_s)
            for ref in ready:
                rank, _ = pending.pop(ref)
                try:
                    parts[rank] = ray.get(ref)
                except faults as error:
                    retry(rank, f"died ({type(error).__name__})")
                except ray.exceptions.RayTaskError as error:
                    raise RuntimeError(f"a sampler actor failed: {error.cause!r}") from error
            now = time.monotonic()
            for ref, (rank, submitted) in list(pending.items()):
                if now - submitted > self.timeout:
                    del pending[ref]
                    retry(rank, f"did not answer within {self.timeout:.0f} s")
        rollouts = Rollouts.concatenate([parts[rank] for rank in sorted(parts)])
        replay_steps(rollouts, on_step)
        return rollouts

    def close(self) -> None:
        """Stop the actors, and the Ray this process started once no sampler uses it."""
        if not self._actors:
            return
        ray = self._ray
        with contextlib.suppress(Exception):  # actors that are gone already
            ray.get([actor.close.remote() for actor in self._actors], timeout=10)
        for actor in self._actors:
            with contextlib.suppress(Exception):
                ray.kill(actor, no_restart=True)
        self._actors = []
        if self._uses_started_ray:
            self._uses_started_ray = False
            _started["users"] -= 1
            if _started["users"] == 0 and ray.is_initialized():
                ray.shutdown()
