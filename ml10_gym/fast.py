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
- the per-step observation is assembled by slicing into one array instead of ``np.split`` and ``np.hstack``,
  and ``step`` runs the stock step's helpers (action to mocap, ``do_simulation``, sites, clipping) inline,
  with MuJoCo's name lookups cached as ids;
- the first reset of a task runs the stock reset; every later reset of the task restores the state that
  reset left (:class:`~ml10_gym.reset_snapshot.ResetSnapshot`: MuJoCo's integration state and the Python
  attributes the reset wrote) instead of settling the hand through 50 simulated steps again: about 0.1 ms
  instead of 5-10 ms.
  A reset is a function of the task while its random vector is frozen, as ``set_task`` leaves it; with
  it thawed, or with ``render_mode="human"``, every reset is simulated.

Nothing in Metaworld is patched: :func:`fast_env_class` returns a subclass, and the stock classes keep
their behaviour. ``ML10MetaEnv(fast=False)`` uses the stock classes.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

from ml10_gym.reset_snapshot import ResetSnapshot, mujoco_module, plain_fields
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
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = np.asarray(xmat, dtype=np.float64).reshape(9).tolist()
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


_MOCAP_QUAT = np.array([1, 0, 1, 0])


class FastSawyerMixin:
    """Overrides of a Metaworld ``SawyerXYZEnv``'s slow helpers; see the module docstring."""

    data: Any
    _obs_obj_max_len: int
    _quaternion_source: tuple[str, str] | None = None
    _pad_ids: tuple[int, int] | None = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # Metaworld sets it to the class name and its evaluator maps it back through the stock classes' names.
        self.task_name = _stock_class_of(type(self)).__name__

    task_name: str

    def __getstate__(self) -> dict[str, Any]:
        """Metaworld's state, less what the copy must redo: unpickling builds a fresh model from its XML, so
        the first reset runs in full (the model fields it sets), and the snapshot (views into the old data)
        is dropped."""
        state: dict[str, Any] = super().__getstate__()  # type: ignore[misc]  # typeshed: object.__getstate__ is 3.11+
        fields = dict(state["state"])
        fields["_reset_snapshot"], fields["_model_set_for_task"] = None, False
        fields.pop("_element_ids", None)
        return {**state, "state": fields}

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
        self._reset_snapshot = None

    def __setattr__(self, name: str, value: Any) -> None:
        recording = self.__dict__.get("_reset_recording")
        if recording is not None:
            recording.add(name)
        object.__setattr__(self, name, value)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """The stock reset, computed once per task and then restored; see :class:`ResetSnapshot`.

        Stock Metaworld runs ``reset_model()`` twice: once, then ``mj_resetData`` and again. The first run
        matters only through the model fields it sets for the task (some envs move bodies there), so it is
        skipped from the second reset of a task on. The state a reset leaves is a function of the task alone
        while the task's random vector is frozen (as ``set_task`` leaves it), so from the second reset of a
        task on it is restored instead of simulated again. As the stock ``reset``, this one ignores ``seed``
        (seed with ``env.seed(s)``).
        """
        snapshot = self._reset_snapshot
        if snapshot is not None and self._reset_is_cacheable():
            return snapshot.restore(self)
        fields_before = plain_fields(self)
        self._reset_recording = set()
        try:
            obs, info = self._simulated_reset(seed=seed, options=options)
            written = self._reset_recording
        finally:
            self._reset_recording = None
        if self._reset_is_cacheable():
            snapshot = ResetSnapshot.take(self, written, fields_before, obs, info)
            # A reset that drew random numbers is not a function of the task alone: never restore it.
            self._reset_snapshot = None if snapshot.fields.keys() & {"_np_random", "np_random"} else snapshot
        return obs, info

    def _simulated_reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if not self._model_set_for_task or not self._freeze_rand_vec:  # a thawed vector draws in each reset_model
            self._model_set_for_task = True
            return super().reset(seed=seed, options=options)  # type: ignore[misc]
        from gymnasium.envs.mujoco import MujocoEnv

        self.curr_path_length = 0
        obs, info = MujocoEnv.reset(self)  # type: ignore[arg-type]  # no seed: the stock reset ignores it
        self._prev_obs = obs[:18].copy()
        obs[18:36] = self._prev_obs
        return obs.astype(np.float64), info

    def _reset_is_cacheable(self) -> bool:
        # A thawed random vector draws a new state at each reset; "human" rendering draws at each reset.
        return bool(self._freeze_rand_vec) and getattr(self, "render_mode", None) != "human"

    curr_path_length: int
    _prev_obs: npt.NDArray[np.float64]
    _freeze_rand_vec: bool
    _model_set_for_task = False
    _reset_snapshot: ResetSnapshot | None = None
    _reset_recording: set[str] | None = None

    def step(self, action: npt.NDArray[np.float32]) -> tuple[npt.NDArray[np.float64], Any, bool, bool, dict[str, Any]]:
        """The stock ``step``, with its helpers' numpy calls inlined and name lookups cached; same arithmetic."""
        if not self._set_task_called or len(action) != 4 or self.curr_path_length >= self.max_path_length:
            return super().step(action)  # type: ignore[misc]  # the stock errors
        data = self.data
        # set_xyz_action
        # np.clip(x, lo, hi) is np.minimum(np.maximum(x, lo), hi), NaNs included, at a third of the cost
        pos_delta = np.minimum(np.maximum(action[:3], -1), 1) * self.action_scale
        new_mocap_pos = data.mocap_pos + pos_delta[None]
        new_mocap_pos[0, :] = np.minimum(np.maximum(new_mocap_pos[0, :], self.mocap_low), self.mocap_high)
        data.mocap_pos[:] = new_mocap_pos
        data.mocap_quat[:] = _MOCAP_QUAT
        # do_simulation([a, -a], frame_skip), without gymnasium's shape check (the shape is fixed here)
        data.ctrl[0] = action[-1]
        data.ctrl[1] = -action[-1]
        mujoco_module().mj_step(self.model, data, nstep=self.frame_skip)
        mujoco_module().mj_rnePostConstraint(self.model, data)
        self.curr_path_length += 1
        for site in self._target_site_config:
            self._set_pos_site(*site)
        mujoco_module().mj_forward(self.model, data)
        space = self.sawyer_observation_space
        obs = np.maximum(self._get_obs(), space.low, dtype=np.float64)
        np.minimum(obs, space.high, out=obs)
        self._last_stable_obs = obs
        reward, info = self.evaluate_state(obs, action)  # type: ignore[attr-defined]
        return obs.copy(), reward, False, self.curr_path_length == self.max_path_length, info

    def _get_obs(self) -> npt.NDArray[np.float64]:
        """The stock frame stacking (current frame, previous frame, goal or zeros), written into one array."""
        pos_goal = self._get_pos_goal()  # type: ignore[attr-defined]
        curr_obs = self._get_curr_obs_combined_no_goal()
        prev, n, m = self._prev_obs, len(curr_obs), len(curr_obs) + len(self._prev_obs)
        obs = np.empty(m + len(pos_goal), dtype=np.result_type(curr_obs, prev, pos_goal))
        obs[:n] = curr_obs
        obs[n:m] = prev
        obs[m:] = 0 if self._partially_observable else pos_goal
        self._prev_obs = curr_obs
        return obs

    def _set_pos_site(self, name: str, pos: npt.NDArray[Any]) -> None:
        assert isinstance(pos, np.ndarray) and pos.ndim == 1
        self.data.site_xpos[self._element_id("site", name)] = pos[:3]

    def get_body_com(self, body_name: str) -> npt.NDArray[np.float64]:
        return self.data.xpos[self._element_id("body", body_name)]  # a view, as stock

    def get_endeff_pos(self) -> npt.NDArray[np.float64]:
        return self.data.xpos[self._element_id("body", "hand")]

    @property
    def tcp_center(self) -> npt.NDArray[np.float64]:
        site_xpos = self.data.site_xpos
        return (
            site_xpos[self._element_id("site", "rightEndEffector")]
            + site_xpos[self._element_id("site", "leftEndEffector")]
        ) / 2.0

    def _element_id(self, kind: str, name: str) -> int:
        """The id of a MuJoCo body/site/geom, cached (ids are fixed by the model file)."""
        ids = self.__dict__.get("_element_ids")
        if ids is None:
            ids = self.__dict__["_element_ids"] = {}
        key = (kind, name)
        if key not in ids:
            ids[key] = getattr(self.model, kind)(name).id
        return ids[key]

    _set_task_called: bool
    max_path_length: int
    action_scale: float
    mocap_low: npt.NDArray[np.float64]
    mocap_high: npt.NDArray[np.float64]
    frame_skip: int
    model: Any
    sawyer_observation_space: Any
    _partially_observable: bool
    _last_stable_obs: npt.NDArray[np.float64]
    _target_site_config: list[tuple[str, npt.NDArray[Any]]]

    def _get_quat_objects(self) -> npt.NDArray[Any]:
        if self._quaternion_source is None:
            return super()._get_quat_objects()  # type: ignore[misc]
        kind, name = self._quaternion_source  # data.geom(name).xmat is row id of data.geom_xmat
        return quat_from_matrix(getattr(self.data, f"{kind}_xmat")[self._element_id(kind, name)])

    def _get_curr_obs_combined_no_goal(self) -> npt.NDArray[np.float64]:
        xpos = self.data.xpos
        pos_hand = xpos[self._element_id("body", "hand")]
        fingers = xpos[self._element_id("body", "rightclaw")] - xpos[self._element_id("body", "leftclaw")]
        # np.linalg.norm of a vector is sqrt(x.dot(x)); both square roots are IEEE's correctly rounded one
        gripper_distance_apart = min(max(math.sqrt(fingers.dot(fingers)) / 0.1, 0.0), 1.0)  # np.clip's result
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


def _stock_class_of(cls: type) -> type:
    """The Metaworld class a fast subclass (or a subclass of one) derives from."""
    for base in cls.__mro__:
        if base is not FastSawyerMixin and not issubclass(base, FastSawyerMixin):
            from metaworld.sawyer_xyz_env import SawyerXYZEnv

            if issubclass(base, SawyerXYZEnv):
                return base
    raise TypeError(f"{cls.__name__} does not derive from a Metaworld env class")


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
