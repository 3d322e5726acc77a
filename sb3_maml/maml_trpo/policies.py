# MAML-TRPO works with SB3's actor-critic policies; the aliases name the ones it accepts.
from stable_baselines3.common.policies import ActorCriticPolicy

MlpPolicy = ActorCriticPolicy
