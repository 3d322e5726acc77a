"""MAMLTRPO's paper defaults that are not plain argument defaults, and its argument checks: run before anything is
built, saying what is allowed."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from torch import nn

from sb3_maml.common.adaptation import ADAPTED_TENSORS, INNER_OBJECTIVES
from sb3_maml.common.baselines import BASELINES
from sb3_maml.common.validation import check_bool, check_int, check_number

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
    for name in ("learn_inner_lr", "first_order", "adapt_log_std"):
        check_bool(name, args[name])
    if args["learn_inner_lr"] and args["num_inner_steps"] == 0:
        raise ValueError(
            "learn_inner_lr=True needs num_inner_steps >= 1: with 0 inner steps (the multi-task control) "
            "there is no step size to learn"
        )
    for name in ("inner_lr", "target_kl"):
        check_number(name, args[name], 0, low_open=True)
    check_number("cg_damping", args["cg_damping"], 0)
    check_number("line_search_shrinking_factor", args["line_search_shrinking_factor"], 0, 1, True, True)
    for name in ("gamma", "gae_lambda"):
        check_number(name, args[name], 0, 1)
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
    check_number("inequality_coef", args["inequality_coef"], 0)
    if not (isinstance(args["normalize_advantage"], bool) or args["normalize_advantage"] == "variance"):
        raise ValueError(
            f"normalize_advantage must be True (by the std), 'variance' or False, got {args['normalize_advantage']!r}"
        )
    check_int("n_workers", args["n_workers"], none="all usable cores")
    check_int("stats_window_size", args["stats_window_size"])
    check_int("seed", args["seed"], minimum=0, none="a random one")
    if not callable(args["learning_rate"]):  # SB3's schedule, or a constant
        check_number("learning_rate", args["learning_rate"], 0, low_open=True)
    if args["use_sde"]:
        raise ValueError("use_sde=True is not supported by MAML-TRPO: the inner step adapts a plain Gaussian policy")


def hyperparameters_of(model: Any, init: Callable[..., None]) -> dict[str, Any]:
    """A built or loaded model's values of the arguments of its constructor ``init`` (the constructor's default for
    one it keeps under another name), for :func:`check_hyperparameters`: ``load(path, **kwargs)`` sets its keyword
    arguments on the model as SB3 does, without the constructor's checks."""
    parameters = inspect.signature(init).parameters
    skipped = ("self", "policy", "env", "_init_setup_model")
    values = {name: getattr(model, name, p.default) for name, p in parameters.items() if name not in skipped}
    if getattr(model, "derive_n_steps", False):  # n_steps=None: the env's episodes (0 until an env gives them)
        values["n_steps"] = None
    return values
