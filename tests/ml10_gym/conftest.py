from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ml10_gym


@pytest.fixture(scope="session")
def metaworld_ml10() -> Any:
    """The reference benchmark, built once (about 10 s)."""
    import metaworld

    return metaworld.ML10(seed=0)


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
