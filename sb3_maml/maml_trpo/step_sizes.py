"""Learned inner step sizes (Meta-SGD, Li et al. 2017, per tensor and per inner step as in Antoniou et al. 2019):
how a model's ``log_inner_lr`` is read by name and restored from a saved file.

The sizes are kept as logarithms, one row per trained inner step and one column per adapted parameter tensor
(:func:`sb3_maml.adaptation.initial_log_step_sizes` makes them), and saved with the model as an SB3 PyTorch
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


def restore_saved(
    log_step_sizes: th.Tensor, source: str | pathlib.Path | io.BufferedIOBase, device: th.device | str
) -> None:
    """Overwrite ``log_step_sizes`` in place with those saved in the model file ``source``, if it has any (SB3's
    ``set_parameters`` restores only the state dicts from a file).

    :raises ValueError: if the file's step sizes have another shape (other inner steps or adapted tensors)."""
    if isinstance(source, io.BufferedIOBase):
        source.seek(0)
    _, _, variables = load_from_zip_file(source, device=device, load_data=False)
    saved: Any = (variables or {}).get(VARIABLE)
    if saved is None:
        return
    if saved.shape != log_step_sizes.shape:
        raise ValueError(
            f"the file's learned step sizes have shape {tuple(saved.shape)} (inner steps, adapted tensors); this "
            f"model's have {tuple(log_step_sizes.shape)}"
        )
    log_step_sizes.data = saved.data.to(log_step_sizes.device)
