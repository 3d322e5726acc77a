"""Sampling on a Ray cluster: actors that each step a contiguous block of a meta-batch's tasks.

Ray core only, imported when a :class:`RaySampler` is built (``pip install "ml10-maml[ray]"``); nothing
else in the package needs it. The actors (one CPU each, spread over the nodes) build their envs once from
the pickled env factory and keep them across calls. The policy architecture travels once, to the object
store; per call the batched parameters are put there once and each actor reads its rows, steps its tasks
batched (:class:`~sb3_maml.sampling.local.LocalSampler`, as the worker processes do) and sends its rollouts
back, with the step hook's calls recorded (:class:`~sb3_maml.sampling.base.RecordedSteps`). Task i of a call
draws from streams seeded ``seed + i`` wherever it runs, so rollouts, episode returns and successes are bitwise
those of :class:`~sb3_maml.sampling.local.LocalSampler` and :class:`~sb3_maml.sampling.process.ProcessSampler`
for any number of actors; SB3 callbacks see the same ``on_step`` calls with the same infos (all but ``Monitor``'s
wall-clock ``episode["t"]``), replayed once a call's rollouts have arrived.

**One set of actors per process.** An actor holds its CPU while it lives, idle or not, so a training sampler and an
evaluation sampler with an actor per CPU each could never both start. The samplers of one process on one Ray with
the same actor options therefore share their actors: the first ``n_workers`` of one pool, which grows to the largest
``n_workers`` asked for and shrinks when samplers close. Each actor keeps each sampler's envs apart (they are built
from that sampler's factory on its first call), so a held-out evaluation and training collect on the same actors,
one after the other, with the results they would have on actors of their own. The last sampler to close (or to be
garbage collected) stops the actors. Samplers of one pool must not collect at the same time from several threads:
the actors would run the calls one after another, and the waiting would count towards ``timeout``.

Faults: an actor that dies (killed, out of memory, its node lost) or does not answer within ``timeout``
is replaced by a fresh actor, placed wherever the cluster has a free CPU, and its block is collected
again from the same seeded streams, so the results equal those of a run without the fault;
:attr:`RaySampler.restarts` counts the replacements. After ``max_restarts`` failures of one block in one
call, ``collect`` raises. A collection cut short (Ctrl-C, an env's error, a block that keeps failing) stops the
actors still busy with it, so that no stale call delays the next one; the next ``collect`` starts them afresh (not
counted as restarts). An actor found dead when a sampler first uses it is replaced too. A sampler that cannot start
(an actor not placed within ``startup_timeout``, a factory an actor cannot load) stops the actors it started, and the
Ray it started, before it raises.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import logging
import os
import time
import uuid
import weakref
from collections.abc import Sequence
from typing import Any

import cloudpickle
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.common.adaptation import Params
from sb3_maml.common.validation import check_int
from sb3_maml.sampling.base import RecordedSteps, Rollouts, StepHook
from sb3_maml.sampling.local import LocalSampler
from sb3_maml.sampling.process import EnvFactory

logger = logging.getLogger(__name__)

INSTALL_HINT = 'RaySampler needs Ray, which is an optional dependency: pip install "ml10-maml[ray]"'
DEFAULT_ACTOR_OPTIONS: dict[str, Any] = {"num_cpus": 1, "scheduling_strategy": "SPREAD"}


def import_ray() -> Any:
    """The ``ray`` module.

    :raises ImportError: naming the extra to install, when Ray is not installed.
    """
    try:
        return importlib.import_module("ray")
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error


class BlockActor:
    """The body of a sampler actor (wrapped with ``ray.remote``): the envs of each sampler that uses it.

    A sampler is known by its key; its payload (the pickled env factory and policy) comes as an object
    reference inside a list, which Ray does not resolve, so that it is fetched only when the actor needs it.
    """

    def __init__(self) -> None:
        th.set_num_threads(1)
        self.blocks: dict[str, LocalSampler] = {}

    def ready(self) -> int:
        """The actor's process id, once it is constructed."""
        return os.getpid()

    def node_id(self) -> str:
        return str(import_ray().get_runtime_context().get_node_id())

    def load(self, key: str, payload: list[Any]) -> None:
        """Unpickle the sampler's env factory and policy (once; their errors surface here)."""
        if key not in self.blocks:
            env_factory, policy = cloudpickle.loads(import_ray().get(payload[0]))
            self.blocks[key] = LocalSampler(env_factory, policy)

    def collect(
        self,
        key: str,
        payload: list[Any],
        tasks: Sequence[Any],
        params: dict[str, np.ndarray],
        first: int,
        n_steps: int,
        seed: int,
        deterministic: bool,
    ) -> tuple[Rollouts, RecordedSteps]:
        """Collect the block of ``tasks`` starting at task ``first`` of the call, with its rows of ``params``."""
        self.load(key, payload)
        rows = slice(first, first + len(tasks))
        torch_params = {k: th.from_numpy(np.array(v[rows])) for k, v in params.items()}  # writable copies
        steps = RecordedSteps()
        return self.blocks[key].collect(tasks, torch_params, n_steps, steps, seed, deterministic), steps

    def forget(self, key: str) -> None:
        """Close the sampler's envs."""
        block = self.blocks.pop(key, None)
        if block is not None:
            block.close()


