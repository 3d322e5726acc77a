"""ML10's families, its train/test split, and its tasks (goal variations).

A *family* is one Metaworld environment class (``"door-close"``); a *task* is one of its 50 goal variations.
Variations are exactly those that ``metaworld.ML10(seed=benchmark_seed)`` draws. Drawing them costs about
8.5 s, because Metaworld builds every family and resets it 50 times through one shared ``np.random`` stream,
so a family's goals depend on every family drawn before it. They are therefore computed once per seed and
cached: the table for ``benchmark_seed=0`` ships with the package; others are written to
``$ML10_GYM_CACHE`` (default ``~/.cache/ml10_gym``) on first use.
"""

from __future__ import annotations

import contextlib
import functools
import os
import pickle
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

TRAIN_TASKS: tuple[str, ...] = (
    "reach",
    "push",
    "pick-place",
    "door-open",
    "drawer-close",
    "button-press-topdown",
    "peg-insert-side",
    "window-open",
    "sweep",
    "basketball",
)
"""The 10 meta-training families of ML10, in Metaworld's order."""

TEST_TASKS: tuple[str, ...] = (
    "drawer-open",
    "door-close",
    "shelf-place",
    "sweep-into",
    "lever-pull",
)
"""The 5 held-out (meta-test) families of ML10, in Metaworld's order."""

ALL_TASKS: tuple[str, ...] = TRAIN_TASKS + TEST_TASKS
SPLITS: dict[str, tuple[str, ...]] = {"train": TRAIN_TASKS, "test": TEST_TASKS}
GOALS_PER_FAMILY = 50
_METAWORLD_SUFFIX = "-v3"
_PACKAGED_DIR = Path(__file__).with_name("data")
PACKAGED_TABLES = {0: _PACKAGED_DIR / "ml10_goals_seed0.npz"}
"""The goal tables ml10_gym ships, by benchmark seed (``scripts/make_goal_table.py`` writes and checks them)."""
PACKAGED_FOR = ("3.1.1", "3.1.2")
"""The Metaworld versions whose ``metaworld.ML10(seed)`` makes exactly the packaged tables (checked with
``python scripts/make_goal_table.py --check``): other versions generate their own, once, into :func:`cache_dir`."""


def metaworld_name(family: str) -> str:
    """Metaworld's name of a family: ``"door-close"`` -> ``"door-close-v3"``."""
    return check_family(family) + _METAWORLD_SUFFIX


def check_family(family: str) -> str:
    """Return the canonical family name (``-v3`` suffix removed) or raise ValueError listing valid names."""
    if not isinstance(family, str):
        raise TypeError(f"an ML10 family name must be a str, got {type(family).__name__}: {family!r}")
    name = family.removesuffix(_METAWORLD_SUFFIX)
    if name not in ALL_TASKS:
        raise ValueError(
            f"unknown ML10 family {family!r}; valid names are: train {', '.join(TRAIN_TASKS)}; "
            f"test {', '.join(TEST_TASKS)}"
        )
    return name


def resolve_families(families: str | Iterable[str]) -> tuple[str, ...]:
    """Turn ``"train"``, ``"test"``, a family name or a list of family names into family names."""
    if isinstance(families, str):
        if families in SPLITS:
            return SPLITS[families]
        return (check_family(families),)
    names = tuple(check_family(f) for f in families)
    if not names:
        raise ValueError("families must name at least one ML10 family, got an empty list")
    if len(set(names)) != len(names):
        raise ValueError(f"families lists a family twice: {list(names)}")
    return names


