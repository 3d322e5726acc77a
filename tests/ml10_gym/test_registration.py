"""Every id is registered with a string entry point and survives a spec round trip."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import pytest

import ml10_gym

IDS = ml10_gym.env_ids()


def test_ids_cover_the_ml10_split() -> None:
    assert len(ml10_gym.TRAIN_TASKS) == 10
    assert len(ml10_gym.TEST_TASKS) == 5
    assert not set(ml10_gym.TRAIN_TASKS) & set(ml10_gym.TEST_TASKS)
    assert len(IDS) == 17
    assert all(env_id in gym.registry for env_id in IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_spec_is_serialisable_and_remakes(env_id: str) -> None:
    spec = gym.spec(env_id)
    assert isinstance(spec.entry_point, str)
    assert spec.max_episode_steps == ml10_gym.DEFAULT_EPISODE_STEPS
    restored = gym.envs.registration.EnvSpec.from_json(spec.to_json())
    assert restored == spec
    env = gym.make(env_id)
    remade = gym.make(env.spec)  # the spec of a made env records its wrappers
    assert remade.spec is not None and remade.spec.id == env_id
    assert isinstance(remade.unwrapped, ml10_gym.ML10MetaEnv)
    env.close()
    remade.close()


def test_split_ids_mix_their_families() -> None:
    assert gym.make("ML10-train-v0").unwrapped.families == ml10_gym.TRAIN_TASKS
    assert gym.make("ML10-test-v0").unwrapped.families == ml10_gym.TEST_TASKS


@pytest.mark.subprocess
def test_module_prefix_registers_without_prior_import() -> None:
    code = (
        "import gymnasium as gym, sys\n"
        "assert 'ml10_gym' not in sys.modules\n"
        "env = gym.make('ml10_gym:ML10-door-close-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(info['task_name'], obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["door-close", "(39,)"]
