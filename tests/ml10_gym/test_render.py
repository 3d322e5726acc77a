"""Offscreen rendering where MuJoCo loads a GL backend (in a subprocess: a failing backend can abort)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CODE = """
import gymnasium as gym, ml10_gym
env = gym.make("ML10-door-close-v0", render_mode="rgb_array", width=64, height=48)
env.reset(seed=0)
image = env.render()
print(image.shape, image.dtype, int(image.std() > 0))
"""


def test_rgb_array_render() -> None:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300, env=env)
    if out.returncode != 0:
        tail = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
        pytest.skip(f"no offscreen GL backend loads here (MUJOCO_GL={env['MUJOCO_GL']}): {tail}")
    assert out.stdout.split() == ["(48,", "64,", "3)", "uint8", "1"]
