"""One integer check (sb3_maml.common.validation.check_int) behind the experiment's configuration, the evaluation and
the callback: bools, floats and too small counts are refused, naming the argument."""

from __future__ import annotations

import pytest

from ml10_gym import MAX_EPISODE_STEPS
from sb3_maml import MAMLTRPO
from sb3_maml.app.config import ExperimentConfig
from sb3_maml.evaluation import evaluate_adaptation
from sb3_maml.evaluation.callbacks import MetaEvalCallback
from tests.helpers import TINY, point_nav


@pytest.mark.parametrize(
    "field, value", [("iterations", True), ("meta_batch_size", 2.0), ("eval_tasks", 0), ("final_test_tasks", "3")]
)
def test_experiment_config_refuses_a_count_when_it_is_no_integer_of_at_least_one(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"{field} must be an integer >= 1, got {value!r}"):
        ExperimentConfig(**{field: value})  # type: ignore[arg-type]


def test_experiment_config_refuses_episodes_when_longer_than_metaworld_allows() -> None:
    assert ExperimentConfig(max_episode_steps=MAX_EPISODE_STEPS).max_episode_steps == MAX_EPISODE_STEPS
    with pytest.raises(ValueError, match=f"between 1 and {MAX_EPISODE_STEPS}.*got {MAX_EPISODE_STEPS + 1}"):
        ExperimentConfig(max_episode_steps=MAX_EPISODE_STEPS + 1)
    with pytest.raises(ValueError, match=f"between 1 and {MAX_EPISODE_STEPS}"):  # held out on ML10 alone
        ExperimentConfig(env="MAML-PointNav-v0", max_episode_steps=MAX_EPISODE_STEPS + 1)


def test_experiment_config_allows_a_meta_env_of_the_users_own_its_own_episode_length() -> None:
    own = {"env": "MAML-PointNav-v0", "eval_env": "MAML-PointNav-v0"}
    assert ExperimentConfig(**own, max_episode_steps=2_000).max_episode_steps == 2_000  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_episode_steps must be an integer >= 1, got 0"):
        ExperimentConfig(**own, max_episode_steps=0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"num_inner_steps": -1}, "num_inner_steps must be an integer >= 0, got -1"),
        ({"num_inner_steps": True}, "num_inner_steps must be an integer >= 0, got True"),
        ({"episodes_per_step": 0}, "episodes_per_step must be an integer >= 1, got 0"),
        ({"n_tasks": 1.5}, "n_tasks must be an integer >= 1, got 1.5"),
    ],
)
def test_evaluate_adaptation_refuses_counts_when_out_of_range_or_not_integers(kwargs: dict, message: str) -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), **TINY)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=message):
        evaluate_adaptation(model, point_nav(), **kwargs)


def test_evaluate_adaptation_accepts_zero_steps_when_only_the_initialisation_is_measured() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), **TINY)  # type: ignore[arg-type]
    result = evaluate_adaptation(model, point_nav(), num_inner_steps=0, episodes_per_step=1, n_tasks=2)
    assert result.returns.shape == (2, 1)


@pytest.mark.parametrize("name", ["eval_freq", "n_tasks", "num_inner_steps", "episodes_per_step"])
def test_meta_eval_callback_refuses_a_bool_count_when_given_one(name: str) -> None:
    with pytest.raises(ValueError, match=f"{name} must be an integer >= 1, got True"):
        MetaEvalCallback(point_nav(), **{name: True})


def test_experiment_config_video_families_are_checked_and_survive_config_json_when_given_as_a_list() -> None:
    import dataclasses
    import json

    config = ExperimentConfig(video_families=["door-close-v3", "reach"])  # type: ignore[arg-type]
    assert config.video_families == ("door-close", "reach")
    assert ExperimentConfig(**json.loads(json.dumps(dataclasses.asdict(config)))) == config
    with pytest.raises(ValueError, match="unknown ML10 family 'door'"):
        ExperimentConfig(video_families=("door",))
    with pytest.raises(TypeError, match="video_families must be a sequence of family names, got 'reach'"):
        ExperimentConfig(video_families="reach")  # type: ignore[arg-type]
