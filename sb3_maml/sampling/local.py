"""The in-process sampler: tasks in waves over the columns of an SB3 VecEnv, the policy batched over tasks."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_maml.common import adaptation
from sb3_maml.common.adaptation import Params
from sb3_maml.common.global_state import torch_threads
from sb3_maml.common.meta_env import Prebuilt
from sb3_maml.sampling.base import Rollouts, StepHook, StopCollection, action_noise, categorical_sample


class VecEnvSampler:
    """Collects a meta-batch on a VecEnv: column j of wave w runs task ``w * num_envs + j``.

    Each step evaluates every column's policy in one vmapped call, with that column's task parameters.

    :param env: a VecEnv whose sub-envs follow the meta-env protocol; the meta-batch size must be a
        multiple of ``env.num_envs``.
    :param policy: the SB3 policy whose architecture the parameters fill.
    """

    restarts = 0
    parallel = False

    def __init__(self, env: VecEnv, policy: ActorCriticPolicy) -> None:
        self.env = env
        self.policy = policy

    def collect(
        self,
        tasks: Sequence[Any],
        params: Params,
        n_steps: int,
        on_step: StepHook,
        seed: int = 0,
        deterministic: bool = False,
    ) -> Rollouts:
        """Run each task for ``n_steps`` steps with its slice of ``params``; see :meth:`Sampler.collect`.

        :param deterministic: act with the distribution's mode (the Gaussian's mean, the categorical's
            argmax) instead of sampling; ``log_probs`` are still those of the actions taken.
        """
        n_tasks, n_envs = len(tasks), self.env.num_envs
        if n_tasks % n_envs:
            raise ValueError(f"{n_tasks} tasks do not fill whole waves of the VecEnv's {n_envs} envs")
        obs_shape = self.env.observation_space.shape or ()
        action_shape = (1,) if isinstance(self.env.action_space, spaces.Discrete) else self.env.action_space.shape
        out = Rollouts(
            observations=np.zeros((n_tasks, n_steps, *obs_shape), dtype=np.float32),
            actions=np.zeros((n_tasks, n_steps, *(action_shape or ())), dtype=np.float32),
            rewards=np.zeros((n_tasks, n_steps), dtype=np.float32),
            episode_starts=np.zeros((n_tasks, n_steps), dtype=np.float32),
            log_probs=np.zeros((n_tasks, n_steps), dtype=np.float32),
            episode_returns=[[] for _ in tasks],
            episode_successes=[[] for _ in tasks],
            task_names=[None for _ in tasks],
        )
        start = time.perf_counter()
        out.seconds = {"env": 0.0, "policy": 0.0}
        # One observation per task and step: a second thread only waits for the first (a (2, 1, 39) x (2, 39, 100)
        # product took 4 us on one thread and 70-400 us on two, on a 2-core machine with other work running), and
        # the actions are then those of the worker processes, which sample on one thread too.
        with torch_threads(1):
            for first in range(0, n_tasks, n_envs):
                columns = slice(first, first + n_envs)
                wave = {k: v[columns] for k, v in params.items()}
                self._collect_wave(tasks[columns], wave, n_steps, on_step, out, first, seed + first, deterministic)
        out.seconds["loop"] = time.perf_counter() - start - out.seconds["env"] - out.seconds["policy"]
        return out

    def _collect_wave(
        self,
        tasks: Sequence[Any],
        params: Params,
        n_steps: int,
        on_step: StepHook,
        out: Rollouts,
        first: int,
        seed: int,
        deterministic: bool,
    ) -> None:
        env, n_envs = self.env, self.env.num_envs
        for j, task in enumerate(tasks):
            env.env_method("set_task", task, indices=[j])
        env.seed(seed)  # column j resets with seed + j: the task's own stream
        clock = time.perf_counter()
        obs = env.reset()  # the tasks take effect at this reset
        env_seconds, policy_seconds, stopped = time.perf_counter() - clock, 0.0, False
        discrete = isinstance(env.action_space, spaces.Discrete)
        noise_shape = (int(env.action_space.n),) if discrete else tuple(env.action_space.shape or ())  # type: ignore[attr-defined]
        noise = action_noise(n_envs, n_steps, noise_shape, seed)
        episode_start = np.ones(n_envs, dtype=np.float32)
        episode_rewards: list[list[float]] = [[] for _ in range(n_envs)]
        running_success = np.zeros(n_envs)
        gaussian = isinstance(self.policy.action_dist, adaptation.DiagGaussianDistribution)
        if gaussian:
            std = params["log_std"].exp().unsqueeze(1)  # (envs, 1, A)
        for step in range(n_steps):
            clock = time.perf_counter()
            with th.no_grad():
                obs_tensor = th.as_tensor(obs, device=self.policy.device).unsqueeze(1)  # (envs, 1, *obs)
                step_noise = noise[:, step].unsqueeze(1).to(self.policy.device)
                if gaussian:  # written out: a distribution object per step costs more than the policy
                    mean = adaptation.actor_outputs(self.policy, params, obs_tensor)
                    actions = mean if deterministic else mean + std * step_noise
                    log_probs = adaptation.gaussian_log_prob(mean, params["log_std"].unsqueeze(1), actions)
                else:
                    dist = adaptation.distribution(self.policy, params, obs_tensor)
                    logits = dist.distribution.logits  # type: ignore[union-attr]
                    if deterministic:
                        actions = logits.argmax(dim=-1, keepdim=True).to(th.float32)
                    else:
                        actions = categorical_sample(logits, step_noise)
                    log_probs = adaptation.log_prob(dist, actions)
            actions_np = actions.squeeze(1).cpu().numpy()
            if isinstance(env.action_space, spaces.Box):
                env_actions = np.clip(actions_np, env.action_space.low, env.action_space.high)
            else:
                env_actions = actions_np.reshape(n_envs).astype(np.int64)
            stepped = time.perf_counter()
            new_obs, rewards, dones, infos = step_envs(env, env_actions)
            policy_seconds += stepped - clock
            env_seconds += time.perf_counter() - stepped
            finite = np.isfinite(new_obs).reshape(n_envs, -1).all(axis=1)
            for column in np.flatnonzero(~finite | np.array([bool(i.get("sim_unstable")) for i in infos])):
                out.unstable_steps += 1
                if not finite[column]:  # a user's env: keep NaNs out of the policy and the data
                    new_obs[column] = np.nan_to_num(new_obs[column], nan=0.0, posinf=0.0, neginf=0.0)

            rows = slice(first, first + n_envs)
            out.observations[rows, step] = obs
            out.actions[rows, step] = actions_np.reshape(n_envs, -1) if discrete else actions_np
            out.rewards[rows, step] = rewards
            out.episode_starts[rows, step] = episode_start
            out.log_probs[rows, step] = log_probs.squeeze(1).cpu().numpy()

            for j, info in enumerate(infos):
                episode_rewards[j].append(float(rewards[j]))
                running_success[j] = max(running_success[j], float(info.get("success", 0.0)))
                if out.task_names[first + j] is None and "task_name" in info:
                    out.task_names[first + j] = str(info["task_name"])
                if dones[j]:
                    out.episode_returns[first + j].append(sum(episode_rewards[j]))  # as SB3's Monitor sums them
                    out.episode_successes[first + j].append(float(info.get("is_success", running_success[j])))
                    episode_rewards[j], running_success[j] = [], 0.0
            episode_start = dones.astype(np.float32)
            obs = new_obs
            stopped = not on_step(n_envs, infos, dones, out.rewards[rows, step], out.actions[rows, step])
            if stopped:
                break
        out.seconds["env"] += env_seconds
        out.seconds["policy"] += policy_seconds
        if stopped:
            raise StopCollection

    def close(self) -> None:
        self.env.close()


def step_envs(env: VecEnv, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """``env.step(actions)``; for a DummyVecEnv, the same done by hand without its per-step deep copy of
    every info dict (a tenth of a step's time with 20 ML10 envs), and with the rewards as the envs gave them
    (float64, where DummyVecEnv rounds them to float32)."""
    if not isinstance(env, DummyVecEnv):
        return env.step(actions)  # type: ignore[return-value]
    observations, infos = [], []
    rewards = np.zeros(env.num_envs)
    dones = np.zeros(env.num_envs, dtype=bool)
    for j, sub_env in enumerate(env.envs):
        obs, reward, terminated, truncated, info = sub_env.step(actions[j])
        dones[j], rewards[j] = terminated or truncated, reward
        if dones[j]:  # as DummyVecEnv does: keep the last observation, start the next episode
            info["TimeLimit.truncated"] = truncated and not terminated
            info["terminal_observation"] = obs
            obs, _ = sub_env.reset()
        observations.append(obs)
        infos.append(info)
    return np.stack(observations), rewards, dones, infos


class LocalSampler:
    """Collects a meta-batch in this process on envs it builds itself, one per task of the largest batch seen.

    The envs are built from ``env_factory`` on first use (each wrapped in SB3's ``Monitor``) and kept across
    calls, so constructing the sampler costs nothing. It is what runs inside each worker process of
    :class:`~sb3_maml.sampling.process.ProcessSampler` too, so both give the same rollouts.

    :param env_factory: builds one fresh meta-env.
    :param policy: the SB3 policy whose architecture the parameters fill.
    :param n_workers: must be 1 (kept for the samplers' common constructor signature).
    """

    restarts = 0
    parallel = False

    def __init__(self, env_factory: Callable[[], gym.Env], policy: ActorCriticPolicy, n_workers: int = 1) -> None:
        if n_workers != 1:
            raise ValueError(f"LocalSampler steps in this process: n_workers must be 1, got {n_workers}")
        self.env_factory, self.policy = env_factory, policy
        self.envs: list[gym.Env] = []
        self._sampler: VecEnvSampler | None = None

    def reserve(self, n_envs: int) -> None:
        """Build envs until there are ``n_envs`` (errors of the factory surface here)."""
        while len(self.envs) < n_envs:
            self.envs.append(Monitor(self.env_factory()))

    def collect(
        self,
        tasks: Sequence[Any],
        params: Params,
        n_steps: int,
        on_step: StepHook,
        seed: int = 0,
        deterministic: bool = False,
    ) -> Rollouts:
        self.reserve(len(tasks))
        if self._sampler is None or self._sampler.env.num_envs != len(tasks):
            self._sampler = VecEnvSampler(DummyVecEnv([Prebuilt(e) for e in self.envs[: len(tasks)]]), self.policy)
        return self._sampler.collect(tasks, params, n_steps, on_step, seed, deterministic)

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.envs, self._sampler = [], None
