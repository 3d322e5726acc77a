"""RaySampler on a real Ray: results bitwise those of the other samplers, and the faults it survives.

One local Ray (2 CPUs and 2 "slots", no dashboard) serves the module; its samplers with the same actor options
share one set of actors, as a training and an evaluation sampler do. It runs with token authentication, as users'
do, but with a throwaway token in ``RAY_AUTH_TOKEN`` and ``RAY_TMPDIR`` under pytest's temporary
directory, so nothing is written to ``~/.ray`` or ``/tmp/ray``.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import ray
import torch as th
from ray.cluster_utils import Cluster
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation
from sb3_maml.envs import PointNavEnv
from sb3_maml.sampling import LocalSampler, ProcessSampler, RaySampler, Rollouts, StopCollection, VecEnvSampler
from tests.helpers import HANG_SECONDS, TASKS, TINY, StepLog, hang, is_gone, point_nav

pytestmark = pytest.mark.ray

# The module's Ray has 2 CPUs and its two-actor sampler lives through the module: a quarter CPU per actor
# leaves room for the samplers the tests start beside it.
QUARTER = {"actor_options": {"num_cpus": 0.25}}
ROLLOUT_FIELDS = ("observations", "actions", "rewards", "episode_starts", "log_probs")
RAY_VARIABLES = ("RAY_AUTH_TOKEN", "RAY_AUTH_MODE", "RAY_TMPDIR")


@pytest.fixture(scope="module")
def ray_environment() -> Iterator[None]:
    """A throwaway auth token, and Ray's files in a temporary directory of a short path: Ray's Unix sockets there
    are limited to 107 characters, which pytest's own temporary directories exceed under pytest-xdist."""
    saved = {name: os.environ.get(name) for name in RAY_VARIABLES}
    os.environ["RAY_AUTH_TOKEN"] = secrets.token_hex(32)
    os.environ["RAY_TMPDIR"] = temporary = tempfile.mkdtemp(prefix="ray-")
    os.environ.pop("RAY_AUTH_MODE", None)
    yield
    shutil.rmtree(temporary, ignore_errors=True)
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


def start_local_ray() -> None:
    ray.init(address="local", num_cpus=2, resources={"slot": 2}, include_dashboard=False)


SLOT = {"actor_options": {"num_cpus": 0, "resources": {"slot": 1}}}
"""Actors of one of the module Ray's two slots: for the tests of what happens when actors cannot all start (the
CPUs' use depends on the other tests' samplers and on when Ray has released their actors; the slots' does not).
Samplers that must start keep the default ``startup_timeout`` (300 s): on a 2-core machine running the suite in
3 processes, two actors once took more than 60 s to start."""
BOTH_SLOTS = {"actor_options": {"num_cpus": 0, "resources": {"slot": 2}}}
"""Actors that each take both slots: one of them fills the module's Ray (an actor start costs seconds of CPU)."""


@pytest.fixture(scope="module")
def local_ray(ray_environment: None) -> Iterator[None]:
    start_local_ray()
    yield
    ray.shutdown()


@pytest.fixture
def with_ray(local_ray: None) -> None:
    """The module's Ray, started again if a test that needed a cluster of its own shut it down."""
    if not ray.is_initialized():
        start_local_ray()


def tiny_policy_and_params(n_tasks: int = len(TASKS)) -> tuple[Any, adaptation.Params]:
    policy = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY).policy
    names = adaptation.actor_parameter_names(policy)
    params = adaptation.batch_parameters(adaptation.actor_parameters(policy, names), n_tasks)
    # Other parameters for each task, so that a block collected with another block's rows would show.
    shift = 0.01 * th.arange(n_tasks, dtype=th.float32)
    return policy, {k: v + shift.reshape(-1, *[1] * (v.dim() - 1)) for k, v in params.items()}


POLICY, PARAMS = tiny_policy_and_params()


def factory() -> gym.Env:
    return gym.make("MAML-PointNav-v0", max_episode_steps=10)


@pytest.fixture(scope="module")
def two_actors(local_ray: None) -> Iterator[RaySampler]:
    sampler = RaySampler(factory, POLICY, 2, **QUARTER)
    yield sampler
    sampler.close()


class StepRecorder:
    def __init__(self) -> None:
        self.calls: list[tuple[int, list[bool]]] = []
        self.episodes: list[tuple[int, float, int]] = []  # (call, return, length)
        self.infos: list[list[dict[str, Any]]] = []
        self.rewards: list[list[float]] = []

    def __call__(
        self, n_envs: int, infos: list[dict[str, Any]], dones: np.ndarray, rewards: np.ndarray, actions: np.ndarray
    ) -> bool:
        self.calls.append((n_envs, dones.tolist()))
        self.infos.append(infos)
        self.rewards.append(rewards.tolist())
        for info in infos:
            if "episode" in info:
                self.episodes.append((len(self.calls), info["episode"]["r"], info["episode"]["l"]))
        return True


