"""A campaign's plan: arms x seeds, read from a TOML file and checked whole before any work.

A plan is one file a user writes and commits (``docs/runs/<page>/plan.toml`` for each published page)::

    description = "the tuned preset against its multi-task control"
    base = "paper"                 # the configuration the arms start from: "paper" or "smoke" (CONFIGS)
    videos = false                 # adaptation videos at the end of each run (they need the 'video' extra)
    reference = "multitask-own-step"   # what the published comparison compares the other arms with

    [evaluation]                   # the final evaluation of every run, alike for all arms
    protocol = "ours"
    final_num_inner_steps = 3
    final_test_tasks = 20
    final_train_tasks = 20

    [[arm]]
    name = "tuned"
    preset = "tuned"
    seeds = [0, 1, 2]
    iterations = 120
    options = { fisher_subsample = 5 }   # any training option: a field of ExperimentConfig

    [[arm]]
    name = "tuned-300"
    continue_from = "tuned"        # the runs of "tuned" continued to more iterations, in copies
    seeds = [0]
    iterations = 300

    [[arm]]
    name = "multitask"
    preset = "multitask"
    seeds = [0, 1]
    inner_lr_grid = [0.01, 0.003, 0.001]  # after training: its own inner step, chosen on training tasks

Every error names the plan's file, the arm and the key, and says what is allowed (:class:`PlanError`).
"""

from __future__ import annotations

import dataclasses
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_maml.app.config import CONFIGS, PRESETS, ExperimentConfig, with_preset

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover  # Python 3.10: the same parser, from PyPI
    import tomli as tomllib

__all__ = ["EVALUATION_FIELDS", "Arm", "Plan", "PlanError", "RunSpec", "load_plan", "parse_plan"]

EVALUATION_FIELDS = (
    "protocol",
    "final_num_inner_steps",
    "final_test_tasks",
    "final_train_tasks",
    "deterministic_eval",
    "metaworld_evaluator",
)
"""The configuration fields of the final evaluation: set once for every arm, in the plan's ``[evaluation]`` table."""

TOP_LEVEL_KEYS = ("description", "base", "videos", "reference", "evaluation", "arm")
ARM_KEYS = ("name", "preset", "seeds", "iterations", "options", "continue_from", "inner_lr_grid")
CONTINUED_ARM_KEYS = ("name", "seeds", "iterations", "continue_from", "inner_lr_grid")
NOT_OPTIONS = {"preset": "the arm's 'preset' key", "iterations": "the arm's 'iterations' key"}
ARM_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
OWN_STEP = "-own-step"
"""The suffix of the name under which an arm with ``inner_lr_grid`` is published evaluated at its chosen step."""
CHOSEN_SUFFIX = "-chosen-checkpoint"
"""The suffix of the name under which an arm with ``checkpoint_choice`` is published at its chosen checkpoints."""


class PlanError(ValueError):
    """A plan that cannot be run, raised before any work: the message names the file, the arm and the key."""


@dataclass(frozen=True)
class Arm:
    """One arm: a configuration trained once per seed.

    :param config: the configuration of each of its runs (a ``continue_from`` arm's is its source's, with its own
        ``iterations``).
    :param continue_from: the arm whose runs this one continues (each seed's run copied, then trained on).
    :param inner_lr_grid: fixed inner step sizes to evaluate each finished run with, choosing one on training
        tasks (the multi-task control's step of its own); empty: none.
    """

    name: str
    config: ExperimentConfig
    seeds: tuple[int, ...]
    continue_from: str | None = None
    inner_lr_grid: tuple[float, ...] = ()


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: an arm's configuration trained with one seed, in ``OUT/<arm>/seed-<seed>/``."""

    arm: str
    seed: int
    config: ExperimentConfig
    continue_from: str | None = None
    inner_lr_grid: tuple[float, ...] = ()

    @property
    def name(self) -> str:
        return f"{self.arm}/seed-{self.seed}"

    def directory(self, out: Path) -> Path:
        return Path(out) / self.arm / f"seed-{self.seed}"

    def source(self, out: Path) -> Path | None:
        """The run directory this run continues (``continue_from``), or None."""
        return None if self.continue_from is None else Path(out) / self.continue_from / f"seed-{self.seed}"


