"""The figures of a run directory, one entry each: its file, how it is drawn, what it shows, what data it needs.

Everything that names a run's figures reads :data:`RUN_FIGURES`: :func:`~sb3_maml.app.reporting.report.make_report`
draws every entry, ``ml10-maml``'s help (:func:`figure_lines`) and the docstrings marked with
:func:`lists_figures` list them, and ``tests/sb3_maml/app/test_run_figures.py`` checks that the outputs table of
docs/guide/reproduce.md names every entry's file. Adding a figure is adding an entry here (a drawing function in
:mod:`sb3_maml.app.reporting.figures` and one of the small adapters below) and a row to that table.

>>> [figure.file for figure in RUN_FIGURES][:2]
['fig1_adaptation_gap.png', 'fig1_policy_loss.png']
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from ml10_gym.tasks import TEST_TASKS, TRAIN_TASKS
from sb3_maml.app.reporting import figures

if TYPE_CHECKING:
    from sb3_maml.app.reporting.run_logs import RunLogs


@dataclass(frozen=True)
class ReportInputs:
    """What a run's figures are drawn from.

    :param logs: the run directory's files.
    :param ours: the run's final success (:func:`~sb3_maml.app.reporting.report.final_success`).
    :param paper: the paper's numbers (:func:`~sb3_maml.app.reporting.report.paper_results`).
    """

    logs: RunLogs
    ours: dict[str, Any]
    paper: dict[str, Any]


@dataclass(frozen=True)
class RunFigure:
    """One figure of a run directory.

    :param name: a short identifier.
    :param file: the file it is written to, in the run directory.
    :param draw: draws it from the run's inputs into the given path and returns that path.
    :param description: one line saying what it shows.
    :param needs: the data it needs, as ``results.md`` and the CLI's help say it.
    :param available: whether the inputs hold that data.
    """

    name: str
    file: str
    draw: Callable[[ReportInputs, Path], Path]
    description: str
    needs: str
    available: Callable[[ReportInputs], bool]


def _has_progress(inputs: ReportInputs) -> bool:
    return bool(inputs.logs.progress)


def _has_final_test(inputs: ReportInputs) -> bool:
    return inputs.logs.result("test", "maml") is not None


def _has_train_families(inputs: ReportInputs) -> bool:
    return bool(inputs.ours["train_families_percent"])


def _has_test_families(inputs: ReportInputs) -> bool:
    return bool(inputs.ours["test_families_percent"])


def _adaptation_gap(inputs: ReportInputs, path: Path) -> Path:
    return figures.adaptation_gap(inputs.logs.progress, path)


def _policy_loss(inputs: ReportInputs, path: Path) -> Path:
    return figures.policy_loss(inputs.logs.progress, path)


def _adaptation_steps(inputs: ReportInputs, path: Path) -> Path:
    maml = inputs.logs.result("test", "maml")
    assert maml is not None  # _has_final_test
    return figures.adaptation_steps(maml, inputs.logs.result("test", "baseline"), path)


def _train_test_success(inputs: ReportInputs, path: Path) -> Path:
    return figures.train_test_success(inputs.logs.progress, inputs.logs.history, path)


def _family_success(inputs: ReportInputs, split: str, path: Path) -> Path:
    """Final success per family of ``split`` ("train" or "test"), beside the paper's."""
    families, which = (TRAIN_TASKS, "training") if split == "train" else (TEST_TASKS, "held-out")
    key = f"{split}_families_percent"
    title = f"Final success by {which} family (after adaptation)"
    return figures.family_success(inputs.ours[key], inputs.paper[key], list(families), title, path)


def _train_tasks(inputs: ReportInputs, path: Path) -> Path:
    return _family_success(inputs, "train", path)


def _test_tasks(inputs: ReportInputs, path: Path) -> Path:
    return _family_success(inputs, "test", path)


RUN_FIGURES: tuple[RunFigure, ...] = (
    RunFigure(
        "adaptation_gap",
        "fig1_adaptation_gap.png",
        _adaptation_gap,
        "mean return before and after the inner step per iteration, and the gap in return and success",
        "progress.csv",
        _has_progress,
    ),
    RunFigure(
        "policy_loss",
        "fig1_policy_loss.png",
        _policy_loss,
        "the paper's figure 1 quantity: the policy loss before and after the inner step",
        "progress.csv",
        _has_progress,
    ),
    RunFigure(
        "adaptation_steps",
        "fig2_adaptation_steps.png",
        _adaptation_steps,
        "return after 0-K gradient steps per held-out family, MAML vs the untrained baseline",
        "final_evaluation.json (run `ml10-maml evaluate`)",
        _has_final_test,
    ),
    RunFigure(
        "train_test_success",
        "fig3_train_test_success.png",
        _train_test_success,
        "success after adaptation on training and held-out tasks over meta-training",
        "progress.csv",
        _has_progress,
    ),
    RunFigure(
        "train_tasks",
        "fig4_train_tasks.png",
        _train_tasks,
        "final success per training family, beside the paper's",
        "per-family success on training tasks: progress.csv's, or a final evaluation with them "
        "(`ml10-maml evaluate --train-env`)",
        _has_train_families,
    ),
    RunFigure(
        "test_tasks",
        "fig5_test_tasks.png",
        _test_tasks,
        "final success per held-out family, beside the paper's",
        "a held-out evaluation",
        _has_test_families,
    ),
)
"""Every figure a run directory gets, in the order they are drawn."""


def figure_lines() -> list[str]:
    """One line per entry of :data:`RUN_FIGURES`: its file, what it shows and what it needs.

    >>> print(figure_lines()[2])  # doctest: +NORMALIZE_WHITESPACE
    fig2_adaptation_steps.png: return after 0-K gradient steps per held-out family, MAML vs the untrained
    baseline (needs final_evaluation.json (run `ml10-maml evaluate`))
    """
    return [f"{figure.file}: {figure.description} (needs {figure.needs})" for figure in RUN_FIGURES]


Documented = TypeVar("Documented", bound=Callable[..., Any])


def lists_figures(func: Documented) -> Documented:
    """Append the list of :data:`RUN_FIGURES` to ``func``'s docstring, so that no docstring lists them by hand."""
    if func.__doc__ is not None:  # None under python -OO
        listing = "\n".join(f"- ``{line.replace(':', '``:', 1)}" for line in figure_lines())
        heading = "The figures (:data:`~sb3_maml.app.reporting.run_figures.RUN_FIGURES`):"
        func.__doc__ = f"{inspect.cleandoc(func.__doc__)}\n\n{heading}\n\n{listing}\n"
    return func
