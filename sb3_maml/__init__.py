"""MAML with a TRPO outer update as a Stable-Baselines3 algorithm.

>>> from sb3_maml import MAMLTRPO
>>> model = MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0)   # the paper's configuration
>>> model.steps_per_iteration   # 20 tasks x 10 episodes x 150 steps, before and after one inner step
60000

``model.learn(progress_bar=True)`` then runs the paper's 300 meta-iterations (18M env steps; hours).

Importing the package registers ``MAML-PointNav-v0`` (a fast, MuJoCo-free meta-env) and the ML10 ids.
"""

import ml10_gym  # noqa: F401  # registers the ML10 ids, so MAMLTRPO("MlpPolicy", "ML10-train-v0") works
from sb3_maml import envs  # noqa: F401  # registers MAML-PointNav-v0
from sb3_maml.common.adaptation import Params
from sb3_maml.maml_trpo import MAMLTRPO, MlpPolicy
from sb3_maml.sampling import Rollouts

__version__ = "0.1.0"

__all__ = ["MAMLTRPO", "MlpPolicy", "Params", "Rollouts"]
