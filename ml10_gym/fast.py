"""Faster Metaworld envs with identical results: subclasses that replace slow Python around the physics.

Profiling a stock step (sweep-into) puts about a quarter of it in ``touching_object``, which walks
``data.contact`` in Python, and about a fifth in scipy's ``Rotation.from_matrix``, which the object
quaternions of 9 of the 15 ML10 families go through. The subclasses here keep the same MuJoCo model and
the same arithmetic, so for the same task, seed and actions, observations, rewards and infos are
identical to the stock classes', bit for bit (``tests/ml10_gym/test_fast.py`` checks every family):

- ``touching_object`` selects the pad/object contacts with array masks over ``data.contact.geom``, then sums
  their normal forces in the same order as the stock code;
- quaternions use the algorithm of scipy's ``from_matrix`` (Shepperd's method, then division by the norm
  summed left to right), on Python floats, for the proper orthonormal matrices MuJoCo produces; any other
  matrix is handed to scipy itself;
- the per-step observation is assembled by slicing instead of ``np.split`` and ``np.hstack``;
- from the second reset of a task on, ``reset`` skips the stock code's first ``reset_model``, whose
  simulation ``mj_resetData`` erases before the second (it matters only for the model fields it sets when
  the task changes), which halves the cost of those resets.

Nothing in Metaworld is patched: :func:`fast_env_class` returns a subclass, and the stock classes keep
their behaviour. ``ML10MetaEnv(fast=False)`` uses the stock classes.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

from ml10_gym.tasks import ALL_TASKS, metaworld_name

# Where each family's object quaternion comes from: the MuJoCo element whose frame the stock
# _get_quat_objects turns into a quaternion with scipy. Families not listed read a quaternion directly.
QUATERNION_SOURCES: dict[str, tuple[str, str]] = {
    "reach": ("geom", "objGeom"),
    "push": ("geom", "objGeom"),
    "pick-place": ("geom", "objGeom"),
    "door-open": ("geom", "handle"),
    "peg-insert-side": ("site", "pegGrasp"),
    "door-close": ("geom", "handle"),
    "shelf-place": ("geom", "objGeom"),
    "sweep-into": ("geom", "objGeom"),
    "lever-pull": ("geom", "objGeom"),
}

_ORTHONORMAL_MARGIN = 1e-13  # far inside scipy's 1e-12 test, so both always take the same branch


def quat_from_matrix(xmat: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``scipy.spatial.transform.Rotation.from_matrix(m).as_quat()`` (x, y, z, w), bit for bit, but fast.

    :param xmat: a rotation matrix, (3, 3) or flat (9,), as MuJoCo's ``xmat``.
    """
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = (float(v) for v in np.asarray(xmat, dtype=np.float64).reshape(9))
    gram = (
        m00 * m00 + m01 * m01 + m02 * m02 - 1.0,
        m10 * m10 + m11 * m11 + m12 * m12 - 1.0,
        m20 * m20 + m21 * m21 + m22 * m22 - 1.0,
        m00 * m10 + m01 * m11 + m02 * m12,
        m00 * m20 + m01 * m21 + m02 * m22,
        m10 * m20 + m11 * m21 + m12 * m22,
    )
    det = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
    if max(abs(g) for g in gram) > _ORTHONORMAL_MARGIN or det < 0.5:
        from scipy.spatial.transform import Rotation  # not clearly a rotation: scipy decides (or raises)

        return np.asarray(Rotation.from_matrix(np.reshape(xmat, (3, 3))).as_quat(), dtype=np.float64)
    trace = m00 + m11 + m22
    decision = (m00, m11, m22, trace)
    choice = decision.index(max(decision))  # the first maximum, as np.argmax
    if choice == 0:
        q = (1 - trace + 2 * m00, m10 + m01, m20 + m02, m21 - m12)
    elif choice == 1:
        q = (m10 + m01, 1 - trace + 2 * m11, m21 + m12, m02 - m20)
    elif choice == 2:
        q = (m20 + m02, m21 + m12, 1 - trace + 2 * m22, m10 - m01)
    else:
        q = (m21 - m12, m02 - m20, m10 - m01, 1 + trace)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return np.array([q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm])


