"""The ML10 meta-environment: one or several Metaworld families behind the meta-env protocol."""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from ml10_gym import pool, rendering
from ml10_gym.fast import fast_env_class, stock_env_class
from ml10_gym.limits import REWARD_FUNCTION_VERSIONS
from ml10_gym.tasks import (
    ML10Task,
    check_family,
    goal_variations,
    resolve_families,
    sample_tasks,
    task_from_metaworld,
)
from ml10_gym.validation import all_finite, check_int

ObsType = npt.NDArray[np.float64]
ActType = npt.NDArray[np.float32]


def _observation_space() -> spaces.Box:
    """Metaworld's goal-hidden observation space.

    Two frames of (hand xyz, gripper opening, 14 object slots), then the goal's 3 slots, pinned to 0.
    """
    from metaworld.sawyer_xyz_env import SawyerXYZEnv

    hand = SawyerXYZEnv._HAND_SPACE
    objects = np.full(14, np.inf)
    frame_high = np.hstack((hand.high, 1.0, objects))
    frame_low = np.hstack((hand.low, -1.0, -objects))
    low = np.hstack((frame_low, frame_low, np.zeros(3)))
    high = np.hstack((frame_high, frame_high, np.zeros(3)))
    return spaces.Box(low, high, dtype=np.float64)


