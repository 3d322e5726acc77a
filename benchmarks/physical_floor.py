"""The physical floor of stepping an ML10 env: MuJoCo alone, beside the fast and the stock env, per family.

    python -m benchmarks.physical_floor [--steps 3000] [--repeats 3]

Per family, on the family's own model after a reset of a task, env steps/s of:

- mj_step: ``mujoco.mj_step(model, data, nstep=frame_skip * steps)``, one call, with a constant action:
  MuJoCo's own integration with no Python around it (the issue's floor);
- step physics: per env step, the mocap and gripper set from a random action (two array writes), then
  ``mj_step(model, data, nstep=frame_skip)``, ``mj_rnePostConstraint`` and ``mj_forward``: the MuJoCo work
  that every Metaworld step does, with as little Python as a step can have;
- fast: ``ml10_gym.fast``'s class, random actions; stock: Metaworld's class, the same.

The medians of ``--repeats`` rounds (measures taken in turn) are printed with the ratios of the fast env to
the two floors and to stock, and their geometric means over the 15 families.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ml10_gym
from benchmarks._timing import fast_rate, geometric_mean, interleaved, stock_rate
from ml10_gym.fast import stock_env_class


def _reset_env(family: str) -> object:
    env = stock_env_class(family)()
    env.set_task(ml10_gym.get_task(family, 0).to_metaworld())
    env.reset()
    return env


def mj_step_rate(family: str, steps: int) -> float:
    """Env steps/s of MuJoCo's integration alone: one ``mj_step`` call of ``frame_skip * steps`` substeps."""
    import mujoco

    env = _reset_env(family)
    model, data, frame_skip = env.model, env.data, env.frame_skip  # type: ignore[attr-defined]
    data.ctrl[:] = (1.0, -1.0)
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=frame_skip * steps)
    return steps / (time.perf_counter() - start)


def step_physics_rate(family: str, steps: int) -> float:
    """Env steps/s of the MuJoCo calls of a Metaworld step (substeps, rnePostConstraint, forward)."""
    import mujoco

    env = _reset_env(family)
    model, data, frame_skip = env.model, env.data, env.frame_skip  # type: ignore[attr-defined]
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 4))
    low, high = env.mocap_low, env.mocap_high  # type: ignore[attr-defined]
    targets = np.clip(data.mocap_pos[0] + np.cumsum(actions[:, :3] / 100, axis=0), low, high)
    mj_step, rne, forward = mujoco.mj_step, mujoco.mj_rnePostConstraint, mujoco.mj_forward
    mocap_pos, ctrl = data.mocap_pos, data.ctrl
    start = time.perf_counter()
    for target, action in zip(targets, actions, strict=True):
        mocap_pos[0] = target
        ctrl[0], ctrl[1] = action[3], -action[3]
        mj_step(model, data, nstep=frame_skip)
        rne(model, data)
        forward(model, data)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement (default 3000)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; medians are shown (default 3)")
    args = parser.parse_args()
    print(
        f"{'family':22}{'mj_step/s':>10}{'physics/s':>10}{'fast/s':>9}{'stock/s':>9}"
        f"{'fast/mj_step':>13}{'fast/physics':>13}{'fast/stock':>11}"
    )
    columns: dict[str, list[float]] = {"floor": [], "physics": [], "stock": []}
    for family in ml10_gym.ALL_TASKS:
        rates = interleaved(
            {
                "mj_step": lambda f=family: mj_step_rate(f, args.steps),
                "physics": lambda f=family: step_physics_rate(f, args.steps),
                "fast": lambda f=family: fast_rate(f, args.steps),
                "stock": lambda f=family: stock_rate(f, args.steps),
            },
            args.repeats,
        )
        ratios = (rates["fast"] / rates["mj_step"], rates["fast"] / rates["physics"], rates["fast"] / rates["stock"])
        for column, ratio in zip(columns.values(), ratios, strict=True):
            column.append(ratio)
        print(
            f"{family:22}{rates['mj_step']:>10.0f}{rates['physics']:>10.0f}{rates['fast']:>9.0f}{rates['stock']:>9.0f}"
            f"{ratios[0]:>13.2f}{ratios[1]:>13.2f}{ratios[2]:>11.2f}"
        )
    means = [geometric_mean(column) for column in columns.values()]
    print(f"{'geometric mean':22}{'':>38}{means[0]:>13.2f}{means[1]:>13.2f}{means[2]:>11.2f}")


if __name__ == "__main__":
    main()
