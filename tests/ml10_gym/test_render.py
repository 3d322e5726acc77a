"""Offscreen rendering where MuJoCo loads a GL backend (in a subprocess: a failing backend can abort)."""

from __future__ import annotations

import json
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


SHADOWS = """
import json, gymnasium as gym, ml10_gym, numpy as np
frames = {}
for size in (None, 256):
    env = gym.make("ML10-door-close-v0", render_mode="rgb_array", width=96, height=96, shadow_size=size)
    env.reset(seed=0)
    frames[size] = env.render().astype(int)
    env.close()
print(json.dumps({"shapes": [list(f.shape) for f in frames.values()],
                  "changed": float((frames[None] != frames[256]).any(axis=2).mean()),
                  "mean_difference": float(np.abs(frames[None] - frames[256]).mean())}))
"""


def test_a_smaller_shadow_map_renders_the_same_scene_with_coarser_shadows() -> None:
    out = subprocess.run([sys.executable, "-c", SHADOWS], capture_output=True, text=True, timeout=300)
    if out.returncode != 0 and not any(backend_loads(backend)[0] for backend in OFFSCREEN_BACKENDS):
        pytest.skip("no offscreen GL backend loads here")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.splitlines()[-1])
    assert result["shapes"] == [[96, 96, 3], [96, 96, 3]]
    assert 0 < result["changed"] < 0.5  # the shadows' pixels, not the scene's
    assert result["mean_difference"] < 10
