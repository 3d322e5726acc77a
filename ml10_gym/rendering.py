"""Headless rendering: the choice of MuJoCo's OpenGL backend, and closing renderers before exit.

MuJoCo picks its OpenGL backend from the ``MUJOCO_GL`` environment variable (``egl``, ``osmesa`` or
``glfw``, the last needing a display). Where the user set none, :func:`ensure_gl_backend` probes the
offscreen backends in a subprocess (a backend that fails to load can abort the process that tries it),
sets the first that works, and otherwise raises an error naming the variable and the packages to install.

An env rendered under EGL and not closed before the interpreter exits prints ``Exception ignored in
OffScreenViewer.__del__ ... EGLError``: the EGL display is gone by the time the garbage collector frees the
context. :func:`close_at_exit` closes registered envs from an ``atexit`` hook, while EGL still works.
"""

from __future__ import annotations

import atexit
import importlib
import logging
import os
import subprocess
import sys
import weakref
from typing import Any

logger = logging.getLogger(__name__)

OFFSCREEN_BACKENDS = ("egl", "osmesa")
"""The headless backends tried, in order, where ``MUJOCO_GL`` is not set."""

PACKAGES = {
    "egl": "Mesa's EGL (Debian/Ubuntu: libegl1 libgl1-mesa-dri; or an NVIDIA driver)",
    "osmesa": "OSMesa (Debian/Ubuntu: libosmesa6)",
    "glfw": "GLFW with a display (Debian/Ubuntu: libglfw3, and X or Wayland)",
}

_PROBE = """
import os, sys
os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = sys.argv[1]
import mujoco
from gymnasium.envs.mujoco.mujoco_rendering import _ALL_RENDERERS
context = _ALL_RENDERERS[sys.argv[1]](8, 8)
context.make_current()
context.free()
"""

_chosen: str | None = None
_hook_registered = False
_open_envs: weakref.WeakSet[Any] = weakref.WeakSet()


def backend_loads(backend: str, timeout: float = 120.0) -> tuple[bool, str]:
    """Whether MuJoCo's ``backend`` creates an OpenGL context, tried in a subprocess.

    :param backend: ``"egl"``, ``"osmesa"`` or ``"glfw"``.
    :param timeout: seconds to wait for the subprocess.
    :return: whether it loaded, and the last line of the subprocess's error output if it did not.
    """
    if backend not in PACKAGES:
        raise ValueError(f"MUJOCO_GL backend must be one of {sorted(PACKAGES)}, got {backend!r}")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    try:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE, backend], capture_output=True, text=True, timeout=timeout, env=env
        )
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout:.0f} s"
    tail = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
    return out.returncode == 0, tail


def ensure_gl_backend() -> str:
    """The OpenGL backend MuJoCo will use; where ``MUJOCO_GL`` is unset, the first offscreen one that loads.

    Call it before the first env renders. The user's ``MUJOCO_GL`` is always kept as it is.

    :return: the backend's name.
    :raises RuntimeError: if ``MUJOCO_GL`` is unset and neither EGL nor OSMesa loads, naming the variable,
        the backends tried and the packages that provide them.
    """
    global _chosen
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if _chosen is not None:
        return _chosen
    failures = []
    for backend in OFFSCREEN_BACKENDS:
        ok, reason = backend_loads(backend)
        if ok:
            os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = backend
            _chosen = backend
            logger.info("MUJOCO_GL was not set: rendering with %s", backend)
            return backend
        failures.append(f"{backend}: {reason}")
    raise RuntimeError(
        "no offscreen OpenGL backend loads, so MuJoCo cannot render: set MUJOCO_GL to egl, osmesa or glfw, "
        f"with {PACKAGES['egl']}, or {PACKAGES['osmesa']}, or {PACKAGES['glfw']} installed "
        f"(tried {'; '.join(failures)})"
    )


def close_at_exit(env: Any) -> None:
    """Close ``env`` (anything with ``close()``) at interpreter exit if it is still alive then.

    Held by weak reference: registering an env does not keep it alive. ``atexit`` runs its hooks last
    registered first, and MuJoCo's EGL module registers one that terminates its display when it makes its first
    context: so a first (tiny) context is made and freed here, and this module's hook registered after it.
    """
    global _hook_registered
    if not _hook_registered:
        backend = ensure_gl_backend()
        if backend in OFFSCREEN_BACKENDS:
            importlib.import_module(f"mujoco.{backend}").GLContext(8, 8).free()
        atexit.register(_close_open_envs)
        _hook_registered = True
    _open_envs.add(env)


def _close_open_envs() -> None:
    for env in list(_open_envs):
        try:
            env.close()
        except Exception as error:  # at exit nothing can be done about it but say so
            logger.debug("closing %r at exit failed: %s", env, error)
