"""The samplers: per-task streams, worker processes, and results that do not depend on their number."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation
from sb3_maml.envs import PointNavEnv
from sb3_maml.sampling import ProcessSampler, SamplerError, VecEnvSampler
from sb3_maml.sampling.base import action_noise
from tests.helpers import HANG_SECONDS, TASKS, TINY, StepLog, hang, is_gone, point_nav


def train(n_workers: int, iterations: int = 2, **overrides: Any) -> tuple[MAMLTRPO, StepLog]:
    kwargs = {**TINY, "n_workers": n_workers, **overrides}
    model = MAMLTRPO("MlpPolicy", kwargs.pop("env", None) or point_nav(), seed=0, **kwargs)
    log = StepLog()
    model.learn(iterations * model.steps_per_iteration, callback=log)
    return model, log


def test_results_do_not_depend_on_the_number_of_workers() -> None:
    reference, reference_log = train(1)
    for n_workers in (2, 3):
        model, log = train(n_workers)
        assert isinstance(model.sampler, ProcessSampler)
        for key, value in reference.policy.state_dict().items():
            assert th.equal(model.policy.state_dict()[key], value), (n_workers, key)
        assert log.timesteps == reference_log.timesteps  # callbacks see the same steps
        assert log.episode_ends == reference_log.episode_ends
        for seen, reference_seen in ((log.rewards, reference_log.rewards), (log.actions, reference_log.actions)):
            assert all(np.array_equal(a, b) for a, b in zip(seen, reference_seen, strict=True))
        episodes = [(e["r"], e["l"]) for e in model.ep_info_buffer]
        assert episodes == [(e["r"], e["l"]) for e in reference.ep_info_buffer]  # Monitor's, as the workers' gave
        model.sampler.close()


def test_a_callback_sees_each_steps_rewards_and_actions_as_sb3_gives_them_and_they_sum_to_the_episodes() -> None:
    model, log = train(2, iterations=1)
    n_tasks, action_dim = TINY["meta_batch_size"], 2
    assert all(r.shape == (n_tasks,) for r in log.rewards) and all(
        a.shape == (n_tasks, action_dim) for a in log.actions
    )
    per_step = np.stack(log.rewards)  # (steps of both phases, tasks)
    episode_length = 10  # point_nav's
    sums = per_step.reshape(-1, episode_length, n_tasks).sum(axis=1)  # each episode of each task, in step order
    monitored = [e["r"] for e in model.ep_info_buffer]  # Monitor's, in the order the episodes ended
    np.testing.assert_allclose(sums.reshape(-1), monitored, rtol=1e-5)
    model.sampler.close()


def test_an_env_instance_without_spec_travels_as_a_copy() -> None:
    model, _ = train(2, iterations=1, env=PointNavEnv(), n_steps=10)
    assert model.num_timesteps == model.steps_per_iteration
    model.sampler.close()


class ScaledPointNav(PointNavEnv):
    """PointNav with its rewards times ``scale``, an attribute a user sets after ``gym.make``."""

    scale = 1.0

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, self.scale * reward, terminated, truncated, info


def test_what_a_user_sets_on_the_env_after_gym_make_holds_in_every_tasks_env_with_any_number_of_workers() -> None:
    def first_phase_returns(env: gym.Env, n_workers: int) -> np.ndarray:
        returns: list[float] = []

        def on_step(local_vars: dict[str, Any], _: Any) -> bool:
            returns.extend(i["episode"]["r"] for i in local_vars["infos"] if "episode" in i)
            return True

        model = MAMLTRPO("MlpPolicy", env, seed=0, **{**TINY, "n_workers": n_workers})
        model.learn(model.steps_per_iteration, callback=on_step)
        model.sampler.close()
        return np.array(returns[: TINY["meta_batch_size"] * TINY["episodes_per_task"]])  # before the inner step

    as_made = first_phase_returns(point_nav(), 1)
    gym.register("tests/ScaledPointNav-v0", entry_point=ScaledPointNav, max_episode_steps=10)
    for n_workers in (1, 2):  # every task's env has the setting, not only the instance given
        env = gym.make("tests/ScaledPointNav-v0")
        env.unwrapped.scale = 100.0  # type: ignore[attr-defined]
        np.testing.assert_allclose(first_phase_returns(env, n_workers), 100.0 * as_made, rtol=1e-4)


def test_worker_errors_are_reported() -> None:
    class Broken(PointNavEnv):
        def step(self, action: Any) -> Any:
            raise RuntimeError("the simulator exploded")

    policy = MAMLTRPO("MlpPolicy", point_nav(), **TINY).policy
    sampler = ProcessSampler(lambda: gym.wrappers.TimeLimit(Broken(), 5), policy, n_workers=1)
    params = adaptation.batch_parameters(
        adaptation.actor_parameters(policy, adaptation.actor_parameter_names(policy)), 2
    )
    with pytest.raises(SamplerError, match="the simulator exploded"):
        sampler.collect([(0.1, 0.1), (0.2, 0.2)], params, 5, lambda *_: True, 0)
    assert sampler.pids[0] is not None  # a worker whose env raised keeps serving
    sampler.close()
    assert sampler.pids == [None]


def test_each_task_has_its_own_noise_stream() -> None:
    noise = action_noise(3, 4, (2,), seed=10)
    np.testing.assert_array_equal(action_noise(2, 4, (2,), seed=11), noise[1:])


def test_local_sampler_waves_match_one_wide_vec_env() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    names = adaptation.actor_parameter_names(model.policy)
    params = adaptation.batch_parameters(adaptation.actor_parameters(model.policy, names), 4)
    tasks = model.sample_tasks(4)
    wide = model.sampler.collect(tasks, params, 20, lambda *_: True, 5)
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    narrow = VecEnvSampler(DummyVecEnv([lambda: Monitor(point_nav())]), model.policy)
    waves = narrow.collect(tasks, params, 20, lambda *_: True, 5)
    np.testing.assert_array_equal(wide.observations, waves.observations)
    np.testing.assert_array_equal(wide.actions, waves.actions)


def worker_sampler(
    n_workers: int = 2, timeout: float = 600.0, env_factory: Any = None, start_timeout: float = 300.0
) -> tuple[ProcessSampler, Any]:
    policy = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY).policy
    names = adaptation.actor_parameter_names(policy)
    params = adaptation.batch_parameters(adaptation.actor_parameters(policy, names), 4)
    factory = env_factory or (lambda: gym.make("MAML-PointNav-v0", max_episode_steps=10))
    return ProcessSampler(factory, policy, n_workers, timeout=timeout, start_timeout=start_timeout), params


class DiesOnce(PointNavEnv):
    """Kills its own process on its first step if a flag file exists (and removes it): a worker dying
    mid-collection, at a known point whatever the machine's speed."""

    flag = ""

    def step(self, action: Any) -> Any:
        import contextlib
        import os
        import signal

        if self.flag:
            with contextlib.suppress(FileNotFoundError):  # one worker claims the flag
                os.remove(self.flag)
                os.kill(os.getpid(), signal.SIGKILL)
        return super().step(action)


