"""The maths of TRPO's step (Schulman et al., 2015, appendix C), as small functions with their own tests.

The step maximises a surrogate ``L(theta)`` subject to ``KL(theta_old, theta) <= delta``: the direction
``s = F^-1 g`` solves the Fisher system by conjugate gradient, using only Fisher-vector products (the
Hessian of the KL at ``theta_old``); the largest step along it is ``sqrt(2 delta / s^T F s)``, shrunk by a
backtracking line search until the surrogate improves within the KL bound.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch as th


def flat_gradient(
    output: th.Tensor,
    inputs: Sequence[th.Tensor],
    create_graph: bool = False,
    retain_graph: bool | None = None,
) -> th.Tensor:
    """The gradient of a scalar with respect to ``inputs``, flattened into one vector.

    Unlike ``sb3_contrib.common.utils.flat_grad``, inputs the output does not depend on contribute zeros
    instead of being dropped, so the vector always lines up with :func:`flatten` of the inputs.
    """
    grads = th.autograd.grad(
        output, list(inputs), create_graph=create_graph, retain_graph=retain_graph, allow_unused=True
    )
    return th.cat([(th.zeros_like(x) if g is None else g).reshape(-1) for x, g in zip(inputs, grads, strict=True)])


def flatten(tensors: Sequence[th.Tensor]) -> th.Tensor:
    """Concatenate tensors into one flat vector."""
    return th.cat([t.reshape(-1) for t in tensors])


def unflatten(vector: th.Tensor, like: Sequence[th.Tensor]) -> list[th.Tensor]:
    """Split a flat vector into tensors shaped like ``like`` (the inverse of :func:`flatten`)."""
    total = sum(t.numel() for t in like)
    if total != vector.numel():
        raise ValueError(f"vector has {vector.numel()} entries, the tensors {total}")
    out, start = [], 0
    for t in like:
        out.append(vector[start : start + t.numel()].view_as(t))
        start += t.numel()
    return out


def fisher_vector_product(
    kl: th.Tensor, params: Sequence[th.Tensor], damping: float
) -> Callable[[th.Tensor], th.Tensor]:
    """``v -> (H_KL + damping I) v``, with ``H_KL`` the Hessian of ``kl`` at ``params`` (double backward).

    At ``theta_old`` the KL's Hessian is the Fisher information of the policy (of the adapted policies, for
    MAML, pulled back through the inner step), positive semi-definite; damping keeps CG well posed.
    """
    grad_kl = flat_gradient(kl, params, create_graph=True)

    def product(vector: th.Tensor) -> th.Tensor:
        return flat_gradient(grad_kl @ vector, params, retain_graph=True) + damping * vector

    return product


def max_step_size(direction: th.Tensor, fisher_direction: th.Tensor, max_kl: float) -> float:
    """The step length ``beta`` for which the quadratic KL model ``beta^2 s^T F s / 2`` equals ``max_kl``."""
    curvature = float(direction @ fisher_direction)
    if not curvature > 0:
        raise FloatingPointError(f"non-positive curvature s^T F s = {curvature}; the Fisher system is degenerate")
    return (2.0 * max_kl / curvature) ** 0.5


@dataclass(frozen=True)
class LineSearchResult:
    """Outcome of :func:`backtracking_line_search`."""

    accepted: bool
    params: th.Tensor  # the accepted parameters, or the original ones (the same tensor) when none was
    steps: int  # candidates evaluated
    surrogate: float  # surrogate at the returned parameters
    kl: float  # KL at the returned parameters (0 when none was accepted)


def backtracking_line_search(
    evaluate: Callable[[th.Tensor], tuple[float, float]],
    params: th.Tensor,
    full_step: th.Tensor,
    surrogate_before: float,
    max_kl: float,
    shrink: float = 0.8,
    max_steps: int = 15,
) -> LineSearchResult:
    """Try ``params + shrink**j * full_step`` for j = 0, 1, ... and accept the first candidate whose
    surrogate exceeds ``surrogate_before`` with a KL of at most ``max_kl``.

    :param evaluate: candidate parameters -> (surrogate, KL from the old policy).
    :return: the result; when no candidate is accepted, ``params`` is returned unchanged.
    """
    for j in range(max_steps):
        candidate = params + (shrink**j) * full_step
        surrogate, kl = evaluate(candidate)
        if kl <= max_kl and surrogate > surrogate_before:
            return LineSearchResult(True, candidate, j + 1, surrogate, kl)
    return LineSearchResult(False, params, max_steps, surrogate_before, 0.0)
