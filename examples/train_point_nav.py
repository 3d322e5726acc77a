"""Meta-train MAML-TRPO on 2-D point navigation (about 20 s on one core), then adapt to new goals.

python examples/train_point_nav.py
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.evaluation import adaptation_rollouts

th.set_num_threads(1)
env = gym.make("MAML-PointNav-v0", max_episode_steps=20)
model = MAMLTRPO(
    "MlpPolicy",
    env,
    meta_batch_size=20,
    episodes_per_task=10,
    baseline="linear",
    seed=0,
    verbose=1,
    policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [32, 32]}},
)
model.learn(total_timesteps=15 * model.steps_per_iteration, progress_bar=True)

eval_env = gym.make("MAML-PointNav-v0", max_episode_steps=20)
eval_env.reset(seed=1)
tasks = eval_env.unwrapped.sample_tasks(10)
(before, after), params = adaptation_rollouts(model, tasks, env=eval_env)
for label, rollouts in (("before adaptation", before), ("after one step", after)):
    print(f"{label}: mean return {np.mean(rollouts.episode_returns):.2f}")