@dataclass(frozen=True)
class ML10Task:
    """One ML10 task: a family and one of its goal variations.

    Picklable, hashable and self-contained: ``rand_vec`` is the vector Metaworld freezes into the env
    (object and goal positions), so setting a task needs no lookup.

    :param family: family name without the ``-v3`` suffix.
    :param goal_index: index of the variation in ``metaworld.ML10(seed=benchmark_seed)``'s list for the
        family, or -1 for a task built from a Metaworld ``Task`` not in the table.
    :param rand_vec: Metaworld's random reset vector for this variation.
    :param benchmark_seed: the seed of the benchmark the variation comes from.
    """

    family: str
    goal_index: int
    rand_vec: tuple[float, ...]
    benchmark_seed: int = 0

    def to_metaworld(self) -> Any:
        """The equivalent ``metaworld.Task`` (goal hidden, as in Metaworld's ML benchmarks)."""
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS
        from metaworld.types import Task

        data = {
            "rand_vec": np.asarray(self.rand_vec, dtype=np.float64),
            "env_cls": ALL_V3_ENVIRONMENTS[metaworld_name(self.family)],
            "partially_observable": True,
        }
        return Task(env_name=metaworld_name(self.family), data=pickle.dumps(data))


def task_from_metaworld(task: Any, benchmark_seed: int = 0) -> ML10Task:
    """Convert a ``metaworld.Task`` of an ML10 family into an :class:`ML10Task`.

    :raises ValueError: if the family is not in ML10 or the task shows the goal (an MT task).
    """
    family = check_family(task.env_name)
    data = pickle.loads(task.data)
    if not data.get("partially_observable", True):
        raise ValueError(
            f"the Metaworld task for {task.env_name} has partially_observable=False (goal visible, as in the "
            "MT benchmarks); ML10 tasks hide the goal"
        )
    rand_vec = tuple(float(x) for x in np.asarray(data["rand_vec"], dtype=np.float64))
    table = goal_variations(family, benchmark_seed)
    goal_index = -1
    if table.shape[1] == len(rand_vec):
        matches = np.flatnonzero((table == np.asarray(rand_vec)).all(axis=1))
        goal_index = int(matches[0]) if len(matches) else -1
    return ML10Task(family=family, goal_index=goal_index, rand_vec=rand_vec, benchmark_seed=benchmark_seed)


def get_task(family: str, goal_index: int, benchmark_seed: int = 0) -> ML10Task:
    """The task of ``family`` with the given goal variation index (0-49)."""
    family = check_family(family)
    table = goal_variations(family, benchmark_seed)
    integer = isinstance(goal_index, (int, np.integer)) and not isinstance(goal_index, bool)
    if not integer or not 0 <= goal_index < len(table):
        raise ValueError(f"goal_index must be an integer in 0..{len(table) - 1}, got {goal_index!r}")
    return ML10Task(family, int(goal_index), tuple(float(x) for x in table[goal_index]), benchmark_seed)


def all_tasks(families: str | Iterable[str], benchmark_seed: int = 0) -> list[ML10Task]:
    """Every task (50 per family) of the given families, in Metaworld's order."""
    return [
        get_task(family, i, benchmark_seed) for family in resolve_families(families) for i in range(GOALS_PER_FAMILY)
    ]


