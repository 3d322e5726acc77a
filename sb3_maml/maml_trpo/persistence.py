"""Saving and loading a MAML-TRPO model exactly: a loaded model continues as the saved one would have.

SB3's ``save`` keeps the networks, the optimizer and the hyperparameters. This adds what training also draws on:
every global random generator's state (torch, NumPy, Python's; the task stream is a saved attribute of the
model), the learned inner step sizes (a saved PyTorch variable, as SAC's ``log_ent_coef``, which SB3's
``set_parameters`` would not restore from a file), and on loading a clear error for a truncated or corrupted file
(:func:`~sb3_maml.checkpoints.load_intact`) and registered ids as ``env``.
"""

from __future__ import annotations

import io
import pathlib
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.type_aliases import GymEnv

from sb3_maml.checkpoints import load_intact
from sb3_maml.global_state import capture_rng_states, restore_rng_states
from sb3_maml.maml_trpo import step_sizes
from sb3_maml.meta_env import given_meta_env

SelfPersistent = TypeVar("SelfPersistent", bound="ExactPersistence")


class ExactPersistence(BaseAlgorithm):
    """Mixed into :class:`~sb3_maml.maml_trpo.MAMLTRPO` before SB3's ``OnPolicyAlgorithm``."""

    log_inner_lr: th.Tensor | None

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return state_dicts, [*variables, step_sizes.VARIABLE] if self.log_inner_lr is not None else variables

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, Any],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """SB3's ``set_parameters``; from a saved file it also restores learned inner step sizes (SB3 restores only
        the state dicts there, and the step sizes are a saved PyTorch variable, as SAC's ``log_ent_coef``).

        :raises ValueError: if the file's step sizes have another shape (other inner steps or adapted tensors)."""
        super().set_parameters(load_path_or_dict, exact_match, device)  # type: ignore[arg-type]
        if self.log_inner_lr is not None and not isinstance(load_path_or_dict, dict):
            step_sizes.restore_saved(self.log_inner_lr, load_path_or_dict, device)

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude: Any = None, include: Any = None) -> None:
        """SB3's ``save``, plus every random state training draws from, so that a loaded model continues
        exactly as the saved one would have (torch, numpy and Python's generators, the task stream)."""
        self._rng_states = capture_rng_states()  # pickled with the model's attributes, taken off again after
        try:
            super().save(path, exclude, include)
        finally:
            del self._rng_states

    @classmethod
    def load(
        cls: type[SelfPersistent],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfPersistent:
        """Load a model, as SB3's ``load``; ``env`` may also be a registered id, as in the constructor."""
        env = given_meta_env(env)
        model = load_intact(super().load, path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        states = model.__dict__.pop("_rng_states", None)  # SB3's load reseeded them; a model saved without: as is
        if states is not None:
            restore_rng_states(states)
        return model