def test_a_killed_worker_is_restarted_and_its_tasks_collected_again(tmp_path: Any) -> None:
    flag = tmp_path / "die"

    def factory() -> gym.Env:
        env = DiesOnce()
        env.flag = str(flag)
        return gym.wrappers.TimeLimit(env, 10)

    reference_sampler, params = worker_sampler(env_factory=factory)
    reference = reference_sampler.collect(TASKS, params, 200, lambda *_: True, 3)
    reference_sampler.close()

    sampler, params = worker_sampler(env_factory=factory)
    sampler.collect(TASKS, params, 10, lambda *_: True, 0)  # the workers are up
    before = sampler.pids
    flag.write_text("")  # the first worker to step next dies mid-collection
    rollouts = sampler.collect(TASKS, params, 200, lambda *_: True, 3)
    assert sampler.restarts == 1 and not flag.exists()
    assert sum(new != old for new, old in zip(sampler.pids, before, strict=True)) == 1  # one replaced
    np.testing.assert_array_equal(rollouts.observations, reference.observations)
    np.testing.assert_array_equal(rollouts.actions, reference.actions)
    sampler.close()


class RecordsClose(PointNavEnv):
    """Writes a file named after its process when it is closed."""

    folder = ""

    def close(self) -> None:
        import os
        import tempfile

        tempfile.NamedTemporaryFile(dir=self.folder, prefix=f"{os.getpid()}-", delete=False).close()
        super().close()


