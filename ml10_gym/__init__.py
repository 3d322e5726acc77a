"""Meta-World ML10 as Gymnasium meta-environments.

>>> import gymnasium as gym
>>> import ml10_gym
>>> env = gym.make("ML10-door-close-v0")      # one family, its 50 goal variations
>>> task = env.unwrapped.sample_tasks(1)[0]
>>> env.unwrapped.set_task(task)
>>> obs, info = env.reset(seed=0)

Ids: ``ML10-<family>-v0`` for each of the 15 families, ``ML10-train-v0`` (the 10 training families) and
``ML10-test-v0`` (the 5 held-out ones). Episodes last 150 steps (the paper's length) unless
``gym.make(..., max_episode_steps=N)`` asks for 1 to 500; ``gym.make(..., reward_function_version="v1")``
selects Metaworld's older reward functions (``"v2"``, the default, is recorded in ``env.spec.kwargs``).
The meta-env protocol is in :mod:`ml10_gym.protocol`.
"""

from typing import TYPE_CHECKING, Any

from gymnasium.envs.registration import WrapperSpec, register

from ml10_gym.limits import DEFAULT_EPISODE_STEPS, MAX_EPISODE_STEPS, REWARD_FUNCTION_VERSIONS, check_episode_limit
from ml10_gym.protocol import META_ENV_METHODS, MetaEnv, check_meta_env, missing_meta_env_methods
from ml10_gym.tasks import (
    ALL_TASKS,
    TEST_TASKS,
    TRAIN_TASKS,
    ML10Task,
    all_tasks,
    get_task,
    goal_variations,
    task_from_metaworld,
)

if TYPE_CHECKING:
    from ml10_gym.env import ML10MetaEnv

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    """``ML10MetaEnv`` on first use: importing ``ml10_gym`` (to register its ids) loads neither Metaworld nor
    MuJoCo; making an env does."""
    if name == "ML10MetaEnv":
        from ml10_gym.env import ML10MetaEnv

        return ML10MetaEnv
    raise AttributeError(f"module 'ml10_gym' has no attribute {name!r}")


__all__ = [
    "ALL_TASKS",
    "DEFAULT_EPISODE_STEPS",
    "MAX_EPISODE_STEPS",
    "META_ENV_METHODS",
    "REGISTRATIONS",
    "REWARD_FUNCTION_VERSIONS",
    "TEST_TASKS",
    "TRAIN_TASKS",
    "ML10MetaEnv",
    "ML10Task",
    "MetaEnv",
    "all_tasks",
    "check_episode_limit",
    "check_meta_env",
    "env_ids",
    "get_task",
    "goal_variations",
    "missing_meta_env_methods",
    "task_from_metaworld",
]

_ENTRY_POINT = "ml10_gym.env:ML10MetaEnv"
# Outside TimeLimit, so that it sees truncation by the episode limit (adds info["is_success"]).
_EPISODE_SUCCESS = (WrapperSpec("EpisodeSuccess", "ml10_gym.wrappers:EpisodeSuccess", {}),)
# Gymnasium's passive checker would warn at every make that the 3 goal slots have equal bounds: Metaworld
# pins them to 0 to hide the goal. The test suite runs the full check_env on every id instead.


REGISTRATIONS: dict[str, str] = {
    **{f"ML10-{family}-v0": family for family in ALL_TASKS},  # one family each, training then held-out
    "ML10-train-v0": "train",  # the 10 training families
    "ML10-test-v0": "test",  # the 5 held-out families
}
"""The registration table: each id and the ``families`` its meta-env is made with (all else is shared)."""


def env_ids() -> list[str]:
    """Every id this package registers: the 15 families, then ``ML10-train-v0`` and ``ML10-test-v0``."""
    return list(REGISTRATIONS)


for _id, _families in REGISTRATIONS.items():
    register(
        id=_id,
        entry_point=_ENTRY_POINT,
        kwargs={"families": _families, "reward_function_version": "v2"},
        max_episode_steps=DEFAULT_EPISODE_STEPS,
        additional_wrappers=_EPISODE_SUCCESS,
        disable_env_checker=True,
    )
