"""MAML-TRPO: Model-Agnostic Meta-Learning with a trust-region outer step, as an SB3 OnPolicyAlgorithm."""

from __future__ import annotations

import io
import pathlib
import time
import warnings
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_maml.common import adaptation
from sb3_maml.common.adaptation import AdaptedTensors, InnerObjective, Params
from sb3_maml.common.files import load_intact
from sb3_maml.common.global_state import torch_threads
from sb3_maml.common.meta_env import (
    ACTION_SPACES,
    check_meta_vec_env,
    check_waves,
    episode_limit,
    given_meta_env,
    warn_unless_whole_episodes,
)
from sb3_maml.maml_trpo import persistence, progress, step_sizes
from sb3_maml.maml_trpo.advantages import Baseline, PhaseBatch, fit_value_network, make_phase_batch
from sb3_maml.maml_trpo.hyperparameters import (
    PAPER_ITERATIONS,
    check_hyperparameters,
    hyperparameters_of,
    on_policy_arguments,
    reported_steps,
)
from sb3_maml.maml_trpo.outer_step import OuterStepResult, trpo_outer_step
from sb3_maml.maml_trpo.policies import MlpPolicy, XavierMlpPolicy
from sb3_maml.maml_trpo.progress import MetaProgressBarCallback, StopTraining, with_progress_bar
from sb3_maml.maml_trpo.task_stream import TaskStream
from sb3_maml.sampling import Rollouts, Sampler, StopCollection, training_sampler, usable_cores

SelfMAMLTRPO = TypeVar("SelfMAMLTRPO", bound="MAMLTRPO")

NO_ENV = "the model has no env (it was loaded without one): pass one to load(path, env=...) or to set_env()"


