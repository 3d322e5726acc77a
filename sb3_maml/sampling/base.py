"""What a sampler gives the algorithm, and the interface every backend implements."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch as th

from sb3_maml.common.adaptation import Params

StepHook = Callable[[int, list[dict[str, Any]], np.ndarray, np.ndarray, np.ndarray], bool]
"""Called after every vectorised env step with (envs stepped, infos, dones, rewards, actions): the rewards and the
policy's actions of that step (before clipping to the action space; as :class:`Rollouts` stores them: float32, a
Discrete action as a column), one row per env; False stops collection."""


def keep_going(*_: Any) -> bool:
    """The :data:`StepHook` of collections nobody watches (evaluations): never stops."""
    return True


@dataclass
class Rollouts:
    """``n_steps`` transitions of each of T tasks, collected with each task's own parameters.

    Arrays are task-major: (T, n_steps, ...). ``episode_starts[t, i]`` is 1.0 where step i begins an
    episode. Episodes still running at the end of the budget are not in the episode statistics.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode_starts: np.ndarray
    log_probs: np.ndarray
    episode_returns: list[list[float]] = field(default_factory=list)  # undiscounted, per task
    episode_successes: list[list[float]] = field(default_factory=list)  # 1.0 if any step succeeded
    task_names: list[str | None] = field(default_factory=list)  # info["task_name"] where the env gives one
    unstable_steps: int = 0  # steps whose observation was not finite or whose info said "sim_unstable"
    seconds: dict[str, float] = field(default_factory=dict)
    """Where the collection's time went, summed over the processes that stepped: ``"env"`` (the VecEnv's steps
    and resets), ``"policy"`` (the batched policy), ``"loop"`` (the rest of the collection loop)."""

    @property
    def n_tasks(self) -> int:
        return int(self.observations.shape[0])

    @classmethod
    def concatenate(cls, parts: Sequence[Rollouts]) -> Rollouts:
        """Join rollouts of consecutive task groups into one, in order."""
        arrays = {name: np.concatenate([getattr(p, name) for p in parts]) for name in _ARRAYS}
        return cls(
            **arrays,
            episode_returns=[r for p in parts for r in p.episode_returns],
            episode_successes=[s for p in parts for s in p.episode_successes],
            task_names=[n for p in parts for n in p.task_names],
            unstable_steps=sum(p.unstable_steps for p in parts),
            seconds={k: sum(p.seconds.get(k, 0.0) for p in parts) for k in {k for p in parts for k in p.seconds}},
        )


_ARRAYS = ("observations", "actions", "rewards", "episode_starts", "log_probs")


class StopCollection(Exception):
    """Raised by a sampler when the step hook asked to stop (a callback returned False)."""


class RecordedSteps:
    """The :data:`StepHook` calls of a collection that ran elsewhere (a worker process, a Ray actor), recorded there
    to be replayed here: each step's infos as the envs gave them (with SB3 ``Monitor``'s ``episode`` and the
    VecEnv's ``terminal_observation``) and its dones.

    A collection with this hook never stops early (it returns True); :meth:`replay` calls the real hook.
    """

    def __init__(self) -> None:
        self.steps: list[tuple[list[dict[str, Any]], np.ndarray]] = []

    def __call__(self, n_envs: int, infos: list[dict[str, Any]], dones: np.ndarray, *_: np.ndarray) -> bool:
        self.steps.append((list(infos), np.array(dones, dtype=bool)))  # rewards and actions travel in the rollouts
        return True

    @classmethod
    def concatenate(cls, parts: Sequence[RecordedSteps]) -> RecordedSteps:
        """The steps of consecutive task groups collected side by side (the same number of steps each), joined
        step by step as one vectorised collection of all their tasks would have made them."""
        if len({len(p.steps) for p in parts}) > 1:
            raise ValueError(f"cannot join recordings of {sorted({len(p.steps) for p in parts})} steps side by side")
        out = cls()
        for step in zip(*(p.steps for p in parts), strict=True):
            out.steps.append(([info for infos, _ in step for info in infos], np.concatenate([d for _, d in step])))
        return out

    def replay(self, on_step: StepHook, rollouts: Rollouts) -> None:
        """Call ``on_step`` once per recorded step, with that step's infos and dones and, from ``rollouts`` (the
        collection's, its tasks in the recording's order), its rewards and actions.

        :raises StopCollection: when ``on_step`` returns False.
        """
        for step, (infos, dones) in enumerate(self.steps):
            if not on_step(len(infos), infos, dones, rollouts.rewards[:, step], rollouts.actions[:, step]):
                raise StopCollection


