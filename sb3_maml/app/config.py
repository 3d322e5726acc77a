"""A run's configuration: :class:`ExperimentConfig` (everything that decides a run; its ``MAMLTRPO`` arguments come
from ``MAMLTRPO``'s signature), the named configurations (:data:`CONFIGS`) and presets (:data:`PRESETS`,
``--preset``), and how a run samples (:class:`Sampling`, which never changes its results)."""

from __future__ import annotations

import dataclasses
import inspect
import logging
from dataclasses import dataclass
from typing import Any

from ml10_gym import TEST_TASKS, check_episode_limit
from ml10_gym import env_ids as ml10_env_ids
from ml10_gym.tasks import check_family
from sb3_maml.common.adaptation import ADAPTED_TENSORS, INNER_OBJECTIVES
from sb3_maml.common.baselines import BASELINES, Baseline
from sb3_maml.common.validation import check_int
from sb3_maml.evaluation.protocols import PROTOCOLS
from sb3_maml.maml_trpo import MAMLTRPO
from sb3_maml.maml_trpo.hyperparameters import PAPER_POLICY_KWARGS, reported_steps
from sb3_maml.sampling import ProcessSampler, RaySampler, usable_cores

logger = logging.getLogger(__name__)


PRESETS: dict[str, dict[str, Any]] = {
    # Exactly the paper's configuration (the default): nothing changes.
    "paper": {},
    # The linear baseline won the baseline comparison of issue 13 at 40 paper iterations, 2 seeds
    # (docs/runs/2026-12-14-baseline-comparison-40-iterations/results.md). Over it, two meta-trained inner steps with
    # learned per-step sizes had the larger training-task gain at 120 iterations, by the rule written down before
    # (docs/runs/2026-12-17-tuned-study/README.md; the arms in docs/runs/2026-12-17-levers-40-iterations/results.md).
    "tuned": {"baseline": "linear", "num_inner_steps": 2, "learn_inner_lr": True},
}
# The multi-task control of the tuned preset (issue 21): the same policy, baseline and outer TRPO step on the tasks'
# data, without an inner step. It follows the tuned preset. Its final evaluation goes through the same 0-3 inner
# steps as MAML's (of the fixed inner_lr: it has no learned sizes); during training it is reported after
# reported_steps(0) = 1 step, where the tuned preset's curves are after its 2 trained steps.
PRESETS["multitask"] = {**PRESETS["tuned"], "num_inner_steps": 0, "learn_inner_lr": False}
# Meta-World+'s MAML-TRPO on ML10 (McLean et al. 2025), read from rainx0r/metaworld-algorithms
# (examples/meta_learning/maml_trpo_ml10.py and the defaults it inherits; docs/guide/metaworld_plus.md lists each
# value with its source and what differs): 500-step episodes, 20M env steps (100 iterations of 20 tasks x 10
# episodes x 2 phases), a 2x512 tanh Gaussian policy with a Xavier-uniform actor, one SGD inner step whose 0.1
# applies to the mean over the meta-batch's tasks and steps (0.1 / 20 per task), the linear feature baseline,
# advantages divided by their variance, gamma 0.99, GAE lambda 1; evaluated by their protocol, acting with the mean,
# on 40 goals per held-out family, and by Metaworld's own evaluator as they ran it.
PRESETS["metaworld_plus"] = {
    "max_episode_steps": 500,
    "iterations": 100,
    "meta_batch_size": 20,
    "episodes_per_task": 10,
    "inner_lr": 0.1 / 20,
    "num_inner_steps": 1,
    "baseline": "linear",
    "policy": "XavierMlpPolicy",
    "policy_net": (512, 512),
    "normalize_advantage": "variance",
    "protocol": "metaworld_plus",
    "deterministic_eval": True,
    "final_num_inner_steps": 1,
    "final_test_tasks": 200,
    "metaworld_evaluator": True,
}
"""Named changes applied over a base configuration (``CONFIGS``) by ``--preset``."""


