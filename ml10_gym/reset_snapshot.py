"""Restoring the state a Metaworld reset left instead of simulating the reset again (:class:`ResetSnapshot`).

:mod:`ml10_gym.fast`'s envs take a snapshot after the first simulated reset of a task and restore it on every
later reset of the task while its random vector is frozen; the results are identical to the simulated reset's.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

NOT_RESET_STATE = frozenset(
    {"model", "data", "mujoco_renderer", "_reset_snapshot", "_reset_recording", "_model_set_for_task", "_element_ids"}
)
"""Attributes a snapshot never copies: MuJoCo's structures (restored through their state) and its own."""


@cache
def mujoco_module() -> Any:
    """The ``mujoco`` module, imported on first use."""
    import mujoco  # type: ignore[import-untyped]

    return mujoco


def _is_view(value: Any) -> bool:
    return isinstance(value, np.ndarray) and value.base is not None and not value.flags.owndata


def plain_fields(env: Any) -> dict[str, Any]:
    """A deep copy of the env's Python-side attributes, to tell which of them a reset changes in place."""
    return {k: copy.deepcopy(v) for k, v in env.__dict__.items() if k not in NOT_RESET_STATE and not _is_view(v)}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
        )
    if isinstance(a, np.random.Generator) and isinstance(b, np.random.Generator):
        return bool(a.bit_generator.state == b.bit_generator.state)
    try:
        return bool(a == b) and type(a) is type(b)
    except Exception:  # objects without a plain equality: count them as changed
        return False


@dataclass
class ResetSnapshot:
    """What a reset of one task leaves behind, restored instead of simulating the reset again.

    With its random vector frozen, a Metaworld reset is a pure function of the task: ``mj_resetData`` erases
    every earlier episode, then ``reset_model`` settles the hand through 50 simulated steps and places the
    objects. Restoring means: ``mj_resetData``, MuJoCo's full integration state (``mjSTATE_INTEGRATION``:
    time, qpos, qvel, act, the solver's warm start, ctrl, applied forces, mocap, ...; what ``mj_step``'s
    result depends on), one ``mj_forward`` for the positions derived from it (it also rewrites the warm
    start, so the state is set again after it; solver outputs such as ``efc_force`` may then differ in the
    last bits from the stock reset's until the first step recomputes them), then the Python-side
    attributes the reset wrote (found by recording ``__setattr__`` during it, and by comparing the others
    before and after it). Arrays that are views into MuJoCo's data (``get_body_com`` returns such views)
    are restored as the same views, so they keep following the simulation as the stock ones do.

    :param state: ``mj_getState(..., mjSTATE_INTEGRATION)`` after the reset.
    :param warnings: MuJoCo's warning counters after the reset (``mj_resetData`` clears them).
    :param fields: the Python-side attributes the reset wrote, as they were after it.
    :param obs: the observation the reset returned.
    :param info: the info the reset returned.
    """

    state: npt.NDArray[np.float64]
    warnings: npt.NDArray[np.int32]
    fields: dict[str, Any]
    obs: npt.NDArray[np.float64]
    info: dict[str, Any]

    @classmethod
    def take(
        cls, env: Any, written: set[str], fields_before: dict[str, Any], obs: Any, info: dict[str, Any]
    ) -> ResetSnapshot:
        """Snapshot ``env`` right after a simulated reset that wrote the attributes ``written``."""
        mujoco = mujoco_module()
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(env.model, spec))
        mujoco.mj_getState(env.model, env.data, state, spec)
        changed = {k for k, v in env.__dict__.items() if k in fields_before and not _same(v, fields_before[k])}
        new = {k for k in env.__dict__ if k not in fields_before}
        names = (written | changed | new) - NOT_RESET_STATE
        fields = {k: env.__dict__[k] if _is_view(env.__dict__[k]) else copy.deepcopy(env.__dict__[k]) for k in names}
        return cls(state, env.data.warning.number.copy(), fields, np.array(obs, copy=True), copy.deepcopy(info))

    def restore(self, env: Any) -> tuple[npt.NDArray[np.float64], dict[str, Any]]:
        """Put ``env`` in the snapshot's post-reset state; returns the reset's ``(obs, info)``."""
        mujoco = mujoco_module()
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        mujoco.mj_resetData(env.model, env.data)
        mujoco.mj_setState(env.model, env.data, self.state, spec)
        mujoco.mj_forward(env.model, env.data)  # positions and the like, for whoever reads them before a step
        mujoco.mj_setState(env.model, env.data, self.state, spec)  # mj_forward rewrote the solver's warm start
        env.data.warning.number[:] = self.warnings
        for name, value in self.fields.items():
            if isinstance(value, np.ndarray) and not _is_view(value):
                value = value.copy()
            elif not isinstance(value, (int, float, bool, str, bytes, type(None), np.ndarray)):
                value = copy.deepcopy(value)
            object.__setattr__(env, name, value)
        return self.obs.copy(), copy.deepcopy(self.info)
