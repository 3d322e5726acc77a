"""ML10's episode limits and reward-function versions: plain constants, importable without Metaworld or MuJoCo."""

from __future__ import annotations

MAX_EPISODE_STEPS = 500
"""Metaworld's hard horizon: its ``step`` raises past 500 steps in one episode."""


def check_episode_limit(max_episode_steps: int) -> None:
    """Raise ValueError unless ``max_episode_steps`` is within Metaworld's 1 to :data:`MAX_EPISODE_STEPS`.

    >>> check_episode_limit(501)
    Traceback (most recent call last):
    ...
    ValueError: max_episode_steps must be between 1 and 500 (Metaworld's limit), got 501
    """
    if isinstance(max_episode_steps, bool) or not 1 <= max_episode_steps <= MAX_EPISODE_STEPS:
        raise ValueError(
            f"max_episode_steps must be between 1 and {MAX_EPISODE_STEPS} (Metaworld's limit), got {max_episode_steps}"
        )


DEFAULT_EPISODE_STEPS = 150
"""The paper's episode length, the registered ``max_episode_steps``."""

REWARD_FUNCTION_VERSIONS: tuple[str, ...] = ("v2", "v1")
"""Metaworld 3.1's reward functions: ``"v2"`` (its default, the one ML10 results are reported with) and ``"v1"``."""
