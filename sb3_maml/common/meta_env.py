"""Meta-env plumbing shared by the algorithm, its samplers, the evaluation and the callbacks.

A *meta-env* follows the protocol of :mod:`ml10_gym.protocol` (``sample_tasks``, ``set_task``, ``get_task`` on
the unwrapped env). These helpers turn what a user passes (a registered id, an env, a VecEnv of meta-envs) into
what the samplers need: a picklable factory of fresh copies, or a VecEnv with one column per task.
"""

from __future__ import annotations

import copy
import functools
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import cloudpickle
import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from ml10_gym.protocol import META_ENV_METHODS, check_meta_env

OBSERVATION_SPACES: tuple[type[spaces.Space], ...] = (spaces.Box, spaces.Discrete)
"""The observation spaces ``MAMLTRPO``'s policies take (SB3's MLP policies; a Dict or Tuple one is flattened first)."""

ACTION_SPACES: tuple[type[spaces.Space], ...] = (spaces.Box, spaces.Discrete)
"""The action spaces ``MAMLTRPO``'s policies act in: a Gaussian policy on a Box with finite bounds, a categorical one
on a Discrete space."""


def check_spaces(env: gym.Env | VecEnv) -> None:
    """Refuse an env whose spaces ``MAMLTRPO``'s policies cannot act in (:data:`OBSERVATION_SPACES`,
    :data:`ACTION_SPACES`), saying what is allowed, before SB3 builds anything.

    >>> check_spaces(gym.make("MountainCarContinuous-v0"))
    >>> try:
    ...     check_spaces(gym.make("Blackjack-v1"))
    ... except ValueError as error:
    ...     print(str(error)[:40])
    observation space Tuple(Discrete(32), Di
    """
    observation, action = env.observation_space, env.action_space
    if not isinstance(observation, OBSERVATION_SPACES):
        raise ValueError(
            f"observation space {observation} is not supported: MAMLTRPO's policies take a Box or Discrete one "
            "(flatten a Dict or Tuple space, e.g. gymnasium.wrappers.FlattenObservation)"
        )
    if not isinstance(action, ACTION_SPACES):
        raise ValueError(
            f"action space {action} is not supported: MAMLTRPO's policies act in a Box with finite bounds (Gaussian) "
            "or a Discrete space (categorical)"
        )
    if isinstance(action, spaces.Box) and not (np.isfinite(action.low).all() and np.isfinite(action.high).all()):
        raise ValueError(
            f"action space {action} has infinite bounds: give the Box the finite bounds its actions really have (the "
            "Gaussian policy's actions are clipped to them), in the env or in a gymnasium.ActionWrapper that sets "
            "action_space; gymnasium.wrappers.ClipAction cannot: the space it gives is unbounded"
        )


@dataclass(frozen=True)
class Prebuilt:
    """A factory that returns an env built already (DummyVecEnv takes factories, not envs)."""

    env: gym.Env

    def __call__(self) -> gym.Env:
        return self.env


def env_factory(env: gym.Env) -> Callable[[], gym.Env]:
    """A picklable function that builds fresh copies of ``env`` (without a Monitor wrapper).

    The copies are deep copies of the instance, so that what a user set on it after ``gym.make`` (an attribute of
    the unwrapped env, a wrapper) holds in every task's env, in this process and in worker processes alike. An
    instance that cannot be pickled (worker processes receive it pickled with cloudpickle) but has a spec is remade
    from the spec instead, with the keyword arguments it was made with.
    """
    inner = env.env if isinstance(env, Monitor) else env
    if inner.spec is not None:
        try:
            cloudpickle.dumps(inner)
        except Exception:  # whatever an env's pickling raises (a lock, an open renderer, a generator)
            return functools.partial(gym.make, inner.spec)
    return functools.partial(copy.deepcopy, inner)


def check_waves(env: VecEnv, n_tasks: int) -> None:
    """Raise ValueError unless ``n_tasks`` tasks fill whole waves of the VecEnv's ``num_envs`` columns."""
    if n_tasks % env.num_envs:
        raise ValueError(
            f"meta_batch_size={n_tasks} must be a multiple of the VecEnv's num_envs={env.num_envs} "
            "(tasks run in waves of num_envs)"
        )


