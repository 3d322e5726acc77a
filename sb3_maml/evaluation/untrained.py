"""The paper's untrained baseline: the same architecture and adaptation from a fresh actor initialisation, with the
meta-trained critic (:func:`untrained_model`, :func:`evaluate_untrained`)."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.vec_env import VecEnv

from sb3_maml.common.global_state import preserved_global_rngs
from sb3_maml.evaluation.evaluate import evaluate_adaptation, seed_or_next
from sb3_maml.evaluation.result import AdaptationResult

if TYPE_CHECKING:
    from sb3_maml.maml_trpo import MAMLTRPO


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
        clone.reinitialise(init_seed)  # a new policy of the same architecture
    if keep_value_network:
        actor = set(model.actor_parameter_names)
        trained = dict(model.policy.named_parameters())
        with th.no_grad():
            for name, param in clone.policy.named_parameters():
                if name not in actor:
                    param.copy_(trained[name])
    return clone


def _init_seed(model: MAMLTRPO, init_seed: int | None) -> int:
    return (model.seed if model.seed is not None else 0) if init_seed is None else init_seed


def describe_untrained(model: MAMLTRPO, init_seed: int | None = None, keep_value_network: bool = True) -> str:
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
        f"seed {seed}{start}, adapted with MAML's inner step at the fixed inner_lr={model.inner_lr} (learned step "
        "sizes, if any, are meta-parameters and are not kept) on the same tasks, "
        f"episodes and seeds; {critic}"
    )


def evaluate_untrained(
    model: MAMLTRPO,
    env: gym.Env | VecEnv | str,
    init_seed: int | None = None,
    keep_value_network: bool = True,
    **kwargs: Any,
) -> AdaptationResult:
    """:func:`evaluate_adaptation` of :func:`untrained_model`: same architecture, same adaptation, same critic.

    The result's ``extra["untrained_baseline"]`` says what the untrained model is (:func:`describe_untrained`).
    With ``seed=None``, the n-th such evaluation of ``model`` uses the seed of its n-th seed-less
    :func:`evaluate_adaptation` (:func:`~sb3_maml.evaluation.evaluate.seed_or_next`): evaluated in turn, both arms
    get the same tasks.
    """
    if "seed" in kwargs:
        kwargs = {**kwargs, "seed": seed_or_next(model, kwargs["seed"], "untrained_baseline")}
    result = evaluate_adaptation(untrained_model(model, init_seed, keep_value_network), env, **kwargs)
    result.extra["untrained_baseline"] = describe_untrained(model, init_seed, keep_value_network)
    return result