def sample_tasks(
    families: Sequence[str], n_tasks: int, rng: np.random.Generator, benchmark_seed: int = 0
) -> list[ML10Task]:
    """Sample ``n_tasks`` tasks, spread evenly over ``families``.

    Each family gets ``n_tasks // len(families)`` tasks; the remainder goes to distinct families chosen at
    random. Within a family goal variations are drawn without replacement (with replacement only when more
    than 50 are asked of one family). The order of the returned list is shuffled.
    """
    if isinstance(n_tasks, bool) or not isinstance(n_tasks, (int, np.integer)) or n_tasks < 1:
        raise ValueError(f"n_tasks must be a positive integer, got {n_tasks!r}")
    families = resolve_families(families)
    counts = np.full(len(families), n_tasks // len(families))
    counts[rng.choice(len(families), size=n_tasks % len(families), replace=False)] += 1
    tasks: list[ML10Task] = []
    for family, count in zip(families, counts, strict=True):
        if count == 0:
            continue
        indices = rng.choice(GOALS_PER_FAMILY, size=int(count), replace=bool(count > GOALS_PER_FAMILY))
        tasks.extend(get_task(family, int(i), benchmark_seed) for i in indices)
    order = rng.permutation(len(tasks))
    return [tasks[i] for i in order]


def goal_variations(family: str, benchmark_seed: int = 0) -> npt.NDArray[np.float64]:
    """The (50, d) array of ``rand_vec`` s of a family, as ``metaworld.ML10(seed=benchmark_seed)`` makes them.

    The array is read-only; it comes from the packaged table, the disk cache, or (once per seed) Metaworld.
    """
    return _goal_table(_check_seed(benchmark_seed))[check_family(family)]


def _check_seed(benchmark_seed: int) -> int:
    if isinstance(benchmark_seed, bool) or not isinstance(benchmark_seed, (int, np.integer)) or benchmark_seed < 0:
        raise ValueError(f"benchmark_seed must be a non-negative integer, got {benchmark_seed!r}")
    return int(benchmark_seed)


def _table_filename(benchmark_seed: int) -> str:
    return f"ml10_goals_metaworld-{metadata.version('metaworld')}_seed{benchmark_seed}.npz"


def cache_dir() -> Path:
    """Where goal tables for seeds other than the packaged ones (or for Metaworld versions not in
    :data:`PACKAGED_FOR`) are cached."""
    return Path(os.environ.get("ML10_GYM_CACHE", Path.home() / ".cache" / "ml10_gym"))


@functools.lru_cache(maxsize=16)
def _goal_table(benchmark_seed: int) -> dict[str, npt.NDArray[np.float64]]:
    packaged = PACKAGED_TABLES.get(benchmark_seed) if metadata.version("metaworld") in PACKAGED_FOR else None
    cached = cache_dir() / _table_filename(benchmark_seed)
    for path in (packaged, cached):
        if path is not None and path.is_file():
            table = load_goal_table(path)
            break
    else:
        table = generate_goal_table(benchmark_seed)
        with contextlib.suppress(OSError):  # a read-only home still works, only slower next time
            write_goal_table(table, cached)
    for array in table.values():
        array.setflags(write=False)
    return table


def generate_goal_table(benchmark_seed: int) -> dict[str, npt.NDArray[np.float64]]:
    """Run ``metaworld.ML10(seed=benchmark_seed)`` and collect each family's ``rand_vec`` s (about 8.5 s)."""
    import metaworld

    benchmark = metaworld.ML10(seed=benchmark_seed)
    vectors: dict[str, list[npt.NDArray[np.float64]]] = {family: [] for family in ALL_TASKS}
    for task in [*benchmark.train_tasks, *benchmark.test_tasks]:
        vectors[check_family(task.env_name)].append(pickle.loads(task.data)["rand_vec"])
    return {family: np.asarray(v, dtype=np.float64) for family, v in vectors.items()}


def load_goal_table(path: Path) -> dict[str, npt.NDArray[np.float64]]:
    """Read a goal table written by :func:`write_goal_table`, checking it is complete."""
    with np.load(path) as data:
        table = {family: np.array(data[family], dtype=np.float64) for family in data.files}
    missing = set(ALL_TASKS) - set(table)
    bad = [f for f, a in table.items() if a.ndim != 2 or len(a) != GOALS_PER_FAMILY]
    if missing or bad:
        raise ValueError(f"goal table {path} is damaged (missing {sorted(missing)}, bad shape {bad}); delete it")
    return table


def write_goal_table(table: dict[str, npt.NDArray[np.float64]], path: Path) -> None:
    """Write a goal table atomically (a crash leaves either the old file or the new one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as tmp:
        np.savez(tmp, **table)  # type: ignore[arg-type]  # numpy stubs type **kwds as allow_pickle
        tmp.flush()
        os.fsync(tmp.fileno())
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp.name, 0o666 & ~umask)  # NamedTemporaryFile creates 0600 files
    os.replace(tmp.name, path)
