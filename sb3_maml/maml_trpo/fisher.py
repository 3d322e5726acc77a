"""Fisher-vector products through the adaptation, by forward-over-reverse differentiation.

The outer step needs ``H v`` for the Hessian ``H`` of the mean KL between the adapted policies before and
after the step, at ``theta_old``, as a function of the initial parameters ``theta``. Differentiating the KL
twice through a second-order inner step (double backward) costs about a third-order pass per product.
At ``theta_old`` the KL and its gradient vanish, so exactly

    H = J^T F J,

with ``J`` the Jacobian of the adapted policies' outputs (action means or logits, and ``log_std``) with
respect to ``theta`` through the inner steps, and ``F`` the Hessian of the KL with respect to those
outputs, which is known in closed form (``1 / sigma^2`` for Gaussian means, 2 for ``log_std``,
``diag(p) - p p^T`` for logits, each divided by the number of samples). So each product is one
forward-mode pass (``J v``, forward over the inner step's reverse pass) and one reverse pass through a graph
built once (``J^T w``). :func:`fisher_vector_product` is that; ``trust_region.fisher_vector_product`` is
the plain double-backward version it is tested against.

The forward-mode pass is the learner's largest cost, and part of it is ``torch.func``'s interpretation
overhead, not arithmetic: :class:`TangentMap` records the pass's operations once (``make_fx``, the tracer
behind ``torch.func.linearize``) with the data as inputs, and replays the recording for every product and
every later meta-iteration with data of the same shapes. The recording runs the same kernels in the same order
as the eager pass, so the products are bitwise the same (``tests/sb3_maml/maml_trpo/test_fisher.py``), and the
forward-mode pass takes about a fifth less time at the paper's configuration (``python -m benchmarks.learner``).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch.func import jvp, vjp
from torch.fx.experimental.proxy_tensor import make_fx

from sb3_maml.common import adaptation
from sb3_maml.maml_trpo.trust_region import unflatten


class AdaptedOutputs:
    """``theta`` (flat) -> (action-head outputs of the adapted policies on ``post_obs``, adapted ``log_std``).

    A pure function of ``theta`` (the inner steps are :func:`sb3_maml.common.adaptation.adapt_parameters`, the same
    function collection adapts with), so that ``jvp`` and ``vjp`` compose with it.

    :param step_size_name: with learned inner step sizes, the entry of ``names`` that holds their logarithms
        (``(S, P)``, see :func:`~sb3_maml.common.adaptation.adapt_parameters`); they are meta-parameters like the
        others.
    :param gradient_offsets: per inner step, constants added to its gradients (:func:`curvature_offsets`): with
        ``inner`` a subsample, the outputs at ``theta_old`` are then the full data's and their derivatives the
        subsample's.
    """

    def __init__(
        self,
        policy: ActorCriticPolicy,
        names: Sequence[str],
        like: Sequence[th.Tensor],
        adapted_names: Sequence[str],
        inner: Sequence[adaptation.StepData],
        post_observations: th.Tensor,
        inner_lr: float,
        second_order: bool,
        step_size_name: str | None = None,
        objective: adaptation.InnerObjective = "reinforce",
        gradient_offsets: Sequence[adaptation.Params] | None = None,
    ) -> None:
        self.policy, self.names, self.like = policy, list(names), list(like)
        self.objective, self.gradient_offsets = objective, gradient_offsets
        self.step_size_name = step_size_name
        self.adapted_names = set(adapted_names)
        self.inner, self.post_observations = list(inner), post_observations
        self.inner_lr, self.second_order = inner_lr, second_order
        self.gaussian = isinstance(policy.action_dist, DiagGaussianDistribution)

    def __call__(self, theta: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        params = dict(zip(self.names, unflatten(theta, self.like), strict=True))
        log_step_sizes = params.pop(self.step_size_name) if self.step_size_name is not None else None
        n_tasks = self.post_observations.shape[0]
        batched, _ = adaptation.adapt_parameters(
            self.policy,
            adaptation.batch_parameters(params, n_tasks),
            self.inner,
            self.inner_lr,
            self.second_order,
            self.adapted_names,
            log_step_sizes,
            objective=self.objective,
            gradient_offsets=self.gradient_offsets,
        )
        outputs = adaptation.actor_outputs(self.policy, batched, self.post_observations)
        log_std = batched["log_std"] if self.gaussian else th.zeros(n_tasks, 0, device=theta.device)
        return outputs, log_std


TRACE_MIN_SAMPLES = 8192
"""Samples (post-adaptation and inner-step, per task summed over tasks) from which :class:`TangentMap` records the
forward pass (recording costs about a second once; below this size the eager pass is cheap anyway)."""


class TangentMap:
    """``(theta, v) -> J v`` for an :class:`AdaptedOutputs`, recorded once per problem shape and replayed.

    The recording takes ``theta``, ``v`` and the data tensors as inputs, so it serves every meta-iteration whose
    data have the same shapes; it is kept per policy (a weak reference) and per structure of the problem (the
    parameter and data shapes and dtypes, the inner learning rate, first or second order, the adapted names, the
    actor's module structure).
    Only plain MLP policies are recorded (:func:`sb3_maml.common.adaptation.is_plain_mlp`): any other module could
    hold state the recording would freeze. The others, and problems under :data:`TRACE_MIN_SAMPLES`, use
    ``torch.func.jvp`` directly.
    """

    _recordings: ClassVar[weakref.WeakKeyDictionary[ActorCriticPolicy, dict[tuple, Callable[..., Any]]]] = (
        weakref.WeakKeyDictionary()
    )

    def __init__(self, adapted_outputs: AdaptedOutputs, record: bool | None = None) -> None:
        self.adapted_outputs = adapted_outputs
        observations = [adapted_outputs.post_observations, *(step.observations for step in adapted_outputs.inner)]
        samples = sum(t.shape[0] * t.shape[1] for t in observations)
        if record is None:
            record = samples >= TRACE_MIN_SAMPLES and adaptation.is_plain_mlp(adapted_outputs.policy)
        self.record = record
        self._data = [adapted_outputs.post_observations] + [
            t for step in adapted_outputs.inner for t in (step.observations, step.actions, step.advantages)
        ]
        offsets = adapted_outputs.gradient_offsets or []
        self._offset_names = [list(step) for step in offsets]
        self._data += [step[name] for step in offsets for name in step]

    def _key(self, theta: th.Tensor) -> tuple:
        a = self.adapted_outputs
        tensors = [theta, *a.like, *self._data]
        return (
            tuple(a.names),
            tuple(sorted(a.adapted_names)),
            a.inner_lr,
            a.second_order,
            a.step_size_name,
            a.objective,
            tuple(map(tuple, self._offset_names)),
            adaptation.actor_structure(a.policy),
            tuple((tuple(t.shape), t.dtype, t.device) for t in tensors),
        )

    def __call__(self, theta: th.Tensor, vector: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        if not self.record:
            return jvp(self.adapted_outputs, (theta,), (vector,))[1]
        recordings = self._recordings.setdefault(self.adapted_outputs.policy, {})
        key = self._key(theta)
        if key not in recordings:
            recordings[key] = make_fx(self._pure)(theta, vector, *self._data)
        d_outputs, d_log_std = recordings[key](theta, vector, *self._data)
        return d_outputs, d_log_std

    def _pure(self, theta: th.Tensor, vector: th.Tensor, *data: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The tangent as a function of its inputs only: the same problem on the given data tensors."""
        a = self.adapted_outputs
        post, rest = data[0], list(data[1 : 1 + 3 * len(a.inner)])
        inner = [adaptation.InnerData(*rest[i : i + 3]) for i in range(0, len(rest), 3)]
        values = iter(data[1 + 3 * len(a.inner) :])
        offsets = (
            [{name: next(values) for name in names} for names in self._offset_names] if a.gradient_offsets else None
        )
        same = AdaptedOutputs(
            a.policy,
            a.names,
            a.like,
            sorted(a.adapted_names),
            inner,
            post,
            a.inner_lr,
            a.second_order,
            a.step_size_name,
            a.objective,
            offsets,
        )
        return jvp(same, (theta,), (vector,))[1]


def subsample(steps: Sequence[adaptation.StepData], every: int) -> list[adaptation.InnerData]:
    """Every ``every``-th sample of each task in each step (along the samples' axis, N)."""
    return [
        adaptation.InnerData(s.observations[:, ::every], s.actions[:, ::every], s.advantages[:, ::every]) for s in steps
    ]


def curvature_offsets(
    adapted_outputs: AdaptedOutputs, theta: th.Tensor, full: Sequence[adaptation.StepData]
) -> list[adaptation.Params]:
    """Per inner step, the full data's gradient minus ``adapted_outputs.inner``'s (a subsample of ``full``), along
    the exact adaptation of ``theta`` (constants, (T, ...) per stepped tensor).

    With them as ``gradient_offsets``, an :class:`AdaptedOutputs` on the subsample adapts ``theta`` exactly as on
    the full data (up to rounding), while its Jacobian takes the inner Hessians on the subsample only: the
    Fisher-vector products through the adaptation get as much cheaper as the subsample is smaller, at the exact
    linearisation point. The surrogate's gradient and the line search keep the full data.
    """
    a = adapted_outputs
    params = dict(zip(a.names, unflatten(theta.detach(), a.like), strict=True))
    log_step_sizes = params.pop(a.step_size_name) if a.step_size_name is not None else None
    batched = adaptation.batch_parameters(params, a.post_observations.shape[0])
    stepped = adaptation.stepped_names(batched, a.adapted_names)
    offsets = []
    for index, (whole, part) in enumerate(zip(full, a.inner, strict=True)):
        on_whole, _ = adaptation.inner_gradients(a.policy, batched, whole, a.objective)
        on_part, _ = adaptation.inner_gradients(a.policy, batched, part, a.objective)
        offsets.append({name: (on_whole[name] - on_part[name]).detach() for name in stepped})
        batched, _ = adaptation.adapt_parameters(  # the step the offsets give, as the products will take it
            a.policy,
            batched,
            [part],
            a.inner_lr,
            a.second_order,
            a.adapted_names,
            log_step_sizes,
            index,
            a.objective,
            offsets[-1:],
        )
    return offsets


class Linearization:
    """The adapted policies' outputs at ``theta``, with the reverse pass kept for reuse.

    :meth:`pull_back` maps a cotangent of the outputs to a gradient with respect to ``theta`` (``J^T w``);
    :meth:`fisher_vector_product` gives ``v -> (J^T F J + damping I) v``.
    """

    def __init__(self, adapted_outputs: AdaptedOutputs, theta: th.Tensor, record: bool | None = None) -> None:
        self.adapted_outputs, self.theta = adapted_outputs, theta
        self.tangent = TangentMap(adapted_outputs, record)
        primal, self._pullback = vjp(adapted_outputs, theta)[:2]
        self.outputs, self.log_std = primal[0].detach(), primal[1].detach()

    def pull_back(self, d_outputs: th.Tensor, d_log_std: th.Tensor) -> th.Tensor:
        (vector,) = self._pullback((d_outputs, d_log_std))
        return vector

    def fisher_vector_product(self, damping: float) -> Callable[[th.Tensor], th.Tensor]:
        gaussian = self.adapted_outputs.gaussian
        n_tasks, n_samples = self.outputs.shape[0], self.outputs.shape[0] * self.outputs.shape[1]
        inverse_variance = th.exp(-2 * self.log_std).unsqueeze(1)  # (T, 1, A) against (T, N, A)
        probabilities = th.softmax(self.outputs, dim=-1)

        def product(vector: th.Tensor) -> th.Tensor:
            d_outputs, d_log_std = self.tangent(self.theta, vector)
            if gaussian:
                w_outputs = d_outputs * inverse_variance / n_samples
                w_log_std = 2.0 * d_log_std / n_tasks  # each of a task's N samples contributes 2 / (T N)
            else:
                centred = d_outputs - (probabilities * d_outputs).sum(-1, keepdim=True)
                w_outputs = probabilities * centred / n_samples
                w_log_std = th.zeros_like(d_log_std)
            return self.pull_back(w_outputs, w_log_std) + damping * vector

        return product


def fisher_vector_product(
    adapted_outputs: AdaptedOutputs, theta: th.Tensor, damping: float, record: bool | None = None
) -> Callable[[th.Tensor], th.Tensor]:
    """``v -> (J^T F J + damping I) v`` at ``theta`` (= the KL Hessian there when ``theta`` is ``theta_old``).

    :param record: replay a recording of the forward pass (:class:`TangentMap`); None: by the problem's size.
    """
    return Linearization(adapted_outputs, theta, record).fisher_vector_product(damping)
