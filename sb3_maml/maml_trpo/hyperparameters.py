"""MAMLTRPO's paper defaults that are not plain argument defaults, and its argument checks: run before anything is
built, saying what is allowed."""

from __future__ import annotations

from typing import Any

import numpy as np
from torch import nn

from sb3_maml.common.adaptation import ADAPTED_TENSORS, INNER_OBJECTIVES
from sb3_maml.common.baselines import BASELINES
from sb3_maml.common.validation import check_int

PAPER_ITERATIONS = 300
"""Meta-iterations of the paper's experiment: ``learn()``'s default budget."""

PAPER_POLICY_KWARGS: dict[str, Any] = {
    "net_arch": {"pi": [100, 100], "vf": [32, 32]},
    "activation_fn": nn.Tanh,
}
"""The paper's networks: (100, 100) tanh Gaussian policy, learned diagonal std; (32, 32) tanh value MLP."""


UNUSED_ON_POLICY_ARGUMENTS: dict[str, Any] = {
    "ent_coef": 0.0,
    "vf_coef": 0.0,
    "max_grad_norm": 0.0,
    "use_sde": False,
    "sde_sample_freq": -1,
}
"""SB3's ``OnPolicyAlgorithm`` arguments that MAML-TRPO has no use for (no entropy bonus, no joint loss, no gradient
clipping, no gSDE): what ``MAMLTRPO`` passes for them."""

SHARED_ON_POLICY_ARGUMENTS = (
    "learning_rate",
    "gamma",
    "gae_lambda",
    "stats_window_size",
    "tensorboard_log",
    "verbose",
    "seed",
    "device",
)
"""``MAMLTRPO``'s arguments that mean what they mean to SB3's ``OnPolicyAlgorithm``, and are handed to it as given."""


def on_policy_arguments(args: dict[str, Any], spaces: tuple[type, ...]) -> dict[str, Any]:
    """What ``MAMLTRPO`` hands SB3's ``OnPolicyAlgorithm.__init__`` besides the policy and the env, from its own
    arguments ``args``: the shared ones as given, ``policy_kwargs`` over the paper's networks, ``n_steps`` 0 when it is
    to come from the env's episode limit, the unused ones, and no networks yet (``_setup_model`` builds them).

    >>> args = {**dict.fromkeys(SHARED_ON_POLICY_ARGUMENTS), "n_steps": None, "policy_kwargs": {"net_arch": [8]}}
    >>> given = on_policy_arguments(args, ())
    >>> given["policy_kwargs"]["net_arch"], given["policy_kwargs"]["activation_fn"].__name__, given["n_steps"]
    ([8], 'Tanh', 0)
    """
    return {
        **{name: args[name] for name in SHARED_ON_POLICY_ARGUMENTS},
        **UNUSED_ON_POLICY_ARGUMENTS,
        "n_steps": args["n_steps"] or 0,
        "policy_kwargs": {**PAPER_POLICY_KWARGS, **(args["policy_kwargs"] or {})},
        "supported_action_spaces": spaces,
        "_init_setup_model": False,
    }


def reported_steps(num_inner_steps: int) -> int:
    """The inner steps after which a model trained with ``num_inner_steps`` is evaluated, filmed and reported by
    default: the trained ones, or 1 for the multi-task control (trained with none).

    >>> reported_steps(0), reported_steps(2)
    (1, 2)
    """
    return max(1, num_inner_steps)


def check_hyperparameters(args: dict[str, Any]) -> None:
    """Refuse out-of-range hyperparameters before anything is built, saying what is allowed."""
    positive_ints = (
        "meta_batch_size",
        "episodes_per_task",
        "cg_max_steps",
        "fisher_subsample",
        "line_search_max_iter",
        "batch_size",
    )
    for name in positive_ints:
        check_int(name, args[name])
    check_int("n_steps", args["n_steps"], none="from the env's episode limit")
    check_int("n_critic_updates", args["n_critic_updates"], minimum=0)
    check_int("num_inner_steps", args["num_inner_steps"], minimum=0)
    if args["learn_inner_lr"] and args["num_inner_steps"] == 0:
        raise ValueError(
            "learn_inner_lr=True needs num_inner_steps >= 1: with 0 inner steps (the multi-task control) "
            "there is no step size to learn"
        )
    for name in ("inner_lr", "target_kl"):
        if not (isinstance(args[name], (int, float)) and np.isfinite(args[name]) and args[name] > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {args[name]!r}")
    if not (isinstance(args["cg_damping"], (int, float)) and args["cg_damping"] >= 0):
        raise ValueError(f"cg_damping must be a number >= 0, got {args['cg_damping']!r}")
    if not 0 < args["line_search_shrinking_factor"] < 1:
        raise ValueError(
            f"line_search_shrinking_factor must be in (0, 1), got {args['line_search_shrinking_factor']!r}"
        )
    for name in ("gamma", "gae_lambda"):
        if not 0 <= args[name] <= 1:
            raise ValueError(f"{name} must be in [0, 1], got {args[name]!r}")
    if args["baseline"] not in BASELINES:
        raise ValueError(f"baseline must be one of {', '.join(map(repr, BASELINES))}, got {args['baseline']!r}")
    if args["inner_objective"] not in INNER_OBJECTIVES:
        raise ValueError(
            f"inner_objective must be one of {', '.join(map(repr, INNER_OBJECTIVES))}, got {args['inner_objective']!r}"
        )
    if args["adapted_tensors"] not in ADAPTED_TENSORS:
        raise ValueError(
            f"adapted_tensors must be one of {', '.join(map(repr, ADAPTED_TENSORS))}, got {args['adapted_tensors']!r}"
        )
    if not (isinstance(args["inequality_coef"], (int, float)) and np.isfinite(args["inequality_coef"])):
        raise ValueError(f"inequality_coef must be a finite number >= 0, got {args['inequality_coef']!r}")
    if args["inequality_coef"] < 0:
        raise ValueError(f"inequality_coef must be a finite number >= 0, got {args['inequality_coef']!r}")
    if args["normalize_advantage"] not in (True, False, "variance"):
        raise ValueError(
            f"normalize_advantage must be True (by the std), 'variance' or False, got {args['normalize_advantage']!r}"
        )
    check_int("n_workers", args["n_workers"], none="all usable cores")
    if args["use_sde"]:
        raise ValueError("use_sde=True is not supported by MAML-TRPO: the inner step adapts a plain Gaussian policy")
