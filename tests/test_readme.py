"""Every Python block of README.md runs, as written, as a plain file: the README cannot drift from the code.

The blocks show the paper's budgets (hours of training); this test shrinks them by substituting the exact
strings in :data:`SHRINK`, each of which must occur in the README, so that a changed block fails here instead of
being skipped. Nothing else is changed: the imports, the calls and their order are the README's.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
TINY = "meta_batch_size=2, episodes_per_task=1, n_steps=30"

SHRINK = {
    'MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0': f'MAMLTRPO("MlpPolicy", "ML10-train-v0", seed=0, {TINY}',
    "model.learn(progress_bar=True)": "model.learn(model.steps_per_iteration, progress_bar=True)",
    'model.learn(callback=MetaEvalCallback("ML10-test-v0", eval_freq=10,': (
        'model.learn(model.steps_per_iteration, callback=MetaEvalCallback("ML10-test-v0", eval_freq=10, n_tasks=2, '
        "episodes_per_step=1,"
    ),
    "episodes_per_step=10, n_tasks=20": "episodes_per_step=1, n_tasks=2",
    "adaptation_steps=3, n_tasks=20": "adaptation_steps=3, episodes_per_step=1, n_tasks=2",
    "num_evals=10": "num_evals=1",
}


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)


def shrunk(block: str) -> str:
    for old, new in SHRINK.items():
        block = block.replace(old, new)
    return block


def test_every_budget_substitution_matches_the_readme() -> None:
    text = "".join(python_blocks())
    assert [old for old in SHRINK if old not in text] == []


@pytest.mark.parametrize("index", range(len(python_blocks())), ids=lambda i: f"block {i + 1}")
def test_a_readme_block_runs_as_a_plain_file_and_exits_quietly(index: int, tmp_path: Path) -> None:
    script = tmp_path / "snippet.py"
    script.write_text(shrunk(python_blocks()[index]))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    result = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr == "", result.stderr[-3000:]
