"""The inner step's objectives against the exact meta-gradient of a softmax bandit, where it can be enumerated.

A 3-armed bandit task with rewards ``r``; the policy's logits are its action head's output on a constant observation.
The inner step draws N actions from the policy (theta), takes one policy-gradient step on them, and the
post-adaptation return is the adapted policy's expected reward, ``J(theta') = softmax(theta') . r``, known exactly.
So the meta-objective ``F(theta) = E_{a_1..a_N ~ pi_theta} J(theta'(a))`` is a sum over all 3^N outcomes and its
gradient is exact by autograd; an estimator's expectation is the same sum of its per-outcome values weighted by the
outcomes' probabilities, with no sampling noise. Today's estimator (differentiating through the REINFORCE step)
misses the term of ``F``'s gradient that comes from the inner samples' distribution; ProMP's LVC objective puts it
back, to first order in the step size.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.common import adaptation

REWARDS = th.tensor([1.0, 0.2, -0.5], dtype=th.float64)
N_SAMPLES = 3


def bandit_policy() -> ActorCriticPolicy:
    th.manual_seed(0)
    policy = ActorCriticPolicy(
        spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
        spaces.Discrete(3),
        lambda _: 1e-3,
        net_arch={"pi": [], "vf": []},
    ).double()
    with th.no_grad():  # a policy that is not uniform, so that every term is there
        policy.action_net.weight.copy_(th.tensor([[0.3], [-0.2], [0.1]], dtype=th.float64))
        policy.action_net.bias.copy_(th.tensor([0.1, 0.4, -0.3], dtype=th.float64))
    return policy


def logits(policy: ActorCriticPolicy, params: adaptation.Params) -> th.Tensor:
    return adaptation.actor_outputs(policy, params, th.ones(1, 1, 1, dtype=th.float64))[0, 0]


def adapted(
    policy: ActorCriticPolicy, theta: adaptation.Params, outcome: tuple[int, ...], lr: float, objective: str
) -> adaptation.Params:
    data = adaptation.InnerData(
        th.ones(1, len(outcome), 1, dtype=th.float64),
        th.tensor([outcome], dtype=th.float64),
        REWARDS[list(outcome)].unsqueeze(0),  # advantages: the rewards themselves (no baseline)
    )
    batched = adaptation.batch_parameters(theta, 1)
    return adaptation.adapt_parameters(policy, batched, [data], lr, True, objective=objective)[0]  # type: ignore[arg-type]


def meta_gradients(lr: float) -> dict[str, th.Tensor]:
    """The exact gradient of F, and the expectation of each objective's estimator, flattened."""
    policy = bandit_policy()
    names = adaptation.actor_parameter_names(policy)
    theta = {name: p.detach().clone().requires_grad_(True) for name, p in policy.named_parameters() if name in names}
    leaves = list(theta.values())
    probabilities = th.softmax(logits(policy, adaptation.batch_parameters(theta, 1)), dim=-1)
    exact_objective = th.zeros((), dtype=th.float64)
    expected = {
        objective: th.zeros(sum(p.numel() for p in leaves), dtype=th.float64) for objective in ("reinforce", "lvc")
    }
    for outcome in itertools.product(range(3), repeat=N_SAMPLES):
        probability = th.prod(probabilities[list(outcome)])
        post = {o: th.softmax(logits(policy, adapted(policy, theta, outcome, lr, o)), -1) @ REWARDS for o in expected}
        exact_objective = exact_objective + probability * post["reinforce"]  # F itself: theta' is REINFORCE's step
        for objective in expected:
            gradient = th.autograd.grad(post[objective], leaves, retain_graph=True)
            expected[objective] += probability.detach() * th.cat([g.flatten() for g in gradient])
    exact = th.cat([g.flatten() for g in th.autograd.grad(exact_objective, leaves)])
    return {"exact": exact, **expected}


@pytest.fixture(scope="module")
def at_two_step_sizes() -> dict[float, dict[str, th.Tensor]]:
    return {lr: meta_gradients(lr) for lr in (0.2, 0.1)}


def test_the_reinforce_estimator_misses_the_sampling_term_and_lvc_puts_it_back_to_first_order(
    at_two_step_sizes: dict[float, dict[str, th.Tensor]],
) -> None:
    errors = {
        lr: {objective: float((g[objective] - g["exact"]).norm()) for objective in ("reinforce", "lvc")}
        for lr, g in at_two_step_sizes.items()
    }
    for lr, error in errors.items():
        scale = float(at_two_step_sizes[lr]["exact"].norm())
        assert error["reinforce"] > 0.02 * scale, (lr, error)  # off by the missing term
        assert error["lvc"] < 0.25 * error["reinforce"], (lr, error)
    # halving the step: REINFORCE's bias is first order in it (halves), LVC's second order (quarters or less)
    assert 0.4 < errors[0.1]["reinforce"] / errors[0.2]["reinforce"] < 0.6, errors
    assert errors[0.1]["lvc"] / errors[0.2]["lvc"] < 0.35, errors


