"""Where :class:`~sb3_maml.maml_trpo.task_stream.TaskStream` was: every ``model.zip`` saved before the move pickles
``sb3_maml.task_stream.TaskStream``, so this path keeps loading them (``tests/test_committed_models.py``)."""

from sb3_maml.maml_trpo.task_stream import TaskStream

__all__ = ["TaskStream"]