class _ActorPool:
    """The actors shared by the samplers of this process on one connection to Ray with the same actor options."""

    def __init__(self, ray: Any, connection: str, options: dict[str, Any]) -> None:
        self.ray, self.connection, self.options = ray, connection, options
        self.actor_class = ray.remote(BlockActor).options(**options)
        self.actors: list[Any | None] = []  # None: to be started by the next sampler that needs it
        self.loaded: list[set[str]] = []  # per actor: the samplers whose payload it has loaded
        self.users: dict[str, int] = {}  # sampler key -> how many of the actors it uses

    def connected(self) -> bool:
        """True while this process is still on the Ray the actors live on."""
        return bool(self.ray.is_initialized()) and _connection(self.ray) == self.connection

    def start(self, n: int, key: str, payload: list[Any], startup_timeout: float) -> int:
        """Start those of the first ``n`` actors that are not running, and have each load the payload of the sampler
        ``key`` where it has not yet, within ``startup_timeout`` (start-up, imports and unpickling are not counted in
        the sampler's ``timeout`` then). An actor found dead (it died while idle) is replaced.

        :return: how many dead actors were replaced.
        :raises RuntimeError: if an actor is not placed within ``startup_timeout`` or cannot be constructed or load
            the payload (the actors this call started are stopped, so that none waits for a CPU to take it later).
        """
        self.actors += [None] * (n - len(self.actors))
        self.loaded += [set() for _ in range(len(self.actors) - len(self.loaded))]
        new = [rank for rank in range(n) if self.actors[rank] is None]
        for rank in new:
            self.actors[rank], self.loaded[rank] = self.actor_class.remote(), set()
        loads = {
            rank: self.actors[rank].load.remote(key, payload)  # type: ignore[union-attr]
            for rank in range(n)
            if key not in self.loaded[rank]
        }
        deadline, dead = time.monotonic() + startup_timeout, []
        try:
            for rank, ref in loads.items():
                try:
                    wait_ready(self.ray, rank, ref, max(0.0, deadline - time.monotonic()), startup_timeout, n)
                except RuntimeError as error:
                    if rank in new or not isinstance(error.__cause__, self.ray.exceptions.RayActorError):
                        raise
                    dead.append(rank)
                    continue
                self.loaded[rank].add(key)
        except BaseException:
            for rank in new:
                self.stop(rank)
            raise
        for rank in dead:
            logger.warning("sampler actor %d died while idle: replacing it", rank)
            self.stop(rank)
        return len(dead) + (self.start(n, key, payload, startup_timeout) if dead else 0)

    def stop(self, rank: int) -> None:
        """Kill actor ``rank`` (busy, hung or dead); the next sampler that needs it starts another."""
        actor, self.actors[rank], self.loaded[rank] = self.actors[rank], None, set()
        if actor is not None and self.connected():
            with contextlib.suppress(Exception):  # an actor that is gone already
                self.ray.kill(actor, no_restart=True)

    def release(self, key: str) -> None:
        """The sampler ``key`` no longer uses the actors: the actors other samplers use close its envs, the others
        stop, and so does the Ray a RaySampler started once no sampler uses it. It sends and never waits, as it also
        runs when a sampler is garbage collected."""
        n = self.users.pop(key, 0)
        for rank, actor in enumerate(self.actors[:n]):
            if actor is not None and key in self.loaded[rank] and self.users and self.connected():
                with contextlib.suppress(Exception):  # an actor that is gone already
                    actor.forget.remote(key)
            self.loaded[rank].discard(key)
        keep = max(self.users.values(), default=0)
        for rank in range(keep, len(self.actors)):
            self.stop(rank)
        del self.actors[keep:], self.loaded[keep:]
        if self.users:
            return
        _pools.pop((self.connection, _options_key(self.options)), None)
        if _started["connection"] == self.connection and not any(c == self.connection for c, _ in _pools):
            _started["connection"] = None
            if self.connected():
                self.ray.shutdown()


