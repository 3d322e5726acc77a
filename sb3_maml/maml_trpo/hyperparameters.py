"""MAMLTRPO's paper defaults that are not plain argument defaults, and its argument checks: run before anything is
built, saying what is allowed."""

from __future__ import annotations

from typing import Any

import numpy as np
from torch import nn

from sb3_maml.baselines import BASELINES

PAPER_ITERATIONS = 300
"""Meta-iterations of the paper's experiment: ``learn()``'s default budget."""

PAPER_POLICY_KWARGS: dict[str, Any] = {
    "net_arch": {"pi": [100, 100], "vf": [32, 32]},
    "activation_fn": nn.Tanh,
}
"""The paper's networks: (100, 100) tanh Gaussian policy, learned diagonal std; (32, 32) tanh value MLP."""


def check_hyperparameters(args: dict[str, Any]) -> None:
    """Refuse out-of-range hyperparameters before anything is built, saying what is allowed."""
    positive_ints = (
        "meta_batch_size",
        "episodes_per_task",
        "num_inner_steps",
        "cg_max_steps",
        "line_search_max_iter",
        "batch_size",
    )
    for name in positive_ints:
        value = args[name]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if args["n_steps"] is not None and (not isinstance(args["n_steps"], (int, np.integer)) or args["n_steps"] < 1):
        raise ValueError(
            f"n_steps must be None (from the env's episode limit) or an integer >= 1, got {args['n_steps']!r}"
        )
    if (
        isinstance(args["n_critic_updates"], bool)
        or not isinstance(args["n_critic_updates"], (int, np.integer))
        or args["n_critic_updates"] < 0
    ):
        raise ValueError(f"n_critic_updates must be an integer >= 0, got {args['n_critic_updates']!r}")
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
    if args["n_workers"] is not None and (
        not isinstance(args["n_workers"], (int, np.integer)) or args["n_workers"] < 1
    ):
        raise ValueError(f"n_workers must be None (all usable cores) or an integer >= 1, got {args['n_workers']!r}")
    if args["use_sde"]:
        raise ValueError("use_sde=True is not supported by MAML-TRPO: the inner step adapts a plain Gaussian policy")
