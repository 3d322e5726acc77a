"""The first thing a user writes runs everywhere: plain scripts without a main guard, ``python -c``, stdin, a
guarded script, pytest and a Jupyter kernel; and every run exits without noise, also after Ctrl-C.

Each case runs the design card's use, ``MAMLTRPO("MlpPolicy", env).learn(...)``, with the default ``n_workers``
(worker processes wherever the machine has more than one core), on real ML10, in a fresh interpreter.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sb3_maml import MAMLTRPO
from sb3_maml.sampling import usable_cores
from tests.fresh_home import new_user_environment

pytestmark = pytest.mark.subprocess

TINY_ML10 = (  # whole episodes of 30 steps (an n_steps that cut them would warn)
    'MAMLTRPO("MlpPolicy", __import__("gymnasium").make("ML10-train-v0", max_episode_steps=30), '
    "meta_batch_size=2, episodes_per_task=1, seed=0)"
)

DESIGN_CARD = f"""
from sb3_maml import MAMLTRPO

model = {TINY_ML10}
model.learn(model.steps_per_iteration)
print("trained", model.num_timesteps, type(model.sampler).__name__)
"""


def run_python(args: list[str], cwd: Path, stdin: str | None = None) -> subprocess.CompletedProcess:
    """Run Python in ``cwd`` as a new user would: with an empty home (``cwd/home``) and this checkout's packages."""
    env = new_user_environment(cwd / "home")
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, input=stdin, capture_output=True, text=True, timeout=300, env=env
    )


def expected_sampler() -> str:
    return "ProcessSampler" if usable_cores() > 1 else "LocalSampler"


def assert_trained_quietly(result: subprocess.CompletedProcess) -> None:
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr == "", result.stderr[-3000:]  # no traceback, no "Exception ignored", no warning
    assert f"trained 120 {expected_sampler()}" in result.stdout


@pytest.mark.parametrize("form", ["script without a guard", "python -c", "python - < file", "guarded script"])
def test_the_design_card_trains_in_every_launch_form(form: str, tmp_path: Path) -> None:
    script = tmp_path / "train.py"
    if form == "guarded script":
        script.write_text(
            "def main():\n" + textwrap.indent(DESIGN_CARD, "    ") + '\nif __name__ == "__main__":\n    main()\n'
        )
    else:
        script.write_text(DESIGN_CARD)
    if form == "python -c":
        result = run_python(["-c", DESIGN_CARD], tmp_path)
    elif form == "python - < file":
        result = run_python(["-"], tmp_path, stdin=DESIGN_CARD)
    else:
        result = run_python([str(script)], tmp_path)
    assert_trained_quietly(result)


def test_the_design_card_trains_with_default_workers_under_pytest() -> None:
    model = eval(TINY_ML10)  # the same construction, in this pytest process
    model.learn(model.steps_per_iteration)
    assert model.num_timesteps == 120 and type(model.sampler).__name__ == expected_sampler()
    model.sampler.close()


def test_the_design_card_trains_in_a_jupyter_kernel() -> None:
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_code_cell(DESIGN_CARD)]
    nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3").execute()
    outputs = notebook.cells[0].outputs
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream" and o.name == "stdout")
    errors = [o for o in outputs if o.output_type == "error" or (o.output_type == "stream" and o.name == "stderr")]
    assert errors == [] and f"trained 120 {expected_sampler()}" in text


EXITS = f"""
from stable_baselines3.common.callbacks import BaseCallback
from sb3_maml import MAMLTRPO

class Explodes(BaseCallback):
    def _on_step(self):
        raise ValueError("a callback failed")

model = {TINY_ML10}
model.learn(model.steps_per_iteration, progress_bar=True)
model.save("model.zip")
try:
    model.learn(model.steps_per_iteration, callback=Explodes(), reset_num_timesteps=False, progress_bar=True)
except ValueError as error:
    print("caught:", error)
print("trained", model.num_timesteps, type(model.sampler).__name__)
"""


def test_nothing_is_printed_at_exit_after_a_progress_bar_a_save_and_a_failing_callback(tmp_path: Path) -> None:
    result = run_python(["-c", EXITS], tmp_path)
    assert result.returncode == 0 and result.stderr == "", result.stderr[-3000:]
    assert "caught: a callback failed" in result.stdout
    assert f"trained 122 {expected_sampler()}" in result.stdout  # the failing callback stopped at its first step
    assert MAMLTRPO.load(tmp_path / "model.zip").num_timesteps == 120


INTERRUPTED = f"""
import os
from stable_baselines3.common.callbacks import BaseCallback
from sb3_maml import MAMLTRPO

class Announce(BaseCallback):
    def _on_rollout_start(self):
        print("collecting", flush=True)
    def _on_step(self):
        return True

model = {TINY_ML10.replace("max_episode_steps=30", "max_episode_steps=150")}
try:
    model.learn(100 * model.steps_per_iteration, callback=Announce(), progress_bar=True)
except KeyboardInterrupt:
    print("interrupted at", model.num_timesteps, "of", model.steps_per_iteration, flush=True)
print("workers", *[p for p in model.sampler.pids if p is not None], flush=True)
model.learn(model.steps_per_iteration, reset_num_timesteps=False)
print("workers", *[p for p in model.sampler.pids if p is not None], flush=True)
print("second learn", model.num_timesteps)
"""


def as_from_a_terminal() -> None:
    """Ctrl-C's default action, as a program started from a terminal has it, whatever the test process's own: a
    program inherits an ignored SIGINT, and Python then never raises KeyboardInterrupt (under pytest-xdist the
    program was seen to start with SIGINT ignored and to run on past the Ctrl-C)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_learn_in_the_iterations_it_interrupts_and_a_second_learn_works(tmp_path: Path) -> None:
    process = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED],
        cwd=tmp_path,
        env=new_user_environment(tmp_path / "home"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_from_a_terminal,
    )
    assert process.stdout is not None
    seen = [process.stdout.readline() for _ in range(2)]  # the first iteration is collecting its second phase
    assert seen == ["collecting\n", "collecting\n"], seen
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    line = process.stdout.readline()
    while line and not line.startswith("interrupted at"):  # the closed progress bar's last line comes first
        line = process.stdout.readline()
    assert line.startswith("interrupted at"), line
    # Counted in iterations, not seconds, so that a loaded machine cannot fail it: the Ctrl-C came 1 s into the
    # first iteration's second phase, and a learn that let it wait for the end would have run all 100 iterations.
    timesteps, steps_per_iteration = map(int, line.split()[2::2])
    assert timesteps < 10 * steps_per_iteration, line
    stdout, stderr = process.communicate(timeout=300)
    assert process.returncode == 0 and stderr == "", stderr[-3000:]
    lines = stdout.splitlines()
    assert lines[-1].startswith("second learn")
    all_workers = {int(pid) for line in lines if line.startswith("workers") for pid in line.split()[1:]}
    for pid in all_workers:  # none left behind, neither the stopped ones nor the second learn's
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
