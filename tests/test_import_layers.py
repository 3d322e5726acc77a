"""The packages' layers: what importing them loads (neither Metaworld nor MuJoCo until an ML10 env is made, so a
user of PointNav or of their own meta-env pays for neither), and the import contract of setup.cfg (import-linter),
which holds and breaks when an import points upward."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.subprocess

ROOT = Path(__file__).resolve().parents[1]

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


def lint_imports(cwd: Path) -> subprocess.CompletedProcess[str]:
    """import-linter's ``lint-imports`` on the contract in ``cwd``'s setup.cfg, the packages found from ``cwd``."""
    command = [str(Path(sys.executable).with_name("lint-imports")), "--no-cache"]
    environment = {**os.environ, "PYTHONPATH": str(cwd)}
    return subprocess.run(command, cwd=cwd, env=environment, capture_output=True, text=True)


def test_the_import_contract_holds_layers_point_down_and_ml10_gym_stands_alone() -> None:
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "3 kept, 0 broken" in result.stdout


@pytest.mark.parametrize(
    "module, upward",
    [
        ("sb3_maml/maml_trpo/trust_region.py", "from sb3_maml.app import experiment"),  # the algorithm reaching the app
        ("sb3_maml/sampling/base.py", "from sb3_maml.maml_trpo import MAMLTRPO"),  # a part reaching the algorithm
        ("ml10_gym/pool.py", "import sb3_maml"),  # the env suite reaching the algorithm's package
        ("sb3_maml/common/validation.py", "from sb3_maml.sampling import Rollouts"),  # common reaching up
        ("sb3_maml/evaluation/result.py", "import mujoco"),  # the library reaching the simulator
        ("sb3_maml/helpers.py", "import json"),  # a new module in no layer (the contract is exhaustive)
    ],
)
def test_an_import_that_points_upward_or_a_module_in_no_layer_breaks_the_contract(
    tmp_path: Path, module: str, upward: str
) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "data")
    for package in ("sb3_maml", "ml10_gym"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=ignore)
    shutil.copy(ROOT / "setup.cfg", tmp_path)
    with open(tmp_path / module, "a") as f:
        f.write(f"\n{upward}  # noqa\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert "BROKEN" in result.stdout or "not listed as layers" in result.stdout


def circles(graph: Any) -> list[tuple[str, str]]:
    """The imports ``(module, imported)`` of the packages through which ``imported`` comes back to ``module``."""
    return [
        (module, imported)
        for module in sorted(graph.modules)
        if module.startswith(("sb3_maml", "ml10_gym"))
        for imported in sorted(graph.find_modules_directly_imported_by(module))
        if graph.find_shortest_chain(importer=imported, imported=module) is not None
    ]


def test_no_module_imports_itself_through_others_at_run_time_and_a_circle_would_be_seen() -> None:
    """Imports for type checking alone (``if TYPE_CHECKING:``) are left out: they never run."""
    import grimp

    graph = grimp.build_graph("sb3_maml", "ml10_gym", exclude_type_checking_imports=True)
    assert circles(graph) == []
    graph.add_import(importer="sb3_maml.common.adaptation", imported="sb3_maml.maml_trpo.maml_trpo")
    assert ("sb3_maml.common.adaptation", "sb3_maml.maml_trpo.maml_trpo") in circles(graph)
