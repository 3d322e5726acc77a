"""Metaworld envs shared by a process's meta-envs (ml10_gym.pool): fewer MuJoCo models, the same episodes."""

from __future__ import annotations

import copy
import gc
import pickle
from collections import Counter
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ml10_gym
from ml10_gym.pool import EnvPool
from tests.helpers import assert_bitwise_equal

COLUMNS = 6
STEPS = 12


def batches() -> list[list[ml10_gym.ML10Task]]:
    """Three meta-batches of training tasks, so that columns change family between them."""
    source = ml10_gym.ML10MetaEnv("train")
    source.reset(seed=3)
    return [source.sample_tasks(COLUMNS) for _ in range(3)]


def rollout(envs: list[gym.Env], tasks: list[ml10_gym.ML10Task], seed: int) -> list[Any]:
    """Every observation, reward and info of the columns running ``tasks`` for two short episodes each."""
    out: list[Any] = []
    actions = np.random.default_rng(seed).uniform(-1, 1, (2 * STEPS, 4)).astype(np.float32)
    for j, (env, task) in enumerate(zip(envs, tasks, strict=True)):
        env.unwrapped.set_task(task)  # type: ignore[attr-defined]
        out.append(env.reset(seed=seed + j))
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(action)
            out.append((obs, reward, terminated, truncated, info))
            if terminated or truncated:
                out.append(env.reset())
    return out


def test_episodes_are_bitwise_those_of_envs_kept_per_meta_env_when_columns_change_family() -> None:
    shared = [gym.make("ML10-train-v0", max_episode_steps=STEPS) for _ in range(COLUMNS)]
    kept = [gym.make("ML10-train-v0", max_episode_steps=STEPS) for _ in range(COLUMNS)]
    for env in kept:  # each its own pool: one env per family it meets, as before pooling
        env.unwrapped._pool = EnvPool()  # type: ignore[attr-defined]
    for seed, tasks in enumerate(batches()):  # from the second on, shared columns get envs other columns used
        assert_bitwise_equal(rollout(shared, tasks, 10 * seed), rollout(kept, tasks, 10 * seed))
    for env in shared + kept:
        env.close()


def test_a_process_builds_envs_for_the_families_running_at_once_not_one_per_column_and_family() -> None:
    pool = EnvPool()
    envs = [ml10_gym.ML10MetaEnv("train") for _ in range(COLUMNS)]
    for env in envs:
        env._pool = pool  # a pool of this test's own, to count its builds
    runs = batches()
    for tasks in runs:
        for env, task in zip(envs, tasks, strict=True):
            env.reset(options={"task": task})
    # While a batch's columns reset one after another, a family's env may still be held by a column of the
    # batch before: at most both batches' columns of that family hold one at once.
    counts = [Counter(t.family for t in tasks) for tasks in runs]
    pairs = list(zip([Counter(), *counts[:-1]], counts, strict=True))
    bound = sum(max(a[f] + b[f] for a, b in pairs) for f in ml10_gym.TRAIN_TASKS)
    per_column = sum(len({t.family for t in column}) for column in zip(*runs, strict=True))  # envs kept per meta-env
    assert pool.built <= bound < per_column
    for env in envs:
        env.close()


def two_reach_envs_reset_in(pool: EnvPool) -> list[ml10_gym.ML10MetaEnv]:
    envs = [ml10_gym.ML10MetaEnv("reach"), ml10_gym.ML10MetaEnv("reach")]
    for env in envs:
        env._pool = pool  # a pool of the test's own, to see what it holds
        env.reset(seed=0)
    return envs


def test_closing_the_last_meta_env_of_a_pool_closes_its_envs_and_a_closed_env_resets_again() -> None:
    pool = EnvPool()
    a, b = two_reach_envs_reset_in(pool)
    a.close()
    assert pool.members == 1 and len(pool.idle[next(iter(pool.idle))]) == 1  # a's env waits for the next one
    b.close()
    assert pool.members == 0 and pool.idle == {}
    obs, _ = a.reset(seed=0)  # a closed env can be used again
    assert obs.shape == (39,) and pool.members == 1
    a.close()


def test_a_collected_meta_env_gives_its_env_back_to_the_pool() -> None:
    pool = EnvPool()
    keeper, dropped = two_reach_envs_reset_in(pool)
    del dropped
    gc.collect()
    assert pool.members == 1 and sum(map(len, pool.idle.values())) == 1
    keeper.close()


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copy_has_the_same_task_and_no_episode_when_copied_mid_episode(how: str) -> None:
    env = ml10_gym.ML10MetaEnv("door-close")
    env.reset(seed=1)
    env.step(np.zeros(4, dtype=np.float32))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.get_task() == env.get_task()
    with pytest.raises(RuntimeError, match="before reset"):
        twin.step(np.zeros(4, dtype=np.float32))
    np.testing.assert_array_equal(twin.reset(seed=1)[0], env.reset(seed=1)[0])
    env.close()
    twin.close()


def test_a_meta_env_whose_reset_raised_after_giving_its_env_back_steps_no_env_another_meta_env_borrowed() -> None:
    pool = EnvPool()
    source = ml10_gym.ML10MetaEnv(["reach", "push"])
    source.reset(seed=0)
    reach, push = sorted(source.sample_tasks(2), key=lambda t: t.family != "reach")
    failing = ml10_gym.ML10MetaEnv(["reach", "push"])
    failing._pool = pool
    failing.reset(options={"task": reach})
    lent = failing._active

    def no_env(family: str) -> Any:
        raise OSError(f"cannot build {family}")

    failing._build = no_env  # type: ignore[method-assign]  # the reset gives reach's env back, then fails
    with pytest.raises(OSError, match="cannot build push"):
        failing.reset(options={"task": push})
    other = ml10_gym.ML10MetaEnv("reach")
    other._pool = pool
    other.reset(options={"task": reach}, seed=1)  # borrows the env the failed reset gave back
    assert other._active is lent
    with pytest.raises(RuntimeError, match="before reset"):
        failing.step(np.zeros(4, dtype=np.float32))
    alone = ml10_gym.ML10MetaEnv("reach")
    alone._pool = EnvPool()
    alone.reset(options={"task": reach}, seed=1)
    action = np.full(4, 0.5, dtype=np.float32)
    assert_bitwise_equal(other.step(action), alone.step(action))  # the other meta-env's episode is its own
    for env in (source, failing, other, alone):
        env.close()