def test_both_objectives_take_the_same_inner_step_bitwise() -> None:
    policy = bandit_policy()
    names = adaptation.actor_parameter_names(policy)
    theta = {name: p.detach().clone() for name, p in policy.named_parameters() if name in names}
    steps = [adapted(policy, theta, (0, 2, 1), 0.1, objective) for objective in adaptation.INNER_OBJECTIVES]
    for name in steps[0]:
        assert th.equal(steps[0][name], steps[1][name]), name


def test_an_unknown_inner_objective_is_refused_naming_the_allowed_ones() -> None:
    from sb3_maml import MAMLTRPO

    with pytest.raises(ValueError, match="inner_objective must be one of 'reinforce', 'lvc', got 'dice'"):
        MAMLTRPO("MlpPolicy", "MAML-PointNav-v0", inner_objective="dice")  # type: ignore[arg-type]


# The other levers against memorization: which tensors adapt, and TAML's inequality penalty -------------------------


@pytest.mark.parametrize(("which", "moved"), [("all", None), ("head", "action_net."), ("body", "mlp_extractor.")])
def test_the_inner_step_moves_only_the_tensors_asked_for_and_learns_a_size_for_each(
    which: str, moved: str | None
) -> None:
    from sb3_maml import MAMLTRPO
    from tests.helpers import TINY, point_nav

    model = MAMLTRPO("MlpPolicy", point_nav(), seed=0, adapted_tensors=which, learn_inner_lr=True, **TINY)  # type: ignore[arg-type]
    rollouts = model.sampler.collect(
        model.sample_tasks(), model.initial_parameters(4), model.n_steps, lambda *_: True, 0
    )
    before, after = model.initial_parameters(4), model.adapt(rollouts)
    changed = {name for name in before if not th.equal(before[name], after[name])}
    if moved is None:
        assert changed == set(before)
    else:
        assert changed and all(name.startswith(moved) or name == "log_std" for name in changed), changed
        assert ("log_std" in changed) is (which == "head")
    assert model.log_inner_lr is not None and model.log_inner_lr.shape[1] == len(changed)
    model.sampler.close()


def test_the_inequality_penalty_is_the_policy_gradient_of_the_return_weighted_sum_of_the_tasks_returns() -> None:
    from sb3_maml.maml_trpo import trust_region
    from sb3_maml.maml_trpo.outer_step import inequality_surrogate, task_return_weights

    policy = bandit_policy()
    names = adaptation.actor_parameter_names(policy)
    like = [p for name, p in policy.named_parameters() if name in names]
    theta_old = trust_region.flatten([p.detach() for p in like])
    task_rewards = th.stack([REWARDS, th.tensor([-0.5, 0.8, 0.0], dtype=th.float64)])
    generator = th.Generator().manual_seed(0)
    probabilities = th.softmax(logits(policy, adaptation.batch_parameters(dict(zip(names, like, strict=True)), 1)), -1)
    actions = th.multinomial(probabilities.detach().expand(2, 3), 40_000, replacement=True, generator=generator)
    rewards = th.gather(task_rewards, 1, actions)
    pre = adaptation.InnerData(
        th.ones(2, 40_000, 1, dtype=th.float64), actions.double(), rewards - rewards.mean(1, keepdim=True)
    )
    weights = task_return_weights([[float(r.mean())] for r in rewards])
    theta = theta_old.clone().requires_grad_(True)
    (estimate,) = th.autograd.grad(inequality_surrogate(policy, names, like, pre, weights, theta_old)(theta), theta)

    exact_theta = theta_old.clone().requires_grad_(True)
    params = dict(zip(names, trust_region.unflatten(exact_theta, like), strict=True))
    returns = th.softmax(logits(policy, adaptation.batch_parameters(params, 1)), -1) @ task_rewards.T  # J_i(theta)
    (exact,) = th.autograd.grad((weights.double() * returns).mean(), exact_theta)
    assert float((estimate - exact).norm()) < 0.05 * float(exact.norm()), (estimate, exact)
    assert weights.tolist() == [-1.0, 1.0] or weights.tolist() == [1.0, -1.0]


def test_task_weights_of_equal_returns_are_zero_so_the_penalty_does_nothing() -> None:
    from sb3_maml.maml_trpo.outer_step import task_return_weights

    assert task_return_weights([[2.0], [2.0, 2.0]]).tolist() == [0.0, 0.0]
