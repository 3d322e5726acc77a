"""What importing the packages loads: sb3_maml and ml10_gym load neither Metaworld nor MuJoCo until an ML10 env is
made, so a user of PointNav or of their own meta-env pays for neither."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("metaworld", "mujoco")

PROBE = """
import json, sys
{code}
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def loaded_after(code: str) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(code=code, heavy=HEAVY)], capture_output=True, text=True, check=True
    )
    return list(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    "code",
    [
        "import sb3_maml",
        "import ml10_gym, gymnasium as gym; gym.spec('ML10-train-v0'); ml10_gym.TRAIN_TASKS",
        "from sb3_maml import MAMLTRPO\n"
        "m = MAMLTRPO('MlpPolicy', 'MAML-PointNav-v0', meta_batch_size=2, episodes_per_task=1, n_workers=1)\n"
        "m.learn(m.steps_per_iteration)",
    ],
)
def test_the_packages_and_a_non_ml10_run_load_neither_metaworld_nor_mujoco(code: str) -> None:
    assert loaded_after(code) == []


def test_an_ml10_id_given_as_a_string_still_makes_its_env_and_loads_metaworld_then() -> None:
    code = "import ml10_gym\nfrom sb3_maml import MAMLTRPO\nMAMLTRPO('MlpPolicy', 'ML10-door-close-v0', n_workers=1)"
    assert loaded_after(code + "\nassert ml10_gym.ML10MetaEnv.__name__ == 'ML10MetaEnv'") == list(HEAVY)
