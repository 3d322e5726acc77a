"""What several test modules share: small meta-envs and configurations, comparisons, reference problems.

Test modules import these from here, never from one another or from a ``conftest.py`` (those hold fixtures only).
Importing this module registers ``TestBandit-v0``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy

import ml10_gym
import sb3_maml  # noqa: F401  # registers MAML-PointNav-v0
from sb3_maml.app.config import ExperimentConfig
from sb3_maml.common import adaptation
from sb3_maml.maml_trpo import trust_region

# Meta-envs and configurations ------------------------------------------------------------------------------------


class BanditMetaEnv(gym.Env):
    """A test-only Discrete meta-env: the task is the rewarding arm; observations are constant."""

    def __init__(self, n_arms: int = 3) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, (1,), dtype=np.float32)
        self.action_space = spaces.Discrete(n_arms)
        self._arm: int | None = None

    def sample_tasks(self, n_tasks: int) -> list[int]:
        return [int(a) for a in self.np_random.integers(0, self.action_space.n, size=n_tasks)]

    def set_task(self, task: int) -> None:
        self._arm = int(task)

    def get_task(self) -> int:
        assert self._arm is not None
        return self._arm

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if self._arm is None:
            self._arm = self.sample_tasks(1)[0]
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict]:
        reward = float(int(action) == self._arm)
        return np.zeros(1, dtype=np.float32), reward, False, False, {"success": reward}


gym.register("TestBandit-v0", entry_point=BanditMetaEnv, max_episode_steps=5)


def point_nav(max_episode_steps: int = 10) -> gym.Env:
    return gym.make("MAML-PointNav-v0", max_episode_steps=max_episode_steps)


TINY = {
    "meta_batch_size": 4,
    "episodes_per_task": 2,
    "n_workers": 1,
    "policy_kwargs": {"net_arch": {"pi": [16, 16], "vf": [8]}},
}
"""A tiny configuration: one iteration is 4 tasks x 2 episodes x 10 steps x 2 phases = 160 steps."""

POINT_NAV_RUN = ExperimentConfig(
    env="MAML-PointNav-v0",
    eval_env="MAML-PointNav-v0",
    iterations=1,
    meta_batch_size=2,
    episodes_per_task=1,
    max_episode_steps=10,
    eval_freq=1,
    eval_tasks=2,
    eval_episodes_per_step=1,
    checkpoint_freq=1,
)
"""An experiment of seconds: one iteration of 2 PointNav tasks x 1 episode of 10 steps."""


# Comparisons and scripted actions for ML10 ------------------------------------------------------------------------


def scripted_action(env: gym.Env, obs: np.ndarray) -> np.ndarray:
    """Metaworld's scripted expert for the current family, shown the goal that ML10 hides.

    The experts read the goal from the observation's last 3 slots, which ML10 zeroes; the test reveals it
    from the Metaworld env inside (private, test-only) so that every family reaches success.
    """
    from metaworld.policies import ENV_POLICY_MAP

    unwrapped = env.unwrapped
    assert isinstance(unwrapped, ml10_gym.ML10MetaEnv)
    family = unwrapped.get_task().family
    policy = _POLICIES.setdefault(family, ENV_POLICY_MAP[ml10_gym.tasks.metaworld_name(family)]())
    revealed = obs.copy()
    revealed[-3:] = unwrapped._active._target_pos
    return np.clip(policy.get_action(revealed), -1.0, 1.0).astype(np.float32)


_POLICIES: dict[str, Any] = {}


def assert_bitwise_equal(a: Any, b: Any) -> None:
    """Equal to the bit, types and dtypes too, through lists, tuples and dicts (trajectories, infos)."""
    assert type(a) is type(b)
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_bitwise_equal(x, y)
    elif isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_bitwise_equal(a[key], b[key])
    else:
        assert a == b


# Reference problems and callbacks ---------------------------------------------------------------------------------


def setup_problem(space: gym.Space, n_inner: int, seed: int = 0):  # type: ignore[no-untyped-def]
    th.manual_seed(seed)
    policy = ActorCriticPolicy(
        gym.spaces.Box(-1, 1, (3,)),
        space,
        lambda _: 1e-3,
        net_arch={"pi": [5, 5], "vf": [4]},
        activation_fn=th.nn.Tanh,
        log_std_init=-0.3,
    ).to(th.float64)
    names = adaptation.actor_parameter_names(policy)
    like = [dict(policy.named_parameters())[n] for n in names]
    gen = th.Generator().manual_seed(seed)

    def data() -> adaptation.InnerData:
        obs = th.randn(3, 6, 3, generator=gen, dtype=th.float64)
        if isinstance(space, gym.spaces.Discrete):
            actions = th.randint(0, int(space.n), (3, 6), generator=gen).to(th.float64)
        else:
            actions = th.randn(3, 6, 2, generator=gen, dtype=th.float64)
        return adaptation.InnerData(obs, actions, th.randn(3, 6, generator=gen, dtype=th.float64))

    inner = [data() for _ in range(n_inner)]
    post_obs = th.randn(3, 6, 3, generator=gen, dtype=th.float64)
    theta = trust_region.flatten([p.detach() for p in like])
    return policy, names, like, inner, post_obs, theta


class StepLog(BaseCallback):
    """What a callback sees at each step: the timesteps, the episodes that ended, the rewards and actions."""

    def __init__(self) -> None:
        super().__init__()
        self.timesteps: list[int] = []
        self.episode_ends: list[int] = []
        self.rewards: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.timesteps.append(self.num_timesteps)
        self.episode_ends.append(int(np.sum(self.locals["dones"])))
        self.rewards.append(np.array(self.locals["rewards"]))
        self.actions.append(np.array(self.locals["actions"]))
        return True


TASKS = [(0.1, 0.2), (-0.3, 0.1), (0.4, -0.4), (0.0, 0.3)]
"""PointNav goals used by the sampler tests."""


# Faults of sampler workers ------------------------------------------------------------------------------------------

HANG_SECONDS = 900.0
"""How long a "stuck simulator" sleeps in the fault tests: far beyond the timeouts they give the samplers and any
start-up delay of a loaded 2-core machine (replacing a hung Ray actor and collecting its block again once took 71 s
there), so a collection that ends before it did not wait for the hang."""


def _start_time(pid: int) -> str | None:
    """The start time (in clock ticks after boot) of process ``pid``, ``None`` if it is gone or a zombie: with the
    PID it names one process, whatever PIDs are reused later."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()  # after the name, which may hold spaces and parentheses
    except FileNotFoundError:
        return None
    return None if fields[0] == "Z" else fields[19]


def hang(pid_file: str) -> None:
    """Write this process's PID and start time to ``pid_file``, then sleep :data:`HANG_SECONDS`, as a stuck simulator
    would."""
    import os
    import time

    with open(pid_file, "w") as file:
        file.write(f"{os.getpid()} {_start_time(os.getpid())}")
    time.sleep(HANG_SECONDS)


def is_gone(pid_file: str, within: float = 60.0) -> bool:
    """Whether the process :func:`hang` recorded in ``pid_file`` is gone (exited, or a zombie) within ``within``
    seconds. One still there then is killed, so that a failing test leaves no sleeping process behind."""
    import os
    import signal
    import time

    with open(pid_file) as file:
        pid, started = file.read().split()
    deadline = time.monotonic() + within
    while _start_time(int(pid)) == started:
        if time.monotonic() > deadline:
            os.kill(int(pid), signal.SIGKILL)
            return False
        time.sleep(0.2)
    return True