def test_closing_the_sampler_closes_every_workers_envs_before_the_workers_exit(tmp_path: Any) -> None:
    import os

    def factory() -> gym.Env:
        env = RecordsClose()
        env.folder = str(tmp_path)
        return gym.wrappers.TimeLimit(env, 10)

    sampler, params = worker_sampler(env_factory=factory)
    sampler.collect(TASKS, params, 10, lambda *_: True, 0)
    pids = sampler.pids
    sampler.close()
    assert sorted({int(path.name.split("-")[0]) for path in tmp_path.iterdir()}) == sorted(pids)
    for pid in pids:  # gone, not left running
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


class HangsOnce(PointNavEnv):
    """Hangs on its first step if a flag file exists (and removes it), as a stuck simulator would."""

    flag = ""

    def step(self, action: Any) -> Any:
        import os

        if self.flag and os.path.exists(self.flag):
            os.remove(self.flag)
            hang(self.flag + ".pid")
        return super().step(action)


def test_a_hung_worker_is_killed_after_the_timeout_and_the_collection_completes(tmp_path: Any) -> None:
    import time

    flag = tmp_path / "hang"
    flag.write_text("")

    def factory() -> gym.Env:
        env = HangsOnce()
        env.flag = str(flag)
        return gym.wrappers.TimeLimit(env, 10)

    sampler, params = worker_sampler(n_workers=1, timeout=10.0, env_factory=factory)
    start = time.monotonic()
    rollouts = sampler.collect(TASKS, params, 20, lambda *_: True, 0)
    assert time.monotonic() - start < HANG_SECONDS and sampler.restarts == 1  # replaced, not waited for
    assert is_gone(f"{flag}.pid")  # the hung worker was killed, not left sleeping
    assert rollouts.observations.shape == (4, 20, 2)
    sampler.close()


def _refuse_to_unpickle(message: str) -> None:
    raise RuntimeError(message)


class Unloadable:
    """Pickles fine, fails when a worker unpickles it (as a factory whose code the worker cannot load)."""

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return _refuse_to_unpickle, ("this factory cannot be rebuilt in a worker",)


def _factory_that_raises() -> gym.Env:
    raise RuntimeError("no such robot on this machine")


def _ghost_module_factory() -> Any:
    """A factory whose module exists in this process only, so a worker cannot import it."""
    import sys
    import types

    module = types.ModuleType("ghost_module_of_this_test")
    exec("def make():\n    raise AssertionError('never called')\n", module.__dict__)
    module.make.__module__ = module.__name__
    sys.modules[module.__name__] = module
    return module.make


@pytest.mark.parametrize(
    ("factory", "text"),
    [
        (functools.partial(gym.make, Unloadable()), "this factory cannot be rebuilt in a worker"),
        (_factory_that_raises, "no such robot on this machine"),
        (_ghost_module_factory(), "No module named 'ghost_module_of_this_test'"),
    ],
    ids=["cannot be unpickled", "raises when called", "cannot be imported"],
)
def test_a_worker_that_cannot_start_raises_its_own_error_after_bounded_tries(
    factory: Any, text: str, caplog: pytest.LogCaptureFixture
) -> None:
    import time

    timeout = 600.0  # a wait for either timeout, once, would take this long
    sampler, params = worker_sampler(n_workers=1, timeout=timeout, start_timeout=timeout, env_factory=factory)
    start = time.monotonic()
    with caplog.at_level("WARNING"), pytest.raises(SamplerError, match="could not start \\(2 tries\\)") as error:
        sampler.collect(TASKS, params, 10, lambda *_: True, 0)
    assert text in str(error.value)  # the worker's own traceback
    assert time.monotonic() - start < timeout  # noticed the dead worker, did not wait for a timeout
    assert sum("could not start" in r.message for r in caplog.records) == 1
    assert sampler.pids == [None] and sampler.restarts == 0


