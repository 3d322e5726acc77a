"""MAML-TRPO's outer step: the trust-region update of the initial parameters through the adaptation.

Maximise the mean surrogate ``mean(pi_theta'(a|s) / pi_old'(a|s) * A)`` of the adapted policies on the
post-adaptation data, where ``theta' = adapt(theta)`` is recomputed from the inner-step data, subject to
the mean KL between the adapted policies before and after the step (summed over action dimensions) being
at most ``target_kl`` (Finn et al., 2017, section 5.3; Schulman et al., 2015). The direction solves the
Fisher system by conjugate gradient on Fisher-vector products through the adaptation
(:mod:`~sb3_maml.maml_trpo.fisher`); a backtracking line search accepts only an improved surrogate
within the bound, and the parameters are written only then, so a rejected step leaves them bit-identical.

Learned inner step sizes (``log_step_sizes``) are meta-parameters like the initial ones: they join ``theta``, so the
search direction, the trust region and the line search cover them too (Li et al., 2017, "Meta-SGD").

With ``inequality_coef`` (TAML, Jamal and Qi 2019, "Task-Agnostic Meta-Learning for Few-shot Learning",
https://arxiv.org/abs/1805.07722) the objective also subtracts the spread of the tasks' pre-update returns
(:func:`inequality_surrogate`); the trust region stays the adapted policies'.

A task whose recomputed adaptation is not finite is left out of the step (and counted in
:attr:`OuterStepResult.left_out`), as collection leaves its adapted parameters out; the others still step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.common import adaptation
from sb3_maml.maml_trpo import fisher, trust_region
from sb3_maml.maml_trpo.advantages import PhaseBatch


@dataclass(frozen=True)
class OuterStepResult:
    """What the outer step did."""

    accepted: bool
    steps: int  # line-search candidates evaluated
    improvement: float  # surrogate gain of the accepted step (0 if none)
    kl: float  # KL of the accepted step (0 if none)
    skipped: str = ""  # why no step was tried (non-finite numbers), if so
    left_out: int = 0  # tasks left out because their recomputed adaptation was not finite

    def skipped_updates(self) -> list[tuple[int, str]]:
        """(count, warning) of each kind of update the step skipped: tasks left out, the step itself."""
        tasks = f"{self.left_out} task(s) left out of the outer step: their recomputed adaptation is not finite"
        step = f"MAML-TRPO skipped an outer step, parameters unchanged: {self.skipped}"
        return [(self.left_out, tasks), (int(bool(self.skipped)), step)]


STEP_SIZE_NAME = "inner_log_step_sizes"
"""The name of the learned step sizes' entry in the outer step's parameters (not a parameter of the policy)."""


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
    log_step_sizes: th.Tensor | None = None,
    fisher_subsample: int = 1,
    inner_objective: adaptation.InnerObjective = "reinforce",
    inequality_coef: float = 0.0,
) -> OuterStepResult:
    """Update ``policy``'s actor parameters (and ``log_step_sizes``) in place by one MAML-TRPO step (or leave them as
    they are).

    :param phases: the meta-batch: the data of each inner step, then the post-adaptation data.
    :param log_step_sizes: learned inner step sizes (:func:`~sb3_maml.common.adaptation.adapt_parameters`), or None for
        ``inner_lr``.
    :param fisher_subsample: the Fisher-vector products (and the trust region's curvature along the direction) on
        every k-th sample of each task in every phase, the inner steps' Hessians included, at the adapted parameters
        of the full data (:func:`~sb3_maml.maml_trpo.fisher.curvature_offsets`); the gradient and the line search on
        all of them.
    :param inner_objective: the inner loss differentiated through
    (:data:`~sb3_maml.common.adaptation.INNER_OBJECTIVES`).
    :param inequality_coef: the weight of TAML's inequality penalty on the pre-update data (``phases[0]``, which
        must then be a :class:`~sb3_maml.maml_trpo.advantages.PhaseBatch`, for its episode returns); 0 leaves it out.
    """
    own = dict(policy.named_parameters())
    names, actor_params = list(actor_names), [cast(th.Tensor, own[name]) for name in actor_names]
    if log_step_sizes is not None:
        names, actor_params = [*names, STEP_SIZE_NAME], [*actor_params, log_step_sizes]
    theta_old = trust_region.flatten([p.detach() for p in actor_params])
    inner: list[adaptation.StepData] = list(phases[:-1])
    post: adaptation.StepData = phases[-1]
    weights = task_return_weights(phases[0].rollouts.episode_returns) if inequality_coef else None

    def linearize(every: int = 1) -> tuple[fisher.AdaptedOutputs, fisher.Linearization]:
        def outputs(steps: list[adaptation.StepData], offsets: list[adaptation.Params] | None) -> fisher.AdaptedOutputs:
            return fisher.AdaptedOutputs(
                policy,
                names,
                actor_params,
                adapted_names,
                steps,
                post.observations[:, ::every],
                inner_lr,
                second_order,
                STEP_SIZE_NAME if log_step_sizes is not None else None,
                inner_objective,
                offsets,
            )

        adapted_outputs = outputs(inner, None)
        if every > 1:  # the Fisher's: every k-th sample of each phase, at the full data's adapted parameters
            part = outputs(list(fisher.subsample(inner, every)), None)
            adapted_outputs = outputs(part.inner, fisher.curvature_offsets(part, theta_old, inner))
        return adapted_outputs, fisher.Linearization(adapted_outputs, theta_old)  # one forward, reused by every product

    adapted_outputs, linear = linearize()
    finite = finite_tasks(linear.outputs, linear.log_std)
    left_out = int((~finite).sum())
    if left_out == len(finite):
        return OuterStepResult(False, 0, 0.0, 0.0, "every task's recomputed adaptation is non-finite", left_out)
    if left_out:
        keep = finite.nonzero().squeeze(1)
        inner = [adaptation.InnerData(p.observations[keep], p.actions[keep], p.advantages[keep]) for p in inner]
        post = adaptation.InnerData(post.observations[keep], post.actions[keep], post.advantages[keep])
        adapted_outputs, linear = linearize()
        weights = None if weights is None else weights[keep]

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
    penalty: Callable[[th.Tensor], th.Tensor] | None = None
    if weights is not None:
        penalty = inequality_surrogate(policy, names, actor_params, (inner or [post])[0], weights, theta_old)
        theta = theta_old.clone().requires_grad_(True)
        (penalty_gradient,) = th.autograd.grad(penalty(theta), theta)
        gradient = gradient - inequality_coef * penalty_gradient
        surrogate = surrogate.detach() - inequality_coef * penalty(theta_old).detach()
    fisher_linear = linear if fisher_subsample == 1 else linearize(fisher_subsample)[1]
    fisher_product = fisher_linear.fisher_vector_product(cg_damping)
    direction = conjugate_gradient_solver(fisher_product, gradient, max_iter=cg_max_steps)
    if not bool(th.isfinite(direction).all()):
        return OuterStepResult(
            False, 0, 0.0, 0.0, "non-finite search direction (non-finite gradient or Fisher products)", left_out
        )
    try:
        step_size = trust_region.max_step_size(direction, fisher_product(direction), target_kl)
    except FloatingPointError as error:
        return OuterStepResult(False, 0, 0.0, 0.0, str(error), left_out)

    def evaluate(candidate: th.Tensor) -> tuple[float, float]:
        with th.no_grad():  # the inner step's gradients are torch.func transforms: they still run
            new_surrogate, new_kl = surrogate_and_kl(*adapted_outputs(candidate))
            if penalty is not None:
                new_surrogate = new_surrogate - inequality_coef * penalty(candidate)
        return float(new_surrogate), float(new_kl)

    result = trust_region.backtracking_line_search(
        evaluate, theta_old, step_size * direction, surrogate.item(), target_kl, shrink, max_candidates
    )
    if not result.accepted:
        return OuterStepResult(False, result.steps, 0.0, 0.0, left_out=left_out)
    with th.no_grad():
        for param, value in zip(actor_params, trust_region.unflatten(result.params, actor_params), strict=True):
            param.copy_(value)
    return OuterStepResult(True, result.steps, result.surrogate - surrogate.item(), result.kl, left_out=left_out)


def task_return_weights(episode_returns: Sequence[Sequence[float]]) -> th.Tensor:
    """Each task's mean episode return, standardised over the tasks (T,): the weights of
    :func:`inequality_surrogate` (0 for a task without a finished episode, and for all when the returns are equal).

    >>> task_return_weights([[1.0, 3.0], [0.0], []]).tolist()
    [1.0, -1.0, 0.0]
    """
    means = th.tensor([sum(r) / len(r) if r else float("nan") for r in episode_returns], dtype=th.float64)
    known = ~th.isnan(means)
    if int(known.sum()) < 2 or float(means[known].std(unbiased=False)) == 0.0:
        return th.zeros(len(episode_returns), dtype=th.float32)
    z = (means - means[known].mean()) / means[known].std(unbiased=False)
    return th.where(known, z, th.zeros_like(z)).to(th.float32)


def inequality_surrogate(
    policy: ActorCriticPolicy,
    names: Sequence[str],
    like: Sequence[th.Tensor],
    pre: adaptation.StepData,
    weights: th.Tensor,
    theta_old: th.Tensor,
) -> Callable[[th.Tensor], th.Tensor]:
    """``theta`` (flat) -> ``mean_i w_i * mean_t(pi_theta(a|s) / pi_old(a|s) * A_i)`` on the pre-update data.

    With ``w_i`` the tasks' standardised pre-update returns (:func:`task_return_weights`), its gradient at
    ``theta_old`` is ``mean_i w_i grad J_i``, the policy-gradient estimate of the gradient of the spread of the
    per-task returns (their variance, up to a constant): subtracting it (``inequality_coef``) moves the
    initialisation towards tasks it does badly on and away from those it solves before any step (TAML's
    inequality-minimisation, Jamal and Qi 2019). Learned step sizes in ``names`` do not enter it.
    """
    n_tasks = pre.observations.shape[0]

    def task_log_prob(theta: th.Tensor) -> th.Tensor:
        params = {n: p for n, p in zip(names, trust_region.unflatten(theta, like), strict=True) if n != STEP_SIZE_NAME}
        batched = adaptation.batch_parameters(params, n_tasks)
        outputs = adaptation.actor_outputs(policy, batched, pre.observations)
        return adaptation.actions_log_prob(policy, batched, outputs, pre.actions)

    with th.no_grad():
        old = task_log_prob(theta_old)

    def surrogate(theta: th.Tensor) -> th.Tensor:
        ratio = th.exp(task_log_prob(theta) - old)
        return (weights.to(ratio.dtype) * (ratio * pre.advantages).mean(dim=-1)).mean()

    return surrogate


def finite_tasks(outputs: th.Tensor, log_std: th.Tensor) -> th.Tensor:
    """Per task (T,), whether its adapted outputs (T, N, A) and ``log_std`` (T, A) are all finite.

    >>> finite_tasks(th.tensor([[[0.0]], [[float("nan")]]]), th.zeros(2, 1)).tolist()
    [True, False]
    """
    return th.isfinite(outputs).flatten(1).all(dim=1) & th.isfinite(log_std).flatten(1).all(dim=1)
