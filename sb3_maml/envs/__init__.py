"""Meta-envs shipped with sb3_maml; registered on import of ``sb3_maml``."""

from gymnasium.envs.registration import register

from sb3_maml.envs.point_nav import PointNavEnv

__all__ = ["PointNavEnv"]

register(
    id="MAML-PointNav-v0",
    entry_point="sb3_maml.envs.point_nav:PointNavEnv",
    max_episode_steps=100,
)
