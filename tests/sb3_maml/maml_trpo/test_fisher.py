"""The forward-over-reverse Fisher-vector product equals the double-backward Hessian of the KL."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_maml.common import adaptation
from sb3_maml.maml_trpo import fisher, trust_region
from tests.helpers import setup_problem


def reference_kl(policy, names, like, inner, post_obs, adapt, second_order, lr):  # type: ignore[no-untyped-def]
    def adapted(theta: th.Tensor) -> adaptation.Params:
        params = dict(zip(names, trust_region.unflatten(theta, like), strict=True))
        batched = adaptation.batch_parameters(params, 3)
        for d in inner:
            batched, _ = adaptation.inner_step(
                policy, batched, d.observations, d.actions, d.advantages, lr, second_order=second_order, adapt=adapt
            )
        return batched

    return adapted


@pytest.mark.parametrize("second_order", [True, False])
@pytest.mark.parametrize("space", [gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(4)], ids=["box", "discrete"])
@pytest.mark.parametrize("n_inner, adapt_log_std", [(0, True), (1, True), (2, True), (1, False)])
def test_matches_the_double_backward_hessian(
    space: gym.Space, second_order: bool, n_inner: int, adapt_log_std: bool
) -> None:
    policy, names, like, inner, post_obs, theta_old = setup_problem(space, n_inner)
    adapt = [n for n in names if adapt_log_std or n != "log_std"]
    adapted = reference_kl(policy, names, like, inner, post_obs, adapt, second_order, lr=0.4)
    with th.no_grad():
        old = adaptation.distribution(policy, adapted(theta_old), post_obs)
    theta = theta_old.clone().requires_grad_(True)
    kl = adaptation.kl_per_sample(old, adaptation.distribution(policy, adapted(theta), post_obs)).mean()
    reference = trust_region.fisher_vector_product(kl, [theta], damping=0.01)

    outputs = fisher.AdaptedOutputs(policy, names, like, adapt, inner, post_obs, 0.4, second_order)
    fast = fisher.fisher_vector_product(outputs, theta_old, damping=0.01)
    gen = th.Generator().manual_seed(1)
    for _ in range(3):
        v = th.randn(theta_old.shape, generator=gen, dtype=th.float64)
        th.testing.assert_close(fast(v), reference(v), rtol=1e-9, atol=1e-12)


def subsampled_outputs(policy, names, like, inner, post_obs, theta, every, objective="reinforce", sizes=None):  # type: ignore[no-untyped-def]
    step_size_name = None if sizes is None else "sizes"
    names, like = (names, like) if sizes is None else ([*names, "sizes"], [*like, sizes])
    theta = theta if sizes is None else th.cat([theta, sizes.flatten()])
    args = (policy, names, like, names, fisher.subsample(inner, every), post_obs[:, ::every], 0.4, True, step_size_name)
    part = fisher.AdaptedOutputs(*args, objective)
    offsets = fisher.curvature_offsets(part, theta, inner)
    return fisher.AdaptedOutputs(*args, objective, offsets), theta


@pytest.mark.parametrize("objective", adaptation.INNER_OBJECTIVES)
@pytest.mark.parametrize("n_inner, learned_sizes", [(1, False), (2, False), (2, True)])
def test_the_subsampled_curvature_keeps_the_full_datas_adapted_outputs(
    n_inner: int, learned_sizes: bool, objective: adaptation.InnerObjective
) -> None:
    policy, names, like, inner, post_obs, theta = setup_problem(gym.spaces.Box(-1, 1, (2,)), n_inner)
    sizes = th.log(th.tensor([[0.3, 0.5, 0.2, 0.4, 0.6, 0.1, 0.7]], dtype=th.float64)).repeat(n_inner, 1)
    sizes = sizes if learned_sizes else None
    subsampled, theta = subsampled_outputs(policy, names, like, inner, post_obs, theta, 2, objective, sizes)
    step_size_name = None if sizes is None else "sizes"
    full_names, full_like = (names, like) if sizes is None else ([*names, "sizes"], [*like, sizes])
    exact = fisher.AdaptedOutputs(
        policy, full_names, full_like, names, inner, post_obs[:, ::2], 0.4, True, step_size_name, objective
    )
    for ours, theirs in zip(subsampled(theta), exact(theta), strict=True):
        th.testing.assert_close(ours, theirs, rtol=1e-12, atol=1e-12)
    plain = fisher.AdaptedOutputs(
        policy, full_names, full_like, names, fisher.subsample(inner, 2), post_obs[:, ::2], 0.4, True, step_size_name
    )
    assert not th.allclose(plain(theta)[0], exact(theta)[0])  # the offsets are what keeps them


def test_the_subsampled_curvature_takes_the_inner_hessian_on_the_subsample_only() -> None:
    """One step: the tangent is the post-adaptation Jacobian at the full data's adapted parameters applied to the
    adaptation's tangent on every other sample, ``J_post(theta'_full) (I - alpha H_sub) v``."""
    policy, names, like, inner, post_obs, theta = setup_problem(gym.spaces.Box(-1, 1, (2,)), 1)
    subsampled, _ = subsampled_outputs(policy, names, like, inner, post_obs, theta, 2)
    half = fisher.subsample(inner, 2)

    def adapted(data: list, flat: th.Tensor) -> th.Tensor:
        params = adaptation.batch_parameters(dict(zip(names, trust_region.unflatten(flat, like), strict=True)), 3)
        batched, _ = adaptation.adapt_parameters(policy, params, data, 0.4)
        return trust_region.flatten([batched[n] for n in names])

    def post_outputs(adapted_flat: th.Tensor) -> th.Tensor:
        shapes = [th.empty(3, *p.shape, dtype=p.dtype) for p in like]
        batched = dict(zip(names, trust_region.unflatten(adapted_flat, shapes), strict=True))
        return adaptation.actor_outputs(policy, batched, post_obs[:, ::2])

    v = th.randn(theta.shape, generator=th.Generator().manual_seed(3), dtype=th.float64)
    _, adapted_tangent = th.func.jvp(lambda flat: adapted(half, flat), (theta,), (v,))
    _, expected = th.func.jvp(post_outputs, (adapted(inner, theta),), (adapted_tangent,))
    _, (tangent, _) = th.func.jvp(subsampled, (theta,), (v,))
    th.testing.assert_close(tangent, expected, rtol=1e-10, atol=1e-12)
    _, exact_tangent = th.func.jvp(lambda flat: post_outputs(adapted(inner, flat)), (theta,), (v,))
    assert not th.allclose(tangent, exact_tangent)  # the full data's Hessian is another


def test_log_probs_match_sb3() -> None:
    policy, names, like, inner, _, _ = setup_problem(gym.spaces.Box(-1, 1, (2,)), 1)
    params = adaptation.batch_parameters(dict(zip(names, like, strict=True)), 3)
    dist = adaptation.distribution(policy, params, inner[0].observations)
    ours = adaptation.gaussian_log_prob(dist.distribution.mean, params["log_std"].unsqueeze(1), inner[0].actions)
    th.testing.assert_close(ours, adaptation.log_prob(dist, inner[0].actions))


@pytest.mark.parametrize("dtype", [th.float64, th.float32])
@pytest.mark.parametrize("second_order", [True, False])
@pytest.mark.parametrize("space", [gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(4)], ids=["box", "discrete"])
@pytest.mark.parametrize("n_inner", [1, 2])
def test_recorded_products_equal_the_eager_ones_bitwise(
    space: gym.Space, second_order: bool, n_inner: int, dtype: th.dtype
) -> None:
    policy, names, like, inner, post_obs, theta = setup_problem(space, n_inner)
    policy = policy.to(dtype)
    like = [dict(policy.named_parameters())[n] for n in names]
    inner = [adaptation.InnerData(*(t.to(dtype) for t in (d.observations, d.actions, d.advantages))) for d in inner]
    post_obs, theta = post_obs.to(dtype), theta.to(dtype)
    outputs = fisher.AdaptedOutputs(policy, names, like, names, inner, post_obs, 0.4, second_order)
    eager = fisher.fisher_vector_product(outputs, theta, damping=0.01, record=False)
    recorded = fisher.fisher_vector_product(outputs, theta, damping=0.01, record=True)
    gen = th.Generator().manual_seed(2)
    for _ in range(3):
        v = th.randn(theta.shape, generator=gen, dtype=dtype)
        assert th.equal(recorded(v), eager(v))


def test_a_recording_serves_new_data_of_the_same_shapes_and_not_other_shapes() -> None:
    policy, names, like, inner, post_obs, theta = setup_problem(gym.spaces.Box(-1, 1, (2,)), 1)
    fisher.TangentMap._recordings.pop(policy, None)

    def product(inner: list, post_obs: th.Tensor) -> th.Tensor:
        outputs = fisher.AdaptedOutputs(policy, names, like, names, inner, post_obs, 0.4, True)
        return fisher.fisher_vector_product(outputs, theta, damping=0.01, record=True)(th.ones_like(theta))

    product(inner, post_obs)
    _, _, _, other_inner, other_post, _ = setup_problem(gym.spaces.Box(-1, 1, (2,)), 1, seed=5)
    replayed = product(other_inner, other_post)
    assert len(fisher.TangentMap._recordings[policy]) == 1  # replayed, not recorded again
    outputs = fisher.AdaptedOutputs(policy, names, like, names, other_inner, other_post, 0.4, True)
    assert th.equal(replayed, fisher.fisher_vector_product(outputs, theta, 0.01, record=False)(th.ones_like(theta)))
    product(inner, post_obs[:, :4])  # fewer post-adaptation samples: a new recording
    assert len(fisher.TangentMap._recordings[policy]) == 2


def small_policy(**kwargs: object) -> ActorCriticPolicy:
    return ActorCriticPolicy(
        gym.spaces.Box(-1, 1, (3,)),
        gym.spaces.Box(-1, 1, (2,)),
        lambda _: 1e-3,
        net_arch={"pi": [5], "vf": [4]},
        **kwargs,
    )


def test_a_policy_with_a_stateful_module_is_never_recorded() -> None:
    """Dropout (or any module holding state or randomness) has no parameters, yet a recording would freeze it."""
    policy = small_policy()
    assert adaptation.is_plain_mlp(policy)
    policy.mlp_extractor.policy_net.append(th.nn.Dropout(0.5))
    assert not adaptation.is_plain_mlp(policy)
    normed = small_policy()
    normed.mlp_extractor.policy_net.append(th.nn.BatchNorm1d(5, affine=False))  # buffers, no parameters
    assert not adaptation.is_plain_mlp(normed)


def test_recordings_are_keyed_on_the_actor_structure() -> None:
    """Two actors of the same shapes but other activations never share a recorded pass."""
    th.manual_seed(0)
    tanh, relu = small_policy(activation_fn=th.nn.Tanh), small_policy(activation_fn=th.nn.ReLU)
    assert adaptation.actor_structure(tanh) != adaptation.actor_structure(relu)
    keys = []
    for policy in (tanh, relu):
        names = adaptation.actor_parameter_names(policy)
        like = [dict(policy.named_parameters())[n] for n in names]
        inner = [adaptation.InnerData(th.zeros(2, 3, 3), th.zeros(2, 3, 2), th.zeros(2, 3))]
        outputs = fisher.AdaptedOutputs(policy, names, like, names, inner, th.zeros(2, 3, 3), 0.1, True)
        keys.append(fisher.TangentMap(outputs, record=True)._key(trust_region.flatten([p.detach() for p in like])))
    assert keys[0] != keys[1]
