"""MAML-TRPO's outer step: the trust-region update of the initial parameters through the adaptation.

Maximise the mean surrogate ``mean(pi_theta'(a|s) / pi_old'(a|s) * A)`` of the adapted policies on the
post-adaptation data, where ``theta' = adapt(theta)`` is recomputed from the inner-step data, subject to
the mean KL between the adapted policies before and after the step (summed over action dimensions) being
at most ``target_kl`` (Finn et al., 2017, section 5.3; Schulman et al., 2015). The direction solves the
Fisher system by conjugate gradient on Fisher-vector products through the adaptation
(:mod:`~sb3_maml.maml_trpo.fisher`); a backtracking line search accepts only an improved surrogate
within the bound, and the parameters are written only then, so a rejected step leaves them bit-identical.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml import adaptation
from sb3_maml.advantages import PhaseBatch
from sb3_maml.maml_trpo import fisher, trust_region


@dataclass(frozen=True)
class OuterStepResult:
    """What the outer step did."""

    accepted: bool
    steps: int  # line-search candidates evaluated
    improvement: float  # surrogate gain of the accepted step (0 if none)
    kl: float  # KL of the accepted step (0 if none)
    skipped: str = ""  # why no step was tried (non-finite numbers), if so


def trpo_outer_step(
    policy: ActorCriticPolicy,
    actor_names: Sequence[str],
    adapted_names: Sequence[str],
    phases: Sequence[PhaseBatch],
    inner_lr: float,
    second_order: bool,
    target_kl: float,
    cg_max_steps: int,
    cg_damping: float,
    shrink: float,
    max_candidates: int,
) -> OuterStepResult:
    """Update ``policy``'s actor parameters in place by one MAML-TRPO step (or leave them as they are).

    :param phases: the meta-batch: the data of each inner step, then the post-adaptation data.
    """
    own = dict(policy.named_parameters())
    actor_params = [own[name] for name in actor_names]
    theta_old = trust_region.flatten([p.detach() for p in actor_params])
    post = phases[-1]
    adapted_outputs = fisher.AdaptedOutputs(
        policy,
        actor_names,
        actor_params,
        adapted_names,
        phases[:-1],
        post.observations,
        inner_lr,
        second_order,
    )
    linear = fisher.Linearization(adapted_outputs, theta_old)  # one forward, reused by every product

    def distribution(outputs: th.Tensor, log_std: th.Tensor) -> adaptation.Distribution:
        return adaptation.action_distribution(policy, {"log_std": log_std}, outputs)

    old_dist = distribution(linear.outputs, linear.log_std)
    old_log_prob = adaptation.log_prob(old_dist, post.actions)

    def surrogate_and_kl(outputs: th.Tensor, log_std: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        dist = distribution(outputs, log_std)
        ratio = th.exp(adaptation.log_prob(dist, post.actions) - old_log_prob)
        return (ratio * post.advantages).mean(), adaptation.kl_per_sample(old_dist, dist).mean()

    outputs, log_std = linear.outputs.clone().requires_grad_(True), linear.log_std.clone().requires_grad_(True)
    surrogate, _ = surrogate_and_kl(outputs, log_std)
    d_outputs, d_log_std = th.autograd.grad(surrogate, [outputs, log_std], allow_unused=True)
    gradient = linear.pull_back(d_outputs, th.zeros_like(log_std) if d_log_std is None else d_log_std)
    fisher_product = linear.fisher_vector_product(cg_damping)
    direction = conjugate_gradient_solver(fisher_product, gradient, max_iter=cg_max_steps)
    if not bool(th.isfinite(direction).all()):
        return OuterStepResult(
            False, 0, 0.0, 0.0, "non-finite search direction (non-finite gradient or Fisher products)"
        )
    try:
        step_size = trust_region.max_step_size(direction, fisher_product(direction), target_kl)
    except FloatingPointError as error:
        return OuterStepResult(False, 0, 0.0, 0.0, str(error))

    def evaluate(candidate: th.Tensor) -> tuple[float, float]:
        with th.no_grad():  # the inner step's gradients are torch.func transforms: they still run
            new_surrogate, new_kl = surrogate_and_kl(*adapted_outputs(candidate))
        return float(new_surrogate), float(new_kl)

    result = trust_region.backtracking_line_search(
        evaluate, theta_old, step_size * direction, surrogate.item(), target_kl, shrink, max_candidates
    )
    if not result.accepted:
        return OuterStepResult(False, result.steps, 0.0, 0.0)
    with th.no_grad():
        for param, value in zip(actor_params, trust_region.unflatten(result.params, actor_params), strict=True):
            param.copy_(value)
    return OuterStepResult(True, result.steps, result.surrogate - surrogate.item(), result.kl)
