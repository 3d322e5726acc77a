"""Wrappers that ``gym.make`` applies to the ML10 ids."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from ml10_gym.limits import check_episode_limit


def episode_limit(env: gym.Env) -> int | None:
    """The ``max_episode_steps`` of the innermost TimeLimit around ``env``, or None if there is none."""
    limit = None
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            limit = env._max_episode_steps
        env = env.env
    return limit


class EpisodeSuccess(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Add ``info["is_success"]`` on the last step of each episode: 1.0 if any step had ``success``, else 0.0.

    SB3 reads ``is_success`` at episode ends for ``rollout/success_rate``. The wrapper sits outside
    ``TimeLimit`` so that it sees truncation by the episode limit. Being the one ML10 layer that sees that
    limit at ``gym.make``, it is also where ``max_episode_steps`` is checked (:func:`~ml10_gym.env.
    check_episode_limit`: Metaworld cannot run episodes longer than 500 steps), before any env is built.

    :param env: an env whose steps report ``info["success"]``.
    :raises ValueError: if a TimeLimit inside allows more than 500 steps.
    """

    def __init__(self, env: gym.Env) -> None:
        limit = episode_limit(env)
        if limit is not None:
            check_episode_limit(limit)
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._succeeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._succeeded = False
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._succeeded = self._succeeded or float(info.get("success", 0.0)) > 0
        if terminated or truncated:
            info["is_success"] = float(self._succeeded)
        return obs, reward, terminated, truncated, info