def in_process(n_steps: int, seed: int = 7) -> tuple[Rollouts, StepRecorder]:
    """The reference: the in-process sampler, one column per task."""
    sampler = VecEnvSampler(DummyVecEnv([lambda: Monitor(factory()) for _ in TASKS]), POLICY)
    steps = StepRecorder()
    rollouts = sampler.collect(TASKS, PARAMS, n_steps, steps, seed)
    sampler.close()
    return rollouts, steps


def collect(sampler: Any, n_steps: int = 25, seed: int = 7) -> tuple[Rollouts, StepRecorder]:
    steps = StepRecorder()
    return sampler.collect(TASKS, PARAMS, n_steps, steps, seed), steps


def assert_same_rollouts(actual: Rollouts, expected: Rollouts) -> None:
    for name in ROLLOUT_FIELDS:
        np.testing.assert_array_equal(getattr(actual, name), getattr(expected, name), err_msg=name)
    assert actual.episode_returns == expected.episode_returns
    assert actual.episode_successes == expected.episode_successes


def test_rollouts_and_callback_steps_are_bitwise_those_of_the_other_samplers_for_any_number_of_actors(
    two_actors: RaySampler,
) -> None:
    reference, reference_steps = in_process(25)
    assert reference_steps.episodes  # episodes end within the budget: their infos are replayed too
    process_sampler = ProcessSampler(factory, POLICY, 2)
    processes, _ = collect(process_sampler)
    process_sampler.close()
    assert_same_rollouts(processes, reference)
    one, three = RaySampler(factory, POLICY, 1, **QUARTER), RaySampler(factory, POLICY, 3, **QUARTER)
    for sampler in (one, two_actors, three):  # 3 actors: blocks of unequal size
        rollouts, steps = collect(sampler)
        assert_same_rollouts(rollouts, reference)
        assert steps.calls == reference_steps.calls and steps.episodes == reference_steps.episodes
        assert steps.rewards == reference_steps.rewards  # replayed from the rollouts as the local sampler gives them
    one.close()
    three.close()


def test_actors_keep_their_processes_and_envs_across_calls_without_changing_results(two_actors: RaySampler) -> None:
    pids = ray.get([actor.ready.remote() for actor in two_actors._actors])
    first, _ = collect(two_actors, seed=3)
    collect(two_actors, n_steps=15, seed=4)
    again, _ = collect(two_actors, seed=3)
    assert ray.get([actor.ready.remote() for actor in two_actors._actors]) == pids and two_actors.restarts == 0
    assert_same_rollouts(again, first)


def test_a_callback_returning_false_stops_the_collection(two_actors: RaySampler) -> None:
    with pytest.raises(StopCollection):
        two_actors.collect(TASKS, PARAMS, 25, lambda *_: False, 0)


def test_two_maml_trpo_iterations_on_ray_give_the_process_samplers_parameters_bitwise(with_ray: None) -> None:
    def train(**sampler: Any) -> tuple[MAMLTRPO, StepLog]:
        model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **{**TINY, "n_workers": 2}, **sampler)
        log = StepLog()
        model.learn(2 * model.steps_per_iteration, callback=log)
        model.sampler.close()
        return model, log

    reference, reference_log = train()  # n_workers=2: the process sampler
    model, log = train(sampler_class=RaySampler, sampler_kwargs=QUARTER)
    assert isinstance(model.sampler, RaySampler) and isinstance(reference.sampler, ProcessSampler)
    for key, value in reference.policy.state_dict().items():
        assert th.equal(model.policy.state_dict()[key], value), key
    assert log.timesteps == reference_log.timesteps and log.episode_ends == reference_log.episode_ends


class Broken(PointNavEnv):
    def step(self, action: Any) -> Any:
        raise RuntimeError("the simulator exploded")


def broken_factory() -> gym.Env:
    return gym.wrappers.TimeLimit(Broken(), 5)


def test_an_env_error_in_an_actor_is_reported_and_not_retried(with_ray: None) -> None:
    sampler = RaySampler(broken_factory, POLICY, 1, **QUARTER)
    with pytest.raises(RuntimeError, match="the simulator exploded"):
        collect(sampler)
    assert sampler.restarts == 0
    sampler.close()


def claim(flag: str) -> bool:
    """True for the one caller that removes the flag file (actors race for it)."""
    try:
        os.remove(flag)
    except (FileNotFoundError, ValueError):
        return False
    return True


class FailsOnce(PointNavEnv):
    """On the first step of any env of the run (the one that claims the flag file): dies or hangs."""

    flag, fault = "", "die"

    def step(self, action: Any) -> Any:
        if self.flag and claim(self.flag):
            if self.fault == "die":  # as the OOM killer would
                os.kill(os.getpid(), signal.SIGKILL)
            hang(self.flag + ".pid")
        return super().step(action)


