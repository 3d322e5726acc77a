"""Functional calls over an SB3 ``ActorCriticPolicy``, and MAML's inner step: its loss and its update, once.

Parameters travel as dicts ``{name: tensor}`` keyed by the policy's own parameter names (those of
``policy.state_dict()``), so an adapted dict loads straight into a policy. A *batched* dict holds one set
per task along a leading dimension; :func:`actor_outputs` maps it over the tasks with ``torch.func.vmap``.
The policy module itself is never modified: ``torch.func.functional_call`` substitutes the tensors.

The inner step is vanilla policy gradient (Finn et al., 2017, eq. 1 with the REINFORCE loss):
``theta_i' = theta - inner_lr * grad L_i(theta)``, ``L_i = -mean_t(log pi(a_t|s_t) * A_t)``.
Only the *actor* parameters are adapted: the policy MLP, the action head and, for Gaussian policies,
``log_std`` (``MAMLTRPO(adapt_log_std=False)`` keeps it out of the inner step), as in the MAML-TRPO
implementations of garage and learn2learn.
The value head never enters the action distribution and is left out.

:func:`inner_loss` and :func:`adapt_parameters` are the one definition of the inner step. Collection
(:meth:`MAMLTRPO.adapt`), evaluation, Metaworld's adapter and the outer step's Fisher-vector products
(:mod:`sb3_maml.maml_trpo.fisher`, which differentiates through it with ``torch.func.jvp``/``vjp``) all call them,
and the logged policy loss is :func:`policy_gradient_loss`. They are written with ``torch.func.grad``, so they
compose with ``torch.func`` transforms and with ordinary autograd alike.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, cast, get_args

import torch as th
from stable_baselines3.common.distributions import (
    CategoricalDistribution,
    DiagGaussianDistribution,
    Distribution,
)
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn
from torch.func import functional_call, grad_and_value, vmap

Params = dict[str, th.Tensor]

InnerObjective = Literal["reinforce", "lvc"]
INNER_OBJECTIVES: tuple[InnerObjective, ...] = get_args(InnerObjective)
"""The inner step's objectives (``MAMLTRPO(inner_objective=)``): ``"reinforce"``, ``-mean(log pi * A)`` (the paper's,
garage's and learn2learn's), and ``"lvc"``, ProMP's low-variance curvature objective ``-mean(pi / stop(pi) * A)``
(Rothfuss et al., 2019, "ProMP: Proximal Meta-Policy Search", https://arxiv.org/abs/1810.06784). Both give the
same inner gradient, so the same inner step and the same collected data; their second derivatives differ: LVC's
adds ``grad log pi grad log pi^T A``, the term of the meta-gradient that comes from the inner step's data being
sampled by the policy being meta-learned, which the REINFORCE objective's Hessian leaves out (to first order in
the step size; tests/sb3_maml/maml_trpo/test_inner_objective.py checks it against the exact meta-gradient of a
bandit)."""

SUPPORTED_DISTRIBUTIONS = (DiagGaussianDistribution, CategoricalDistribution)
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class _ActorOutput(nn.Module):
    """``forward`` = the actor path of an SB3 policy (features -> policy MLP -> action head).

    ``functional_call`` only calls ``forward``, so this small module exposes the actor path as one.
    """

    def __init__(self, policy: ActorCriticPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs: th.Tensor) -> th.Tensor:
        # SB3's preprocessing casts to float32; follow the weights instead, so float64 checks stay float64.
        features = actor_features(self.policy, obs).to(cast(th.Tensor, self.policy.action_net.weight).dtype)
        return self.policy.action_net(self.policy.mlp_extractor.forward_actor(features))


def actor_features(policy: ActorCriticPolicy, obs: th.Tensor) -> th.Tensor:
    """The actor's features of ``obs``: SB3's preprocessing, then the policy's features extractor (the shared one,
    or the actor's own with ``share_features_extractor=False``, where SB3's ``extract_features`` gives a pair)."""
    preprocessed = cast(th.Tensor, preprocess_obs(obs, policy.observation_space, policy.normalize_images))
    weights = next(policy.pi_features_extractor.parameters(), None)  # SB3 casts to float32; follow the weights
    return cast(th.Tensor, policy.pi_features_extractor(preprocessed if weights is None else preprocessed.to(weights)))


def check_policy(policy: ActorCriticPolicy) -> None:
    """Refuse policies the functional inner step cannot handle, saying what is supported."""
    if not isinstance(policy, ActorCriticPolicy):
        raise TypeError(f"MAML needs an SB3 ActorCriticPolicy (e.g. 'MlpPolicy'), got {type(policy).__name__}")
    if not isinstance(policy.action_dist, SUPPORTED_DISTRIBUTIONS):
        raise ValueError(
            f"MAML supports Box (diagonal Gaussian) and Discrete (categorical) actions; the policy's "
            f"distribution is {type(policy.action_dist).__name__}"
        )


def actor_parameter_names(policy: ActorCriticPolicy) -> list[str]:
    """Names of the parameters the action distribution depends on, in ``named_parameters`` order."""
    value_modules = [policy.value_net, policy.mlp_extractor.value_net]
    if not policy.share_features_extractor:
        value_modules.append(policy.vf_features_extractor)
    value_ids = {id(p) for module in value_modules for p in module.parameters()}
    return [name for name, p in policy.named_parameters() if id(p) not in value_ids]


AdaptedTensors = Literal["all", "head", "body"]
ADAPTED_TENSORS: tuple[AdaptedTensors, ...] = get_args(AdaptedTensors)
"""Which actor tensors the inner step adapts (``MAMLTRPO(adapted_tensors=)``): ``"all"`` (MAML's), ``"head"`` (the
action head and ``log_std``: ANIL, Raghu et al. 2020, https://arxiv.org/abs/1909.09157) or ``"body"`` (the
features and policy MLP, the head frozen: BOIL, Oh et al. 2021, https://arxiv.org/abs/2008.08882)."""
HEAD_TENSORS = ("action_net.", "log_std")


def adapted_parameter_names(
    actor_names: Sequence[str], which: AdaptedTensors = "all", adapt_log_std: bool = True
) -> list[str]:
    """The actor parameters the inner step adapts, in ``actor_names``' order (:data:`ADAPTED_TENSORS`).

    >>> names = ["mlp_extractor.policy_net.0.weight", "action_net.weight", "action_net.bias", "log_std"]
    >>> adapted_parameter_names(names, "head"), adapted_parameter_names(names, "body")
    (['action_net.weight', 'action_net.bias', 'log_std'], ['mlp_extractor.policy_net.0.weight'])
    >>> adapted_parameter_names(names, "all", adapt_log_std=False)[-1]
    'action_net.bias'
    """
    if which not in ADAPTED_TENSORS:
        raise ValueError(f"adapted_tensors must be one of {', '.join(map(repr, ADAPTED_TENSORS))}, got {which!r}")
    head = [name for name in actor_names if name.startswith(HEAD_TENSORS)]
    chosen = {"all": list(actor_names), "head": head, "body": [n for n in actor_names if n not in head]}[which]
    return [name for name in chosen if adapt_log_std or name != "log_std"]


def actor_parameters(policy: ActorCriticPolicy, names: Sequence[str]) -> Params:
    """The policy's current tensors for ``names`` (detached copies: changing them leaves the policy alone)."""
    own = dict(policy.named_parameters())
    return {name: own[name].detach().clone() for name in names}


def batch_parameters(params: Params, n_tasks: int) -> Params:
    """One copy of ``params`` per task, as expanded views (gradients flow back to ``params``)."""
    return {name: p.unsqueeze(0).expand(n_tasks, *p.shape) for name, p in params.items()}


def actor_outputs(policy: ActorCriticPolicy, batched_params: Params, obs: th.Tensor) -> th.Tensor:
    """Action-head outputs (Gaussian means or logits) of each task's parameters on its own observations.

    :param batched_params: tensors with a leading task dimension T (``log_std`` may be among them; it is
        not used here).
    :param obs: observations of shape (T, N, *obs_shape).
    :return: outputs of shape (T, N, action_dim).
    """
    plan = _mlp_plan(policy, strict=False)
    if plan is not None and all(f"{name}.weight" in batched_params for name, _ in plan if name):
        return _batched_mlp(policy, plan, batched_params, obs)
    module = _ActorOutput(policy)
    prefixed = {f"policy.{name}": p for name, p in batched_params.items() if name != "log_std"}

    def one_task(task_params: Params, task_obs: th.Tensor) -> th.Tensor:
        # tie_weights=False: a shared features extractor is one module under three names (features_extractor,
        # pi_ and vf_features_extractor), one slot that the given name fills; tying would swap that slot once per
        # name and put a task's tensor back in it on the way out (torch restores in the order it swapped).
        return functional_call(module, task_params, (task_obs,), strict=False, tie_weights=False)

    return vmap(one_task)(prefixed, obs)


STATELESS_ACTIVATIONS: tuple[type[nn.Module], ...] = (
    nn.Tanh,
    nn.ReLU,
    nn.ELU,
    nn.LeakyReLU,
    nn.GELU,
    nn.SiLU,
    nn.Sigmoid,
    nn.Softplus,
    nn.Identity,
)
"""Modules :func:`is_plain_mlp` accepts between Linear layers: pure functions of their input. Any other module,
even one without parameters (Dropout, BatchNorm without affine weights, a module with buffers), may hold state or
randomness that a batched or recorded pass would freeze."""


def is_plain_mlp(policy: ActorCriticPolicy) -> bool:
    """Whether the actor path is SB3's flattening features, Linear layers and :data:`STATELESS_ACTIVATIONS` (SB3's
    MlpPolicy): then :func:`actor_outputs` runs it as batched matrix products, and it holds no state besides the
    parameters it is given."""
    return _mlp_plan(policy) is not None


def actor_structure(policy: ActorCriticPolicy) -> str:
    """The actor path's module structure as text (layer types, sizes, activations): part of the key under which a
    recorded pass is kept, so that two policies of other structures never share one."""
    return repr((policy.pi_features_extractor, policy.mlp_extractor.policy_net, policy.action_net))


def _mlp_plan(policy: ActorCriticPolicy, strict: bool = True) -> list[tuple[str, nn.Module]] | None:
    """The actor path as (parameter prefix, module) steps, if it is parameter-free features, then Linear layers and
    parameter-free modules; None for anything else. ``strict`` (what a recording needs): only SB3's flattening
    features and :data:`STATELESS_ACTIVATIONS` between the layers. The batched matrix products of
    :func:`actor_outputs` call each module as it is, so they take any parameter-free one (Dropout included)."""
    extractor = policy.pi_features_extractor
    if any(True for _ in extractor.parameters()):
        return None
    if strict and (type(extractor) is not FlattenExtractor or any(True for _ in extractor.buffers())):
        return None
    steps: list[tuple[str, nn.Module]] = []
    for name, module in policy.mlp_extractor.policy_net.named_children():
        if isinstance(module, nn.Linear) and (not strict or type(module) is nn.Linear):
            steps.append((f"mlp_extractor.policy_net.{name}", module))
        elif any(True for _ in module.parameters()):
            return None
        elif not strict or (type(module) in STATELESS_ACTIVATIONS and not any(True for _ in module.buffers())):
            steps.append(("", module))
        else:
            return None
    if not isinstance(policy.action_net, nn.Linear) or (strict and type(policy.action_net) is not nn.Linear):
        return None
    return [*steps, ("action_net", policy.action_net)]


def _batched_mlp(
    policy: ActorCriticPolicy, plan: list[tuple[str, nn.Module]], batched_params: Params, obs: th.Tensor
) -> th.Tensor:
    """The MLP actor with one weight set per task, as batched matrix products (much faster than vmap)."""
    n_tasks, n = obs.shape[:2]
    features = actor_features(policy, obs.reshape(n_tasks * n, *obs.shape[2:]))
    x = features.to(batched_params[f"{plan[-1][0]}.weight"].dtype).reshape(n_tasks, n, -1)
    for prefix, module in plan:
        if prefix:
            weight, bias = batched_params[f"{prefix}.weight"], batched_params[f"{prefix}.bias"]
            x = th.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
        else:
            x = module(x)
    return x


def action_distribution(
    policy: ActorCriticPolicy, batched_params: Params, outputs: th.Tensor
) -> DiagGaussianDistribution | CategoricalDistribution:
    """A fresh SB3 distribution from :func:`actor_outputs` (never the policy's shared ``action_dist``)."""
    dist = copy.copy(policy.action_dist)
    if isinstance(dist, DiagGaussianDistribution):
        log_std = batched_params["log_std"]
        while log_std.dim() < outputs.dim():  # (T, A) -> (T, 1, A) against (T, N, A)
            log_std = log_std.unsqueeze(-2)
        return dist.proba_distribution(outputs, log_std)
    assert isinstance(dist, CategoricalDistribution)
    return dist.proba_distribution(outputs)


def distribution(
    policy: ActorCriticPolicy, batched_params: Params, obs: th.Tensor
) -> DiagGaussianDistribution | CategoricalDistribution:
    """The action distribution of each task's parameters on its observations."""
    return action_distribution(policy, batched_params, actor_outputs(policy, batched_params, obs))


def log_prob(dist: Distribution, actions: th.Tensor) -> th.Tensor:
    """Log-probability of ``actions`` per sample, for any number of leading dimensions.

    SB3's ``Distribution.log_prob`` sums Gaussian dimensions over axis 1, which is only right for 2-D
    batches; batched tasks are (T, N, A).
    """
    torch_dist = cast(th.distributions.Distribution, dist.distribution)
    if isinstance(dist, DiagGaussianDistribution):
        return torch_dist.log_prob(actions).sum(dim=-1)
    logits = cast(th.distributions.Categorical, torch_dist).logits
    return torch_dist.log_prob(actions.long().reshape(actions.shape[: logits.dim() - 1]))


def gaussian_log_prob(mean: th.Tensor, log_std: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """Diagonal-Gaussian log-density summed over the last dimension, written out (``torch.func`` transforms do
    not take SB3's distribution objects) op for op as torch's ``Normal.log_prob`` on SB3's broadcast standard
    deviation, so it equals SB3's log-probabilities and their gradients bitwise."""
    std = th.ones_like(mean) * log_std.exp()
    return (-((actions - mean) ** 2) / (2 * std**2) - std.log() - LOG_SQRT_2PI).sum(dim=-1)


def categorical_log_prob(logits: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """Categorical log-probability of integer ``actions`` (any trailing singleton dimension is dropped)."""
    index = actions.long().reshape(logits.shape[:-1]).unsqueeze(-1)
    normalised = logits - logits.logsumexp(dim=-1, keepdim=True)  # as torch's Categorical, so it equals SB3's
    return normalised.gather(-1, index).squeeze(-1)


def actions_log_prob(
    policy: ActorCriticPolicy, batched_params: Params, outputs: th.Tensor, actions: th.Tensor
) -> th.Tensor:
    """Log-probabilities (T, N) of ``actions`` under the distribution of :func:`actor_outputs`' ``outputs``."""
    if isinstance(policy.action_dist, DiagGaussianDistribution):
        return gaussian_log_prob(outputs, batched_params["log_std"].unsqueeze(-2), actions)
    return categorical_log_prob(outputs, actions)


def kl_per_sample(p: Distribution, q: Distribution) -> th.Tensor:
    """KL(p || q) per sample, summed over action dimensions (SB3's ``kl_divergence`` keeps them apart)."""
    kl = th.distributions.kl_divergence(p.distribution, q.distribution)  # type: ignore[arg-type]
    return kl.sum(dim=-1) if isinstance(p, DiagGaussianDistribution) else kl


def policy_gradient_loss(
    log_prob: th.Tensor, advantages: th.Tensor, objective: InnerObjective = "reinforce"
) -> th.Tensor:
    """Per-task policy-gradient loss of (T, N) inputs, shape (T,): REINFORCE's ``-mean_t(log_prob * A)``, or with
    ``objective="lvc"`` ProMP's ``-mean_t(exp(log_prob - stop(log_prob)) * A)`` (:data:`INNER_OBJECTIVES`).

    >>> lp, a = th.tensor([[-1.0, -2.0]], requires_grad=True), th.tensor([[1.0, -0.5]])
    >>> [th.autograd.grad(policy_gradient_loss(lp, a, o).sum(), lp)[0].tolist() for o in INNER_OBJECTIVES]
    [[[-0.5, 0.25]], [[-0.5, 0.25]]]
    """
    terms = log_prob if objective == "reinforce" else th.exp(log_prob - log_prob.detach())
    return -(terms * advantages).mean(dim=-1)


def inner_loss(
    policy: ActorCriticPolicy,
    batched_params: Params,
    obs: th.Tensor,
    actions: th.Tensor,
    advantages: th.Tensor,
    objective: InnerObjective = "reinforce",
) -> th.Tensor:
    """MAML's inner loss of each task (T,): the policy-gradient loss (:func:`policy_gradient_loss`) of its
    parameters on its own data."""
    outputs = actor_outputs(policy, batched_params, obs)
    return policy_gradient_loss(actions_log_prob(policy, batched_params, outputs, actions), advantages, objective)


def inner_gradients(
    policy: ActorCriticPolicy, batched_params: Params, data: StepData, objective: InnerObjective = "reinforce"
) -> tuple[Params, th.Tensor]:
    """Each task's gradient (T, ...) of its :func:`inner_loss` on ``data``, and those losses (T,). Each task's loss
    depends only on its own slice, so the gradient of their sum gives every task's gradient in one pass."""

    def total_loss(params: Params) -> tuple[th.Tensor, th.Tensor]:
        losses = inner_loss(policy, params, data.observations, data.actions, data.advantages, objective)
        return losses.sum(), losses

    gradients, (_, losses) = grad_and_value(total_loss, has_aux=True)(dict(batched_params))
    return gradients, losses


class StepData(Protocol):
    """The data of one inner step, task-major: (T, N, ...) observations and actions, (T, N) advantages
    (constants). :class:`sb3_maml.maml_trpo.advantages.PhaseBatch` is one."""

    observations: th.Tensor
    actions: th.Tensor
    advantages: th.Tensor


def adapt_parameters(
    policy: ActorCriticPolicy,
    batched_params: Params,
    steps: Sequence[StepData],
    inner_lr: float,
    second_order: bool = True,
    adapt: Collection[str] | None = None,
    log_step_sizes: th.Tensor | None = None,
    first_step: int = 0,
    objective: InnerObjective = "reinforce",
    gradient_offsets: Sequence[Params] | None = None,
) -> tuple[Params, list[th.Tensor]]:
    """One vanilla policy-gradient step per task and entry of ``steps``, all tasks at once:
    ``theta' = theta - alpha * grad inner_loss(theta)``, with ``alpha = inner_lr``, or with learned step sizes.

    A pure function of ``batched_params`` (and of ``log_step_sizes``): differentiable through the gradient too when
    ``second_order`` (MAML), or with the gradient held constant (first-order MAML, whose Jacobian is the identity),
    under ``torch.func`` transforms and ordinary autograd alike. The tasks' gradients come from :func:`inner_gradients`.

    :param batched_params: (T, ...) parameters, one set per task.
    :param steps: the data of each step, collected with the parameters that step starts from.
    :param adapt: names of the parameters to step; the others pass through unchanged (default: all).
    :param log_step_sizes: learned step sizes (Meta-SGD, Li et al. 2017, per tensor and per step as in Antoniou et
        al. 2019): ``(S, P)`` logarithms, row ``s`` for inner step ``s``, column ``j`` for the ``j``-th stepped
        parameter (:func:`stepped_names`); steps past the last row use it. None: ``inner_lr`` for every step.
    :param first_step: the index of ``steps[0]`` among the inner steps (which row of ``log_step_sizes`` it uses).
    :param objective: the inner loss (:data:`INNER_OBJECTIVES`): the same step, other second derivatives.
    :param gradient_offsets: per step, constants (T, ...) added to the stepped parameters' gradients: the step
        then moves as a gradient on other data would while its derivatives are those of ``steps`` (the subsampled
        curvature of :func:`sb3_maml.maml_trpo.fisher.curvature_offsets`). None: nothing added.
    :return: the adapted (T, ...) parameters and each step's per-task losses before it (T,).
    """

    params, losses = dict(batched_params), []
    stepped = stepped_names(params, adapt)
    for index, data in enumerate(steps):
        gradients, step_losses = inner_gradients(policy, params, data, objective)
        if gradient_offsets is not None:
            gradients = {
                name: g + gradient_offsets[index][name] if name in stepped else g for name, g in gradients.items()
            }
        if log_step_sizes is None:
            sizes: dict[str, float | th.Tensor] = dict.fromkeys(stepped, inner_lr)
        else:
            row = log_step_sizes[min(first_step + index, log_step_sizes.shape[0] - 1)].exp()
            sizes = {name: row[j] for j, name in enumerate(stepped)}
        params = {
            name: p
            if name not in sizes
            else p - sizes[name] * (gradients[name] if second_order else gradients[name].detach())
            for name, p in params.items()
        }
        losses.append(step_losses.detach())
    return params, losses


def stepped_names(params: Collection[str], adapt: Collection[str] | None = None) -> list[str]:
    """The names of ``params`` that the inner step moves, in ``params``' order: the columns of learned step sizes.

    >>> stepped_names(["w", "b", "log_std"], adapt={"w", "log_std"})
    ['w', 'log_std']
    """
    return [name for name in params if adapt is None or name in adapt]


def check_policy_order(params: Collection[str], adapted: Sequence[str]) -> None:
    """Refuse parameters whose adapted ones are not in the policy's order (``adapted``): learned step sizes' columns
    follow it (:func:`stepped_names`).

    >>> check_policy_order(["b", "w"], ["w", "b"])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ValueError: the parameters must come in the policy's order (adapted_parameter_names): ...; got ['b', 'w']
    """
    if stepped_names(params, adapted) != list(adapted):
        raise ValueError(
            "the parameters must come in the policy's order (adapted_parameter_names): the learned step sizes' "
            f"columns follow it; got {list(params)}"
        )


def initial_log_step_sizes(inner_lr: float, num_steps: int, n_stepped: int) -> th.Tensor:
    """Learned step sizes' starting point: every step size ``inner_lr``, as ``(num_steps, n_stepped)`` logarithms.

    >>> initial_log_step_sizes(0.1, 2, 3).exp()
    tensor([[0.1000, 0.1000, 0.1000],
            [0.1000, 0.1000, 0.1000]])
    """
    return th.full((num_steps, n_stepped), math.log(inner_lr))


def inner_step(
    policy: ActorCriticPolicy,
    batched_params: Params,
    obs: th.Tensor,
    actions: th.Tensor,
    advantages: th.Tensor,
    inner_lr: float,
    second_order: bool = True,
    adapt: Collection[str] | None = None,
) -> tuple[Params, th.Tensor]:
    """One inner step on one batch of data: :func:`adapt_parameters` with a single step.

    :param obs: (T, N, *obs_shape) observations collected with ``batched_params``.
    :param actions: (T, N, ...) actions taken.
    :param advantages: (T, N) advantages (constants).
    :return: the adapted (T, ...) parameters and the per-task losses before the step (T,).
    """
    data = InnerData(obs, actions, advantages)
    adapted, losses = adapt_parameters(policy, batched_params, [data], inner_lr, second_order, adapt)
    return adapted, losses[0]


@dataclass
class InnerData:
    """A :class:`StepData` of plain tensors."""

    observations: th.Tensor
    actions: th.Tensor
    advantages: th.Tensor


def finite_or_previous(adapted: Params, previous: Params) -> tuple[Params, int]:
    """The adapted parameters, except for tasks where a step gave non-finite values: those keep ``previous``
    (so no NaN ever acts in an env). :return: the parameters and the number of tasks that kept ``previous``."""
    finite = th.stack([th.isfinite(p).reshape(p.shape[0], -1).all(dim=1) for p in adapted.values()]).all(dim=0)
    if bool(finite.all()):
        return adapted, 0
    kept = {k: th.where(finite.view(-1, *([1] * (v.dim() - 1))), v, previous[k]) for k, v in adapted.items()}
    return kept, int((~finite).sum())


def adapted_policy(policy: ActorCriticPolicy, params: Params) -> ActorCriticPolicy:
    """A copy of ``policy`` with one task's adapted ``params`` loaded: ``predict`` works on it as usual."""
    clone = copy.deepcopy(policy)
    with th.no_grad():
        own = dict(clone.named_parameters())
        for name, value in params.items():
            if name not in own:
                raise KeyError(f"{name!r} is not a parameter of the policy; it has {sorted(own)}")
            own[name].copy_(value.detach())
    return clone
