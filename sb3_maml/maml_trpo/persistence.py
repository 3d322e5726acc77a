"""Saving and loading a MAML-TRPO model exactly (helpers of :class:`~sb3_maml.maml_trpo.MAMLTRPO`'s ``save``,
``load``, ``get_parameters`` and ``set_parameters``): a loaded model continues as the saved one would have.

SB3's ``save`` keeps the networks, the optimizer and the hyperparameters. The model adds what training also draws on:
every global random generator's state (torch, NumPy, Python's; the task stream is a saved attribute of the
model), the learned inner step sizes (a saved PyTorch variable, as SAC's ``log_ent_coef``, which SB3's
``set_parameters`` would not restore from a file), and on loading a clear error for a truncated or corrupted file
(:func:`~sb3_maml.common.files.load_intact`) and registered ids as ``env``.
"""

from __future__ import annotations

import contextlib
import io
import pathlib
from collections.abc import Iterator
from typing import Any

import torch as th
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_maml.common.global_state import capture_rng_states, restore_rng_states
from sb3_maml.maml_trpo import step_sizes

RNG_STATES = "_rng_states"
"""The attribute that carries the global random states in a saved model's data (set only while it is saved)."""


@contextlib.contextmanager
def rng_states_saved_with(model: Any) -> Iterator[None]:
    """Within the block, ``model`` carries the global random states as an attribute, which SB3's ``save`` pickles
    with the others: torch's, NumPy's and Python's generators (the task stream is an attribute already)."""
    setattr(model, RNG_STATES, capture_rng_states())
    try:
        yield
    finally:
        delattr(model, RNG_STATES)


def restore_rng_states_saved_with(model: Any) -> None:
    """Put back the random states a loaded ``model`` was saved with (:func:`rng_states_saved_with`), and take them
    off it; a model saved without them leaves the generators as they are."""
    states = model.__dict__.pop(RNG_STATES, None)
    if states is not None:
        restore_rng_states(states)


def with_step_sizes(params: dict[str, dict], log_inner_lr: th.Tensor | None) -> dict[str, dict]:
    """SB3's ``get_parameters`` dict with the learned step sizes as one more entry (if the model learns them)."""
    if log_inner_lr is not None:
        params[step_sizes.VARIABLE] = {step_sizes.VARIABLE: log_inner_lr.detach().clone()}
    return params


def split_parameters(
    source: str | pathlib.Path | io.BufferedIOBase | dict[str, Any], device: th.device | str
) -> tuple[th.Tensor | None, dict[str, Any]]:
    """A ``set_parameters`` source as (its learned step sizes or None, SB3's state dicts without them)."""
    if isinstance(source, dict):
        given = dict(source)
        return given.pop(step_sizes.VARIABLE, {}).get(step_sizes.VARIABLE), given
    # a file: its state dicts (SB3 reads them so too), and its step sizes, a saved PyTorch variable
    saved = step_sizes.saved(source, device)
    _, given, _ = load_from_zip_file(source, device=device, load_data=False)
    given.pop(step_sizes.VARIABLE, None)  # also a state dict in files saved with get_parameters' entry
    return saved, given


def refuse_a_fixed_step_for_learned_sizes(path: str | pathlib.Path | io.BufferedIOBase, kwargs: dict[str, Any]) -> None:
    """``load(path, learn_inner_lr=False)`` of a model that learned its step sizes: refused, saying what to do.

    :raises ValueError: naming the file, the step sizes' shape and the way to load it with a fixed step.
    """
    if kwargs.get("learn_inner_lr") is not False or not isinstance(path, (str, pathlib.Path)):
        return
    if pathlib.Path(path).is_file() and (saved := step_sizes.saved(path, "cpu")) is not None:
        raise ValueError(
            f"{path} learned its inner step sizes {tuple(saved.shape)} (inner steps, adapted tensors) and "
            "adapts with them; load it without learn_inner_lr=False (a fixed step: load(..., "
            "custom_objects={'inner_lr': x}) of a model trained with a fixed one)"
        )
