"""Offscreen rendering where MuJoCo loads a GL backend (in a subprocess: a failing backend can abort)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ml10_gym.rendering import OFFSCREEN_BACKENDS, backend_loads

pytestmark = pytest.mark.render

CODE = """
import os, gymnasium as gym, ml10_gym
env = gym.make("ML10-door-close-v0", render_mode="rgb_array", width=64, height=48)
env.reset(seed=0)
image = env.render()
print(image.shape, image.dtype, int(image.std() > 0), os.environ["MUJOCO_GL"])
"""  # the env is left open on purpose: rendering must close it before EGL goes at exit


def test_rgb_array_render_chooses_a_backend_and_exits_cleanly_when_mujoco_gl_is_unset() -> None:
    loads = {backend: backend_loads(backend) for backend in OFFSCREEN_BACKENDS}
    if not any(ok for ok, _ in loads.values()):
        pytest.skip(f"no offscreen GL backend loads here: {loads}")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    first = next(backend for backend, (ok, _) in loads.items() if ok)
    assert out.stdout.split() == ["(48,", "64,", "3)", "uint8", "1", first]
    assert "Exception ignored" not in out.stderr, out.stderr
