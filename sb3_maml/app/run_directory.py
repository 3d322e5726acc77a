"""The files of a run directory, each named once: what ``ml10-maml train`` and ``reproduce`` write into ``--out``, and
what ``report``, ``study`` and the Hub read back from it; and its logs resumed from a checkpoint (:func:`run_logger`:
``progress.csv`` truncated back to the checkpoint's iteration, TensorBoard told to purge the events logged past it,
so the continued logs have neither duplicated nor missing rows; :func:`truncated_history`). The checkpoint files in
:data:`CHECKPOINTS` and the figures are named by :mod:`sb3_maml.common.files` and
:mod:`sb3_maml.app.reporting.run_figures`.
"""

from __future__ import annotations

import csv
import json
import logging
import os
from pathlib import Path
from typing import Any

from stable_baselines3.common import logger as sb3_logger
from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, TensorBoardOutputFormat, configure

logger = logging.getLogger(__name__)

__all__ = [
    "CHECKPOINTS",
    "CONFIG",
    "EVAL_HISTORY",
    "FINAL_EVALUATION",
    "MODEL",
    "PROGRESS",
    "RESULTS",
    "RESULTS_MARKDOWN",
    "VIDEOS",
    "ResumedCSVOutputFormat",
    "ResumedTensorBoardOutputFormat",
    "run_logger",
    "tensorboard_installed",
    "truncated_history",
]

PROGRESS = "progress.csv"
"""SB3's csv log of a run directory, one row per iteration (the file its ``configure(out, ["csv"])`` writes)."""

CONFIG = "config.json"
"""The run's configuration, seed, versions and resumes (written by :func:`sb3_maml.app.experiment.train`)."""

EVAL_HISTORY = "eval_history.json"
"""The meta-evaluations during training, one entry per evaluation."""

MODEL = "model.zip"
"""The final model (``MAMLTRPO.load`` reads it)."""

FINAL_EVALUATION = "final_evaluation.json"
"""The final evaluation after 0..K inner steps of both splits; a run that has it is finished."""

METAWORLD_EVALUATION = "metaworld_evaluation.json"
"""Metaworld's own evaluator's numbers for the final model (``ExperimentConfig.metaworld_evaluator``)."""

RESULTS = "results.json"
"""The report's numbers (written beside ``results.md`` by :func:`sb3_maml.app.reporting.report.make_report`)."""

RESULTS_MARKDOWN = "results.md"
"""The report itself, beside the paper's numbers."""

CHECKPOINTS = "checkpoints"
"""The folder of the checkpoints, one every ``checkpoint_freq`` iterations (``--resume`` continues the newest)."""

VIDEOS = "videos"
"""The folder of the held-out adaptation videos."""


class ResumedCSVOutputFormat(CSVOutputFormat):
    """SB3's csv log, continuing an existing ``progress.csv`` from the rows up to ``iteration``."""

    def __init__(self, filename: str, iteration: int) -> None:
        rows, header = [], []
        if os.path.exists(filename):
            with open(filename, newline="") as f:
                reader = csv.reader(f)
                header = next(reader, [])
                column = header.index("time/iterations") if "time/iterations" in header else None
                rows = [r for r in reader if column is None or (r[column] and int(float(r[column])) <= iteration)]
        super().__init__(filename)  # opens the file for writing, empty
        if header:
            writer = csv.writer(self.file, lineterminator="\n")
            writer.writerow(header)
            writer.writerows(rows)
            self.file.flush()
            self.keys = list(header)


class ResumedTensorBoardOutputFormat(TensorBoardOutputFormat):
    """SB3's tensorboard log, hiding what a killed run logged past the checkpoint (TensorBoard's purge_step)."""

    def __init__(self, folder: str, purge_step: int) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=folder, purge_step=purge_step)
        self._is_closed = False


def tensorboard_installed() -> bool:
    """Whether SB3 can write tensorboard logs (the ``plot`` extra installs tensorboard; the core install does not)."""
    return sb3_logger.SummaryWriter is not None


def run_logger(out: Path, iteration: int | None = None, purge_step: int = 0) -> Logger:
    """SB3's logger of a run directory: ``progress.csv``, and tensorboard's event files where tensorboard is
    installed (without it the run logs to the csv alone, and says so).

    :param iteration: for a resumed run, the checkpoint's iteration: the csv keeps its rows up to it
        (:class:`ResumedCSVOutputFormat`) and tensorboard hides the events logged from ``purge_step`` on
        (:class:`ResumedTensorBoardOutputFormat`). None: a new run, whose logs start empty.
    """
    tensorboard = tensorboard_installed()
    if not tensorboard:
        logger.info("tensorboard is not installed (pip install 'ml10-maml[plot]'): %s logs to progress.csv only", out)
    if iteration is None:
        return configure(str(out), ["csv", "tensorboard"] if tensorboard else ["csv"])
    formats: list[KVWriter] = [ResumedCSVOutputFormat(str(out / PROGRESS), iteration)]
    if tensorboard:
        formats.append(ResumedTensorBoardOutputFormat(str(out), purge_step=purge_step))
    return Logger(str(out), formats)


def truncated_history(path: Path, iteration: int) -> list[dict[str, Any]]:
    """The evaluation history of a run up to, not including, ``iteration`` (which will be evaluated again)."""
    if not path.is_file():
        return []
    return [entry for entry in json.loads(path.read_text()) if entry["iteration"] < iteration]
