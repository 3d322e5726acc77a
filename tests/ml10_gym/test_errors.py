"""Bad input is refused with an error that says what was wrong and what is allowed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import ml10_gym
from ml10_gym import tasks


@pytest.mark.parametrize(
    "call",
    [
        lambda: tasks.check_family("door-closed"),
        lambda: ml10_gym.get_task("door-closed", 0),
        lambda: ml10_gym.goal_variations("door-closed"),
        lambda: ml10_gym.all_tasks(["reach", "door-closed"]),
        lambda: ml10_gym.ML10MetaEnv("door-closed"),
        lambda: gym.make("ML10-train-v0", families="door-closed"),
    ],
)
def test_unknown_family_lists_the_valid_names(call: object) -> None:
    with pytest.raises(ValueError, match="door-closed") as excinfo:
        call()  # type: ignore[operator]
    message = str(excinfo.value)
    assert all(family in message for family in ml10_gym.ALL_TASKS)


@pytest.mark.parametrize("steps", [0, -5, 501, 10_000, True])  # True is no length (it was 1)
def test_episode_limit_outside_1_to_500_is_refused_at_make(steps: int) -> None:
    with pytest.raises(ValueError, match="max_episode_steps"):
        gym.make("ML10-reach-v0", max_episode_steps=steps)


@pytest.mark.parametrize("steps", [1, 500])
def test_episode_limit_bounds_are_allowed(steps: int) -> None:
    env = gym.make("ML10-reach-v0", max_episode_steps=steps)
    env.reset(seed=0)
    for _ in range(steps - 1):
        assert not env.step(env.action_space.sample())[3]
    _, _, _, truncated, info = env.step(env.action_space.sample())
    assert truncated and "is_success" in info


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([0.0, np.nan, 0.0, 0.0]), "finite"),
        (np.array([0.0, 0.0, np.inf, 0.0]), "finite"),
        (np.zeros(3), "shape"),
        (np.zeros((1, 4)), "shape"),
    ],
)
def test_bad_actions_are_refused_before_mujoco(action: np.ndarray, match: str) -> None:
    env = gym.make("ML10-reach-v0")
    env.reset(seed=0)
    qpos = env.unwrapped._active.data.qpos.copy()
    with pytest.raises(ValueError, match=match):
        env.unwrapped.step(action)
    np.testing.assert_array_equal(env.unwrapped._active.data.qpos, qpos)  # the simulation did not move


def test_step_before_reset_is_a_clear_error() -> None:
    with pytest.raises(ResetNeeded):
        gym.make("ML10-reach-v0").step(np.zeros(4, dtype=np.float32))
    with pytest.raises(RuntimeError, match="before reset"):
        ml10_gym.ML10MetaEnv("reach").step(np.zeros(4, dtype=np.float32))


def test_a_reset_that_raises_leaves_no_episode_to_step_on() -> None:
    env = gym.make("ML10-door-close-v0", max_episode_steps=5)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with pytest.raises(ValueError, match=r"'reach'.*door-close"):
        env.reset(options={"task": ml10_gym.get_task("reach", 0)})
    with pytest.raises(RuntimeError, match="after a reset that raised"):
        env.unwrapped.step(np.zeros(4, dtype=np.float32))


@pytest.mark.parametrize("options", [{"tsk": 1}, {"task": None, "seed": 3}, [1, 2], "task"])
def test_reset_options_other_than_a_task_are_refused_not_ignored(options: object) -> None:
    with pytest.raises(ValueError, match=r"options may hold 'task' .* and nothing else"):
        gym.make("ML10-reach-v0").unwrapped.reset(seed=0, options=options)  # type: ignore[arg-type]


def test_a_goal_index_or_a_flag_of_the_wrong_type_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match=r"goal_index must be an integer in 0..49, got 2.7"):
        ml10_gym.get_task("reach", 2.7)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="terminate_on_success must be True or False, got 'no'"):
        gym.make("ML10-reach-v0", terminate_on_success="no")


def test_a_hand_made_task_whose_positions_do_not_fit_its_family_is_refused_at_set_task() -> None:
    env = gym.make("ML10-reach-v0").unwrapped
    task = ml10_gym.get_task("reach", 0)
    for rand_vec in (task.rand_vec[:2], (float("nan"),) * len(task.rand_vec)):
        with pytest.raises(ValueError, match=f"a reach task's rand_vec must be {len(task.rand_vec)} finite numbers"):
            env.set_task(ml10_gym.ML10Task("reach", -1, rand_vec))


def test_an_action_of_bools_or_complex_numbers_is_refused() -> None:
    env = gym.make("ML10-reach-v0")
    env.reset(seed=0)
    for action in (np.ones(4, dtype=bool), np.ones(4, dtype=complex)):
        with pytest.raises(ValueError, match=f"real numbers, got dtype {action.dtype}"):
            env.unwrapped.step(action)


def test_human_rendering_without_a_display_is_refused_at_make_not_aborted(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match=r"no display .*render_mode='rgb_array'"):
        gym.make("ML10-reach-v0", render_mode="human")


def test_task_of_another_family_names_both() -> None:
    env = gym.make("ML10-door-close-v0")
    with pytest.raises(ValueError, match=r"'reach'.*door-close"):
        env.unwrapped.set_task(ml10_gym.get_task("reach", 0))
    with pytest.raises(ValueError, match=r"'reach'.*door-close"):
        env.unwrapped.set_task(ml10_gym.get_task("reach", 0).to_metaworld())


def test_set_task_refuses_non_tasks_and_goal_visible_tasks() -> None:
    import pickle

    env = gym.make("ML10-reach-v0")
    with pytest.raises(TypeError, match="ML10Task"):
        env.unwrapped.set_task("reach")
    visible = ml10_gym.get_task("reach", 0).to_metaworld()
    data = pickle.loads(visible.data)
    data["partially_observable"] = False
    with pytest.raises(ValueError, match="partially_observable"):
        env.unwrapped.set_task(visible._replace(data=pickle.dumps(data)))


def test_get_task_before_any_task_is_a_clear_error() -> None:
    with pytest.raises(RuntimeError, match="set_task"):
        ml10_gym.ML10MetaEnv("reach").get_task()


@pytest.mark.parametrize("n", [0, -1, 2.5, True])
def test_sample_tasks_needs_a_positive_count(n: object) -> None:
    with pytest.raises(ValueError, match="n_tasks"):
        ml10_gym.ML10MetaEnv("reach").sample_tasks(n)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"benchmark_seed": -1}, "benchmark_seed"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"families": []}, "at least one"),
        ({"families": ["reach", "reach"]}, "twice"),
    ],
)
def test_bad_constructor_arguments(kwargs: dict, match: str) -> None:
    kwargs = {"families": "reach", **kwargs}
    with pytest.raises(ValueError, match=match):
        ml10_gym.ML10MetaEnv(**kwargs)


def test_goal_index_out_of_range() -> None:
    with pytest.raises(ValueError, match=r"0\.\.49"):
        ml10_gym.get_task("reach", 50)


def test_protocol_check_names_the_missing_methods() -> None:
    assert ml10_gym.missing_meta_env_methods(gym.make("ML10-reach-v0")) == []
    assert isinstance(gym.make("ML10-reach-v0").unwrapped, ml10_gym.MetaEnv)
    with pytest.raises(TypeError, match="sample_tasks, set_task, get_task"):
        ml10_gym.check_meta_env(gym.make("CartPole-v1"))
