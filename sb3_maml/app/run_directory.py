"""The files of a run directory, each named once: what ``ml10-maml train`` and ``reproduce`` write into ``--out``, and
what ``report``, ``study`` and the Hub read back from it. The checkpoint files in :data:`CHECKPOINTS` and the figures
are named by :mod:`sb3_maml.checkpoints` and :mod:`sb3_maml.app.reporting.run_figures`.
"""

from __future__ import annotations

from sb3_maml.checkpoints import PROGRESS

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
]

CONFIG = "config.json"
"""The run's configuration, seed, versions and resumes (written by :func:`sb3_maml.app.experiment.train`)."""

EVAL_HISTORY = "eval_history.json"
"""The meta-evaluations during training, one entry per evaluation."""

MODEL = "model.zip"
"""The final model (``MAMLTRPO.load`` reads it)."""

FINAL_EVALUATION = "final_evaluation.json"
"""The final evaluation after 0..K inner steps of both splits; a run that has it is finished."""

RESULTS = "results.json"
"""The report's numbers (written beside ``results.md`` by :func:`sb3_maml.app.reporting.report.make_report`)."""

RESULTS_MARKDOWN = "results.md"
"""The report itself, beside the paper's numbers."""

CHECKPOINTS = "checkpoints"
"""The folder of the checkpoints, one every ``checkpoint_freq`` iterations (``--resume`` continues the newest)."""

VIDEOS = "videos"
"""The folder of the held-out adaptation videos."""
