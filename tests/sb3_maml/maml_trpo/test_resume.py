"""Exact resume through the Python API: an interrupted, saved and reloaded run ends where a straight one does."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.common.baselines import BASELINES
from tests.fresh_home import new_user_environment
from tests.helpers import POINT_NAV_RUN, TINY, point_nav


def tiny(**overrides: object) -> MAMLTRPO:
    return MAMLTRPO("MlpPolicy", point_nav(), seed=0, **{**TINY, **overrides})  # type: ignore[arg-type]


@pytest.mark.parametrize("baseline", BASELINES)
def test_two_plus_two_iterations_equal_four(tmp_path: Path, baseline: str) -> None:
    straight = tiny(baseline=baseline)
    straight.learn(4 * straight.steps_per_iteration)

    first = tiny(baseline=baseline)
    first.learn(2 * first.steps_per_iteration)
    first.save(tmp_path / "half.zip")
    th.manual_seed(12345)  # whatever happens in between must not matter
    resumed = MAMLTRPO.load(tmp_path / "half.zip", env=point_nav())
    resumed.learn(2 * resumed.steps_per_iteration, reset_num_timesteps=False)

    assert resumed.num_timesteps == straight.num_timesteps and resumed.iterations_done == 4
    for key, value in straight.policy.state_dict().items():
        assert th.equal(resumed.policy.state_dict()[key], value), key


RUN = [
    "--config",
    "smoke",
    "--iterations",
    "4",
    "--checkpoint-freq",
    "1",
    "--eval-freq",
    "2",
    "--no-progress-bar",
]


def iterations_logged(run: Path) -> list[int]:
    import csv

    with open(run / "progress.csv", newline="") as f:
        return [int(float(row["time/iterations"])) for row in csv.DictReader(f)]


@pytest.mark.subprocess
def test_kill_minus_nine_then_resume_ends_as_an_uninterrupted_run(tmp_path: Path) -> None:
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    from sb3_maml.app.cli import main

    straight, killed = tmp_path / "straight", tmp_path / "killed"
    assert main(["train", "--out", str(straight), *RUN]) == 0

    argv = [sys.executable, "-m", "sb3_maml.app.cli", "train", "--out", str(killed), *RUN]
    process = subprocess.Popen(argv, env=new_user_environment(tmp_path / "home"))
    deadline = time.time() + 300
    while not list((killed / "checkpoints").glob("maml_00002_*.zip")) and time.time() < deadline:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not (killed / "model.zip").exists(), "the run finished before it could be killed"

    assert main(["train", "--resume", str(killed)]) == 0
    a = MAMLTRPO.load(straight / "model.zip")
    b = MAMLTRPO.load(killed / "model.zip")
    for key, value in a.policy.state_dict().items():
        assert th.equal(b.policy.state_dict()[key], value), key
    assert iterations_logged(killed) == [1, 2, 3, 4] == iterations_logged(straight)
    history = [h["iteration"] for h in json.loads((killed / "eval_history.json").read_text())]
    assert history == [0, 2, 4]
    assert tensorboard_steps(killed) == tensorboard_steps(straight)  # the killed run's extra events are purged


def test_a_run_continued_to_more_iterations_ends_as_a_run_of_that_length_from_the_start(tmp_path: Path) -> None:
    import dataclasses
    import json

    from sb3_maml.app.cli import main
    from sb3_maml.app.config import Sampling
    from sb3_maml.app.experiment import train

    config = dataclasses.replace(POINT_NAV_RUN, iterations=3, learn_inner_lr=True)  # its step sizes continue too
    straight, short = tmp_path / "straight", tmp_path / "short"
    train(straight, config, progress_bar=False, sampling=Sampling(n_workers=1))
    train(short, dataclasses.replace(config, iterations=1), progress_bar=False, sampling=Sampling(n_workers=1))
    assert main(["train", "--resume", str(short), "--iterations", "3", "--n-workers", "1", "--no-progress-bar"]) == 0

    a, b = MAMLTRPO.load(straight / "model.zip"), MAMLTRPO.load(short / "model.zip")
    for key, value in a.policy.state_dict().items():
        assert th.equal(b.policy.state_dict()[key], value), key
    assert th.equal(a.log_inner_lr, b.log_inner_lr)
    assert iterations_logged(short) == [1, 2, 3] == iterations_logged(straight)
    history = [
        [h["iteration"] for h in json.loads((run / "eval_history.json").read_text())] for run in (short, straight)
    ]
    assert history[0] == history[1] == [0, 1, 2, 3]
    record = json.loads((short / "config.json").read_text())
    assert record["config"]["iterations"] == 3 and record["resumes"][-1]["iterations"] == [1, 3]


def tensorboard_steps(run: Path) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run))
    events.Reload()
    return [event.step for event in events.Scalars("meta/post_adapt_success")]


def test_resume_without_a_checkpoint_is_refused(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from sb3_maml.app.cli import main

    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "not a run directory" in caplog.text
    (tmp_path / "config.json").write_text('{"config": {}, "seed": 0}')
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "no checkpoint" in caplog.text
    assert main(["train", "--resume", str(tmp_path), "--iterations", "9", "--inner-lr", "0.2"]) == 2
    assert "(--iterations may change its length); drop --inner-lr" in caplog.text


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_a_damaged_checkpoint_names_the_file(tmp_path: Path, damage: str) -> None:
    model = tiny()
    path = tmp_path / "model.zip"
    model.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage == "truncate" else b"not a zip file at all")
    with pytest.raises(ValueError, match=r"model\.zip.*truncated or corrupted"):
        MAMLTRPO.load(path)


def test_checkpoints_are_written_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from sb3_maml.common.files import save_atomically

    model = tiny()
    path = tmp_path / "maml_00001_iterations.zip"
    save_atomically(model, path)
    good = path.read_bytes()
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # readable as any file saved normally

    def crash(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt  # a crash in the middle of a save

    monkeypatch.setattr(MAMLTRPO, "save", crash)
    with pytest.raises(KeyboardInterrupt):
        save_atomically(model, path)
    assert path.read_bytes() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary file left behind


def test_results_of_a_resumed_run_count_the_training_time_of_every_process(tmp_path: Path) -> None:
    import csv

    from sb3_maml.app.reporting.report import make_report

    # SB3's time/time_elapsed restarts with each process: 2 h before the resume (iterations 1-2), 1 h after.
    elapsed = {1: 3600, 2: 7200, 3: 1800, 4: 3600}
    with open(tmp_path / "progress.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, ["time/iterations", "time/time_elapsed", "meta/post_adapt_success"])
        writer.writeheader()
        writer.writerows(
            {"time/iterations": i, "time/time_elapsed": t, "meta/post_adapt_success": 0.1} for i, t in elapsed.items()
        )
    results = make_report(tmp_path)
    assert results["training_wall_clock_s"] == 3 * 3600
    assert "training wall-clock 3.0 h" in (tmp_path / "results.md").read_text()
