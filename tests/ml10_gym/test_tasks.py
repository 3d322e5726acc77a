"""Tasks: Metaworld's goal variations, sampling, conversion, caching."""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ml10_gym
from ml10_gym import tasks


@pytest.mark.slow
def test_goal_variations_match_metaworld(metaworld_ml10: Any) -> None:
    """The shipped table equals what metaworld.ML10(seed=0) draws, family by family, in order."""
    for split, families in (("train", ml10_gym.TRAIN_TASKS), ("test", ml10_gym.TEST_TASKS)):
        reference = metaworld_ml10.train_tasks if split == "train" else metaworld_ml10.test_tasks
        for family in families:
            expected = [pickle.loads(t.data)["rand_vec"] for t in reference if t.env_name == f"{family}-v3"]
            np.testing.assert_array_equal(ml10_gym.goal_variations(family, 0), np.asarray(expected))


def test_the_packaged_table_serves_the_installed_metaworld(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """A new user's first env reads the shipped table: no ``metaworld.ML10()`` (8.5 s) in an empty cache. Fails for a
    Metaworld not in ``PACKAGED_FOR``: ``python scripts/make_goal_table.py --check`` says whether it may be added."""
    from importlib import metadata

    def no_generation(seed: int) -> Any:
        raise AssertionError(f"metaworld {metadata.version('metaworld')} generated the seed-{seed} table")

    monkeypatch.setattr(tasks, "generate_goal_table", no_generation)
    monkeypatch.setenv("ML10_GYM_CACHE", str(tmp_path))
    tasks._goal_table.cache_clear()
    try:
        assert tasks.goal_variations("door-close").shape == (tasks.GOALS_PER_FAMILY, 3)
    finally:
        tasks._goal_table.cache_clear()
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_set_task_with_metaworlds_task_gives_metaworlds_observation(metaworld_ml10: Any) -> None:
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    for family in ("door-close", "pick-place", "shelf-place"):
        mw_tasks = [t for t in metaworld_ml10.train_tasks + metaworld_ml10.test_tasks if t.env_name == f"{family}-v3"]
        stock = ALL_V3_ENVIRONMENTS[f"{family}-v3"]()
        env = gym.make(f"ML10-{family}-v0")
        for index in (0, 17, 49):
            stock.set_task(mw_tasks[index])
            expected, _ = stock.reset()
            env.unwrapped.set_task(mw_tasks[index])
            assert env.unwrapped.get_task() == ml10_gym.get_task(family, index)
            obs, _ = env.reset(seed=0)
            np.testing.assert_array_equal(obs, expected)


@pytest.mark.slow
def test_other_seeds_are_generated_once_and_cached(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """A new seed's table is what metaworld.ML10(seed) draws; Metaworld is built once, then the file is read."""
    import metaworld

    built: list[tuple[Any, Any]] = []  # (the seed it was given, the benchmark)

    def recording_ml10(seed: Any = None) -> Any:
        built.append((seed, metaworld_ml10(seed=seed)))
        return built[-1][1]

    metaworld_ml10 = metaworld.ML10
    monkeypatch.setattr(metaworld, "ML10", recording_ml10)
    monkeypatch.setenv("ML10_GYM_CACHE", str(tmp_path))
    seed = 12345
    table = tasks.goal_variations("lever-pull", seed)
    cached = list(tmp_path.glob(f"*seed{seed}.npz"))
    assert len(cached) == 1 and [given for given, _ in built] == [seed]
    reference = built[0][1]  # what Metaworld drew for this seed
    expected = [pickle.loads(t.data)["rand_vec"] for t in reference.test_tasks if t.env_name == "lever-pull-v3"]
    np.testing.assert_array_equal(table, np.asarray(expected))
    tasks._goal_table.cache_clear()  # a new process: only the file remains
    np.testing.assert_array_equal(tasks.goal_variations("lever-pull", seed), table)
    assert len(built) == 1
    np.testing.assert_array_equal(tasks.load_goal_table(cached[0])["lever-pull"], table)
    assert not np.array_equal(table, tasks.goal_variations("lever-pull", 0))


def test_goal_table_is_read_only() -> None:
    with pytest.raises(ValueError):
        ml10_gym.goal_variations("reach")[0, 0] = 1.0


def test_damaged_goal_table_is_reported(tmp_path: Any) -> None:
    path = tmp_path / "table.npz"
    np.savez(path, reach=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="damaged"):
        tasks.load_goal_table(path)


def test_sampled_tasks_are_picklable_distinct_and_reproducible() -> None:
    env = gym.make("ML10-door-close-v0")
    env.reset(seed=0)
    sampled = env.unwrapped.sample_tasks(20)
    assert pickle.loads(pickle.dumps(sampled)) == sampled
    assert len({t.goal_index for t in sampled}) == 20  # without replacement within a family
    assert len({t.rand_vec for t in sampled}) == 20  # and the goals themselves differ
    env.reset(seed=0)
    assert env.unwrapped.sample_tasks(20) == sampled
    env.reset(seed=1)
    assert env.unwrapped.sample_tasks(20) != sampled


def test_sampling_spreads_over_families() -> None:
    env = gym.make("ML10-train-v0")
    env.reset(seed=0)
    counts = {f: 0 for f in ml10_gym.TRAIN_TASKS}
    for task in env.unwrapped.sample_tasks(20):
        counts[task.family] += 1
    assert set(counts.values()) == {2}
    counts = {f: 0 for f in ml10_gym.TRAIN_TASKS}
    for task in env.unwrapped.sample_tasks(13):
        counts[task.family] += 1
    assert sorted(counts.values()) == [1] * 7 + [2] * 3
    assert len(env.unwrapped.sample_tasks(120)) == 120  # more than 50 of a family: with replacement


def test_task_round_trips_through_metaworld() -> None:
    task = ml10_gym.get_task("basketball", 21)
    mw_task = task.to_metaworld()
    assert mw_task.env_name == "basketball-v3"
    data = pickle.loads(mw_task.data)
    assert data["partially_observable"] is True
    np.testing.assert_array_equal(data["rand_vec"], ml10_gym.goal_variations("basketball")[21])
    assert ml10_gym.task_from_metaworld(mw_task) == task


def test_all_tasks_lists_fifty_per_family() -> None:
    listed = ml10_gym.all_tasks("test")
    assert len(listed) == 250
    assert [t.goal_index for t in listed[:50]] == list(range(50))


def test_family_names_accept_the_metaworld_suffix() -> None:
    assert tasks.check_family("door-close-v3") == "door-close"
    assert tasks.resolve_families(["reach", "push-v3"]) == ("reach", "push")