@pytest.mark.parametrize("env_id", ["MAML-PointNav-v0", "TestBandit-v0"])
def test_deterministic_collection_takes_the_mode_and_its_log_prob_when_asked(env_id: str) -> None:
    model = MAMLTRPO("MlpPolicy", gym.make(env_id, max_episode_steps=5), seed=0, **TINY)
    names = adaptation.actor_parameter_names(model.policy)
    params = adaptation.batch_parameters(adaptation.actor_parameters(model.policy, names), 4)
    with th.no_grad():
        params = {k: v + 0.3 * th.randn(v.shape, generator=th.Generator().manual_seed(1)) for k, v in params.items()}
    tasks = model.sample_tasks(4)
    sampler = VecEnvSampler(model.env, model.policy)
    greedy = sampler.collect(tasks, params, 10, lambda *_: True, 2, deterministic=True)
    sampled = sampler.collect(tasks, params, 10, lambda *_: True, 2)
    dist = adaptation.distribution(model.policy, params, th.as_tensor(greedy.observations))
    if env_id.startswith("MAML"):
        expected = dist.distribution.mean  # type: ignore[union-attr]
    else:  # SB3's mode() takes the argmax over dim 1, which is not the action dim of (T, N, n) logits
        expected = dist.distribution.logits.argmax(dim=-1, keepdim=True).float()  # type: ignore[union-attr]
    np.testing.assert_allclose(greedy.actions, expected.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(
        greedy.log_probs, adaptation.log_prob(dist, th.as_tensor(greedy.actions)).detach().numpy(), rtol=1e-5, atol=1e-5
    )
    assert not np.array_equal(sampled.actions, greedy.actions)  # the default still samples


def test_iterations_log_where_the_sampling_time_went_summed_over_workers() -> None:
    from stable_baselines3.common.logger import configure

    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **{**TINY, "n_workers": 2})
    model.set_logger(configure(None, []))
    model.collect_meta_batch()
    parts = [phase.rollouts.seconds for phase in model.phases]
    assert all(set(p) == {"env", "policy", "loop"} and min(p.values()) >= 0 for p in parts)
    assert all(p["env"] > 0 and p["policy"] > 0 for p in parts)
    logged = model.logger.name_to_value
    assert logged["time/sample_env_s"] == pytest.approx(sum(p["env"] for p in parts))
    # two workers step at once: their seconds may add up to more than the wall-clock, never to more than twice it
    assert sum(logged[f"time/sample_{k}_s"] for k in ("env", "policy", "loop")) <= 2 * logged["time/sample_s"]
    model.sampler.close()


def test_a_worker_killed_while_idle_is_restarted_and_the_results_equal_a_run_without_the_fault() -> None:
    import os
    import signal

    reference_sampler, params = worker_sampler()
    reference_sampler.collect(TASKS, params, 10, lambda *_: True, 0)
    reference = reference_sampler.collect(TASKS, params, 30, lambda *_: True, 3)
    reference_sampler.close()

    sampler, params = worker_sampler()
    sampler.collect(TASKS, params, 10, lambda *_: True, 0)  # the workers are up, and idle now
    kept, killed = sampler.pids
    assert killed is not None
    os.kill(killed, signal.SIGKILL)  # as the OOM killer would, between two collections
    assert sampler._workers[1] is not None and sampler._workers[1].conn.poll(30)  # its end is closed: it is gone
    for _ in range(2):  # the sampler is not broken for good: every later collect works
        rollouts = sampler.collect(TASKS, params, 30, lambda *_: True, 3)
        for name in ("observations", "actions", "rewards", "episode_starts", "log_probs"):
            np.testing.assert_array_equal(getattr(rollouts, name), getattr(reference, name), err_msg=name)
        assert rollouts.episode_returns == reference.episode_returns
    assert sampler.restarts == 1 and sampler.pids[0] == kept and sampler.pids[1] not in (None, killed)
    sampler.close()


