"""The TRPO maths helpers, each on problems with known answers."""

from __future__ import annotations

import pytest
import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver

from sb3_maml.maml_trpo import trust_region


def test_flat_gradient_fills_zeros_for_unused_inputs() -> None:
    a, b = th.tensor([1.0, 2.0], requires_grad=True), th.tensor([[3.0]], requires_grad=True)
    g = trust_region.flat_gradient((a**2).sum(), [a, b])
    assert th.equal(g, th.tensor([2.0, 4.0, 0.0]))


def test_flatten_unflatten_round_trip() -> None:
    tensors = [th.arange(6.0).view(2, 3), th.tensor([7.0])]
    flat = trust_region.flatten(tensors)
    assert [t.tolist() for t in trust_region.unflatten(flat, tensors)] == [t.tolist() for t in tensors]
    with pytest.raises(ValueError, match="entries"):
        trust_region.unflatten(th.zeros(3), tensors)


def test_fisher_vector_product_is_the_hessian_times_v_plus_damping() -> None:
    matrix = th.tensor([[2.0, 0.5], [0.5, 1.0]])
    x = th.zeros(2, requires_grad=True)
    product = trust_region.fisher_vector_product(0.5 * x @ matrix @ x, [x], damping=0.1)
    v = th.tensor([1.0, -2.0])
    th.testing.assert_close(product(v), matrix @ v + 0.1 * v)
    th.testing.assert_close(product(v), matrix @ v + 0.1 * v)  # reusable: the graph is retained


def test_conjugate_gradient_solves_the_fisher_system() -> None:
    th.manual_seed(0)
    matrix = th.tensor([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]])
    b = th.tensor([1.0, 2.0, 3.0])
    solution = conjugate_gradient_solver(lambda v: matrix @ v, b, max_iter=10)
    th.testing.assert_close(matrix @ solution, b, atol=1e-4, rtol=1e-4)


def test_max_step_size_puts_the_quadratic_kl_on_the_bound() -> None:
    s, fs = th.tensor([1.0, 2.0]), th.tensor([3.0, 1.0])
    beta = trust_region.max_step_size(s, fs, max_kl=0.01)
    assert 0.5 * beta**2 * float(s @ fs) == pytest.approx(0.01)
    with pytest.raises(FloatingPointError, match="curvature"):
        trust_region.max_step_size(s, -fs, max_kl=0.01)


def test_line_search_takes_the_first_improving_step_within_the_bound() -> None:
    params, step = th.zeros(1), th.ones(1)

    def evaluate(candidate: th.Tensor) -> tuple[float, float]:
        x = float(candidate)
        return x, x**2  # surrogate grows with x, KL = x^2

    result = trust_region.backtracking_line_search(evaluate, params, step, 0.0, max_kl=0.5, shrink=0.5, max_steps=5)
    assert result.accepted and result.steps == 2 and float(result.params) == 0.5 and result.kl == 0.25


def test_line_search_rejects_everything_and_returns_the_same_tensor() -> None:
    params = th.tensor([1.0, 2.0])
    calls = []

    def evaluate(candidate: th.Tensor) -> tuple[float, float]:
        calls.append(candidate)
        return float("nan"), float("nan")

    result = trust_region.backtracking_line_search(evaluate, params, th.ones(2), 0.0, 0.01, 0.8, 15)
    assert not result.accepted and result.params is params and result.steps == 15 == len(calls)
