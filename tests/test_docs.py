"""Every Python block of README.md and of the documentation pages runs, as written, as a plain file, and the site
builds with ``mkdocs build --strict``: the documentation cannot drift from the code.

The blocks show the paper's budgets (hours of training); this test shrinks them by substituting the exact
strings in :data:`SHRINK`, each of which must occur in a page, so that a changed block fails here instead of
being skipped. Nothing else is changed: the imports, the calls and their order are the README's.

Each block runs as a new user's first program: in a fresh, empty home directory (``tests/fresh_home.py``). It must
print nothing on stderr, except what a first use of Ray prints there: a block that starts a local Ray makes the
user's authentication token, as Ray does on first use, and Ray says where it saved it, in one line of its own log
format (:data:`FIRST_RAY_USE`); that line, naming the new home's ``.ray/auth_token``, and nothing else.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fresh_home import new_user_environment

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = (README, *sorted(p for p in (ROOT / "docs").rglob("*.md") if "runs" not in p.relative_to(ROOT / "docs").parts))
"""README.md and the site's own pages (the committed runs' pages under docs/runs/ are results, not documentation)."""
TINY = "meta_batch_size=2, episodes_per_task=1, n_workers=1"
"""The budget of a block's model: seconds, sampled in the block's own process (tests/sb3_maml/test_first_use.py runs
the default worker processes in every way a user launches Python)."""

SHRINK = {
    'MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0': (  # whole episodes of 30 steps: n_steps cutting them warns
        f'MAMLTRPO("MlpPolicy", __import__("gymnasium").make("ML10-train-v0", max_episode_steps=30), seed=0, {TINY}'
    ),
    "model.learn(progress_bar=True)": "model.learn(model.steps_per_iteration, progress_bar=True)",
    'model.learn(callback=MetaEvalCallback("ML10-test-v0", eval_freq=10,': (
        'model.learn(model.steps_per_iteration, callback=MetaEvalCallback("ML10-test-v0", eval_freq=10, n_tasks=2, '
        "episodes_per_step=1,"
    ),
    "episodes_per_step=10, n_tasks=20": "episodes_per_step=1, n_tasks=2",
    "num_inner_steps=3, n_tasks=20": "num_inner_steps=3, episodes_per_step=1, n_tasks=2",
    'reproduce(Path("runs/smoke"), CONFIGS["smoke"],': (
        'reproduce(Path("runs/smoke"), __import__("dataclasses").replace(CONFIGS["smoke"], iterations=1, '
        'final_num_inner_steps=1), sampling=__import__("sb3_maml.app.config").app.config.Sampling(n_workers=1),'
    ),
    "num_evals=10)": "num_evals=1, adaptation_episodes=1, evaluation_episodes=1)",
    "meta_batch_size=10, max_episode_steps=150)": "meta_batch_size=10, max_episode_steps=30)",
}


FIRST_RAY_USE = re.compile(r"\[[^\]\n]*\] \w+\.cc:\d+: Generated new authentication token and saved to (\S+)\n")
"""Ray's one line on stderr when a local ``ray.init`` finds no token (Ray 2.6x: its C++ log's
``[time level pid tid] file.cc:line: message``)."""


def python_blocks() -> list[tuple[str, str]]:
    """(where, code) of every Python block of :data:`PAGES`: ``where`` is the page and the block's number in it."""
    return [
        (f"{page.relative_to(ROOT)} block {i + 1}", block)
        for page in PAGES
        for i, block in enumerate(re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.DOTALL))
    ]


def shrunk(block: str) -> str:
    for old, new in SHRINK.items():
        block = block.replace(old, new)
    return block


def test_every_budget_substitution_matches_a_page() -> None:
    text = "".join(block for _, block in python_blocks())
    assert [old for old in SHRINK if old not in text] == []


@pytest.mark.subprocess
@pytest.mark.parametrize("block", [block for _, block in python_blocks()], ids=[where for where, _ in python_blocks()])
def test_a_documented_python_block_runs_as_a_plain_file_and_exits_quietly(block: str, tmp_path: Path) -> None:
    script = tmp_path / "snippet.py"
    script.write_text(shrunk(block))
    (tmp_path / "docs").symlink_to(README.parent / "docs")  # as from the clone's root: the published models
    home = tmp_path / "home"
    result = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=new_user_environment(home),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    if "RaySampler" in block:  # it starts a local Ray
        first_use = FIRST_RAY_USE.fullmatch(result.stderr)
        assert first_use is not None, result.stderr[-3000:]
        assert first_use.group(1) == str(home / ".ray" / "auth_token")
        assert (home / ".ray" / "auth_token").stat().st_size > 0
    else:
        assert result.stderr == "", result.stderr[-3000:]


def published_model_commands() -> list[list[str]]:
    """The ``ml10-maml`` command lines of the README's first step (the published model)."""
    text = README.read_text()
    section = text[text.index("## The first five minutes") :].split("\n## ", 1)[0]
    block = re.findall(r"```bash\n(.*?)```", section, flags=re.DOTALL)[0]
    return [line.split()[1:] for line in block.splitlines() if line.startswith("ml10-maml ")]


def test_the_first_steps_published_model_is_committed_and_its_commands_parse() -> None:
    from sb3_maml.app.cli import build_parser

    commands = published_model_commands()
    assert [c[0] for c in commands] == ["evaluate", "video"]
    for argv in commands:
        args = build_parser().parse_args(argv)
        assert (README.parent / args.model).is_file(), args.model


@pytest.mark.subprocess
def test_the_site_builds_with_mkdocs_in_strict_mode(tmp_path: Path) -> None:
    """Every page in the nav exists, every link and anchor resolves, and the API reference's docstrings render:
    any warning fails a strict build."""
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**new_user_environment(tmp_path / "home"), "NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "sb3_maml" / "index.html").read_text().count("meta_batch_size") > 0


def test_every_page_of_the_docs_folder_is_in_the_sites_nav_or_a_run() -> None:
    """A page that is neither in mkdocs.yml's nav nor a run's result page would be built but unreachable."""
    nav = set(re.findall(r":\s*([\w/]+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), flags=re.MULTILINE))
    pages = {str(p.relative_to(ROOT / "docs")) for p in PAGES if p != README}
    assert pages - nav == set()