_pools: dict[tuple[str, str], _ActorPool] = {}  # (connection, actor options) -> the actors of this process's samplers
_started: dict[str, str | None] = {"connection": None}  # the connection to a Ray a RaySampler started (and stops)


def _connection(ray: Any) -> str:
    """This process's connection to Ray: its job on that Ray session (a new Ray may number its jobs alike)."""
    context = ray.get_runtime_context()
    return f"{context.get_session_name()}/{context.get_job_id()}"


def _options_key(options: dict[str, Any]) -> str:
    return repr(sorted(options.items(), key=lambda item: item[0]))


def wait_ready(ray: Any, rank: int, ref: Any, timeout: float, startup_timeout: float, n_workers: int) -> None:
    """Wait for an actor's first answer (``ref``) within ``timeout`` seconds.

    :raises RuntimeError: saying that actor ``rank`` did not start within ``startup_timeout``, or why it failed.
    """
    try:
        ray.get(ref, timeout=timeout)
    except ray.exceptions.GetTimeoutError:
        raise RuntimeError(
            f"sampler actor {rank} did not start within startup_timeout={startup_timeout:.0f} s: "
            f"does the cluster have a free CPU for each of the {n_workers} actors? "
            "(`ray status` shows its resources)"
        ) from None
    except ray.exceptions.RayError as error:
        raise RuntimeError(f"sampler actor {rank} could not start: {error}") from error