def fails_once_factory(flag: str, fault: str) -> Any:
    def make() -> gym.Env:
        env = FailsOnce()
        env.flag, env.fault = flag, fault
        return gym.wrappers.TimeLimit(env, 10)

    return make


def test_a_killed_actor_is_restarted_and_its_block_collected_again(with_ray: None, tmp_path: Path) -> None:
    reference, _ = in_process(25)
    flag = tmp_path / "die"
    flag.write_text("")  # the first env to step removes it and kills its actor, mid-collection
    sampler = RaySampler(fails_once_factory(str(flag), "die"), POLICY, 2, **QUARTER)
    pids = ray.get([actor.ready.remote() for actor in sampler._actors])
    rollouts, _ = collect(sampler)
    assert sampler.restarts == 1 and len(set(pids) & set(ray.get([a.ready.remote() for a in sampler._actors]))) == 1
    assert_same_rollouts(rollouts, reference)
    sampler.close()


def test_a_hung_actor_is_killed_after_the_timeout_and_its_block_collected_again(with_ray: None, tmp_path: Path) -> None:
    reference, _ = in_process(25)
    flag = tmp_path / "hang"
    flag.write_text("")  # the first env to step removes it and hangs (HANG_SECONDS)
    sampler = RaySampler(fails_once_factory(str(flag), "hang"), POLICY, 2, timeout=3.0, **QUARTER)
    start = time.monotonic()
    rollouts, _ = collect(sampler)
    assert time.monotonic() - start < HANG_SECONDS and sampler.restarts == 1  # replaced, not waited for
    assert is_gone(f"{flag}.pid")  # the hung actor's process was killed, not left sleeping
    assert_same_rollouts(rollouts, reference)
    sampler.close()


class AlwaysHangs(PointNavEnv):
    def step(self, action: Any) -> Any:
        time.sleep(60)
        return super().step(action)


def always_hangs_factory() -> gym.Env:
    return gym.wrappers.TimeLimit(AlwaysHangs(), 10)


def test_a_block_that_keeps_failing_gives_a_clear_error_after_max_restarts(with_ray: None) -> None:
    sampler = RaySampler(always_hangs_factory, POLICY, 1, timeout=1.0, max_restarts=1, **QUARTER)
    with pytest.raises(RuntimeError, match=r"failed 2 times collecting tasks 0-3 .*max_restarts=1"):
        collect(sampler, n_steps=5)
    assert sampler.restarts == 1
    sampler.close()


class Slow(PointNavEnv):
    """Takes 5 ms a step, so that a collection lasts long enough to lose a node during it."""

    def step(self, action: Any) -> Any:
        time.sleep(0.005)
        return super().step(action)


def slow_factory() -> gym.Env:
    return gym.wrappers.TimeLimit(Slow(), 10)


def test_a_node_lost_mid_collection_leaves_the_run_going_on_the_remaining_node(ray_environment: None) -> None:
    ray.shutdown()  # this test needs a cluster of its own; the module's Ray restarts for later tests
    reference, _ = in_process(200)
    health = {"health_check_period_ms": 500, "health_check_failure_threshold": 2, "health_check_timeout_ms": 500}
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 2, "include_dashboard": False, "_system_config": health},
    )
    try:
        worker = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address)
        sampler = RaySampler(slow_factory, POLICY, 2, **QUARTER)
        nodes = ray.get([actor.node_id.remote() for actor in sampler._actors])
        assert sorted(nodes) == sorted([cluster.head_node.node_id, worker.node_id])  # spread over both
        threading.Timer(0.5, cluster.remove_node, (worker,)).start()  # each block takes 2 s
        rollouts, _ = collect(sampler, n_steps=200)
        assert sampler.restarts == 1
        assert ray.get([actor.node_id.remote() for actor in sampler._actors]) == [cluster.head_node.node_id] * 2
        assert_same_rollouts(rollouts, reference)
        sampler.close()
    finally:
        ray.shutdown()
        cluster.shutdown()


def comparable(infos: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The infos with arrays as lists and without Monitor's wall-clock ``episode["t"]`` (where the env ran)."""
    out = []
    for info in infos:
        plain = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in info.items()}
        if "episode" in plain:
            plain["episode"] = {k: v for k, v in plain["episode"].items() if k != "t"}
        out.append(plain)
    return out


