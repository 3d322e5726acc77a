"""What ``MAMLTRPO.learn`` shows of its progress: each iteration's log row (:func:`record_collection`,
:func:`record_train`: SB3's logger, so its csv, stdout and TensorBoard formats), the progress bar of
``learn(progress_bar=True)`` (SB3's, counting the env steps of the tasks stepped); and :class:`StopTraining`, how a
callback ends ``learn`` between two meta-iterations."""

from __future__ import annotations

from collections.abc import Sequence

from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback, ProgressBarCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_maml.maml_trpo.advantages import PhaseBatch, meta_statistics
from sb3_maml.maml_trpo.outer_step import OuterStepResult


def record_collection(logger: Logger, phases: Sequence[PhaseBatch], seconds: float, restarts: int) -> None:
    """The meta-batch's rows: returns and success before and after adaptation (``meta/``), and where its time went
    (``time/sample_*``, summed over the processes that stepped: :attr:`~sb3_maml.sampling.Rollouts.seconds`)."""
    for key, value in meta_statistics(phases[0], phases[-1]).items():
        logger.record(key, value)
    logger.record("time/sample_s", seconds)
    for part in ("env", "policy", "loop"):
        logger.record(f"time/sample_{part}_s", sum(p.rollouts.seconds.get(part, 0.0) for p in phases))
    logger.record("time/sampler_restarts", restarts)


def record_train(
    logger: Logger,
    result: OuterStepResult,
    skipped_updates: int,
    value_loss: float | None,
    std: float | None,
    step_sizes: list[dict[str, float]] | None,
    n_updates: int,
) -> None:
    """The outer step's rows (``train/``: its KL, surrogate improvement, line search, the updates skipped so far; the
    value loss with a value baseline, the Gaussian's mean std, learned step sizes per step and tensor)."""
    logger.record("train/kl", result.kl)
    logger.record("train/surrogate_improvement", result.improvement)
    logger.record("train/line_search_steps", result.steps)
    logger.record("train/line_search_success", float(result.accepted))
    logger.record("train/skipped_updates", skipped_updates)
    if value_loss is not None:
        logger.record("train/value_loss", value_loss)
    if std is not None:
        logger.record("train/std", std)
    for step, sizes in enumerate(step_sizes or []):
        for name, size in sizes.items():
            logger.record(f"train/inner_lr/{step}/{name}", size, exclude="stdout")
    logger.record("train/n_updates", n_updates, exclude="tensorboard")


class StopTraining(Exception):  # a signal to learn, not an error
    """Raised by a callback's ``on_rollout_start`` at the start of a meta-iteration (before any of its work: the
    iteration's first call, when ``iterations_done`` has just changed) to end ``MAMLTRPO.learn`` there.

    ``learn`` then ends as when a callback's ``on_step`` returns False, but between two iterations: nothing of the
    next one was drawn, so the model's state (and the checkpoint that
    :class:`~sb3_maml.evaluation.callbacks.IterationCheckpoint` saves at the training's end) is exactly that of an
    uninterrupted run after ``iterations_done`` iterations. :class:`~sb3_maml.evaluation.callbacks.IterationHook`
    raises it.
    """


class MetaProgressBarCallback(ProgressBarCallback):
    """SB3's progress bar, counting the env steps each sampler step reports (``n_envs`` in the callback's locals:
    the tasks stepped together), and closed by :meth:`close` when ``learn`` ends early (an exception, Ctrl-C), so
    that no display is left open at interpreter exit."""

    def _on_step(self) -> bool:
        self.pbar.update(self.locals["n_envs"])
        return True

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        """Close the bar if it is open (idempotent)."""
        pbar = getattr(self, "pbar", None)
        if pbar is not None:
            pbar.refresh()
            pbar.close()
            del self.pbar


def with_progress_bar(callback: MaybeCallback, bar: MetaProgressBarCallback) -> list[BaseCallback]:
    """``callback`` (None, a callback, a function or a list of them) as a list of callbacks, ``bar`` last: what
    ``learn(progress_bar=True)`` hands SB3 instead of its own bar (which would count the training env's
    ``num_envs`` per sampler step, not the tasks stepped)."""
    given = callback if isinstance(callback, list) else [] if callback is None else [callback]
    return [*(c if isinstance(c, BaseCallback) else ConvertCallback(c) for c in given), bar]
