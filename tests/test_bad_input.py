"""One case per row of docs/errors.md: each bad input gets the documented error, naming what was wrong."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import ml10_gym
from sb3_maml import MAMLTRPO
from sb3_maml.app import hub
from sb3_maml.app.cli import main
from sb3_maml.app.config import ExperimentConfig
from sb3_maml.evaluation import evaluate_adaptation
from sb3_maml.evaluation.callbacks import MetaEvalCallback
from tests.helpers import TINY, point_nav

TABLE = Path(__file__).parents[1] / "docs" / "errors.md"


def tiny(**kwargs: object) -> MAMLTRPO:
    return MAMLTRPO("MlpPolicy", point_nav(), **{**TINY, **kwargs})  # type: ignore[arg-type]


def stepped_without_reset() -> None:
    gym.make("ML10-reach-v0").step(np.zeros(4, dtype=np.float32))


def saved_point_nav_model(tmp: Path) -> Path:
    path = tmp / "model.zip"
    tiny().save(path)
    return path


def saved_learned_sizes_model(tmp: Path) -> Path:
    path = tmp / "learned.zip"
    tiny(learn_inner_lr=True).save(path)
    return path


def saved_model_of_a_run_with_a_split(tmp: Path) -> Path:
    """A saved model beside the config.json of a run that trained on one meta-env and held out another."""
    path = saved_point_nav_model(tmp)
    config = {"env": "MAML-PointNav-v0", "eval_env": "ML10-test-v0"}
    (tmp / "config.json").write_text(json.dumps({"config": config, "seed": 0}))
    return path


def corrupted(tmp: Path) -> Path:
    path = saved_point_nav_model(tmp)
    path.write_bytes(path.read_bytes()[:100])
    return path


CASES: dict[str, tuple[Callable[[Path], object], type[BaseException] | int, str]] = {
    "unknown-family": (lambda tmp: gym.make("ML10-train-v0", families="door-closed"), ValueError, "lever-pull"),
    "episode-limit": (lambda tmp: gym.make("ML10-reach-v0", max_episode_steps=501), ValueError, "between 1 and 500"),
    "bad-action": (
        lambda tmp: (env := gym.make("ML10-reach-v0"), env.reset(seed=0), env.step(np.full(4, np.nan))),
        ValueError,
        "finite",
    ),
    "reset-options": (
        lambda tmp: gym.make("ML10-reach-v0").reset(seed=0, options={"tsk": ml10_gym.get_task("reach", 0)}),
        ValueError,
        r"options may hold 'task' \(an ML10Task to set first\) and nothing else, got \{'tsk'",
    ),
    "shadow-size": (
        lambda tmp: gym.make("ML10-door-close-v0", shadow_size=0),
        ValueError,
        r"shadow_size must be None \(the model's shadow map\) or an integer >= 1, got 0",
    ),
    "step-before-reset": (lambda tmp: stepped_without_reset(), ResetNeeded, "reset"),
    "reward-function-version": (
        lambda tmp: gym.make("ML10-reach-v0", reward_function_version="v3"),
        ValueError,
        r"reward_function_version must be one of \['v2', 'v1'\].*got 'v3'",
    ),
    "foreign-task": (
        lambda tmp: gym.make("ML10-reach-v0").unwrapped.set_task(ml10_gym.get_task("push", 0)),
        ValueError,
        "'push'.*reach",
    ),
    "not-a-meta-env": (lambda tmp: evaluate_adaptation(tiny(), "Pendulum-v1"), TypeError, "sample_tasks"),
    "hyperparameter": (lambda tmp: tiny(inner_lr=-1.0), ValueError, "inner_lr must be a finite number > 0"),
    "no-env": (
        lambda tmp: MAMLTRPO.load(saved_point_nav_model(tmp)).learn(1),
        ValueError,
        r"the model has no env .*load\(path, env=...\) or to set_env\(\)",
    ),
    "waves": (
        lambda tmp: MAMLTRPO("MlpPolicy", _vec_env(3), meta_batch_size=4, episodes_per_task=1),
        ValueError,
        "meta_batch_size=4 must be a multiple of the VecEnv's num_envs=3",
    ),
    "no-episode-limit": (lambda tmp: MAMLTRPO("MlpPolicy", _bare_point_nav()), ValueError, "n_steps"),
    "no-episode-limit-evaluation": (
        lambda tmp: evaluate_adaptation(tiny(), _bare_point_nav()),
        ValueError,
        r"no TimeLimit .*gymnasium.wrappers.TimeLimit\(env, max_episode_steps=N\)",
    ),
    "space-kind": (
        lambda tmp: MAMLTRPO("MlpPolicy", _point_nav_with_dict_observations()),
        ValueError,
        r"observation space Dict\(.*is not supported: .*Box or Discrete .*FlattenObservation",
    ),
    "task-count": (
        lambda tmp: MAMLTRPO("MlpPolicy", _point_nav_one_task_short(), **{**TINY, "meta_batch_size": 2}).learn(1),
        ValueError,
        r"sample_tasks\(2\) returned 1 task\(s\): .*must return a list of n tasks",
    ),
    "eval-env-of-other-spaces": (
        lambda tmp: tiny().learn(1, callback=MetaEvalCallback(eval_freq=1, n_tasks=1, episodes_per_step=1)),
        ValueError,
        r"(?s)MetaEvalCallback's eval_env 'ML10-test-v0' does not fit the model .*Observation spaces.*Pass eval_env=",
    ),
    "policy-space": (
        lambda tmp: MAMLTRPO.load(saved_point_nav_model(tmp), env=gym.make("ML10-reach-v0")),
        ValueError,
        "spaces do not match",
    ),
    "corrupted-model": (lambda tmp: MAMLTRPO.load(corrupted(tmp)), ValueError, "model.zip.*truncated or corrupted"),
    "cli-flag": (lambda tmp: _parse(["train", "--out", str(tmp), "--inner-lr", "-1"]), 2, "must be > 0.0"),
    "out-holds-a-run": (
        lambda tmp: main(["train", "--out", str(_checkpointed_run(tmp, done=30)), "--config", "smoke"]),
        2,
        r"holds a run already \(config.json, checkpoints\): continue it with --resume .*or give another --out",
    ),
    "out-is-a-file": (
        lambda tmp: _parse(["evaluate", "m.zip", "--out", str(_a_file(tmp) / "sub")]),
        2,
        r"is a file, not a directory",
    ),
    "resume-without-checkpoint": (lambda tmp: main(["train", "--resume", str(tmp)]), 2, "not a run directory"),
    "resume-other-length": (
        lambda tmp: main(["train", "--resume", str(_checkpointed_run(tmp, done=30)), "--iterations", "20"]),
        2,
        "has done 30 iterations: --iterations 20 must be at least 30",
    ),
    "sampler-option": (
        lambda tmp: main(["train", "--out", str(tmp), "--ray-address", "auto"]),
        2,
        "a Ray address is for the ray sampler",
    ),
    "evaluate-other-space": (
        lambda tmp: main(["evaluate", str(saved_point_nav_model(tmp)), "--out", str(tmp / "e"), "--tasks", "1"]),
        2,
        "spaces do not match|Observation spaces",
    ),
    "evaluate-unknown-env": (
        lambda tmp: main(
            [
                *("evaluate", str(saved_point_nav_model(tmp)), "--out", str(tmp / "e")),
                *("--env", "MAML-PointNav-v0", "--train-env", "ML10-trian-v0"),
            ]
        ),
        2,
        "--train-env ML10-trian-v0: .* doesn't exist. Did you mean: `ML10-train`",
    ),
    "evaluate-training-env-as-held-out": (
        lambda tmp: main(
            [
                "evaluate",
                str(saved_model_of_a_run_with_a_split(tmp)),
                "--out",
                str(tmp / "e"),
                "--env",
                "MAML-PointNav-v0",
            ]
        ),
        2,
        "--env MAML-PointNav-v0 is the meta-env this model was trained on .* --train-env MAML-PointNav-v0",
    ),
    "evaluate-train-tasks-alone": (
        lambda tmp: main(["evaluate", str(tmp / "m.zip"), "--out", str(tmp / "e"), "--train-tasks", "5"]),
        2,
        "--train-tasks goes with --train-env",
    ),
    "evaluate-inner-lr-learned": (
        lambda tmp: main(
            ["evaluate", str(saved_learned_sizes_model(tmp)), "--out", str(tmp / "e"), "--inner-lr", "0.01"]
        ),
        2,
        "learned its inner step sizes",
    ),
    "study-other-configuration": (
        lambda tmp: _study_config(tmp) and main(["study", "--smoke", "--out", str(tmp), "--iterations", "1"]),
        2,
        "iterations: 2 there, 1 asked",
    ),
    "study-mixed-runs": (lambda tmp: main(["study", "--aggregate", *_two_runs(tmp)]), 2, "differ in iterations"),
    "study-nothing-finished": (lambda tmp: main(["study", "--aggregate", str(tmp)]), 2, "neither a run directory"),
    "compare-input": (
        lambda tmp: main(["compare", str(tmp), str(tmp), "--out", str(tmp / "c")]),
        2,
        "no study.json in",
    ),
    "recorded-config-field": (
        lambda tmp: ExperimentConfig.from_record({"iterations": 2, "warp_speed": 9}),
        ValueError,
        "field.*'warp_speed' that this version of sb3_maml does not know",
    ),
    "study-seeds": (lambda tmp: main(["study", "--out", str(tmp), "--seeds", "1", "1"]), 2, r"repeats \[1\]"),
    "hub-untrusted": (lambda tmp: hub.load_from_hub("someone/model"), PermissionError, "trust_remote_code=True"),
    "video-task": (
        lambda tmp: _parse(["video", "m.zip", "--family", "door-close", "--task", "50", "--out", str(tmp)]),
        2,
        "--task.*must be >= 0 and <= 49",
    ),
    "ray-sampler-argument": (
        lambda tmp: _ray_sampler(max_restarts=-1),
        ValueError,
        "max_restarts must be an integer >= 0, got -1",
    ),
    "ray-not-installed": (lambda tmp: _ray_sampler(without_ray=True), ImportError, r'pip install "ml10-maml\[ray\]"'),
    "count": (
        lambda tmp: ExperimentConfig(iterations=True),
        ValueError,
        "iterations must be an integer >= 1, got True",
    ),
    "unknown-protocol": (
        lambda tmp: evaluate_adaptation(tiny(), point_nav(), n_tasks=1, protocol="metaworld"),
        ValueError,
        "protocol must be one of 'ours', 'metaworld_plus', got 'metaworld'",
    ),
    "unknown-preset": (
        lambda tmp: _preset("fast"),
        ValueError,
        "preset must be one of 'paper', 'tuned', 'multitask', 'metaworld_plus', got 'fast'",
    ),
    "campaign-plan": (
        lambda tmp: main(["campaign", str(_plan(tmp, "options = { inner_lrr = 0.1 }")), "--out", str(tmp / "c")]),
        2,
        r"arm 'a': unknown key 'inner_lrr' in options; allowed: env, eval_env",
    ),
    "campaign-changed": (
        lambda tmp: main(["campaign", str(_plan(tmp, "options = { inner_lr = 0.05 }")), "--out", str(_campaign(tmp))]),
        2,
        r"would change the run a/seed-0 started in .*inner_lr: 0.1 there, 0.05 asked",
    ),
    "metaworld-evaluator-env": (
        lambda tmp: ExperimentConfig(eval_env="MAML-PointNav-v0", metaworld_evaluator=True),
        ValueError,
        "metaworld_evaluator .* needs an ML10 eval_env .*ML10-test-v0.*got 'MAML-PointNav-v0'",
    ),
}


def _plan(tmp: Path, options: str) -> Path:
    """A one-arm campaign plan over the smoke configuration, with ``options``."""
    path = tmp / "plan.toml"
    path.write_text(f'base = "smoke"\n[[arm]]\nname = "a"\nseeds = [0]\n{options}\n')
    return path


def _campaign(tmp: Path) -> Path:
    """A campaign directory whose run a/seed-0 was started with the smoke configuration (inner_lr 0.1)."""
    _checkpointed_run(tmp / "c" / "a" / "seed-0", done=1)
    return tmp / "c"


def _preset(name: str) -> object:
    from sb3_maml.app.config import CONFIGS, with_preset

    return with_preset(CONFIGS["paper"], name)


def _study_config(tmp: Path) -> bool:
    """A study directory started with the smoke configuration."""
    import dataclasses
    import json

    from sb3_maml.app.config import CONFIGS

    (tmp / "study_config.json").write_text(json.dumps({"config": dataclasses.asdict(CONFIGS["smoke"]), "seeds": [0]}))
    return True


def _checkpointed_run(tmp: Path, done: int) -> Path:
    """A run directory of the smoke configuration, as far as a resume's checks read it: its config.json and a
    checkpoint's name saying ``done`` iterations."""
    import dataclasses
    import json

    from sb3_maml.app.config import CONFIGS

    (tmp / "checkpoints").mkdir(parents=True)
    (tmp / "checkpoints" / f"maml_{done:05d}_iterations.zip").write_bytes(b"")
    (tmp / "config.json").write_text(json.dumps({"config": dataclasses.asdict(CONFIGS["smoke"]), "seed": 0}))
    return tmp