RENAMED_FIELDS = {"eval_episodes": "eval_episodes_per_step", "final_adaptation_steps": "final_num_inner_steps"}
"""Fields that records written before 2026-12-22 name otherwise: since then, the names of ``evaluate_adaptation``'s
arguments (``episodes_per_step``, ``num_inner_steps``), one name per idea."""


def with_current_names(record: dict[str, Any]) -> dict[str, Any]:
    """A recorded configuration (``config.json``'s ``"config"``) with its fields under today's names
    (:data:`RENAMED_FIELDS`).

    >>> with_current_names({"eval_episodes": 10, "iterations": 300})
    {'eval_episodes_per_step': 10, 'iterations': 300}
    """
    return {RENAMED_FIELDS.get(name, name): value for name, value in record.items()}


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that decides a run. The defaults are the paper's configuration."""

    env: str = "ML10-train-v0"
    eval_env: str = "ML10-test-v0"
    iterations: int = 300
    meta_batch_size: int = 20
    episodes_per_task: int = 10
    max_episode_steps: int = 150
    inner_lr: float = 0.1
    num_inner_steps: int = 1
    """Inner steps in training (0: the multi-task control, evaluated after ``reported_steps`` steps)."""
    learn_inner_lr: bool = False
    """Meta-learn a step size per adapted tensor and inner step (``MAMLTRPO(learn_inner_lr=True)``)."""
    adapt_log_std: bool = True
    """Whether the inner step adapts the Gaussian's ``log_std``."""
    inner_objective: str = "reinforce"
    """The inner loss the outer step differentiates through: ``"reinforce"`` or ProMP's ``"lvc"``
    (:data:`~sb3_maml.common.adaptation.INNER_OBJECTIVES`)."""
    adapted_tensors: str = "all"
    """Which actor tensors the inner step adapts: ``"all"``, ``"head"`` (ANIL) or ``"body"`` (BOIL)."""
    inequality_coef: float = 0.0
    """TAML's inequality penalty on the spread of the pre-update per-task returns (0: none)."""
    target_kl: float = 0.01
    fisher_subsample: int = 1
    """The outer step's Fisher-vector products on every k-th post-adaptation sample (1: all, the paper's)."""
    first_order: bool = False
    baseline: Baseline = "value"
    policy: str = "MlpPolicy"
    """The policy's alias (``MAMLTRPO.policy_aliases``): ``"MlpPolicy"`` (SB3's, orthogonal initialisation) or
    ``"XavierMlpPolicy"`` (Xavier-uniform actor, Meta-World+'s)."""
    policy_net: tuple[int, ...] = (100, 100)
    """The policy MLP's hidden sizes (tanh); the value network stays (32, 32)."""
    normalize_advantage: bool | str = True
    """Per-task advantage normalisation: True by the std, ``"variance"`` by the variance (Meta-World+'s), False none."""
    eval_freq: int = 10
    eval_tasks: int = 10
    eval_episodes_per_step: int = 10
    final_num_inner_steps: int = 3
    final_test_tasks: int = 20
    final_train_tasks: int = 20
    checkpoint_freq: int = 10
    deterministic_eval: bool = False
    """Evaluations report episodes acting with the adapted policies' means instead of the sampled ones
    (False: the paper's protocol; see :func:`~sb3_maml.evaluation.evaluate_adaptation`)."""
    checkpoint_choice: bool = False
    """After the final evaluation, also evaluate the checkpoint with the largest training-task gap of the run's second
    half (:data:`~sb3_maml.app.reporting.training_gap.CHECKPOINT_RULE`: training tasks only), the same way, into
    ``chosen-checkpoint/``; it changes no training."""
    metaworld_evaluator: bool = False
    """After training, also score the final model with Metaworld's own ``metalearning_evaluation`` as Meta-World+ ran
    it (:mod:`sb3_maml.app.metaworld_evaluator`), into ``metaworld_evaluation.json``, shown beside the final
    evaluation's numbers; it changes no training."""
    protocol: str = "ours"
    """The final evaluation's protocol: ``"ours"`` or ``"metaworld_plus"`` (see
    :func:`~sb3_maml.evaluation.evaluate_adaptation`); evaluations during training always use ``"ours"``."""
    preset: str = "paper"
    """The preset (:data:`PRESETS`) the configuration was built from; recorded in config.json and results.json."""
    video_families: tuple[str, ...] = TEST_TASKS
    """The families whose adaptation video ``reproduce`` renders at the end (:func:`adaptation_videos`); it does
    not change the results. The smoke configuration renders one: rendering is most of a smoke run's time."""

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> ExperimentConfig:
        """The configuration that a ``config.json`` or ``study_config.json`` recorded.

        Fields added since it was written take their defaults and renamed ones are read under today's names
        (:func:`with_current_names`), so that runs and studies started by an earlier version are resumed, continued
        and aggregated as the configuration they were.

        >>> ExperimentConfig.from_record({"iterations": 5}) == dataclasses.replace(CONFIGS["paper"], iterations=5)
        True

        :raises ValueError: naming the fields this version does not know (a record of a later version), or a
            recorded value that is out of range.
        """
        record = with_current_names(record)
        unknown = sorted(set(record) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(
                f"the recorded configuration has field(s) {', '.join(map(repr, unknown))} that this version of "
                "sb3_maml does not know (was it written by a later version?); known fields: "
                f"{', '.join(f.name for f in dataclasses.fields(cls))}"
            )
        return cls(**record)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.type == "int":  # the annotation's text (postponed annotations)
                check_int(f.name, getattr(self, f.name), minimum=0 if f.name == "num_inner_steps" else 1)
        for name in ("inner_lr", "target_kl"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be a number > 0, got {getattr(self, name)!r}")
        for name, allowed in (("inner_objective", INNER_OBJECTIVES), ("adapted_tensors", ADAPTED_TENSORS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {getattr(self, name)!r}")
        if not self.inequality_coef >= 0:
            raise ValueError(f"inequality_coef must be a number >= 0, got {self.inequality_coef!r}")
        if self.baseline not in BASELINES:
            raise ValueError(f"baseline must be one of {', '.join(map(repr, BASELINES))}, got {self.baseline!r}")
        if self.learn_inner_lr and self.num_inner_steps == 0:
            raise ValueError("learn_inner_lr needs num_inner_steps >= 1 (0 inner steps: nothing to learn)")
        if {self.env, self.eval_env} & set(ml10_env_ids()):  # Metaworld's horizon; a user's meta-env has its own
            check_episode_limit(self.max_episode_steps)
        if self.metaworld_evaluator and self.eval_env not in ml10_env_ids():
            raise ValueError(
                "metaworld_evaluator scores the model on Metaworld's own ML10 held-out split: it needs an ML10 "
                f"eval_env (one of {', '.join(ml10_env_ids())}), got {self.eval_env!r}"
            )
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {', '.join(map(repr, PROTOCOLS))}, got {self.protocol!r}")
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(map(repr, PRESETS))}, got {self.preset!r}")
        if self.policy not in MAMLTRPO.policy_aliases:
            raise ValueError(
                f"policy must be one of {', '.join(map(repr, MAMLTRPO.policy_aliases))}, got {self.policy!r}"
            )
        if isinstance(self.policy_net, str) or not all(isinstance(n, int) and n >= 1 for n in self.policy_net):
            raise ValueError(
                f"policy_net must be hidden sizes (integers >= 1), e.g. (512, 512), got {self.policy_net!r}"
            )
        object.__setattr__(self, "policy_net", tuple(self.policy_net))  # json: a list
        if self.normalize_advantage not in (True, False, "variance"):
            raise ValueError(f"normalize_advantage must be True, 'variance' or False, got {self.normalize_advantage!r}")
        if isinstance(self.video_families, str):
            raise TypeError(f"video_families must be a sequence of family names, got {self.video_families!r}")
        object.__setattr__(self, "video_families", tuple(check_family(f) for f in self.video_families))  # json: a list

    @property
    def reported_steps(self) -> int:
        """The inner steps after which a run's success is reported and evaluated during training: the trained
        ``num_inner_steps``, or 1 for the multi-task control (which trains with none)."""
        return reported_steps(self.num_inner_steps)

    def model_kwargs(self) -> dict[str, Any]:
        """The fields that are also ``MAMLTRPO``'s arguments, by name (the one list is ``MAMLTRPO``'s signature), but
        ``env`` and ``policy`` (the experiment passes them first), and ``policy_kwargs`` from ``policy_net``.

        >>> sorted(CONFIGS["paper"].model_kwargs())[:4]
        ['adapt_log_std', 'adapted_tensors', 'baseline', 'episodes_per_task']
        """
        accepted = set(inspect.signature(MAMLTRPO.__init__).parameters) - {"env", "policy"}
        kwargs = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name in accepted}
        value_net = PAPER_POLICY_KWARGS["net_arch"]["vf"]
        return {**kwargs, "policy_kwargs": {"net_arch": {"pi": list(self.policy_net), "vf": list(value_net)}}}


SAMPLERS = ("auto", "process", "ray")
"""Sampling backends of ``--sampler``: ``auto`` (worker processes with more than one worker, else in-process),
``process`` (worker processes, also with one) and ``ray`` (:class:`~sb3_maml.sampling.RaySampler`)."""


@dataclass(frozen=True)
class Sampling:
    """How a run collects its meta-batches. It never changes a run's results (every backend gives the same
    rollouts for a seed), so it is not part of :class:`ExperimentConfig` and may change on a resume.

    :param backend: one of :data:`SAMPLERS`.
    :param n_workers: worker processes or Ray actors (default: the usable cores).
    :param ray_address: with ``backend="ray"``: None starts a local Ray, ``"auto"`` or ``"ray://host:port"`` joins
        a cluster.
    """

    backend: str = "auto"
    n_workers: int | None = None
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.backend not in SAMPLERS:
            raise ValueError(f"sampler must be one of {', '.join(SAMPLERS)}, got {self.backend!r}")
        if self.n_workers is not None:
            check_int("n_workers", self.n_workers)
        if self.ray_address is not None and self.backend != "ray":
            raise ValueError(f"a Ray address is for the ray sampler; got --ray-address with {self.backend!r}")

    def model_kwargs(self) -> dict[str, Any]:
        """The ``MAMLTRPO`` arguments that select this backend."""
        kwargs: dict[str, Any] = {"n_workers": self.n_workers, "sampler_class": None, "sampler_kwargs": None}
        if self.backend == "process":
            kwargs["sampler_class"] = ProcessSampler
        elif self.backend == "ray":
            kwargs["sampler_class"], kwargs["sampler_kwargs"] = RaySampler, {"address": self.ray_address}
        return kwargs

    def apply(self, model: MAMLTRPO) -> None:
        """Make a loaded model sample this way (before its sampler is built)."""
        kwargs = self.model_kwargs()
        model.n_workers = usable_cores() if kwargs["n_workers"] is None else kwargs["n_workers"]
        model.sampler_class, model.sampler_kwargs = kwargs["sampler_class"], kwargs["sampler_kwargs"] or {}


CONFIGS: dict[str, ExperimentConfig] = {
    "paper": ExperimentConfig(),
    # The same pipeline on a budget of a few minutes on 2 cores: every family, tiny episodes.
    "smoke": ExperimentConfig(
        iterations=2,
        meta_batch_size=10,
        episodes_per_task=1,
        max_episode_steps=20,
        eval_freq=1,
        eval_tasks=5,
        eval_episodes_per_step=1,
        final_test_tasks=5,
        final_train_tasks=10,
        checkpoint_freq=1,
        video_families=("door-close",),
    ),
}


def with_preset(config: ExperimentConfig, preset: str) -> ExperimentConfig:
    """``config`` with the fields of ``PRESETS[preset]`` replaced, and the preset's name recorded.

    :raises ValueError: for an unknown preset, naming the allowed ones.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(map(repr, PRESETS))}, got {preset!r}")
    return dataclasses.replace(config, preset=preset, **PRESETS[preset])