class Sampler(Protocol):
    """Collects rollouts of a meta-batch: the one interface of every backend (in-process, worker processes, Ray).

    **Construction.** ``MAMLTRPO(..., sampler_class=C, sampler_kwargs=kw)`` builds the sampler on first use as
    ``C(env_factory, policy, n_workers, **kw)``: ``env_factory`` is a picklable zero-argument callable that builds one
    fresh meta-env, ``policy`` the SB3 policy whose architecture the parameters fill (the backend keeps its own
    copy of the architecture; parameters travel per call), ``n_workers`` the model's ``n_workers``. A backend owns
    its environments; tasks and parameters travel to it, environments never do.

    **What a backend guarantees.**

    - Per-task seeded streams: task i of a call draws its env resets from ``seed + i`` and its action noise from
      :func:`action_noise` with ``seed + i``, so the rollouts do not depend on how the tasks are spread over envs,
      processes or machines: the in-process (:class:`~sb3_maml.sampling.local.LocalSampler`), process and Ray
      backends give bitwise equal rollouts, episode returns (float64 sums of the env's own rewards, as SB3's
      ``Monitor`` sums them) and successes.
    - The callbacks' step sequence: ``on_step(n_envs, infos, dones, rewards, actions)`` is called once per
      vectorised step of the ``len(tasks)`` tasks (or of each wave of a VecEnv), with the infos the envs gave (their
      own keys, ``Monitor``'s ``episode``, the VecEnv's ``terminal_observation``) and the step's rewards and actions.
      A backend that collects elsewhere records the infos and dones there and replays them once the rollouts have
      arrived (:class:`RecordedSteps`, the rewards and actions from the rollouts): the same calls with
      equal infos, except ``info["episode"]["t"]``, the wall-clock seconds ``Monitor`` measured where the env ran,
      and except that the calls come after the whole collection (a callback that stops it saves no time). When
      ``on_step`` returns False it raises :class:`StopCollection`.
    - Faults it recovers from (a worker that dies or hangs) change nothing in the results; they are counted in
      :attr:`restarts`. What it cannot recover from raises an error carrying the cause, never a silent retry loop.
    """

    restarts: int
    """Workers restarted after a death or a hang, over the sampler's life (0 for in-process backends)."""

    parallel: bool
    """True if the envs are stepped outside this process, so the learner may use this process's cores."""

    def collect(
        self,
        tasks: Sequence[Any],
        params: Params,
        n_steps: int,
        on_step: StepHook,
        seed: int,
        deterministic: bool = False,
    ) -> Rollouts:
        """Run each task for ``n_steps`` steps with its slice of the batched ``params`` (leading dim T).

        :param deterministic: act with each task's distribution mode (a Gaussian's mean, a categorical's
            argmax) instead of sampling, as for deterministic evaluation episodes; ``log_probs`` are those
            of the actions taken. Training and inner steps always sample (a policy gradient needs sampled
            actions); the resets still follow ``seed``.
        """
        ...

    def close(self) -> None:
        """Release the backend's environments and processes (a later ``collect`` may start them again)."""
        ...


def action_noise(n_tasks: int, n_steps: int, noise_shape: tuple[int, ...], seed: int) -> th.Tensor:
    """Standard-normal noise of shape (T, n_steps, *noise_shape), task i from a generator seeded ``seed + i``."""
    out = th.empty((n_tasks, n_steps, *noise_shape))
    for i in range(n_tasks):
        out[i] = th.randn((n_steps, *noise_shape), generator=th.Generator().manual_seed(seed + i))
    return out


def categorical_sample(logits: th.Tensor, noise: th.Tensor) -> th.Tensor:
    """Categorical actions from pre-drawn standard-normal ``noise`` (one value per action), by the Gumbel-max
    trick on ``-log(-log(Phi(noise)))``; returned as float, with a trailing singleton dimension."""
    uniform = th.special.ndtr(noise).clamp(1e-12, 1 - 1e-12)
    gumbel = -th.log(-th.log(uniform))
    return (logits + gumbel).argmax(dim=-1, keepdim=True).to(th.float32)
