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

from gymnasium.envs.registration import WrapperSpec, register

from ml10_gym.env import DEFAULT_EPISODE_STEPS, MAX_EPISODE_STEPS, REWARD_FUNCTION_VERSIONS, ML10MetaEnv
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

__version__ = "0.1.0"

__all__ = [
    "ALL_TASKS",
    "DEFAULT_EPISODE_STEPS",
    "MAX_EPISODE_STEPS",
    "META_ENV_METHODS",
    "REWARD_FUNCTION_VERSIONS",
    "TEST_TASKS",
    "TRAIN_TASKS",
    "ML10MetaEnv",
    "ML10Task",
    "MetaEnv",
    "all_tasks",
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


def env_ids() -> list[str]:
    """Every id this package registers: the 15 families, then ``ML10-train-v0`` and ``ML10-test-v0``."""
    return [f"ML10-{family}-v0" for family in ALL_TASKS] + ["ML10-train-v0", "ML10-test-v0"]


# Meta-training families
register(
    id="ML10-reach-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "reach", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-push-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "push", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-pick-place-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "pick-place", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-door-open-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "door-open", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-drawer-close-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "drawer-close", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-button-press-topdown-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "button-press-topdown", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-peg-insert-side-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "peg-insert-side", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-window-open-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "window-open", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-sweep-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "sweep", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-basketball-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "basketball", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)

# Held-out (meta-test) families
register(
    id="ML10-drawer-open-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "drawer-open", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-door-close-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "door-close", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-shelf-place-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "shelf-place", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-sweep-into-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "sweep-into", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-lever-pull-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "lever-pull", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)

# Mixtures of the split
register(
    id="ML10-train-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "train", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
register(
    id="ML10-test-v0",
    entry_point=_ENTRY_POINT,
    kwargs={"families": "test", "reward_function_version": "v2"},
    max_episode_steps=DEFAULT_EPISODE_STEPS,
    additional_wrappers=_EPISODE_SUCCESS,
    disable_env_checker=True,
)