class FastSawyerMixin:
    """Overrides of a Metaworld ``SawyerXYZEnv``'s slow helpers; see the module docstring."""

    data: Any
    _obs_obj_max_len: int
    _quaternion_source: tuple[str, str] | None = None
    _pad_ids: tuple[int, int] | None = None

    def touching_object(self, object_geom_id: int) -> bool:
        if self._pad_ids is None:
            self._pad_ids = (self.data.geom("leftpad_geom").id, self.data.geom("rightpad_geom").id)
        contact = self.data.contact
        geom1, geom2 = contact.geom1, contact.geom2
        with_object = (geom1 == object_geom_id) | (geom2 == object_geom_id)
        forces = []
        for pad in self._pad_ids:
            addresses = contact.efc_address[with_object & ((geom1 == pad) | (geom2 == pad))]
            forces.append(sum(self.data.efc_force[a] for a in addresses))  # the stock order of summation
        return bool(forces[0] > 0 and forces[1] > 0)

    def set_task(self, task: Any) -> None:
        super().set_task(task)  # type: ignore[misc]
        self._model_set_for_task = False

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Stock Metaworld runs ``reset_model()`` twice: once, then ``mj_resetData`` and again. The first run
        matters only through the model fields it sets for the task (some envs move bodies there), so it is
        skipped once those are in place, that is from the second reset of a task on."""
        if not self._model_set_for_task:
            self._model_set_for_task = True
            return super().reset(seed=seed, options=options)  # type: ignore[misc]
        from gymnasium.envs.mujoco import MujocoEnv

        self.curr_path_length = 0
        obs, info = MujocoEnv.reset(self, seed=seed, options=options)  # type: ignore[arg-type]
        self._prev_obs = obs[:18].copy()
        obs[18:36] = self._prev_obs
        return obs.astype(np.float64), info

    curr_path_length: int
    _prev_obs: npt.NDArray[np.float64]
    _model_set_for_task = False

    def _get_quat_objects(self) -> npt.NDArray[Any]:
        if self._quaternion_source is None:
            return super()._get_quat_objects()  # type: ignore[misc]
        kind, name = self._quaternion_source
        return quat_from_matrix(getattr(self.data, kind)(name).xmat)

    def _get_curr_obs_combined_no_goal(self) -> npt.NDArray[np.float64]:
        pos_hand = self.get_endeff_pos()  # type: ignore[attr-defined]
        finger_right, finger_left = self.data.body("rightclaw"), self.data.body("leftclaw")
        gripper_distance_apart = np.linalg.norm(finger_right.xpos - finger_left.xpos)
        gripper_distance_apart = np.clip(gripper_distance_apart / 0.1, 0.0, 1.0)
        obj_pos = self._get_pos_objects()  # type: ignore[attr-defined]
        obj_quat = self._get_quat_objects()
        assert len(obj_pos) % 3 == 0 and len(obj_quat) % 4 == 0
        obs = np.zeros(4 + self._obs_obj_max_len)
        obs[:3] = pos_hand
        obs[3] = gripper_distance_apart
        for i in range(len(obj_pos) // 3):  # (pos, quat) per object, padded with zeros
            obs[4 + 7 * i : 7 + 7 * i] = obj_pos[3 * i : 3 * i + 3]
            obs[7 + 7 * i : 11 + 7 * i] = obj_quat[4 * i : 4 * i + 4]
        return obs


@cache
def fast_env_class(family: str) -> type:
    """The fast subclass of a family's Metaworld class (``FastSawyer...``), importable from this module."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    stock = ALL_V3_ENVIRONMENTS[metaworld_name(family)]
    name = f"Fast{stock.__name__}"
    namespace = {"_quaternion_source": QUATERNION_SOURCES.get(family), "__module__": __name__}
    cls = type(name, (FastSawyerMixin, stock), namespace)
    cls.__qualname__ = name
    globals()[name] = cls  # so that pickle (and Metaworld's EzPickle) can find the class
    return cls


def stock_env_class(family: str) -> type:
    """Metaworld's own class for a family."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    return ALL_V3_ENVIRONMENTS[metaworld_name(family)]


def __getattr__(name: str) -> Any:
    # Unpickling a fast env in a fresh process looks its class up here before anyone has built it.
    for family in ALL_TASKS:
        if name == f"Fast{stock_env_class(family).__name__}":
            return fast_env_class(family)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