class MAMLTRPO(OnPolicyAlgorithm):
    """Model-Agnostic Meta-Learning with a TRPO outer update; the defaults are the paper's ML10 configuration.

    One meta-iteration is one ``collect_rollouts`` and one ``train`` (:mod:`sb3_maml.maml_trpo` has the steps and
    the papers); ``total_timesteps`` counts every env step of both phases (:attr:`steps_per_iteration`).

    :param policy: the policy model (``"MlpPolicy"`` or an ``ActorCriticPolicy`` subclass).
    :param env: a meta-env (``ml10_gym.protocol``): a registered id, an env (copied once per task), or a VecEnv of
        meta-envs (the tasks run in waves of its size, which must divide ``meta_batch_size``).
    :param meta_batch_size: tasks per meta-iteration.
    :param episodes_per_task: episodes per task and phase (``n_steps=None``: this times the episode limit).
    :param n_steps: steps per task and phase (fixed: an episode that ends early is followed by a new one); None:
        ``episodes_per_task`` times the env's episode limit, taken again from the env given to ``set_env`` or ``load``.
    :param inner_lr: the inner step size ``alpha`` (with ``learn_inner_lr``: every learned step size's start).
    :param num_inner_steps: inner policy-gradient steps per task; 0 trains the multi-task control (the same outer
        step on the tasks' data, no inner step), which can still be evaluated after steps of size ``inner_lr``.
    :param learn_inner_lr: meta-learn a step size per adapted tensor and inner step (Meta-SGD, Li et al. 2017;
        Antoniou et al. 2019), starting at ``inner_lr`` (:attr:`inner_step_sizes`; docs/guide/options.md).
    :param first_order: first-order MAML (the inner gradient is held constant in the outer step).
    :param inner_objective: ``"reinforce"`` (the paper's) or ``"lvc"`` (ProMP's low-variance curvature: the same
        step, with the inner data's sampling term in the meta-gradient).
    :param adapted_tensors: the actor tensors the inner step adapts: ``"all"``, ``"head"`` (ANIL), ``"body"`` (BOIL).
    :param adapt_log_std: whether the inner step adapts the Gaussian policy's ``log_std``.
    :param inequality_coef: TAML's inequality penalty (Jamal and Qi, 2019) on the spread of the pre-update per-task
        returns (:func:`~sb3_maml.maml_trpo.outer_step.inequality_surrogate`); 0 (the paper's) leaves it out.
    :param target_kl: the outer step's bound on the mean KL divergence ``delta``.
    :param cg_max_steps: conjugate-gradient iterations.
    :param cg_damping: damping added to the Fisher-vector products.
    :param fisher_subsample: Fisher-vector products on every k-th sample of every phase, inner Hessians included,
        at the full data's adapted parameters (:func:`~sb3_maml.maml_trpo.fisher.curvature_offsets`); the gradient
        and the line search keep every sample. 1 (the paper's): all samples.
    :param line_search_shrinking_factor: step shrink factor of the backtracking line search.
    :param line_search_max_iter: candidate steps of the line search.
    :param baseline: ``"value"`` (the value network, fitted after each iteration), ``"linear"`` or ``"fitted_value"``
        (refitted on each task's or phase's data; :mod:`sb3_maml.common.baselines`).
    :param learning_rate: the value network's Adam learning rate (a float or a schedule).
    :param n_critic_updates: passes over the iteration's data when fitting the value network.
    :param batch_size: minibatch size of the value-network fit.
    :param gamma: discount factor.
    :param gae_lambda: GAE's lambda (1.0: Monte-Carlo returns minus the baseline).
    :param normalize_advantage: per-task advantages divided by their std (True), ``"variance"`` (Meta-World+'s), or
        not (False).
    :param n_workers: sampler processes (default: the usable cores; 1, or a VecEnv that is not a DummyVecEnv: this
        process); rollouts do not depend on it (docs/guide/reproducibility.md).
    :param sampler_class: the :class:`~sb3_maml.sampling.Sampler` (e.g. :class:`~sb3_maml.sampling.RaySampler`);
        None: worker processes with ``n_workers`` > 1, else in-process.
    :param sampler_kwargs: keyword arguments of ``sampler_class`` (e.g. ``{"address": "auto"}`` for Ray).
    :param use_sde: not supported (must be False); kept for SB3's signature.
    :param stats_window_size: episodes averaged in ``rollout/`` logs.
    :param tensorboard_log: tensorboard log directory.
    :param policy_kwargs: policy keyword arguments, merged over the paper's networks.
    :param verbose: 0 none, 1 info, 2 debug.
    :param seed: seed of torch, numpy, the envs and task sampling.
    :param device: torch device.
    :param _init_setup_model: build the networks at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "XavierMlpPolicy": XavierMlpPolicy}

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str | None,
        meta_batch_size: int = 20,
        episodes_per_task: int = 10,
        n_steps: int | None = None,
        inner_lr: float = 0.1,
        num_inner_steps: int = 1,
        learn_inner_lr: bool = False,
        first_order: bool = False,
        inner_objective: InnerObjective = "reinforce",
        adapted_tensors: AdaptedTensors = "all",
        adapt_log_std: bool = True,
        inequality_coef: float = 0.0,
        target_kl: float = 0.01,
        cg_max_steps: int = 10,
        cg_damping: float = 1e-5,
        fisher_subsample: int = 1,
        line_search_shrinking_factor: float = 0.8,
        line_search_max_iter: int = 15,
        baseline: Baseline = "value",
        learning_rate: float | Schedule = 1e-3,
        n_critic_updates: int = 5,
        batch_size: int = 2048,
        gamma: float = 0.99,
        gae_lambda: float = 1.0,
        normalize_advantage: bool | str = True,
        n_workers: int | None = None,
        sampler_class: type[Sampler] | None = None,
        sampler_kwargs: dict[str, Any] | None = None,
        use_sde: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_hyperparameters(locals())
        on_policy = on_policy_arguments(locals(), ACTION_SPACES)
        super().__init__(policy, given_meta_env(env), **on_policy)  # type: ignore[arg-type]  # env None: a load
        # the inner step
        self.meta_batch_size, self.episodes_per_task = meta_batch_size, episodes_per_task
        self.derive_n_steps = n_steps is None  # n_steps follows the env's episode limit, through set_env and load
        self.inner_lr, self.num_inner_steps, self.learn_inner_lr = inner_lr, num_inner_steps, learn_inner_lr
        self.first_order, self.inner_objective, self.adapted_tensors = first_order, inner_objective, adapted_tensors
        self.adapt_log_std, self.inequality_coef = adapt_log_std, inequality_coef
        # the outer step
        self.target_kl, self.cg_max_steps, self.cg_damping = target_kl, cg_max_steps, cg_damping
        self.fisher_subsample, self.line_search_max_iter = fisher_subsample, line_search_max_iter
        self.line_search_shrinking_factor = line_search_shrinking_factor
        # advantages and the value network
        self.baseline, self.normalize_advantage = baseline, normalize_advantage
        self.n_critic_updates, self.batch_size = n_critic_updates, batch_size
        # sampling
        self.n_workers = usable_cores() if n_workers is None else n_workers
        self.sampler_class, self.sampler_kwargs = sampler_class, sampler_kwargs or {}
        self.skipped_updates = 0
        self._phases: list[PhaseBatch] = []
        self._progress_bar: MetaProgressBarCallback | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        check_hyperparameters(hyperparameters_of(self, type(self).__init__))  # also what load(**kwargs) set
        self._setup_lr_schedule()
        if self.env is not None:
            check_waves(self.env, self.meta_batch_size)
            if self.derive_n_steps or not self.n_steps:
                self.n_steps = self.episodes_per_task * episode_limit(self.env)
            warn_unless_whole_episodes(self.n_steps, self.env)
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, use_sde=False, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        adaptation.check_policy(self.policy)
        self._actor_names = adaptation.actor_parameter_names(self.policy)
        self._adapted_names = adaptation.adapted_parameter_names(
            self._actor_names, self.adapted_tensors, self.adapt_log_std
        )
        self.log_inner_lr: th.Tensor | None = None
        if self.learn_inner_lr:  # a loaded model's values replace these (SB3's saved pytorch variables)
            self.log_inner_lr = adaptation.initial_log_step_sizes(
                self.inner_lr, self.num_inner_steps, len(self._adapted_names)
            ).to(self.device)
        if getattr(self, "_task_stream", None) is None:  # a loaded model keeps its stream
            self._task_stream = TaskStream(self.seed)
        self._sampler: Sampler | None = None  # built on first use: worker processes start then

    @property
    def sampler(self) -> Sampler:
        """The backend that collects meta-batches on the training env (:func:`~sb3_maml.sampling.training_sampler`)."""
        if self._sampler is None:
            if self.env is None:
                raise ValueError(NO_ENV)
            self._sampler = training_sampler(
                self.env, self.policy, self.n_workers, self.sampler_class, self.sampler_kwargs
            )
        return self._sampler

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; the sampler of the previous env is closed (a new one is built on first use)."""
        check_meta_vec_env(env)
        super().set_env(env, force_reset)
        check_waves(self.env, self.meta_batch_size)  # type: ignore[arg-type]
        if self.derive_n_steps:  # the new env's episodes, whole, as a model built on it would take them
            self.n_steps = self.episodes_per_task * episode_limit(self.env)  # type: ignore[arg-type]
        warn_unless_whole_episodes(self.n_steps, self.env)  # type: ignore[arg-type]
        if self._sampler is not None:
            self._sampler.close()
        self._sampler = None
        self._task_stream.forget_source()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_sampler", "_phases", "_progress_bar"]

    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer | None, n_rollout_steps: int
    ) -> bool:
        """Collect one meta-batch (pre-adaptation data, inner steps, post-adaptation data) into :attr:`phases`
        instead of SB3's single ``rollout_buffer``; False if a callback stopped training."""
        start = time.perf_counter()
        self._phases = []
        for phase in range(self.num_inner_steps + 1):
            callback.on_rollout_start()
            if phase == 0:  # after the callbacks, so that a checkpoint saved there precedes every draw
                tasks = self.sample_tasks()
                params = self.initial_parameters(len(tasks))
            try:
                rollouts = self.sampler.collect(
                    tasks, params, n_rollout_steps, self._step_hook(callback), self._task_stream.phase_seed()
                )
            except StopCollection:
                return False
            finally:
                callback.on_rollout_end()
            self._phases.append(self._phase_batch(rollouts))
            if phase < self.num_inner_steps:
                params = self._finite_or_previous(self._inner_step(params, self._phases[-1], phase), params)
        progress.record_collection(self.logger, self._phases, time.perf_counter() - start, self.sampler.restarts)
        return True

    def _step_hook(self, callback: BaseCallback) -> Any:
        def on_step(
            n_envs: int, infos: list[dict[str, Any]], dones: np.ndarray, rewards: np.ndarray, actions: np.ndarray
        ) -> bool:
            self.num_timesteps += n_envs
            self._update_info_buffer(infos, dones)
            step = {"infos": infos, "dones": dones, "rewards": rewards, "actions": actions, "n_envs": n_envs}
            callback.update_locals(step)  # the names SB3's collect_rollouts gives callbacks
            return bool(callback.on_step())

        return on_step

    def _phase_batch(self, rollouts: Rollouts) -> PhaseBatch:
        return make_phase_batch(
            rollouts, self.policy, self.baseline, self.gamma, self.gae_lambda, self.normalize_advantage
        )

    def _inner_step(self, params: Params, phase: PhaseBatch, step: int = 0) -> Params:
        """Inner step number ``step`` (from 0) per task on ``phase``, as the outer step takes it."""
        sizes = None if self.log_inner_lr is None else self.log_inner_lr.detach()
        args = (self.inner_lr, False, self._adapted_names, sizes, step, self.inner_objective)
        return adaptation.adapt_parameters(self.policy, params, [phase], *args)[0]

    def adapt(self, rollouts: Rollouts, params: Params | None = None, step: int = 0) -> Params:
        """One inner step per task on ``rollouts`` (collected with ``params``, default: the current policy), number
        ``step`` (0 for the first; learned sizes are per step): the tasks' parameters (:meth:`adapted_policy`)."""
        params = self.initial_parameters(rollouts.n_tasks) if params is None else params
        if self.learn_inner_lr:  # the learned sizes' columns follow the policy's order
            adaptation.check_policy_order(params, self._adapted_names)
        return self._finite_or_previous(self._inner_step(params, self._phase_batch(rollouts), step), params)

    def _finite_or_previous(self, adapted: Params, previous: Params) -> Params:
        """The adapted parameters, but the previous ones for tasks whose step is not finite (counted as skipped)."""
        params, bad = adaptation.finite_or_previous(adapted, previous)
        self._skipped(bad, f"{bad} task(s) got non-finite adapted parameters; they keep the previous ones")
        return params

    def _skipped(self, count: int, message: str) -> None:
        """Count ``count`` skipped updates (``train/skipped_updates``) and warn with ``message`` if there are any, at
        the line that called the public method (``adapt``, ``collect_rollouts``, ``train``) that skipped them."""
        if count:
            self.skipped_updates += count
            warnings.warn(message, RuntimeWarning, stacklevel=4)

    def train(self) -> None:
        """The outer TRPO step on the post-adaptation data, then the value-network fit."""
        if not self._phases:
            raise RuntimeError("train() needs a meta-batch: call collect_rollouts() (or learn()) first")
        start = time.perf_counter()
        self.policy.set_training_mode(True)
        # Sampler workers wait during the outer step: the learner may use their cores.
        threads = usable_cores() if self.sampler.parallel else th.get_num_threads()
        with torch_threads(threads):
            result = self.outer_step()
        value_loss = self._fit_value_function() if self.baseline == "value" else None
        self._n_updates += 1
        std = th.exp(self.policy.log_std).mean().item() if hasattr(self.policy, "log_std") else None
        sizes = self.inner_step_sizes if self.log_inner_lr is not None else None
        progress.record_train(self.logger, result, self.skipped_updates, value_loss, std, sizes, self._n_updates)
        self.logger.record("time/optimize_s", time.perf_counter() - start)
        self._phases = []  # frees the meta-batch; nothing in the policy holds a graph

    @property
    def phases(self) -> tuple[PhaseBatch, ...]:
        """The meta-batch collected last (a :class:`PhaseBatch` per phase): what :meth:`train` steps on, and frees."""
        return tuple(self._phases)

    def outer_step(self) -> OuterStepResult:
        """The trust-region step on :attr:`phases`: what :meth:`train` takes before fitting the value network."""
        result = trpo_outer_step(
            self.policy,
            self._actor_names,
            self._adapted_names,
            self._phases,
            inner_lr=self.inner_lr,
            second_order=not self.first_order,
            target_kl=self.target_kl,
            cg_max_steps=self.cg_max_steps,
            cg_damping=self.cg_damping,
            fisher_subsample=self.fisher_subsample,
            shrink=self.line_search_shrinking_factor,
            max_candidates=self.line_search_max_iter,
            log_step_sizes=self.log_inner_lr,
            inner_objective=self.inner_objective,
            inequality_coef=self.inequality_coef,
        )
        for count, message in result.skipped_updates():
            self._skipped(count, message)
        return result

    def _fit_value_function(self) -> float:
        self._update_learning_rate(self.policy.optimizer)
        loss, skipped = fit_value_network(
            self.policy, self._phases, self.n_critic_updates, self.batch_size, self._actor_names
        )
        self._skipped(skipped, f"skipped {skipped} value-network minibatches with a non-finite loss or gradient")
        return loss

    def learn(
        self: SelfMAMLTRPO,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MAMLTRPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMAMLTRPO:
        """Meta-train until ``total_timesteps`` env steps (every phase's) have been taken; default the paper's 300
        meta-iterations (18,000,000 at the paper's configuration).

        Each log row is one meta-iteration; ``time/iterations`` counts outer steps over the model's life. A callback
        ends it by returning False from ``on_step`` (the iteration is dropped) or by raising
        :class:`~sb3_maml.maml_trpo.progress.StopTraining` when an iteration starts (the state is then an
        uninterrupted run's). After an exception (Ctrl-C too) ``learn`` continues from the last complete iteration.
        """
        if self.env is None:
            raise ValueError(NO_ENV)
        if total_timesteps is None:
            total_timesteps = PAPER_ITERATIONS * self.steps_per_iteration
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        try:
            callback.on_training_start(locals(), globals())
            assert self.env is not None
            while self.num_timesteps < total_timesteps:
                try:
                    if not self.collect_rollouts(self.env, callback, None, self.n_steps):
                        break
                except StopTraining:  # a callback ended learn between two iterations
                    break
                self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
                self.train()
                if log_interval is not None and self._n_updates % log_interval == 0:
                    self.dump_logs(self._n_updates)
            callback.on_training_end()
        finally:
            if self._progress_bar is not None:
                self._progress_bar.close()
                self._progress_bar = None
            self._phases = []  # an interrupted iteration is dropped whole
        return self

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """SB3's, with :class:`~sb3_maml.maml_trpo.progress.MetaProgressBarCallback` as the progress bar."""
        if progress_bar:
            self._progress_bar = MetaProgressBarCallback()
            callback = with_progress_bar(callback, self._progress_bar)
        return super()._init_callback(callback, progress_bar=False)

    @property
    def actor_parameter_names(self) -> tuple[str, ...]:
        """The actor parameters (what the inner and outer steps move), in the policy's order."""
        return tuple(self._actor_names)

    @property
    def adapted_parameter_names(self) -> tuple[str, ...]:
        """The actor parameters the inner step adapts (all of them, ``log_std`` aside with ``adapt_log_std=False``)."""
        return tuple(self._adapted_names)

    @property
    def inner_step_sizes(self) -> list[dict[str, float]]:
        """Each inner step's sizes per adapted parameter (``inner_lr`` unless ``learn_inner_lr``; the multi-task
        control lists the one step it is evaluated after); steps past the trained ones use the last step's."""
        return step_sizes.step_sizes_by_name(
            self.log_inner_lr, self._adapted_names, self.inner_lr, reported_steps(self.num_inner_steps)
        )

    @property
    def iterations_done(self) -> int:
        """Meta-iterations completed (outer steps taken, accepted or not)."""
        return int(self._n_updates)

    @property
    def reported_steps(self) -> int:
        """The inner steps a model is evaluated, filmed and reported after by default: its ``num_inner_steps``, or 1
        for the multi-task control (:func:`~sb3_maml.maml_trpo.hyperparameters.reported_steps`)."""
        return reported_steps(self.num_inner_steps)

    @property
    def steps_per_iteration(self) -> int:
        """Env steps of one meta-iteration: ``meta_batch_size * n_steps * (num_inner_steps + 1)``."""
        return self.meta_batch_size * self.n_steps * (self.num_inner_steps + 1)

    def sample_tasks(self, n_tasks: int | None = None) -> list[Any]:
        """Draw tasks (default ``meta_batch_size``) from the training env's task distribution, from the model's own
        stream (:meth:`TaskStream.tasks <sb3_maml.maml_trpo.task_stream.TaskStream.tasks>`)."""
        assert self.env is not None, "the model has no env; pass one to load() or set_env()"
        return self._task_stream.tasks(n_tasks or self.meta_batch_size, self.env)

    def evaluation_seed(self, arm: str = "model") -> int:
        """The next evaluation seed of ``arm`` (``"model"`` or ``"untrained_baseline"``), from a stream of the
        model's own (:class:`~sb3_maml.maml_trpo.task_stream.TaskStream`): evaluating changes no training."""
        return self._task_stream.evaluation_seed(arm)

    def initial_parameters(self, n_tasks: int) -> Params:
        """The policy's current actor parameters, batched over ``n_tasks`` tasks (what each task adapts from)."""
        return adaptation.batch_parameters(adaptation.actor_parameters(self.policy, self._actor_names), n_tasks)

    def adapted_policy(self, params: Params, task_index: int = 0) -> ActorCriticPolicy:
        """A copy of the policy with one task's adapted ``params`` (batched over tasks, as :meth:`adapt` gives them):
        ``predict`` works on it as usual."""
        return adaptation.adapted_policy(self.policy, {name: p[task_index] for name, p in params.items()})

    def reinitialise(self, seed: int) -> None:
        """Rebuild the networks as at construction from ``seed``, keeping the task stream: an untrained baseline."""
        self.seed = seed
        self._setup_model()

    def collect_meta_batch(self, callback: MaybeCallback = None) -> tuple[PhaseBatch, ...]:
        """Collect one meta-batch outside :meth:`learn`, set up as ``learn`` sets it up (to inspect it, or to time
        :meth:`train` on it); returns the phases :meth:`train` steps on (empty if a callback stopped it)."""
        assert self.env is not None, "the model has no env; pass one to load() or set_env()"
        _, callback = self._setup_learn(self.steps_per_iteration, callback, reset_num_timesteps=False)
        if not self.collect_rollouts(self.env, callback, None, self.n_steps):
            self._phases = []
        return tuple(self._phases)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return state_dicts, [*variables, step_sizes.VARIABLE] if self.log_inner_lr is not None else variables

    def get_parameters(self) -> dict[str, dict]:
        """SB3's ``get_parameters``, with learned inner step sizes as ``{"log_inner_lr": {"log_inner_lr": t}}``."""
        return persistence.with_step_sizes(super().get_parameters(), self.log_inner_lr)

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, Any],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """SB3's ``set_parameters``, restoring learned inner step sizes too (a saved PyTorch variable, as SAC's
        ``log_ent_coef``, which SB3 leaves out), checked first: a refused source changes nothing.

        :raises ValueError: for learned step sizes into a model with a fixed ``inner_lr``, or of another shape."""
        saved, given = persistence.split_parameters(load_path_or_dict, device)
        step_sizes.check_fit(saved, self.log_inner_lr, self.inner_lr)
        super().set_parameters(given, exact_match, device)
        if saved is not None and self.log_inner_lr is not None:
            self.log_inner_lr.data = saved.detach().to(self.log_inner_lr.device).clone()

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude: Any = None, include: Any = None) -> None:
        """SB3's ``save``, plus the random states training draws from: a loaded model goes on as this one would."""
        with persistence.rng_states_saved_with(self):
            super().save(path, exclude, include)

    @classmethod
    def load(
        cls: type[SelfMAMLTRPO],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfMAMLTRPO:
        """SB3's ``load``, with a clear error for a damaged file and ``env`` also a registered id; the random states
        it was saved with are restored (SB3's load reseeds them)."""
        persistence.refuse_a_fixed_step_for_learned_sizes(path, kwargs)
        if "n_steps" in kwargs:  # as the constructor takes it: None follows the env's episode limit
            kwargs["derive_n_steps"] = kwargs["n_steps"] is None
        model = load_intact(
            super().load, path, given_meta_env(env), device, custom_objects, print_system_info, force_reset, **kwargs
        )
        step_sizes.check_shape(model.log_inner_lr, model.num_inner_steps, len(model._adapted_names), path)
        persistence.restore_rng_states_saved_with(model)
        return model
