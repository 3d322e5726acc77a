"""Process-global state that training touches: the global random generators SB3 seeds, and torch's threads.

One definition each of capturing and restoring the generators (checkpoints, :meth:`MAMLTRPO.save`/``load``, which
carry them in the model as ``_rng_states``) and of running a block without disturbing them (evaluations, bootstrap
intervals).
"""

from __future__ import annotations

import contextlib
import random
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch as th


def capture_rng_states() -> dict[str, Any]:
    """The states of the global generators SB3 seeds: torch, numpy's legacy global and Python's ``random``."""
    return {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002  # the legacy global is what SB3 seeds
        "python": random.getstate(),
    }


def restore_rng_states(states: dict[str, Any]) -> None:
    """Put the global generators back as :func:`capture_rng_states` found them."""
    th.set_rng_state(states["torch"])
    np.random.set_state(states["numpy"])  # noqa: NPY002
    random.setstate(states["python"])


@contextlib.contextmanager
def rng_states_attached(model: Any) -> Iterator[None]:
    """Give ``model`` the global generators' states as ``_rng_states`` for the block (a save, which pickles them with
    the model), and take them off again after it."""
    model._rng_states = capture_rng_states()
    try:
        yield
    finally:
        del model._rng_states


def restore_attached_rng_states(model: Any) -> None:
    """Take the states :func:`rng_states_attached` saved off a loaded ``model`` and put the global generators back
    as they were at the save (SB3's ``load`` reseeds them); a model saved without them leaves them as they are."""
    states = model.__dict__.pop("_rng_states", None)
    if states is not None:
        restore_rng_states(states)


@contextlib.contextmanager
def preserved_global_rngs() -> Iterator[None]:
    """Run a block without disturbing the global generators training draws from (torch, numpy, random)."""
    states = capture_rng_states()
    try:
        yield
    finally:
        restore_rng_states(states)


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run a block with ``n`` torch intra-op threads, then restore the previous number."""
    previous = th.get_num_threads()
    th.set_num_threads(n)
    try:
        yield
    finally:
        th.set_num_threads(previous)
