"""MAML with a TRPO outer update as a Stable-Baselines3 algorithm (built in the next issue)."""

__version__ = "0.1.0"
