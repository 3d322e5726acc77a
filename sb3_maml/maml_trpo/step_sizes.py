"""Learned inner step sizes (Meta-SGD, Li et al. 2017, per tensor and per inner step as in Antoniou et al. 2019):
how a model's ``log_inner_lr`` is read by name and restored from a saved file.

The sizes are kept as logarithms, one row per trained inner step and one column per adapted parameter tensor
(:func:`sb3_maml.common.adaptation.initial_log_step_sizes` makes them), and saved with the model as an SB3 PyTorch
variable, as SAC's ``log_ent_coef``.
"""

from __future__ import annotations

import io
import pathlib
from collections.abc import Sequence
from typing import Any

import torch as th
from stable_baselines3.common.save_util import load_from_zip_file

VARIABLE = "log_inner_lr"
"""The name of the saved PyTorch variable (and of the model's attribute)."""


def step_sizes_by_name(
    log_step_sizes: th.Tensor | None, names: Sequence[str], inner_lr: float, num_steps: int
) -> list[dict[str, float]]:
    """The step size of each adapted parameter, one dict per inner step: ``inner_lr`` for all when nothing is learned.

    >>> step_sizes_by_name(None, ["w", "b"], 0.1, 1)
    [{'w': 0.1, 'b': 0.1}]
    >>> step_sizes_by_name(th.tensor([[0.0, 1.0]]).log(), ["w", "b"], 0.1, 1)
    [{'w': 0.0, 'b': 1.0}]
    """
    if log_step_sizes is None:
        return [dict.fromkeys(names, inner_lr) for _ in range(num_steps)]
    return [dict(zip(names, row, strict=True)) for row in log_step_sizes.detach().exp().cpu().tolist()]


def saved(source: str | pathlib.Path | io.BufferedIOBase, device: th.device | str) -> th.Tensor | None:
    """The learned step sizes saved in the model file ``source`` (logarithms), None if it has none."""
    if isinstance(source, io.BufferedIOBase):
        source.seek(0)
    _, _, variables = load_from_zip_file(source, device=device, load_data=False)
    if isinstance(source, io.BufferedIOBase):
        source.seek(0)
    value: Any = (variables or {}).get(VARIABLE)
    return value


def check_fit(source: th.Tensor | None, own: th.Tensor | None, inner_lr: float) -> None:
    """Refuse learned step sizes ``source`` that a model with step sizes ``own`` (None: a fixed ``inner_lr``)
    cannot take, saying why.

    >>> check_fit(th.zeros(1, 3), None, 0.1)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: the source has learned inner step sizes (1, 3) ..., and this model adapts with a fixed inner_lr=0.1: ...
    """
    if source is None:
        return
    if own is None:
        raise ValueError(
            f"the source has learned inner step sizes {tuple(source.shape)} (inner steps, adapted tensors), and this "
            f"model adapts with a fixed inner_lr={inner_lr}: build it with learn_inner_lr=True and the same "
            "num_inner_steps and adapted tensors, or MAMLTRPO.load the file"
        )
    if source.shape != own.shape:
        raise ValueError(
            f"the source's learned step sizes have shape {tuple(source.shape)} (inner steps, adapted tensors); this "
            f"model's have {tuple(own.shape)}"
        )


def check_shape(log_step_sizes: th.Tensor | None, num_inner_steps: int, n_adapted: int, where: Any) -> None:
    """Refuse a loaded model whose learned step sizes do not have a row per inner step and a column per adapted
    tensor (a ``load(..., num_inner_steps=...)`` or another adapted set than the file was trained with)."""
    if log_step_sizes is not None and tuple(log_step_sizes.shape) != (num_inner_steps, n_adapted):
        raise ValueError(
            f"{where} learned step sizes of shape {tuple(log_step_sizes.shape)} (inner steps, adapted tensors), but "
            f"the model loaded from it has {num_inner_steps} inner step(s) and {n_adapted} adapted tensor(s): load "
            "it with the num_inner_steps and adapted tensors it was trained with"
        )