class ML10MetaEnv(gym.Env[ObsType, ActType]):
    """Meta-World ML10 families as one Gymnasium meta-environment.

    Observations are Metaworld's 39-d float64 vectors with the goal hidden (its 3 slots are zeros), so the
    agent must infer the goal from rewards; actions are ``Box(-1, 1, (4,))`` (end-effector xyz displacement
    and gripper). The task set is exactly ``metaworld.ML10(seed=benchmark_seed)``'s: 50 goal variations per
    family. Metaworld envs are built lazily, on first use, so making an env is cheap; the meta-envs of a
    process that do not render share them (:mod:`ml10_gym.pool`): a meta-env holds the env of its current
    family only. A copy (``copy.deepcopy``, pickling) has the same configuration and task and no episode.

    It follows the meta-env protocol of :mod:`ml10_gym.protocol`: :meth:`sample_tasks`, :meth:`set_task`
    (takes effect at the next reset and persists) and :meth:`get_task`. Until a task is set, each reset with a seed
    draws one from that seed (so ``reset(seed=s)`` starts the same episode whatever came before) and a reset without
    one keeps the task drawn last. A plain reset never moves to another task: the meta-learner sets them (for one
    RL agent trained across tasks, set a sampled task before each reset).

    ``info`` holds Metaworld's per-step entries, with ``success`` as a float 0.0/1.0 every step and
    ``task_name`` (the family). If MuJoCo warns of an instability or the observation is not finite, the step
    returns the last stable observation, reward 0 and ``truncated=True``, with ``info["sim_unstable"] = 1.0``.
    Through ``gym.make`` the :class:`~ml10_gym.wrappers.EpisodeSuccess` wrapper adds ``is_success`` on the
    last step of every episode: 1.0 if the episode succeeded at *any* step, which is what SB3 reads for
    ``rollout/success_rate``.

    ``reset(seed=s)`` behaves like Metaworld's ``env.seed(s)`` followed by ``reset()`` (Metaworld's own
    ``reset`` ignores its seed); it also seeds ``np_random``, which :meth:`sample_tasks` draws from.

    :param families: ``"train"`` (10 families), ``"test"`` (5), one family name, or a list of names.
    :param benchmark_seed: seed of ``metaworld.ML10`` whose goal variations are used.
    :param terminate_on_success: end the episode (``terminated=True``) at the first successful step.
    :param render_mode: ``"rgb_array"``, ``"depth_array"``, ``"human"`` or None, passed to Metaworld.
    :param width: render width in pixels.
    :param height: render height in pixels.
    :param camera_name: a Metaworld camera (e.g. ``"corner"``), or None for the default.
    :param shadow_size: the side in pixels of MuJoCo's square shadow map when rendering, or None for the model's
        own (4096). Rendering in software (EGL or OSMesa without a GPU) spends most of a frame on it: 1024 renders
        about 1.7 times as fast, with coarser shadow edges.
    :param fast: step :mod:`ml10_gym.fast`'s subclasses of the Metaworld envs, which give identical results
        faster; False uses Metaworld's stock classes.
    :param reward_function_version: Metaworld's reward functions, ``"v2"`` (the default) or ``"v1"``; also in
        :attr:`reward_function_version`, the ``info`` of every reset, and (through ``gym.make``) ``env.spec.kwargs``.
    :raises ValueError: for an unknown ``reward_function_version``, ``render_mode``, a bad ``benchmark_seed`` or
        ``shadow_size``.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 80}  # noqa: RUF012

    def __init__(
        self,
        families: str | Iterable[str] = "train",
        *,
        benchmark_seed: int = 0,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        shadow_size: int | None = None,
        fast: bool = True,
        reward_function_version: str = "v2",
    ) -> None:
        self.families = resolve_families(families)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if render_mode == "human" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ValueError(  # MuJoCo's viewer would abort the process (GLFW finds no monitor)
                "render_mode='human' opens a window and this machine has no display (neither DISPLAY nor "
                "WAYLAND_DISPLAY is set): use render_mode='rgb_array' (offscreen, MUJOCO_GL=egl) and save the frames"
            )
        check_int("shadow_size", shadow_size, none="the model's shadow map")
        self.shadow_size = None if shadow_size is None else int(shadow_size)
        if isinstance(benchmark_seed, bool) or not isinstance(benchmark_seed, (int, np.integer)) or benchmark_seed < 0:
            raise ValueError(f"benchmark_seed must be a non-negative integer, got {benchmark_seed!r}")
        self.benchmark_seed = int(benchmark_seed)
        if not isinstance(reward_function_version, str) or reward_function_version not in REWARD_FUNCTION_VERSIONS:
            raise ValueError(
                f"reward_function_version must be one of {list(REWARD_FUNCTION_VERSIONS)} (Metaworld's reward "
                f"functions; 'v2' is the default), got {reward_function_version!r}"
            )
        self.reward_function_version = reward_function_version
        if not isinstance(terminate_on_success, (bool, np.bool_)):  # "no" would be truthy
            raise ValueError(f"terminate_on_success must be True or False, got {terminate_on_success!r}")
        self.terminate_on_success = bool(terminate_on_success)
        self.fast = bool(fast)
        self.render_mode = render_mode
        self._render_kwargs = {"width": width, "height": height, "camera_name": camera_name}
        self.observation_space: spaces.Box = _observation_space()  # type: ignore[assignment]
        self.action_space: spaces.Box = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)  # type: ignore[assignment]
        self._init_envs()
        self._task: ML10Task | None = None  # selected by set_task, used from the next reset on
        self._task_set = False  # whether a task was set (else each seeded reset draws one from its seed)
        self._episode_task: ML10Task | None = None
        self._episode_over = False

    def _init_envs(self) -> None:
        # Renderers hold a GL context each: a rendering meta-env keeps its envs (one per family) to itself.
        self._pool = pool.SHARED if self.render_mode is None else pool.EnvPool()
        self._loan: list[pool.Loan] = []  # the env of the current family, lent by the pool
        self._leave: Any = None  # gives it back and leaves the pool (on close, or when this env is collected)
        self._active: Any = None  # the Metaworld env of the current episode

    def __getstate__(self) -> dict[str, Any]:
        excluded = {"_pool", "_loan", "_leave", "_active", "_last_obs", "_warnings", "_episode_task"}
        return {k: v for k, v in self.__dict__.items() if k not in excluded}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, _episode_task=None, _episode_over=False)
        self._init_envs()

    # -- meta-env protocol -------------------------------------------------------------------------------
    def sample_tasks(self, n_tasks: int) -> list[ML10Task]:
        """``n_tasks`` tasks spread evenly over the families (see :func:`ml10_gym.tasks.sample_tasks`)."""
        return sample_tasks(self.families, n_tasks, self.np_random, self.benchmark_seed)

    def set_task(self, task: ML10Task | Any) -> None:
        """Select the task for the next reset; it persists across resets.

        :param task: an :class:`~ml10_gym.tasks.ML10Task`, or a ``metaworld.Task`` of one of the families.
        :raises ValueError: for a task of another family, naming both.
        :raises TypeError: for anything that is not a task.
        """
        if not isinstance(task, ML10Task):
            if not (hasattr(task, "env_name") and hasattr(task, "data")):
                raise TypeError(f"set_task takes an ML10Task or a metaworld.Task, got {type(task).__name__}")
            task = task_from_metaworld(task, self.benchmark_seed)
        family = check_family(task.family)
        if family not in self.families:
            raise ValueError(f"task of family {family!r} cannot be set on an env of families {list(self.families)}")
        expected = goal_variations(family, self.benchmark_seed).shape[1]
        if len(task.rand_vec) != expected or not np.isfinite(task.rand_vec).all():
            raise ValueError(
                f"a {family} task's rand_vec must be {expected} finite numbers (its objects' and goal's positions), "
                f"got {task.rand_vec!r}"
            )
        self._task, self._task_set = task, True  # the running episode, if any, keeps its task until the next reset

    def get_task(self) -> ML10Task:
        """The task set last, or the one the last seeded reset drew."""
        if self._task is None:
            raise RuntimeError("no task yet: call set_task(task) or reset() first")
        return self._task

    # -- gymnasium API -----------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Start an episode of the current task. ``options={"task": task}`` sets a task first.

        Until a task is set (``set_task`` or the option), the task is drawn from ``seed``: a reset with a seed
        starts the same episode whatever the env did before, and one without a seed keeps the task drawn last.
        """
        # No episode until this reset succeeds: a reset that raises leaves none to step, and _lend may give the
        # held env back to the pool, where another meta-env can borrow it, before something below raises.
        self._active, self._episode_task = None, None
        if options is not None and (not isinstance(options, dict) or set(options) - {"task"}):
            raise ValueError(f"options may hold 'task' (an ML10Task to set first) and nothing else, got {options!r}")
        super().reset(seed=seed)
        if options is not None and "task" in options:
            self.set_task(options["task"])
        if self._task is None or (seed is not None and not self._task_set):
            # drawn apart from np_random, so that sample_tasks after reset(seed) repeats
            self._task = sample_tasks(self.families, 1, np.random.default_rng(seed), self.benchmark_seed)[0]
        task = self._task
        loan = self._lend(task)
        env = loan.env
        if seed is not None:
            env.seed(seed)
        if loan.task != task:
            env.set_task(task.to_metaworld())
            loan.task = task
        obs, _ = env.reset()
        self._last_obs = obs
        self._warnings = env.data.warning.number  # MuJoCo's warning counters: a view, looked up once per episode
        self._active, self._episode_task, self._episode_over = env, task, False
        return obs, {"task_name": task.family, "reward_function_version": self.reward_function_version}

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._active is None:
            raise RuntimeError(
                "ML10MetaEnv.step() called before reset() (or after a reset that raised); call reset() first"
            )
        if self._episode_over:
            raise RuntimeError("the episode is over (terminated or truncated); call reset() before stepping again")
        action = np.asarray(action)
        if action.dtype.kind not in "fiu":  # a bool, complex or object array
            raise ValueError(f"action must be an array of real numbers, got dtype {action.dtype}")
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if not all_finite(action):
            raise ValueError(f"action must be finite, got {action}")
        warnings = self._warnings
        warnings_before = int(warnings.sum())
        obs, reward, terminated, truncated, info = self._active.step(action)
        info = dict(info)
        if int(warnings.sum()) > warnings_before or not all_finite(obs):
            # The simulation went unstable: as Metaworld's own guard intends, keep the last stable observation
            # with no reward, and end the episode (the state cannot be trusted).
            obs, reward, truncated = self._last_obs, 0.0, True
            info["sim_unstable"] = 1.0
        self._last_obs = obs
        info["success"] = float(info.get("success", 0.0))
        info["task_name"] = self._episode_task.family  # type: ignore[union-attr]  # set with _active
        terminated = bool(terminated) or (self.terminate_on_success and info["success"] > 0)
        self._episode_over = terminated or bool(truncated)
        return obs, float(reward), terminated, bool(truncated), info

    def render(self) -> Any:
        if self.render_mode is None:
            gym.logger.warn("render() called on an ML10MetaEnv made without render_mode; returning None")
            return None
        if self._active is None:
            raise RuntimeError("render() needs an episode: call reset() first")
        return self._active.render()

    def close(self) -> None:
        """Give the Metaworld env back to the pool; envs nobody uses any more are closed."""
        if self._leave is not None:
            self._leave()
        self._leave, self._active = None, None

    # -- internals ---------------------------------------------------------------------------------------
    def _lend(self, task: ML10Task) -> pool.Loan:
        """The env of ``task``'s family: the one held if it is of that family, else one from the pool."""
        key = (task.family, self.fast, self.reward_function_version)
        if self._loan and self._loan[0].key == key:
            return self._loan[0]
        if self._leave is None:
            self._leave = self._pool.join(self, self._loan)
        if self._loan:
            self._pool.give_back(self._loan.pop())
        self._loan.append(self._pool.borrow(key, task, lambda: self._build(task.family)))
        return self._loan[0]

    def _build(self, family: str) -> Any:
        if self.render_mode in ("rgb_array", "depth_array"):
            rendering.ensure_gl_backend()  # before the first renderer is made
            rendering.close_at_exit(self)  # EGL prints errors for renderers freed after exit
        env_cls = fast_env_class(family) if self.fast else stock_env_class(family)
        version = self.reward_function_version
        env = env_cls(render_mode=self.render_mode, reward_function_version=version, **self._render_kwargs)
        if self.shadow_size is not None:  # read when the renderer's GL context is made, at the first render
            env.model.vis.quality.shadowsize = self.shadow_size
        return env
