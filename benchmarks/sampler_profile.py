"""Where a sampler worker's time goes: cProfile of one worker-like collection, split by layer.

    python -m benchmarks.sampler_profile [--steps 1500] [--envs 10] [--top 0]

As a worker of ``sb3_maml.sampling.process`` collects: ``VecEnvSampler`` over a ``DummyVecEnv`` of
``--envs`` Monitor-wrapped ``gym.make("ML10-train-v0")`` envs, one training task per column (spread over the
families), ``--steps`` steps per column (150-step episodes), the paper's (100, 100) tanh policy, one torch
thread. A first collection builds the Metaworld envs; the second, on new tasks as in the next
meta-iteration, is profiled. Printed: the wall-clock, then seconds and shares of

- physics: MuJoCo's own calls (``mj_step``, ``mj_forward``, ``mj_rnePostConstraint``, state and reset calls);
- reward: the families' ``evaluate_state`` (reward functions, contact checks), without MuJoCo calls;
- observation: ``_get_obs`` (positions, quaternions, frame stacking), without MuJoCo calls;
- rest of the Metaworld step: action to mocap and controls, sites, clipping;
- resets: the whole ``reset`` chain (Monitor, wrappers, ML10MetaEnv, Metaworld's reset simulated for the
  first episode of a task and restored for the others), without MuJoCo calls;
- ML10MetaEnv: its ``step`` checks and info, around the Metaworld step;
- wrappers: EpisodeSuccess, TimeLimit, OrderEnforcing; Monitor: SB3's Monitor;
- policy: the batched forward, sampling and log-probabilities (torch);
- bookkeeping: the rest of the collection loop (numpy arrays, infos, stacking).

The shares come from cProfile, which slows Python code more than C code: they overstate the Python layers.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import DummyVecEnv

import ml10_gym
from sb3_maml.common import adaptation
from sb3_maml.sampling import VecEnvSampler


def _cumulative(stats: dict[tuple[str, int, str], Any], path: str, name: str) -> float:
    return sum(v[3] for (file, _, func), v in stats.items() if func == name and file.endswith(path))


def _total(stats: dict[tuple[str, int, str], Any], path: str, name: str) -> float:
    return sum(v[2] for (file, _, func), v in stats.items() if func == name and file.endswith(path))


def _mujoco_under(stats: dict[tuple[str, int, str], Any], parents: set[str]) -> float:
    """MuJoCo time attributed (by cProfile's caller records) to the functions named in ``parents``."""
    total = 0.0
    for (_, _, func), v in stats.items():
        if "mujoco" in func or "mj_" in func:
            for (caller_file, _, caller), timing in v[4].items():
                if caller in parents and (
                    "ml10_gym" in caller_file or "metaworld" in caller_file or "gymnasium" in caller_file
                ):
                    total += timing[2]
    return total


ENV_ROWS = (
    "physics (MuJoCo calls)",
    "reward (evaluate_state)",
    "observation (_get_obs)",
    "rest of the Metaworld step",
    "resets (all layers), without MuJoCo",
    "ML10MetaEnv around the step",
    "wrappers (EpisodeSuccess, TimeLimit, ...)",
    "Monitor",
)
"""The rows of :func:`profile_collection` that are the env's (the others are the policy and the loop)."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1500, help="steps per env column (default 1500)")
    parser.add_argument("--envs", type=int, default=10, help="env columns, one task each (default 10)")
    parser.add_argument("--top", type=int, default=0, help="also print cProfile's top N functions by own time")
    args = parser.parse_args()
    rows, wall, profile = profile_collection(args.steps, args.envs)
    total = sum(rows.values())
    steps = args.steps * args.envs
    print(f"{steps} env steps in {wall:.2f} s wall-clock ({steps / wall:.0f} steps/s, profiled: {total:.2f} s)")
    for name, seconds in rows.items():
        print(f"{name:44}{seconds:>8.2f} s{100 * seconds / total:>7.1f}%")
    if args.top:
        pstats.Stats(profile).sort_stats("tottime").print_stats(args.top)


def profile_collection(steps: int, n_envs: int) -> tuple[dict[str, float], float, cProfile.Profile]:
    """Profile one worker-like collection; :return: seconds per row (they sum to the profiled collection),
    the wall-clock, and the profile."""
    th.set_num_threads(1)
    envs = DummyVecEnv([_made] * n_envs)
    policy = ActorCriticPolicy(
        envs.observation_space,
        envs.action_space,
        ConstantSchedule(0.0),
        net_arch={"pi": [100, 100], "vf": [32, 32]},
        activation_fn=th.nn.Tanh,
    )
    names = adaptation.actor_parameter_names(policy)
    params = adaptation.batch_parameters(adaptation.actor_parameters(policy, names), n_envs)
    meta_env = envs.envs[0].unwrapped
    meta_env.reset(seed=0)
    sampler = VecEnvSampler(envs, policy)
    # Warm-up collections build the process's pooled Metaworld envs (ml10_gym.pool), as a worker has them after
    # a few iterations; one episode each is enough.
    for warm_up in range(3):
        sampler.collect(meta_env.sample_tasks(n_envs), params, min(steps, 150), _continue, seed=warm_up * n_envs)
    # New tasks, as in the next meta-iteration (the collection reseeded the env that sample_tasks draws from).
    tasks = ml10_gym.tasks.sample_tasks(meta_env.families, n_envs, np.random.default_rng(1), 0)
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    sampler.collect(tasks, params, steps, _continue, seed=100)
    profile.disable()
    wall = time.perf_counter() - start
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
    total = _cumulative(stats, "sampling/local.py", "collect")
    physics = sum(v[2] for (file, _, func), v in stats.items() if file == "~" and "mujoco._functions" in func)
    reward = _cumulative(stats, "", "evaluate_state") - _mujoco_under(stats, {"evaluate_state"})
    observation = _cumulative(stats, "ml10_gym/fast.py", "_get_obs")
    metaworld_step = _cumulative(stats, "ml10_gym/fast.py", "step")
    reset_physics = sum(
        timing[2]
        for (file, _, func), v in stats.items()
        if file == "~" and "mujoco._functions" in func
        for (_, _, caller), timing in v[4].items()
        if caller in {"restore", "_reset_hand", "do_simulation", "_step_mujoco_simulation", "set_state", "reset"}
        and caller != "step"
    )
    step_physics = physics - reset_physics
    meta_step = _cumulative(stats, "ml10_gym/env.py", "step")
    wrapped = _cumulative(stats, "ml10_gym/wrappers.py", "step")
    monitor = _cumulative(stats, "stable_baselines3/common/monitor.py", "step")
    monitor_reset = _cumulative(stats, "stable_baselines3/common/monitor.py", "reset")
    policy_time = (
        _cumulative(stats, "sb3_maml/common/adaptation.py", "actor_outputs")
        + _cumulative(stats, "sb3_maml/common/adaptation.py", "gaussian_log_prob")
        + _total(stats, "~", "<method 'exp' of 'torch._C.TensorBase' objects>")
    )
    rows = {
        "physics (MuJoCo calls)": physics,
        "reward (evaluate_state)": reward,
        "observation (_get_obs)": observation,
        "rest of the Metaworld step": metaworld_step - step_physics - reward - observation,
        "resets (all layers), without MuJoCo": monitor_reset - reset_physics,
        "ML10MetaEnv around the step": meta_step - metaworld_step,
        "wrappers (EpisodeSuccess, TimeLimit, ...)": wrapped - meta_step,
        "Monitor": monitor - wrapped,
        "policy (torch)": policy_time,
    }
    rows["bookkeeping (the rest of the loop)"] = total - sum(rows.values())
    envs.close()
    return rows, wall, profile


def _made() -> gym.Env:
    return Monitor(gym.make("ML10-train-v0"))


def _continue(*_: object) -> bool:
    return True


if __name__ == "__main__":
    main()