def _two_runs(tmp: Path) -> list[str]:
    """Two finished run directories whose configurations differ in the number of iterations."""
    import json

    for name, iterations in (("a", 2), ("b", 3)):
        (tmp / name).mkdir()
        (tmp / name / "config.json").write_text(json.dumps({"config": {"iterations": iterations}, "seed": 0}))
        (tmp / name / "final_evaluation.json").write_text(json.dumps({"seed": 0, "test": {}}))
    return [str(tmp / "a"), str(tmp / "b")]


def _ray_sampler(without_ray: bool = False, **kwargs: object) -> object:
    """A RaySampler refused before Ray starts: by its argument check, or (without_ray) as if Ray were missing."""
    import sys
    from unittest import mock

    from sb3_maml.sampling import RaySampler

    with mock.patch.dict(sys.modules, {"ray": None} if without_ray else {}):
        return RaySampler(point_nav, tiny().policy, 1, **kwargs)  # type: ignore[arg-type]


def _vec_env(n: int) -> object:
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: Monitor(point_nav())] * n)


def _bare_point_nav() -> gym.Env:
    from sb3_maml.envs import PointNavEnv

    return PointNavEnv()


def _point_nav_one_task_short() -> gym.Env:
    from sb3_maml.envs import PointNavEnv

    class OneTaskShort(PointNavEnv):  # a broken meta-env: sample_tasks(n) returns n - 1 tasks
        def sample_tasks(self, n_tasks: int) -> list[tuple[float, float]]:
            return super().sample_tasks(n_tasks)[:-1]

    return gym.wrappers.TimeLimit(OneTaskShort(), max_episode_steps=10)


def _point_nav_with_dict_observations() -> gym.Env:
    from gymnasium.wrappers import TransformObservation

    env = point_nav()
    space = gym.spaces.Dict({"position": env.observation_space})
    return TransformObservation(env, lambda obs: {"position": obs}, space)


def _a_file(tmp: Path) -> Path:
    (tmp / "notes.txt").write_text("not a directory")
    return tmp / "notes.txt"


def _parse(argv: list[str]) -> int:
    from sb3_maml.app.cli import build_parser

    try:
        build_parser().parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0


def test_the_table_and_the_cases_agree() -> None:
    rows = re.findall(r"^\| ([a-z-]+) \|", TABLE.read_text(), flags=re.MULTILINE)
    assert [row for row in rows if row not in ("id", "---")] == list(CASES)


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_refused_with_the_documented_error(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture, caplog: pytest.LogCaptureFixture
) -> None:
    call, expected, message = CASES[case]
    if isinstance(expected, int):
        assert call(tmp_path) == expected
        output = capsys.readouterr().err + caplog.text
        assert re.search(message, output), output
    else:
        with pytest.raises(expected, match=message):
            call(tmp_path)