def meta_vec_env(env: gym.Env | VecEnv | str, n_tasks: int) -> VecEnv:
    """A VecEnv of task columns for ``n_tasks`` tasks from an id, an env or a VecEnv of meta-envs.

    An id, a single env or a one-env DummyVecEnv gives a DummyVecEnv of ``n_tasks`` Monitor-wrapped copies (the
    given env first); any other VecEnv is used as it is, running the tasks in waves of ``num_envs``.

    :raises TypeError: if the env does not follow the meta-env protocol, naming the missing methods.
    :raises ValueError: if a VecEnv's ``num_envs`` does not divide ``n_tasks``.
    """
    if isinstance(env, str):
        env = gym.make(env)
    check_meta_vec_env(env)
    if isinstance(env, DummyVecEnv) and env.num_envs == 1:
        env = env.envs[0]  # widened below, as a single env is
    if isinstance(env, VecEnv):
        check_waves(env, n_tasks)
        return env
    first = env if isinstance(env, Monitor) else Monitor(env)
    factory = env_factory(first)
    return DummyVecEnv([Prebuilt(first), *(Prebuilt(Monitor(factory())) for _ in range(n_tasks - 1))])


def check_meta_vec_env(env: gym.Env | VecEnv) -> None:
    """Raise TypeError naming what is missing if ``env`` (or a VecEnv's sub-envs) is not a meta-env."""
    if isinstance(env, VecEnv):
        missing = [m for m in META_ENV_METHODS if not env.has_attr(m)]
        if missing:
            raise TypeError(f"the VecEnv's sub-envs are not meta-environments: they lack {', '.join(missing)}")
    else:
        check_meta_env(env)


def given_meta_env(env: gym.Env | VecEnv | str | None) -> gym.Env | VecEnv | None:
    """What a user passed as a model's env: an id made into an env (with ``gym.make``, not SB3's ``maybe_make_env``,
    which asks for rgb_array rendering), checked to be a meta-env; None stays None.

    :raises TypeError: if it is not a meta-env (:func:`check_meta_vec_env`).
    :raises ValueError: if its spaces are not ones the policies act in (:func:`check_spaces`).
    """
    if isinstance(env, str):
        env = gym.make(env)
    if env is not None:
        check_meta_vec_env(env)
        check_spaces(env)
    return env


def episode_limit(env: gym.Env | VecEnv, remedy: str = "or pass n_steps, the steps per task and phase") -> int:
    """The ``max_episode_steps`` of the env's TimeLimit (a VecEnv's: its first sub-env's).

    :param remedy: what the error says to do besides making the env with a TimeLimit.
    :raises ValueError: if the env has none.
    """
    try:
        if isinstance(env, VecEnv):
            limit = env.get_attr("_max_episode_steps", indices=[0])[0]
        else:
            limit = env.get_wrapper_attr("_max_episode_steps")
    except AttributeError:
        limit = None
    if not isinstance(limit, int) or limit < 1:
        raise ValueError(
            f"cannot tell the episode length: the env has no TimeLimit (make it with max_episode_steps, {remedy})"
        )
    return limit


def warn_unless_whole_episodes(n_steps: int, env: gym.Env | VecEnv) -> None:
    """Warn if ``n_steps`` steps per task and phase cut the env's episodes (of its TimeLimit): the last episode of each
    task then ends at the cut, as if terminal, and with ``n_steps`` below the limit none completes (no returns, no
    success are logged). An env without a TimeLimit is not checked.
    """
    try:
        limit = episode_limit(env)
    except ValueError:
        return
    if n_steps % limit:
        warnings.warn(
            f"n_steps={n_steps} is not a whole number of the env's {limit}-step episodes: each task's last episode is "
            f"cut after {n_steps % limit} steps and ends there as if terminal"
            + (" (no episode completes, so no return or success is logged)" if n_steps < limit else "")
            + f"; n_steps=None takes episodes_per_task x {limit}",
            UserWarning,
            stacklevel=3,
        )
