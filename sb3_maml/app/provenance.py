"""What code made a run, and on what: the versions of the packages that decide its numbers, the git commit of this
code, and the machine's CPU with the kernels torch chose for it (another CPU kind rounds differently,
docs/guide/reproducibility.md).

:func:`provenance` is the one record; ``config.json`` (written when a run starts, with each resume's record beside
it: :func:`record_resume`) and ``results.json`` hold it::

    >>> record = provenance()
    >>> sorted(record["versions"]) == sorted(("python", *PACKAGES))
    True
    >>> set(record) <= {"versions", "git", "machine"}
    True
    >>> record["machine"]["kernels"] in {"DEFAULT", "VSX", "ZVECTOR", "AVX2", "AVX512", "SVE256"}
    True
"""

from __future__ import annotations

import json
import logging
import platform
import subprocess
import time
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import torch

from sb3_maml.common.files import write_json_atomic

logger = logging.getLogger(__name__)

DISTRIBUTION = "ml10-maml"
"""This project's distribution name, as ``pip`` knows it."""

PACKAGES = (DISTRIBUTION, "torch", "stable-baselines3", "sb3-contrib", "metaworld", "mujoco", "gymnasium", "numpy")
"""The distributions whose versions a run records (besides Python's)."""

CODE_DIRECTORY = Path(__file__).resolve().parent
"""The directory of this package's code: its git checkout, if any, is the one recorded."""


def package_version() -> str:
    """This project's installed version (``ml10-maml --version``), or ``"unknown"`` if it runs uninstalled."""
    return _version(DISTRIBUTION) or "unknown"


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _git(*args: str) -> str:
    """The output of ``git args`` run in :data:`CODE_DIRECTORY`.

    :raises OSError, subprocess.SubprocessError: without git or outside a checkout.
    """
    done = subprocess.run(
        ["git", "-C", str(CODE_DIRECTORY), *args], capture_output=True, text=True, timeout=30, check=True
    )
    return done.stdout.strip()


def git_commit() -> dict[str, Any] | None:
    """The commit of the git checkout this code runs from and whether its tracked files differ from it (as
    ``git describe --dirty`` says: untracked files do not count), or None if the code is not a checkout's.

    An install inside a checkout's ignored directory (a venv's ``site-packages`` in a clone) is not that
    checkout's code: the package's own ``__init__.py`` must be tracked there.
    """
    try:
        _git("ls-files", "--error-unmatch", "__init__.py")
        commit = _git("rev-parse", "HEAD")
        dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty}


@cache
def machine() -> dict[str, str]:
    """The machine's kind, as far as it decides the bits of a run: ``cpu``, the processor's model name (Linux's
    ``/proc/cpuinfo``; elsewhere what :func:`platform.processor` says), and ``kernels``, the instruction set of the
    kernels torch's ATen chose for this CPU (``AVX512``, ``AVX2``; ``DEFAULT`` in the portable numerics mode, the same
    on every x86-64 CPU: :data:`sb3_maml.common.global_state.PORTABLE_NUMERICS`)."""
    cpu = platform.processor() or platform.machine()
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    cpu = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), cpu)
    return {"cpu": cpu, "kernels": torch.backends.cpu.get_cpu_capability()}


def provenance() -> dict[str, Any]:
    """The code that runs now and where: ``versions`` (of :data:`PACKAGES`, None for one not installed, and of
    Python), when the code is a git checkout's, ``git`` (:func:`git_commit`), and ``machine`` (:func:`machine`)."""
    record: dict[str, Any] = {
        "versions": {p: _version(p) for p in PACKAGES} | {"python": platform.python_version()},
    }
    commit = git_commit()
    if commit is not None:
        record["git"] = commit
    record["machine"] = dict(machine())  # a copy: machine() is computed once
    return record


def record_resume(config_path: Path, iterations: int | None = None) -> None:
    """Append this code's :func:`provenance` to the ``resumes`` of a run's ``config.json``.

    A resume never fails for other versions, another commit or another machine than the run was started (or last
    resumed) with: the differences are logged as a warning (on another CPU kind the resumed run is not bitwise the
    uninterrupted one), and every record is kept, the start's at the top level and each
    resume's, with its time, in ``resumes``.

    :param iterations: a new length of the run, written into its configuration; the resume's record keeps the
        length before and after (``"iterations": [before, after]``).
    """
    config = json.loads(config_path.read_text())
    change = {}
    if iterations is not None and iterations != config["config"]["iterations"]:
        change = {"iterations": [config["config"]["iterations"], iterations]}
        config["config"]["iterations"] = iterations
    now = provenance()
    before = (config.get("resumes") or [config])[-1]
    versions = before.get("versions", {})
    changed = [f"{name} {versions.get(name)} -> {v}" for name, v in now["versions"].items() if versions.get(name) != v]
    if before.get("git") != now.get("git"):
        changed.append(f"git {_describe(before.get('git'))} -> {_describe(now.get('git'))}")
    if "machine" in before and before["machine"] != now["machine"]:  # runs recorded before 2026-12-18 have none
        changed.append(f"machine {_machine(before['machine'])} -> {_machine(now['machine'])}")
    if changed:
        logger.warning(
            "resuming %s with other code or on another machine than it last ran with: %s (both are recorded in "
            "config.json)",
            config_path.parent,
            "; ".join(changed),
        )
    config["resumes"] = [*config.get("resumes", []), {**now, "resumed": time.ctime(), **change}]
    write_json_atomic(config_path, config)


def _describe(commit: dict[str, Any] | None) -> str:
    if commit is None:
        return "none"
    return f"{commit['commit'][:12]}{' (dirty)' if commit['dirty'] else ''}"


def _machine(record: dict[str, str]) -> str:
    return f"{record.get('cpu')} ({record.get('kernels')} kernels)"
