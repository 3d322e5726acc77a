"""What a pip user gets: the declared dependencies, the licence, ``ml10-maml --version``, and a core install (no
extras) in a fresh venv that makes every env and trains from the command line."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import pytest

import ml10_gym
from sb3_maml.app.cli import main

pytestmark = pytest.mark.subprocess

tomllib = pytest.importorskip("tomllib", reason="tomllib is Python 3.11's")

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ml10_gym", "sb3_maml")
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
BUILD_INPUTS = ("pyproject.toml", "setup.cfg", "README.md", "LICENSE", *PACKAGES)
"""What ``pip install .`` reads from a clone."""


def normalised(name: str) -> str:
    """A distribution's name as PEP 503 compares them."""
    return re.sub(r"[-_.]+", "-", name).lower()


def requirement_names(requirements: list[str]) -> set[str]:
    return {normalised(re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", r).group()) for r in requirements}  # type: ignore[union-attr]


CORE = requirement_names(PYPROJECT["dependencies"])
EXTRAS = {extra: requirement_names(reqs) for extra, reqs in PYPROJECT["optional-dependencies"].items()}


def third_party_imports() -> dict[tuple[str, bool], set[str]]:
    """Per (top-level module, imported at module level rather than inside a function), the files importing it."""
    found: dict[tuple[str, bool], set[str]] = {}

    class Imports(ast.NodeVisitor):
        def __init__(self, path: str) -> None:
            self.path, self.depth = path, 0

        def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
            self.depth += 1
            self.generic_visit(node)
            self.depth -= 1

        visit_AsyncFunctionDef = visit_FunctionDef

        def add(self, name: str) -> None:
            module = name.split(".")[0]
            if module not in sys.stdlib_module_names and module not in (*PACKAGES, "__future__"):
                found.setdefault((module, self.depth == 0), set()).add(self.path)

        def visit_Import(self, node: ast.Import) -> None:
            for alias in node.names:
                self.add(alias.name)

        def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
            if node.level == 0 and node.module:
                self.add(node.module)

    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            Imports(str(path.relative_to(ROOT))).visit(ast.parse(path.read_text()))
    return found


def test_every_module_the_packages_import_is_declared_in_the_core_or_in_an_extra() -> None:
    distributions = metadata.packages_distributions()
    declared_anywhere = CORE.union(*EXTRAS.values())
    undeclared = []
    for (module, module_level), files in sorted(third_party_imports().items()):
        names = {normalised(d) for d in distributions.get(module, [module])}
        # imported when the module is (or anywhere in ml10_gym, which has no extra): a core dependency
        needed_by_core = module_level or any(f.startswith("ml10_gym") for f in files)
        if not names & (CORE if needed_by_core else declared_anywhere):
            undeclared.append(f"{module} ({'core' if needed_by_core else 'an extra'}; {', '.join(sorted(files))})")
    assert not undeclared, f"imported but not declared in pyproject.toml: {'; '.join(undeclared)}"


def test_the_licence_file_is_the_mit_licence_that_pyproject_declares() -> None:
    assert PYPROJECT["license"] == "MIT"
    text = (ROOT / "LICENSE").read_text()
    assert (
        text.startswith("MIT License\n\nCopyright (c) ") and "the ml10-maml developers\n" in text.splitlines()[2] + "\n"
    )
    assert 'THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND' in text


def test_version_option_prints_the_installed_version(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out == f"ml10-maml {metadata.version('ml10-maml')}\n"
    assert metadata.version("ml10-maml") == PYPROJECT["version"]


TORCH = re.search(r"torch==[0-9][^\s]*", (ROOT / "Makefile").read_text()).group()  # type: ignore[union-attr]
"""The torch the Makefile installs first (a CPU build on these machines)."""

CPU_INDEX = "https://download.pytorch.org/whl/cpu"
"""PyTorch's CPU wheel index: torch's CPU build on any machine."""


def test_the_cpu_build_of_torch_is_one_make_variable_away_and_the_default_install_asks_no_other_index() -> None:
    def torch_line(*variables: str) -> str:
        dry = subprocess.run(["make", "-n", "-B", "install", *variables], cwd=ROOT, capture_output=True, text=True)
        assert dry.returncode == 0, dry.stderr
        (line,) = [line for line in dry.stdout.splitlines() if f" {TORCH}" in line]
        return line

    assert "--index-url" not in torch_line()  # these machines reach PyPI (and their local wheels) only
    assert torch_line(f"TORCH_INDEX={CPU_INDEX}").endswith(f"install --quiet {TORCH} --index-url {CPU_INDEX}")
    readme = (ROOT / "README.md").read_text()
    assert f"pip install {TORCH} --index-url {CPU_INDEX}" in readme
    assert f"`make install TORCH_INDEX={CPU_INDEX}`" in readme
    assert f"TORCH_INDEX={CPU_INDEX}" in (ROOT / "Makefile").read_text()


@pytest.mark.parametrize(
    "path, published",
    [
        ("docs/runs/2026-12-13-study-seed0/model.zip", True),
        ("docs/runs/2026-12-13-baseline-comparison/linear-seed0/model.zip", True),
        ("docs/runs/2026-12-13-study-seed0/checkpoints/maml_00300_iterations.zip", False),
        ("docs/runs/2026-12-13-study-seed0/best_model.zip", False),
        ("docs/runs/2026-12-17-tuned-study/partial/study-tuned/seed-2/checkpoints/maml_00020_iterations.zip", False),
        ("docs/runs/2026-12-22-five-seeds/tuned/seed-3/checkpoints/maml_00120_iterations.zip", False),
        ("campaigns/2026-12-22-five-seeds/tuned/seed-0/model.zip", True),
        ("campaigns/2026-12-22-five-seeds/tuned/seed-3/checkpoints/maml_00120_iterations.zip", True),
        ("runs/a/model.zip", False),
        ("logs/maml_trpo/ML10-train-v0_1/ML10-train-v0.zip", False),
    ],
)
def test_git_tracks_the_published_models_and_the_carried_campaigns_and_ignores_other_zips(
    path: str, published: bool
) -> None:
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    ignored = subprocess.run(["git", "check-ignore", "-q", "--no-index", path], cwd=ROOT).returncode == 0
    assert ignored is not published


MACHINE_PATH = re.compile(r"/root/|/work/|/home/[a-z_][a-z0-9_-]*/|/Users/[A-Za-z]+/|~/ml10-runs")
"""Paths of one machine or checkout (a home, the workspace, a runs folder of ours): a user's paths come from options."""


def test_no_tracked_file_names_a_path_of_one_machine_or_checkout() -> None:
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    found = []
    for name in files.decode().split("\0"):
        path = ROOT / name
        if not name or not path.is_file() or path.suffix in (".zip", ".png", ".gif", ".npz", ".mp4"):
            continue
        text = path.read_text(errors="replace")
        found += [f"{name}: {m.group()}" for m in MACHINE_PATH.finditer(text) if name != "tests/test_distribution.py"]
    assert not found, found[:10]


EXTRA_MODULES = ("tensorboard", "matplotlib", "moviepy", "rl_zoo3", "huggingface_hub", "ray", "pytest")
"""A module of each extra: none may be in the core install, or the check would not be of the core."""

MAKE_EVERY_ENV = f"""
import importlib.util
import gymnasium as gym
import ml10_gym, sb3_maml

present = [m for m in {EXTRA_MODULES!r} if importlib.util.find_spec(m) is not None]
assert not present, f"not a core install: {{present}}"
ids = [i for i, spec in gym.registry.items() if str(spec.entry_point).split(".")[0] in ("ml10_gym", "sb3_maml")]
for env_id in ids:
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
print(" ".join(ids))
"""


@pytest.mark.slow  # a fresh venv, torch, the core install and a smoke iteration: about 100 s of CPU here
def test_a_core_install_without_extras_makes_every_env_and_trains_from_the_command_line(tmp_path: Path) -> None:
    source = tmp_path / "ml10-maml"  # a copy, so that pip's build writes nothing into the clone
    source.mkdir()
    for name in BUILD_INPUTS:
        if name in PACKAGES:
            shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(ROOT / name, source / name)
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    venv = tmp_path / "venv"
    python, cli = venv / "bin" / "python", venv / "bin" / "ml10-maml"

    def run(command: list[object], **env: str) -> subprocess.CompletedProcess:
        done = subprocess.run(
            [str(c) for c in command], cwd=tmp_path, env={**clean, **env}, capture_output=True, text=True, timeout=900
        )
        assert done.returncode == 0, f"{command}: {done.stdout[-2000:]}\n{done.stderr[-4000:]}"
        return done

    run([sys.executable, "-m", "venv", venv])
    run([python, "-m", "pip", "install", "--quiet", "--no-compile", TORCH])  # first, as the Makefile does
    run([python, "-m", "pip", "install", "--quiet", "--no-compile", source])
    run([python, "-m", "pip", "check"])
    home = tmp_path / "home"  # a new user's: no caches (pip keeps the session's, see tests/fresh_home.py)
    home.mkdir()
    user = {"HOME": str(home), "PYTHONNOUSERSITE": "1"}
    ids = run([python, "-I", "-c", textwrap.dedent(MAKE_EVERY_ENV)], **user).stdout.split()
    assert set(ids) >= {*ml10_gym.env_ids(), "MAML-PointNav-v0"}
    assert run([cli, "--version"], **user).stdout == f"ml10-maml {PYPROJECT['version']}\n"

    log = run(
        [cli, "train", "--config", "smoke", "--iterations", "1", "--out", "run", "--no-progress-bar"], **user
    ).stderr
    run_dir = tmp_path / "run"
    assert (run_dir / "model.zip").is_file()
    assert len((run_dir / "progress.csv").read_text().splitlines()) == 2  # the header and one iteration
    assert "logs to progress.csv only" in log and not list(run_dir.glob("events.out.tfevents.*"))
    config = json.loads((run_dir / "config.json").read_text())
    assert config["versions"]["ml10-maml"] == PYPROJECT["version"] and "git" not in config  # not a checkout
