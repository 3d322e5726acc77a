from sb3_maml.maml_trpo.maml_trpo import MAMLTRPO
from sb3_maml.maml_trpo.policies import MlpPolicy

__all__ = ["MAMLTRPO", "MlpPolicy"]
