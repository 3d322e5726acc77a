"""Meta-evaluation: adapt a model to tasks for 0..K inner steps and measure returns and success after each.

This is the protocol of the paper's held-out evaluation: for each task, collect ``episodes_per_step``
episodes with the meta-learned initialisation (column 0), take an inner step on them, collect again
(column 1), and so on. The inner steps always adapt on sampled actions (a policy gradient needs them);
with ``deterministic=True`` each column instead reports separate episodes acting with the policy's mean
after k steps. The untrained baseline (:func:`untrained_model`) is the same procedure from the actor's
initialisation, with the meta-trained value network as its advantage baseline.

Counting differs from ``metaworld.evaluation.metalearning_evaluation`` (see :mod:`sb3_maml.metaworld`):
there, success is tallied per family until each family has its episodes, so envs whose episodes end
early (it turns on ``terminate_on_success``) reset and are counted again, biasing success upwards. Here
every task contributes exactly its own episodes: one column of the VecEnv per task, a fixed number of
steps, and only complete episodes counted.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.utils import check_for_correct_spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_maml import adaptation
from sb3_maml.adaptation import Params
from sb3_maml.global_state import preserved_global_rngs
from sb3_maml.meta_env import check_meta_vec_env, env_factory, episode_limit, meta_vec_env
from sb3_maml.protocols import METAWORLD_PLUS_EPISODES, PROTOCOLS, benchmark_facts, metaworld_plus_rollouts, phase_seed
from sb3_maml.sampling import Rollouts, Sampler, VecEnvSampler, make_sampler
from sb3_maml.sampling.base import keep_going
from sb3_maml.task_stream import sample_eval_tasks
from sb3_maml.validation import check_int

if TYPE_CHECKING:
    from sb3_maml.maml_trpo import MAMLTRPO


@dataclass
class AdaptationResult:
    """Returns and success of each task after 0..K inner steps (column k: after k steps).

    :param task_names: the family (``info["task_name"]``) of each task, or the task's repr.
    :param returns: (n_tasks, K + 1) mean undiscounted episode return.
    :param success: (n_tasks, K + 1) fraction of episodes that succeeded at some step.
    :param episodes: (n_tasks, K + 1) complete episodes each mean is over.
    """

    task_names: list[str]
    returns: np.ndarray
    success: np.ndarray
    episodes: np.ndarray
    episodes_per_step: int
    seed: int | None = None
    deterministic: bool = False  # columns from episodes acting with the mean (True) or sampled (False)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def adaptation_steps(self) -> int:
        return int(self.returns.shape[1]) - 1

    def mean_success(self, step: int = -1) -> float:
        return float(self.success[:, step].mean())

    def mean_return(self, step: int = -1) -> float:
        return float(self.returns[:, step].mean())

    def by_family(self) -> dict[str, dict[str, list[float]]]:
        """Per family, the mean return and success of each column."""
        out = {}
        for name in sorted(set(self.task_names)):
            rows = [i for i, n in enumerate(self.task_names) if n == name]
            out[name] = {
                "returns": self.returns[rows].mean(axis=0).tolist(),
                "success": self.success[rows].mean(axis=0).tolist(),
                "n_tasks": [float(len(rows))],
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "task_names": list(self.task_names),
            "returns": self.returns.tolist(),
            "success": self.success.tolist(),
            "episodes": self.episodes.tolist(),
            "episodes_per_step": self.episodes_per_step,
            "adaptation_steps": self.adaptation_steps,
            "seed": self.seed,
            "deterministic": self.deterministic,
            "by_family": self.by_family(),
            **self.extra,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AdaptationResult:
        known = {
            "task_names",
            "returns",
            "success",
            "episodes",
            "episodes_per_step",
            "seed",
            "deterministic",
            "adaptation_steps",
            "by_family",
        }
        return cls(
            task_names=list(data["task_names"]),
            returns=np.asarray(data["returns"], dtype=np.float64),
            success=np.asarray(data["success"], dtype=np.float64),
            # Results written before episode counts were recorded: every task had its episodes_per_step.
            episodes=np.asarray(data.get("episodes", np.full(np.shape(data["returns"]), data["episodes_per_step"]))),
            episodes_per_step=int(data["episodes_per_step"]),
            seed=data.get("seed"),
            deterministic=bool(data.get("deterministic", False)),  # earlier results were all sampled
            extra={k: v for k, v in data.items() if k not in known},
        )


def single_env(env: gym.Env | VecEnv | str) -> gym.Env | VecEnv:
    """An id made into an env, a one-env DummyVecEnv unwrapped to its env; other VecEnvs as they are.

    :raises TypeError: if it is not a meta-env.
    """
    if isinstance(env, str):
        env = gym.make(env)
    if isinstance(env, DummyVecEnv) and env.num_envs == 1:
        env = env.envs[0]
    check_meta_vec_env(env)
    return env


def evaluation_sampler(model: MAMLTRPO, env: gym.Env) -> Sampler:
    """A sampler of copies of ``env`` of the kind the model trains with (its ``sampler_class``, else worker
    processes for ``n_workers`` > 1): evaluations are distributed as training is, with the same results."""
    factory = env_factory(env)
    return make_sampler(factory, model.policy, model.n_workers, model.sampler_class, model.sampler_kwargs)


def adaptation_rollouts(
    model: MAMLTRPO,
    tasks: Sequence[Any],
    env: GymEnv | str | None = None,
    num_steps: int | None = None,
    n_steps: int | None = None,
    seed: int | None = None,
    deterministic: bool = False,
    sampler: Sampler | None = None,
) -> tuple[list[Rollouts], Params]:
    """Adapt ``model`` to ``tasks`` as in training, without training: collect, step, collect again, ...

    Nothing is counted in ``num_timesteps`` and no callback runs: this is for evaluation.

    :param tasks: tasks of the env (e.g. from ``env.unwrapped.sample_tasks``).
    :param env: the meta-env to run them on (an id, an env or a VecEnv); default: the training env. An id or an
        env is stepped by a sampler of the model's kind (:func:`evaluation_sampler`), a VecEnv in this process.
    :param num_steps: inner steps (default the model's ``num_inner_steps``).
    :param n_steps: steps per task and phase (default: the model's ``n_steps``).
    :param seed: seed of the envs' resets and the action noise (phase k uses :func:`phase_seed`);
        default: drawn from the model's sampling stream.
    :param deterministic: return, for each number of steps k, episodes acting with the mode of the policy
        after k steps (the Gaussian's mean), from the same resets as phase k. The inner steps still adapt
        on sampled episodes, collected besides (a policy gradient needs sampled actions).
    :return: the rollouts before adaptation and after each step (``num_steps + 1`` of them; sampled, or
        deterministic with ``deterministic``), and the final adapted parameters, batched over the tasks.
    :param sampler: collect with this sampler (e.g. one kept across evaluations); ``env`` is then ignored.
    """
    if sampler is not None:
        return _adaptation_rollouts(model, sampler, tasks, num_steps, n_steps, seed, deterministic)
    if env is None:
        return _adaptation_rollouts(model, model.sampler, tasks, num_steps, n_steps, seed, deterministic)
    target = single_env(env)
    check_for_correct_spaces(target, model.observation_space, model.action_space)  # before any step
    if isinstance(target, VecEnv):
        vec_sampler = VecEnvSampler(meta_vec_env(target, len(tasks)), model.policy)
        return _adaptation_rollouts(model, vec_sampler, tasks, num_steps, n_steps, seed, deterministic)
    own = evaluation_sampler(model, target)
    try:
        return _adaptation_rollouts(model, own, tasks, num_steps, n_steps, seed, deterministic)
    finally:
        own.close()


def _adaptation_rollouts(
    model: MAMLTRPO,
    sampler: Sampler,
    tasks: Sequence[Any],
    num_steps: int | None,
    n_steps: int | None,
    seed: int | None,
    deterministic: bool,
) -> tuple[list[Rollouts], Params]:
    params = model._initial_params(len(tasks))
    steps = n_steps or model.n_steps
    base = model._task_stream.phase_seed() if seed is None else seed
    last = model.num_inner_steps if num_steps is None else num_steps
    reported: list[Rollouts] = []
    sampled: Rollouts | None = None
    for step in range(last + 1):
        if sampled is not None:
            params = model.adapt(sampled, params)
        if step < last or not deterministic:  # the data of the next inner step, or the reported sampled column
            sampled = sampler.collect(tasks, params, steps, keep_going, phase_seed(base, step))
        if deterministic:
            reported.append(
                sampler.collect(tasks, params, steps, keep_going, phase_seed(base, step), deterministic=True)
            )
        else:
            assert sampled is not None
            reported.append(sampled)
    return reported, params


def adapted_policy(model: MAMLTRPO, params: Params, task_index: int = 0) -> ActorCriticPolicy:
    """A copy of ``model``'s policy with one task's adapted ``params``: ``predict`` works on it as usual."""
    return adaptation.adapted_policy(model.policy, {name: p[task_index] for name, p in params.items()})


def evaluate_adaptation(
    model: MAMLTRPO,
    env: gym.Env | VecEnv | str,
    adaptation_steps: int = 3,
    episodes_per_step: int = 10,
    n_tasks: int = 10,
    seed: int | None = 0,
    tasks: Sequence[Any] | None = None,
    deterministic: bool = False,
    sampler: Sampler | None = None,
    protocol: str = "ours",
) -> AdaptationResult:
    """Adapt ``model`` to ``n_tasks`` tasks of ``env`` for 0..``adaptation_steps`` inner steps.

    Deterministic for a seed (tasks, env resets and action sampling); training's global RNGs are left as
    they were. The model's inner step (``inner_lr``, baseline, normalisation) is used unchanged.

    :param env: a meta-env id, env or VecEnv. An id or an env draws the tasks in this process and is stepped by a
        sampler of the model's kind (worker processes, Ray: :func:`evaluation_sampler`), a VecEnv in this process.
    :param sampler: for repeated evaluations, a sampler of copies of ``env`` kept across them
        (``evaluation_sampler(model, env)``; :class:`~sb3_maml.callbacks.MetaEvalCallback` keeps one).
    :param episodes_per_step: episodes per task collected before each inner step and after the last; the
        steps per phase are this times the env's ``max_episode_steps``.
    :param tasks: evaluate these tasks instead of sampling ``n_tasks``.
    :param deterministic: report, in column k, separate episodes that act with the mean of the policy after
        k steps, instead of the sampled episodes the next inner step adapts on (the inner steps always
        adapt on sampled actions). The default, False, is the paper's protocol: it collects trajectories,
        takes the gradient step on them and measures success and return on the trajectories of the
        adapted policy, i.e. on sampled actions; garage's MAML-TRPO evaluator (the public implementation
        of the paper's setup) also measures sampled episodes. True costs ``episodes_per_step`` more
        episodes per task and column, minus the last sampled phase.
    :param protocol: ``"ours"`` (above) or ``"metaworld_plus"``: adapt on 10 episodes per step and report 3
        separate episodes after each number of steps (:func:`metaworld_plus_rollouts`; ``episodes_per_step``
        is then unused). The result's ``protocol`` and benchmark facts (:func:`benchmark_facts`) say which.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(map(repr, PROTOCOLS))}, got {protocol!r}")
    check_int("adaptation_steps", adaptation_steps, minimum=0)
    check_int("episodes_per_step", episodes_per_step)
    check_int("n_tasks", n_tasks)
    n_tasks = len(tasks) if tasks is not None else n_tasks
    target = single_env(env)
    check_for_correct_spaces(target, model.observation_space, model.action_space)
    n_steps = episodes_per_step * episode_limit(target)
    with preserved_global_rngs():  # envs of users' may draw from the global generators
        chosen = list(tasks) if tasks is not None else sample_eval_tasks(target, n_tasks, seed)
        if protocol == "metaworld_plus":  # in this process
            base = model._task_stream.phase_seed() if seed is None else seed
            vec_env = target if isinstance(target, VecEnv) else meta_vec_env(target, len(chosen))
            phases = metaworld_plus_rollouts(model, chosen, vec_env, adaptation_steps, base, deterministic)
            episodes_per_step = METAWORLD_PLUS_EPISODES["evaluation_episodes"]
        else:
            phases, _ = adaptation_rollouts(
                model,
                chosen,
                env=target,
                num_steps=adaptation_steps,
                n_steps=n_steps,
                seed=seed,
                deterministic=deterministic,
                sampler=sampler,
            )
    returns = np.array([[np.mean(r) for r in phase.episode_returns] for phase in phases]).T
    success = np.array([[np.mean(s) for s in phase.episode_successes] for phase in phases]).T
    episodes = np.array([[len(r) for r in phase.episode_returns] for phase in phases]).T
    names = [name if name is not None else repr(task) for name, task in zip(phases[0].task_names, chosen, strict=True)]
    extra = {"protocol": protocol, **benchmark_facts(target)}
    if protocol == "metaworld_plus":
        extra["adaptation_episodes"] = METAWORLD_PLUS_EPISODES["adaptation_episodes"]
    return AdaptationResult(names, returns, success, episodes, episodes_per_step, seed, deterministic, extra)


def untrained_model(model: MAMLTRPO, init_seed: int | None = None, keep_value_network: bool = True) -> MAMLTRPO:
    """A copy of ``model`` whose actor is freshly initialised: the paper's untrained baseline.

    The actor (policy MLP, action head, ``log_std``) is rebuilt as at construction; by default the value
    network stays the meta-trained one. Adaptation uses the value network only as the baseline of the
    inner step's advantages, so with it kept the baseline and MAML adapt with the same critic, and the gap
    between them measures the meta-learned initialisation alone, which is what the paper's baseline is for
    ("to isolate the benefit of meta-learning"). With ``baseline="linear"`` or ``"fitted_value"`` the value
    network is unused.

    :param init_seed: seed of the initialisation; default the model's own seed, which rebuilds exactly the
        actor meta-training started from.
    :param keep_value_network: False re-initialises the value network too (an untrained critic as well).
    """
    init_seed = _init_seed(model, init_seed)
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    with preserved_global_rngs():
        clone = type(model).load(buffer, device=model.device)
        clone.seed = init_seed
        clone._setup_model()  # a new policy of the same architecture, from init_seed
    if keep_value_network:
        actor = set(model._actor_names)
        trained = dict(model.policy.named_parameters())
        with th.no_grad():
            for name, param in clone.policy.named_parameters():
                if name not in actor:
                    param.copy_(trained[name])
    return clone


def _init_seed(model: MAMLTRPO, init_seed: int | None) -> int:
    return (model.seed if model.seed is not None else 0) if init_seed is None else init_seed


def describe_untrained_baseline(model: MAMLTRPO, init_seed: int | None = None, keep_value_network: bool = True) -> str:
    """One sentence saying exactly what :func:`untrained_model` of ``model`` is (for results.md)."""
    if model.baseline == "linear":
        critic = "both adapt with a per-task linear feature baseline refitted on each task's data"
    elif model.baseline == "fitted_value":
        critic = "both adapt with a value MLP fitted on each phase's data before its advantages"
    elif keep_value_network:
        critic = "its advantage baseline is the meta-trained value network, the same critic MAML adapts with"
    else:
        critic = "its value network is freshly initialised too (MAML adapts with its meta-trained one)"
    seed = _init_seed(model, init_seed)
    start = ", the initialisation meta-training started from" if seed == model.seed else ""
    return (
        f"the same architecture with its actor (policy MLP, action head, log_std) freshly initialised from "
        f"seed {seed}{start}, adapted with MAML's inner step (inner_lr={model.inner_lr}) on the same tasks, "
        f"episodes and seeds; {critic}"
    )


def evaluate_untrained_baseline(
    model: MAMLTRPO,
    env: gym.Env | VecEnv | str,
    init_seed: int | None = None,
    keep_value_network: bool = True,
    **kwargs: Any,
) -> AdaptationResult:
    """:func:`evaluate_adaptation` of :func:`untrained_model`: same architecture, same adaptation, same critic.

    The result's ``extra["untrained_baseline"]`` says what the baseline is (:func:`describe_untrained_baseline`).
    """
    result = evaluate_adaptation(untrained_model(model, init_seed, keep_value_network), env, **kwargs)
    result.extra["untrained_baseline"] = describe_untrained_baseline(model, init_seed, keep_value_network)
    return result