@dataclass(frozen=True)
class Plan:
    """A whole campaign, as :func:`parse_plan` read it."""

    arms: tuple[Arm, ...]
    text: str
    """The plan's TOML, as written (copied beside the runs, into a carry folder and onto the published page)."""
    description: str = ""
    videos: bool = False
    reference: str | None = None

    def arm(self, name: str) -> Arm:
        return next(arm for arm in self.arms if arm.name == name)

    def runs(self) -> list[RunSpec]:
        """Every run, arms interleaved by seed (arm A's first seed, arm B's first seed, arm A's second, ...), so that
        whatever stops a campaign, its finished runs pair up; a run that continues another comes after it.

        >>> plan = parse_plan('''
        ... base = "smoke"
        ... [[arm]]
        ... name = "a"
        ... seeds = [0, 1]
        ... [[arm]]
        ... name = "b"
        ... seeds = [0, 1]
        ... ''')
        >>> [run.name for run in plan.runs()]
        ['a/seed-0', 'b/seed-0', 'a/seed-1', 'b/seed-1']
        """
        interleaved = [
            (arm, arm.seeds[i])
            for i in range(max(len(arm.seeds) for arm in self.arms))
            for arm in self.arms
            if i < len(arm.seeds)
        ]
        ordered: list[RunSpec] = []
        waiting = [
            RunSpec(arm.name, seed, arm.config, arm.continue_from, arm.inner_lr_grid) for arm, seed in interleaved
        ]
        while waiting:  # a run waits until the run it continues is placed (continue_from names earlier arms only)
            placed = {run.name for run in ordered}
            ready = next(
                run for run in waiting if run.continue_from is None or f"{run.continue_from}/seed-{run.seed}" in placed
            )
            ordered.append(ready)
            waiting.remove(ready)
        return ordered