def test_the_in_process_process_and_ray_backends_give_equal_returns_and_infos(with_ray: None) -> None:
    backends = {
        "in-process": LocalSampler(factory, POLICY),
        "process": ProcessSampler(factory, POLICY, 2),
        "ray": RaySampler(factory, POLICY, 2, **QUARTER),
    }
    results = {}
    for name, sampler in backends.items():
        results[name] = collect(sampler)
        sampler.close()
    reference, reference_steps = results["in-process"]
    keys = {key for infos in reference_steps.infos for info in infos for key in info}
    assert {"success", "task_name", "distance", "terminal_observation", "episode"} <= keys  # the env's own too
    for task, returns in enumerate(reference.episode_returns):  # the returns are those Monitor reports
        reported = [infos[task]["episode"]["r"] for infos in reference_steps.infos if "episode" in infos[task]]
        assert [round(r, 6) for r in returns] == reported and returns
    for name in ("process", "ray"):
        rollouts, steps = results[name]
        assert rollouts.episode_returns == reference.episode_returns, name
        assert rollouts.episode_successes == reference.episode_successes, name
        assert steps.calls == reference_steps.calls, name
        assert [comparable(i) for i in steps.infos] == [comparable(i) for i in reference_steps.infos], name


def test_a_collect_after_close_starts_the_actors_again(with_ray: None) -> None:
    reference, _ = in_process(25)
    sampler = RaySampler(factory, POLICY, 1, **QUARTER)
    collect(sampler)
    sampler.close()
    rollouts, _ = collect(sampler)
    assert_same_rollouts(rollouts, reference)
    assert sampler.restarts == 0
    sampler.close()


def test_a_sampler_that_cannot_start_releases_the_actors_it_started(with_ray: None) -> None:
    with pytest.raises(RuntimeError, match="did not start within startup_timeout=10 s") as failure:
        RaySampler(factory, POLICY, 2, startup_timeout=10.0, **BOTH_SLOTS)  # one actor starts, the other finds none
    # The error is kept (as a notebook or a log handler keeps it), and with it the failed sampler.
    sampler = RaySampler(factory, POLICY, 1, **BOTH_SLOTS)  # the slots are free again
    sampler.close()
    assert failure.value


def test_a_sampler_dropped_without_close_releases_its_actors(with_ray: None) -> None:
    import gc

    collect(RaySampler(factory, POLICY, 1, **BOTH_SLOTS))
    gc.collect()
    sampler = RaySampler(factory, POLICY, 1, **BOTH_SLOTS)  # starts only if the dropped one's actor was released
    sampler.close()


def test_samplers_of_one_process_share_their_actors_so_training_and_evaluation_fit_the_cluster(
    with_ray: None,
) -> None:
    training = RaySampler(factory, POLICY, 2, **SLOT)  # takes both slots
    evaluation = RaySampler(fails_once_factory("", "die"), POLICY, 2, startup_timeout=10.0, **SLOT)  # other envs
    pids = [ray.get([actor.ready.remote() for actor in s._actors]) for s in (training, evaluation)]
    assert pids[0] == pids[1]  # one set of actors
    reference, _ = in_process(25)
    for sampler in (evaluation, training, evaluation):
        rollouts, _ = collect(sampler)
        assert_same_rollouts(rollouts, reference)
    evaluation.close()
    rollouts, _ = collect(training)  # the other sampler's close leaves the actors of this one
    assert_same_rollouts(rollouts, reference)
    assert training.restarts == evaluation.restarts == 0
    training.close()


def test_stale_calls_of_an_aborted_collect_do_not_make_the_next_collect_report_a_hang(
    with_ray: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    reference, _ = in_process(25)
    sampler = RaySampler(slow_factory, POLICY, 2, timeout=5.0, **QUARTER)
    wait = ray.wait

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        monkeypatch.setattr(ray, "wait", wait)
        raise KeyboardInterrupt  # Ctrl-C while each actor has a 10 s block to collect

    monkeypatch.setattr(ray, "wait", interrupted)
    with pytest.raises(KeyboardInterrupt):
        collect(sampler, n_steps=1000)
    rollouts, _ = collect(sampler)
    assert sampler.restarts == 0  # its calls did not wait behind the stale ones and count as hung
    assert_same_rollouts(rollouts, reference)
    sampler.close()


def test_a_ray_that_a_sampler_started_is_shut_down_when_it_fails_to_start_or_is_dropped_unclosed(
    ray_environment: None,
) -> None:
    import gc

    ray.shutdown()  # this test needs Rays of its own; the module's Ray restarts for later tests
    with pytest.raises(RuntimeError, match="did not start within startup_timeout=1 s"):
        RaySampler(factory, POLICY, 1, startup_timeout=1.0, actor_options={"num_cpus": 2})  # a 1-CPU Ray
    assert not ray.is_initialized()
    collect(RaySampler(factory, POLICY, 1))
    gc.collect()
    assert not ray.is_initialized()


def test_importing_the_package_and_its_samplers_does_not_import_ray() -> None:
    code = "import sys, sb3_maml, sb3_maml.sampling; assert 'ray' not in sys.modules, 'ray was imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
