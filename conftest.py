"""pytest configuration of the whole repository: the doctests of ml10_gym and sb3_maml.

setup.cfg's ``--doctest-modules`` and ``testpaths`` make ``python -m pytest`` run every ``>>>`` example in the two
packages besides the tests. The rule for modules that need an optional extra (``[project.optional-dependencies]``
in pyproject.toml: plot, study, and those that come later, such as Ray's): importing such a module must not fail
where its extra is missing, so import the extra inside the functions that use it (as ``reporting/figures.py``
imports matplotlib). A module that imports an extra at its top anyway is left out of the doctests where that extra
is not installed, and the run's summary names it and the missing module; a module whose import fails for any
other reason (a module of ml10_gym or sb3_maml itself, a syntax error, an exception) fails the collection as usual.

Every ``>>>`` example runs, so it must be self-contained and take seconds: building ML10 envs is fine, training,
the network (the Hugging Face Hub) or a model that the example does not make itself are not; show those as a
literal ``::`` block instead.

The whole session, doctests included, runs in a home directory of its own, made before anything is collected
(``tests/fresh_home.py``): the suite needs no state from earlier runs and writes nothing into the user's home.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from tests import fresh_home

ROOT = Path(__file__).resolve().parent
PACKAGES = ("ml10_gym", "sb3_maml")
_left_out: dict[str, str] = {}
_session_root = pytest.StashKey[Path]()


def _module_name(path: Path) -> str | None:
    """The dotted name of a module file of one of :data:`PACKAGES`, or None for any other path."""
    try:
        parts = path.resolve().relative_to(ROOT).with_suffix("").parts
    except ValueError:
        return None
    if path.suffix != ".py" or not parts or parts[0] not in PACKAGES or parts[-1] == "__main__":
        return None  # pytest's doctests never import a __main__.py (it would run)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def pytest_configure(config: pytest.Config) -> None:
    """Before any module is collected (and imports the libraries that read ``HOME`` when they load)."""
    config.stash[_session_root] = fresh_home.isolate_session()


def pytest_unconfigure(config: pytest.Config) -> None:
    if _session_root in config.stash:
        fresh_home.remove(config.stash[_session_root])


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """Leave out of the doctests a package module whose import needs a third-party module that is not installed."""
    name = _module_name(collection_path)
    if name is None or not config.getoption("doctestmodules"):
        return None
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as error:
        missing = (error.name or "").split(".")[0]
        if missing and missing not in PACKAGES:
            _left_out[name] = missing
            return True
    except Exception:
        return None  # the doctest collection imports it again and reports the error
    return None


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    for name, missing in sorted(_left_out.items()):
        terminalreporter.write_line(f"doctests of {name} not run: its extra is not installed (no module {missing!r})")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """With ``pytest -n N --dist loadgroup`` (pytest-xdist, as ``make test`` runs the suite), a module's tests run in
    one worker, so that its module-scoped fixtures (trained models) are made once; the modules that read the
    session's smoke run share one worker, so that it is made once; and the tests that start a real Ray all run in
    one worker, one after another: two Rays at once on a 2-core machine only wait for each other's CPUs."""
    sharing = {module(item) for item in items if SHARED_SMOKE_RUN in getattr(item, "fixturenames", ())}
    groups: dict[pytest.Item, str] = {}
    for item in items:
        ray = item.get_closest_marker("ray") is not None
        groups[item] = "ray" if ray else SHARED_SMOKE_RUN if module(item) in sharing else module(item)
        item.add_marker(pytest.mark.xdist_group(groups[item]))
    # The two longest groups first (xdist hands groups out in this order), so that neither starts near the end.
    items.sort(key=lambda item: FIRST_GROUPS.index(groups[item]) if groups[item] in FIRST_GROUPS else len(FIRST_GROUPS))


SHARED_SMOKE_RUN = "smoke_study"
"""The session fixture of the suite's one smoke run (``tests/sb3_maml/conftest.py``): the modules that use it run in
one worker, which makes it once."""
FIRST_GROUPS = ("ray", SHARED_SMOKE_RUN)


def module(item: pytest.Item) -> str:
    return item.nodeid.split("::")[0]
