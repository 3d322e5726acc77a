"""Metaworld's own evaluator on a model, as Meta-World+ ran it: the second number beside the project's.

:func:`metaworld_evaluation` scores a meta-trained model with ``metaworld.evaluation.metalearning_evaluation``
through :class:`~sb3_maml.evaluation.metaworld_agent.MetaWorldAgent` (the real client), on the vector env and
settings of Meta-World+'s ML10 runs (``rainx0r/metaworld-algorithms``, ``envs/metaworld.py``: ``spawn_test`` and
``evaluate_metalearning``): ``gym.make_vec("Meta-World/ML10-test", meta_batch_size=20, total_tasks_per_cls=40,
terminate_on_success=True)``, ``5 * 40 // 20 = 10`` evaluations, each adapting on 10 sampled episodes per env and
then counting the first 3 episodes to end per family, acting with the adapted mean. Its counting is not the
project's (``sb3_maml.evaluation.protocols``): the 4 envs of a family pool their episodes and an env that
succeeds early resets and counts again, so its rates come out higher for the same model. ``metaworld_evaluation.json``
records both what it counted and its settings, and ``results.md`` shows it beside the project's number.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch as th

from ml10_gym.tasks import GOALS_PER_FAMILY, SPLITS, check_family
from sb3_maml.app.run_directory import METAWORLD_EVALUATION
from sb3_maml.common.files import write_json_atomic
from sb3_maml.common.global_state import preserved_global_rngs
from sb3_maml.common.validation import check_int
from sb3_maml.maml_trpo.hyperparameters import reported_steps

if TYPE_CHECKING:
    from sb3_maml.maml_trpo import MAMLTRPO

logger = logging.getLogger(__name__)

METAWORLD_ENVS = {"test": "Meta-World/ML10-test", "train": "Meta-World/ML10-train"}
"""Metaworld's vector env of each ML10 split (its families are ``ml10_gym.tasks.SPLITS``')."""

OUR_ENVS = {"test": "ML10-test-v0", "train": "ML10-train-v0"}
"""``ml10_gym``'s meta-env of each split: a model that acts there acts in Metaworld's."""


@dataclasses.dataclass(frozen=True)
class EvaluatorSettings:
    """How Metaworld's evaluator is run; the defaults are Meta-World+'s for ML10's held-out split."""

    meta_batch_size: int = 20
    """Envs of the vector env, split evenly over the families (4 per held-out family)."""
    goals_per_family: int = 40
    """Goals per family the vector env cycles through (``total_tasks_per_cls``)."""
    adaptation_episodes: int = 10
    """Sampled episodes per env before each inner step."""
    evaluation_episodes: int = 3
    """Episodes per family counted after the steps (the first to end, pooled over the family's envs)."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            check_int(field.name, getattr(self, field.name), minimum=1)

    def num_evals(self, families: int) -> int:
        """Evaluations of the whole vector env, so that every goal is adapted to once (Meta-World+'s count).

        :raises ValueError: if the envs do not split evenly over the families, or a family's goals over its envs.

        >>> EvaluatorSettings().num_evals(5)
        10
        """
        if self.meta_batch_size % families:
            raise ValueError(
                f"meta_batch_size must be a multiple of the split's {families} families (its envs are split evenly "
                f"over them), got {self.meta_batch_size}"
            )
        envs = self.meta_batch_size // families
        if self.goals_per_family > GOALS_PER_FAMILY or self.goals_per_family % envs:
            raise ValueError(
                f"goals_per_family must be at most {GOALS_PER_FAMILY} and a multiple of the {envs} envs per family "
                f"(each env cycles through its share), got {self.goals_per_family}"
            )
        return max(1, families * self.goals_per_family // self.meta_batch_size)


META_WORLD_PLUS = EvaluatorSettings()
"""Meta-World+'s settings for ML10 (``envs/metaworld.py``: ``meta_batch_size``, ``total_goals_per_task_test``,
``evaluation_adaptation_episodes``, ``evaluation_num_episodes``): what ``metaworld_evaluator`` and
``ml10-maml evaluate --metaworld-evaluator`` run."""


def metaworld_evaluation(
    model: MAMLTRPO,
    max_episode_steps: int,
    seed: int = 0,
    split: str = "test",
    settings: EvaluatorSettings | None = None,
    deterministic: bool = True,
) -> dict[str, Any]:
    """Score ``model`` with Metaworld's ``metalearning_evaluation`` after its trained inner steps (one for a model
    trained without inner steps, the multi-task control); return the record ``metaworld_evaluation.json`` holds.

    :param split: ``"test"`` (the held-out families, Meta-World+'s number) or ``"train"``.
    :param settings: how many envs, goals and episodes (default :data:`META_WORLD_PLUS`).
    :param deterministic: count episodes acting with the adapted policies' means (Meta-World+'s) or sampled ones.
    """
    import gymnasium as gym
    from metaworld.evaluation import metalearning_evaluation

    from sb3_maml.evaluation.metaworld_agent import MetaWorldAgent

    if split not in METAWORLD_ENVS:
        raise ValueError(f"split must be one of {sorted(METAWORLD_ENVS)}, got {split!r}")
    env_id, families = METAWORLD_ENVS[split], len(SPLITS[split])
    settings = META_WORLD_PLUS if settings is None else settings
    num_evals = settings.num_evals(families)
    adaptation_steps = reported_steps(model.num_inner_steps)
    envs = gym.make_vec(
        env_id,
        seed=seed,
        vector_strategy="sync",
        max_episode_steps=max_episode_steps,
        meta_batch_size=settings.meta_batch_size,
        total_tasks_per_cls=settings.goals_per_family,
        terminate_on_success=True,
    )
    logger.info(
        "Metaworld's evaluator on %s: %d evaluations of %d envs, %d inner step(s)",
        env_id,
        num_evals,
        settings.meta_batch_size,
        adaptation_steps,
    )
    try:
        with preserved_global_rngs():  # the agent samples from torch's generator: seeded here, training's kept
            th.manual_seed(seed)
            success, mean_return, per_family = metalearning_evaluation(
                MetaWorldAgent(model, deterministic=deterministic),
                envs,
                num_evals=num_evals,
                adaptation_steps=adaptation_steps,
                adaptation_episodes=settings.adaptation_episodes,
                evaluation_episodes=settings.evaluation_episodes,
            )
    finally:
        envs.close()
    return {
        "evaluator": "metaworld.evaluation.metalearning_evaluation",
        "env": env_id,
        "split": split,
        "success": float(success),
        "mean_return": float(mean_return),
        "success_by_family": {check_family(name): float(rate) for name, rate in sorted(per_family.items())},
        "iterations": model.iterations_done,
        "adaptation_steps": adaptation_steps,
        "inner_lr": None if model.learn_inner_lr else model.inner_lr,  # None: the learned per-step sizes
        "num_evals": num_evals,
        "max_episode_steps": max_episode_steps,
        "seed": seed,
        "deterministic": deterministic,
        **dataclasses.asdict(settings),
        "counts": (
            f"per family, the first {settings.evaluation_episodes} episodes to end over its "
            f"{settings.meta_batch_size // families} envs (an env that succeeds resets and may count again), "
            f"averaged over {num_evals} evaluations"
        ),
    }


def is_current(out: Path, model: MAMLTRPO) -> bool:
    """Whether ``out`` holds Metaworld's evaluator's record of ``model`` as trained now (a run resumed to more
    iterations after it was scored is scored again)."""
    path = Path(out) / METAWORLD_EVALUATION
    return path.is_file() and json.loads(path.read_text()).get("iterations") == model.iterations_done


def write_metaworld_evaluation(
    model: MAMLTRPO,
    out: Path,
    max_episode_steps: int,
    seed: int,
    settings: EvaluatorSettings | None = None,
) -> dict[str, Any]:
    """:func:`metaworld_evaluation` on the held-out split, written to ``out/metaworld_evaluation.json``."""
    record = metaworld_evaluation(model, max_episode_steps, seed, settings=settings)
    write_json_atomic(Path(out) / METAWORLD_EVALUATION, record)
    logger.info("Metaworld's evaluator: held-out success %.1f%%", 100 * record["success"])
    return record