def load_plan(path: Path) -> Plan:
    """The plan in the TOML file ``path``.

    :raises FileNotFoundError: if there is no such file.
    :raises PlanError: for TOML that does not parse or a plan that cannot be run (:func:`parse_plan`).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no plan file at {path}")
    return parse_plan(path.read_text(), str(path))


def parse_plan(text: str, where: str = "the plan") -> Plan:
    """Read and check a plan (the module's docstring shows one); nothing is run.

    :param where: how errors name the plan (its file's path).
    :raises PlanError: naming the arm and key, for TOML that does not parse, an unknown key or training option, a
        value out of range, an arm named twice, a seed listed twice, a ``continue_from`` that names no earlier arm
        or continues to no more iterations, or a step-size grid on a model that learns its step sizes.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise PlanError(f"{where} is not valid TOML: {error}") from error
    _check_keys(data, TOP_LEVEL_KEYS, where, "at the top level")
    base_name = data.get("base", "paper")
    if base_name not in CONFIGS:
        raise PlanError(f"{where}: base must be one of {', '.join(map(repr, CONFIGS))}, got {base_name!r}")
    evaluation = data.get("evaluation", {})
    if not isinstance(evaluation, dict):
        raise PlanError(f"{where}: [evaluation] must be a table of {', '.join(EVALUATION_FIELDS)}")
    _check_keys(evaluation, EVALUATION_FIELDS, where, "in [evaluation]")
    base = _replaced(CONFIGS[base_name], evaluation, f"{where}: [evaluation]")
    arms_data = data.get("arm")
    if not isinstance(arms_data, list) or not arms_data:
        raise PlanError(f"{where} has no arm: add at least one [[arm]] table with a name and seeds")
    arms: list[Arm] = []
    for index, arm_data in enumerate(arms_data):
        arms.append(_arm(arm_data, index, base, evaluation, {a.name: a for a in arms}, where))
    for key, kind in (("description", str), ("videos", bool), ("reference", str)):
        if key in data and not isinstance(data[key], kind):
            raise PlanError(f"{where}: {key} must be a {kind.__name__}, got {data[key]!r}")
    names = [arm.name for arm in arms] + [arm.name + OWN_STEP for arm in arms if arm.inner_lr_grid]
    names += [arm.name + CHOSEN_SUFFIX for arm in arms if arm.config.checkpoint_choice]
    reference = data.get("reference")
    if reference is not None and reference not in names:
        raise PlanError(f"{where}: reference {reference!r} is no arm; the arms: {', '.join(names)}")
    return Plan(tuple(arms), text, data.get("description", ""), data.get("videos", False), reference)


def _arm(
    data: Any, index: int, base: ExperimentConfig, evaluation: dict[str, Any], earlier: dict[str, Arm], where: str
) -> Arm:
    """One arm of the plan: its preset over ``base``, then the plan's ``evaluation`` (over the preset's own final
    evaluation: every arm is evaluated alike), then its options."""
    if not isinstance(data, dict):
        raise PlanError(f"{where}: arm {index + 1} must be a table ([[arm]])")
    name = data.get("name")
    if not isinstance(name, str) or not ARM_NAME.fullmatch(name) or name.endswith((OWN_STEP, CHOSEN_SUFFIX)):
        raise PlanError(
            f"{where}: arm {index + 1} needs a name of letters, digits, '.', '_' and '-' (a folder's name, not ending "
            f"in {OWN_STEP!r} or {CHOSEN_SUFFIX!r}), got {name!r}"
        )
    what = f"{where}: arm {name!r}"
    if name in earlier:
        raise PlanError(f"{what} is named twice: give each arm its own name")
    source_name = data.get("continue_from")
    _check_keys(data, ARM_KEYS if source_name is None else CONTINUED_ARM_KEYS, what, "")
    seeds = _seeds(data.get("seeds"), what)
    if source_name is None:
        preset = data.get("preset", "paper")
        if preset not in PRESETS:
            raise PlanError(f"{what}: preset must be one of {', '.join(map(repr, PRESETS))}, got {preset!r}")
        options = data.get("options", {})
        if not isinstance(options, dict):
            raise PlanError(
                f"{what}: options must be a table of training options, e.g. options = {{ inner_lr = 0.05 }}"
            )
        for key in options:
            if key in NOT_OPTIONS:
                raise PlanError(f"{what}: options key {key!r}: give it as {NOT_OPTIONS[key]}")
            if key in EVALUATION_FIELDS:
                raise PlanError(f"{what}: options key {key!r} is the final evaluation's: set it in [evaluation]")
        _check_keys(options, _training_options(), what, "in options")
        evaluated_alike = _replaced(with_preset(base, preset), evaluation, f"{where}: [evaluation]")
        config = _replaced(evaluated_alike, options, what + ": options")
        source = None
    else:
        source = earlier.get(source_name)
        if source is None:
            raise PlanError(
                f"{what}: continue_from {source_name!r} names no arm defined before it"
                + (f" (defined before: {', '.join(earlier)})" if earlier else "")
            )
        missing = sorted(set(seeds) - set(source.seeds))
        if missing:
            raise PlanError(f"{what}: seeds {missing} are not seeds of {source_name!r}, whose runs it continues")
        config = source.config
    if "iterations" in data:
        config = _replaced(config, {"iterations": data["iterations"]}, what)
    if source is not None and config.iterations <= source.config.iterations:
        raise PlanError(
            f"{what}: iterations must be more than the {source.config.iterations} of {source.name!r}, which it "
            f"continues, got {config.iterations}"
        )
    grid = data.get("inner_lr_grid", [])
    if not isinstance(grid, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in grid):
        raise PlanError(f"{what}: inner_lr_grid must be a list of step sizes, e.g. [0.01, 0.003, 0.001], got {grid!r}")
    if any(v <= 0 for v in grid) or len(set(grid)) < len(grid):
        raise PlanError(f"{what}: inner_lr_grid's sizes must be positive and distinct, got {grid}")
    if grid and config.learn_inner_lr:
        raise PlanError(
            f"{what}: inner_lr_grid chooses a fixed inner step, and this arm learns its step sizes (learn_inner_lr); "
            "give the grid to an arm with a fixed step (the multi-task control)"
        )
    return Arm(name, config, seeds, source_name, tuple(float(v) for v in grid))


def _seeds(seeds: Any, what: str) -> tuple[int, ...]:
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise PlanError(f"{what}: seeds must be a list of integers >= 0, e.g. seeds = [0, 1, 2], got {seeds!r}")
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise PlanError(f"{what}: seeds lists {repeated} more than once: give each seed once")
    if any(s < 0 for s in seeds):
        raise PlanError(f"{what}: seeds must be integers >= 0, got {seeds}")
    return tuple(seeds)


def _training_options() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(ExperimentConfig) if f.name not in NOT_OPTIONS)


def _check_keys(data: dict[str, Any], allowed: Sequence[str], what: str, place: str) -> None:
    unknown = [key for key in data if key not in allowed]
    if unknown:
        raise PlanError(
            f"{what}: unknown key {unknown[0]!r}{' ' + place if place else ''}; allowed: {', '.join(allowed)}"
        )


FIELD_KINDS: dict[str, tuple[type, ...]] = {
    "bool": (bool,),
    "int": (int,),
    "float": (int, float),
    "bool | str": (bool, str),
}
"""The TOML values each ``ExperimentConfig`` annotation takes (tuples take lists; the rest strings)."""


def _replaced(config: ExperimentConfig, values: dict[str, Any], what: str) -> ExperimentConfig:
    """``config`` with ``values`` (TOML's: lists for tuples), each checked against the field's type and range."""
    current = dataclasses.asdict(config)
    annotations = {f.name: str(f.type) for f in dataclasses.fields(config)}
    for key, value in values.items():
        kinds = FIELD_KINDS.get(annotations[key], (list,) if annotations[key].startswith("tuple") else (str,))
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            raise PlanError(
                f"{what}: {key} must be a {' or '.join(k.__name__ for k in kinds)} (as {current[key]!r}), got {value!r}"
            )
    try:
        return dataclasses.replace(config, **values)
    except (TypeError, ValueError) as error:
        raise PlanError(f"{what}: {error}") from error