class RaySampler:
    """Collects a meta-batch with ``n_workers`` Ray actors, each stepping a contiguous block of the tasks.

    The samplers of one process share their actors (see the module documentation): a training sampler and an
    evaluation sampler with ``n_workers`` each hold ``n_workers`` CPUs together.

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
    :param startup_timeout: seconds the actors may take to start (placement, imports, unpickling).
    :param init_kwargs: extra keyword arguments for ``ray.init`` when the sampler initialises Ray (e.g.
        ``runtime_env``, ``_temp_dir``).
    :param actor_options: options of the actors (``.options(...)``), over ``{"num_cpus": 1,
        "scheduling_strategy": "SPREAD"}``; samplers with other options have actors of their own.
    :raises ImportError: if Ray is not installed.
    :raises RuntimeError: if the actors do not start (nothing it started is left running).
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
        self._ray = import_ray()
        self.n_workers, self.timeout, self.startup_timeout = int(n_workers), timeout, startup_timeout
        self.max_restarts, self.restarts = max_restarts, 0
        self._address, self._init_kwargs = address, dict(init_kwargs or {})
        self._options = {**DEFAULT_ACTOR_OPTIONS, **(actor_options or {})}
        self._payload = cloudpickle.dumps((env_factory, copy.deepcopy(policy).cpu()))
        self._pool: _ActorPool | None = None
        self._key = ""
        self._payload_ref: list[Any] = []
        self._finalizer: weakref.finalize[[str], RaySampler] | None = None  # releases the actors if it is dropped
        self._start()

    @property
    def _actors(self) -> list[Any]:
        """This sampler's actors (handles; None for one to be started by the next ``collect``)."""
        return [] if self._pool is None else self._pool.actors[: self.n_workers]

    def _start(self) -> None:
        """Join (or start) Ray, take the first ``n_workers`` actors of the pool and have them load the payload."""
        ray = self._ray
        if not ray.is_initialized():
            # Ray's own INFO lines ("Started a local Ray instance") would print at every run: warnings only.
            kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING, **self._init_kwargs}
            if self._address is None:  # "local": a new Ray even if one runs on this machine already
                kwargs = {"address": "local", "num_cpus": self.n_workers, **kwargs}
            else:
                kwargs["address"] = self._address
            ray.init(**kwargs)
            _started["connection"] = _connection(ray)
        connection, options = _connection(ray), self._options
        pool = _pools.get((connection, _options_key(options)))
        if pool is None:
            pool = _pools[connection, _options_key(options)] = _ActorPool(ray, connection, options)
        key = uuid.uuid4().hex
        pool.users[key] = self.n_workers
        self._finalizer = weakref.finalize(self, pool.release, key)
        self._pool, self._key = pool, key
        try:
            cpus = ray.cluster_resources().get("CPU", 0.0)
            needed = max(pool.users.values()) * options.get("num_cpus", 1)
            if cpus < needed:
                logger.warning(
                    "RaySampler: %d actors of %s CPU need more than the %s CPUs of the Ray cluster; they start only "
                    "if it grows (else after startup_timeout=%.0f s, an error)",
                    max(pool.users.values()),
                    options.get("num_cpus", 1),
                    cpus,
                    self.startup_timeout,
                )
            self._payload_ref = [ray.put(self._payload)]
            self.restarts += pool.start(self.n_workers, key, self._payload_ref, self.startup_timeout)
        except BaseException:  # leave nothing running: the actors it started, the Ray it started
            self._release()
            raise

    def _release(self) -> None:
        if self._finalizer is not None:
            self._finalizer()
        self._pool, self._payload_ref, self._finalizer = None, [], None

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

        After :meth:`close` (or once the Ray it used was shut down) it starts again: it joins Ray as it did at
        construction and starts its actors.

        :raises RuntimeError: if an env raised in an actor, or a block failed more than ``max_restarts``
            times.
        :raises StopCollection: when ``on_step`` returns False.
        """
        if self._pool is None or not self._pool.connected():
            self._release()
            self._start()
        ray, pool = self._ray, self._pool
        assert pool is not None
        self.restarts += pool.start(self.n_workers, self._key, self._payload_ref, self.startup_timeout)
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
            actor = pool.actors[rank]
            assert actor is not None  # started above, or by retry
            call = (list(tasks[first:last]), params_ref, first, n_steps, seed + first, deterministic)
            pending[actor.collect.remote(self._key, self._payload_ref, *call)] = (rank, time.monotonic())

        def retry(rank: int, why: str) -> None:
            pool.stop(rank)  # dead already, or hung
            failures[rank] += 1
            if failures[rank] > self.max_restarts:
                first, last = blocks[rank]
                raise RuntimeError(
                    f"sampler actor {rank} failed {failures[rank]} times collecting tasks {first}-{last - 1} "
                    f"(last: {why}); giving up after max_restarts={self.max_restarts}"
                )
            logger.warning("sampler actor %d %s: replacing it and collecting its tasks again", rank, why)
            self.restarts += 1 + pool.start(self.n_workers, self._key, self._payload_ref, self.startup_timeout)
            submit(rank)

        parts: dict[int, tuple[Rollouts, RecordedSteps]] = {}
        faults = (ray.exceptions.RayActorError, ray.exceptions.ObjectLostError, ray.exceptions.NodeDiedError)
        try:
            for rank in blocks:
                submit(rank)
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
        except BaseException:  # stop the actors still busy with this call: stale calls would delay the next one
            for rank in {rank for rank, _ in pending.values()}:
                pool.stop(rank)
            raise
        ordered = [parts[rank] for rank in sorted(parts)]
        joined = Rollouts.concatenate([rollouts for rollouts, _ in ordered])
        RecordedSteps.concatenate([steps for _, steps in ordered]).replay(on_step, joined)
        return joined

    def close(self) -> None:
        """Close this sampler's envs in its actors and release them: the actors no other sampler uses stop, and the
        Ray a RaySampler started stops once no sampler uses it. A later ``collect`` starts again."""
        if self._pool is not None and self._pool.connected():
            with contextlib.suppress(Exception):  # actors that are gone already, or busy for long
                self._ray.get([a.forget.remote(self._key) for a in self._actors if a is not None], timeout=10)
        self._release()