def test_a_worker_that_dies_as_it_is_sent_its_payload_is_started_again(monkeypatch: pytest.MonkeyPatch) -> None:
    import os
    import signal
    from multiprocessing.connection import Connection

    reference_sampler, params = worker_sampler(n_workers=1)
    reference = reference_sampler.collect(TASKS, params, 20, lambda *_: True, 3)
    reference_sampler.close()

    sampler, params = worker_sampler(n_workers=1)
    send, killed = Connection.send, []

    def die_before_the_handshake(conn: Connection, message: Any) -> None:
        if not killed and isinstance(message, tuple) and isinstance(message[0], list):  # (sys.path, payload)
            killed.append(sampler.pids[0])
            os.kill(killed[0], signal.SIGKILL)
            assert conn.poll(30)  # its end is closed: the send below meets a dead worker
        send(conn, message)

    monkeypatch.setattr(Connection, "send", die_before_the_handshake)
    rollouts = sampler.collect(TASKS, params, 20, lambda *_: True, 3)
    assert killed and sampler.pids[0] not in (None, killed[0])
    np.testing.assert_array_equal(rollouts.observations, reference.observations)
    np.testing.assert_array_equal(rollouts.actions, reference.actions)
    sampler.close()


def test_a_ctrl_c_in_the_middle_of_a_send_costs_no_timeout_and_no_restart_in_the_next_collect(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import struct
    from multiprocessing.connection import Connection
    from multiprocessing.reduction import ForkingPickler

    sampler, params = worker_sampler(timeout=60.0)
    reference = sampler.collect(TASKS, params, 20, lambda *_: True, 3)  # the workers are up, and idle now
    send, interrupted = Connection.send, []

    def interrupted_half_way(conn: Connection, message: Any) -> None:
        if not interrupted and message[0] == "collect":  # half the request is written when Ctrl-C comes
            interrupted.append(True)
            data = bytes(ForkingPickler.dumps(message))
            conn._send(struct.pack("!i", len(data)) + data[: len(data) // 2])  # type: ignore[attr-defined]
            raise KeyboardInterrupt
        send(conn, message)

    monkeypatch.setattr(Connection, "send", interrupted_half_way)
    with pytest.raises(KeyboardInterrupt):
        sampler.collect(TASKS, params, 20, lambda *_: True, 3)
    rollouts = sampler.collect(TASKS, params, 20, lambda *_: True, 3)
    assert sampler.restarts == 0  # neither a restart nor the timeout, which would have restarted the workers
    np.testing.assert_array_equal(rollouts.observations, reference.observations)
    np.testing.assert_array_equal(rollouts.actions, reference.actions)
    sampler.close()


def test_in_process_sampling_acts_on_one_torch_thread_and_gives_the_callers_threads_back() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **TINY)
    seen: list[int] = []

    def on_step(*_: Any) -> bool:  # called between the policy's steps
        seen.append(th.get_num_threads())
        return True

    sampler = VecEnvSampler(model.env, model.policy)
    before = th.get_num_threads()
    th.set_num_threads(2)
    try:
        sampler.collect(model.sample_tasks(4), model.initial_parameters(4), 5, on_step, 0)
        assert seen and set(seen) == {1}  # a few observations a step: a second thread would only wait
        assert th.get_num_threads() == 2
    finally:
        th.set_num_threads(before)
