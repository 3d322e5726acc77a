"""Gradient facts of the functional inner step (in the spirit of learn2learn's tests)."""

from __future__ import annotations

import copy
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.distributions import kl_divergence
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from sb3_maml.common import adaptation


class LinearFeatures(BaseFeaturesExtractor):
    """A features extractor with parameters of its own, as users write them for SB3."""

    def __init__(self, observation_space: gym.spaces.Box, features_dim: int = 5) -> None:
        super().__init__(observation_space, features_dim)
        self.linear = th.nn.Linear(int(np.prod(observation_space.shape)), features_dim)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return th.tanh(self.linear(obs))


def make_policy(action_space: gym.Space, dtype: th.dtype = th.float32, **policy_kwargs: Any) -> ActorCriticPolicy:
    policy = ActorCriticPolicy(
        gym.spaces.Box(-1, 1, (3,)),
        action_space,
        lambda _: 1e-3,
        net_arch={"pi": [6, 6], "vf": [4]},
        activation_fn=th.nn.Tanh,
        **policy_kwargs,
    )
    return policy.to(dtype)


def task_data(policy: ActorCriticPolicy, n_tasks: int = 3, n: int = 7, seed: int = 0, dtype: th.dtype = th.float32):
    gen = th.Generator().manual_seed(seed)
    obs = th.randn(n_tasks, n, 3, generator=gen, dtype=dtype)
    if isinstance(policy.action_space, gym.spaces.Discrete):
        actions = th.randint(0, int(policy.action_space.n), (n_tasks, n), generator=gen).to(dtype)
    else:
        actions = th.randn(n_tasks, n, 2, generator=gen, dtype=dtype)
    advantages = th.randn(n_tasks, n, generator=gen, dtype=dtype)
    return obs, actions, advantages


EXTRACTORS = {
    "own-extractor": {"features_extractor_class": LinearFeatures},  # one module under three names in the policy
    "unshared-extractors": {"features_extractor_class": LinearFeatures, "share_features_extractor": False},
}


@pytest.fixture(params=["box", "discrete", *EXTRACTORS])
def policy(request: pytest.FixtureRequest) -> ActorCriticPolicy:
    th.manual_seed(0)
    space = gym.spaces.Discrete(4) if request.param == "discrete" else gym.spaces.Box(-1, 1, (2,))
    return make_policy(space, **EXTRACTORS.get(request.param, {}))


def test_actor_parameters_leave_out_the_value_head(policy: ActorCriticPolicy) -> None:
    names = adaptation.actor_parameter_names(policy)
    assert not any("value" in name for name in names)
    assert ("log_std" in names) == isinstance(policy.action_space, gym.spaces.Box)
    assert "action_net.weight" in names and "mlp_extractor.policy_net.0.weight" in names


def test_inner_step_equals_sgd_on_a_deep_copy(policy: ActorCriticPolicy) -> None:
    names = adaptation.actor_parameter_names(policy)
    obs, actions, advantages = task_data(policy)
    theta = adaptation.actor_parameters(policy, names)
    adapted, losses = adaptation.inner_step(
        policy, adaptation.batch_parameters(theta, 3), obs, actions, advantages, inner_lr=0.3
    )
    for task in range(3):
        clone = copy.deepcopy(policy)
        optimizer = th.optim.SGD([p for n, p in clone.named_parameters() if n in names], lr=0.3)
        dist = clone.get_distribution(obs[task])
        loss = -(dist.log_prob(actions[task]) * advantages[task]).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        assert losses[task].item() == pytest.approx(loss.item(), abs=1e-6)
        for name, param in clone.named_parameters():
            if name in names:
                th.testing.assert_close(adapted[name][task], param.detach(), atol=1e-6, rtol=1e-5)


def test_inner_step_never_touches_the_policy(policy: ActorCriticPolicy) -> None:
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    names = adaptation.actor_parameter_names(policy)
    obs, actions, advantages = task_data(policy)
    adaptation.inner_step(
        policy,
        adaptation.batch_parameters(adaptation.actor_parameters(policy, names), 3),
        obs,
        actions,
        advantages,
        0.5,
    )
    for key, value in policy.state_dict().items():
        assert th.equal(value, before[key])
    assert all(p.grad is None for p in policy.parameters())
    assert all(isinstance(p, th.nn.Parameter) for p in policy.parameters())  # none left a task's tensor behind


def test_parameters_kept_out_of_adaptation_pass_through() -> None:
    policy = make_policy(gym.spaces.Box(-1, 1, (2,)))
    names = adaptation.actor_parameter_names(policy)
    obs, actions, advantages = task_data(policy)
    theta = adaptation.batch_parameters(adaptation.actor_parameters(policy, names), 3)
    adapted, _ = adaptation.inner_step(
        policy, theta, obs, actions, advantages, 0.5, adapt=[n for n in names if n != "log_std"]
    )
    assert th.equal(adapted["log_std"], theta["log_std"])
    assert not th.equal(adapted["action_net.weight"], theta["action_net.weight"])


def meta_objective(policy: ActorCriticPolicy, theta_flat: th.Tensor, second_order: bool) -> th.Tensor:
    """Mean over tasks of the post-adaptation log-likelihood-weighted advantages, as a function of theta."""
    names = adaptation.actor_parameter_names(policy)
    shapes = [p for n, p in policy.named_parameters() if n in names]
    pieces, start = {}, 0
    for name, like in zip(names, shapes, strict=True):
        pieces[name] = theta_flat[start : start + like.numel()].view_as(like)
        start += like.numel()
    obs, actions, advantages = task_data(policy, dtype=th.float64, seed=1)
    post_obs, post_actions, post_adv = task_data(policy, dtype=th.float64, seed=2)
    adapted, _ = adaptation.inner_step(
        policy,
        adaptation.batch_parameters(pieces, 3),
        obs,
        actions,
        advantages,
        0.7,
        second_order=second_order,
    )
    dist = adaptation.distribution(policy, adapted, post_obs)
    return (adaptation.log_prob(dist, post_actions) * post_adv).mean()


def test_second_order_meta_gradient_matches_finite_differences(policy: ActorCriticPolicy) -> None:
    policy = policy.to(th.float64)
    names = adaptation.actor_parameter_names(policy)
    theta = th.cat([p.detach().reshape(-1) for n, p in policy.named_parameters() if n in names]).requires_grad_()
    (gradient,) = th.autograd.grad(meta_objective(policy, theta, second_order=True), theta)
    (first_order,) = th.autograd.grad(meta_objective(policy, theta, second_order=False), theta)
    gen = th.Generator().manual_seed(3)
    eps = 1e-5
    for _ in range(4):
        v = th.randn(theta.shape, generator=gen, dtype=th.float64)
        with th.no_grad():
            fd = (meta_objective(policy, theta + eps * v, True) - meta_objective(policy, theta - eps * v, True)) / (
                2 * eps
            )
        assert float(gradient @ v) == pytest.approx(float(fd), rel=1e-5, abs=1e-9)
    # The Hessian term reaches the initial parameters: first order differs from the true meta-gradient.
    assert not th.allclose(gradient, first_order, rtol=1e-3, atol=1e-6)


def test_log_prob_and_kl_match_sb3_on_flat_batches(policy: ActorCriticPolicy) -> None:
    names = adaptation.actor_parameter_names(policy)
    obs, actions, _ = task_data(policy)
    params = adaptation.batch_parameters(adaptation.actor_parameters(policy, names), 3)
    ours = adaptation.distribution(policy, params, obs)
    for task in range(3):
        reference = copy.copy(policy.get_distribution(obs[task]))
        th.testing.assert_close(adaptation.log_prob(ours, actions)[task], reference.log_prob(actions[task]))
    gen = th.Generator().manual_seed(5)
    shifted = {k: v + 0.1 * th.randn(v.shape, generator=gen) for k, v in params.items()}
    other = adaptation.distribution(policy, shifted, obs)
    kl = adaptation.kl_per_sample(ours, other)
    assert kl.shape == (3, 7) and bool((kl > 0).all())
    flat_p = copy.copy(policy.action_dist).proba_distribution(
        *((ours.distribution.mean[0], params["log_std"][0]) if "log_std" in params else (ours.distribution.logits[0],))
    )
    flat_q = copy.copy(policy.action_dist).proba_distribution(
        *(
            (other.distribution.mean[0], shifted["log_std"][0])
            if "log_std" in shifted
            else (other.distribution.logits[0],)
        )
    )
    reference_kl = kl_divergence(flat_p, flat_q)
    reference_kl = reference_kl.sum(-1) if reference_kl.dim() == 2 else reference_kl
    th.testing.assert_close(kl[0], reference_kl)


def test_adapted_policy_predicts_with_the_adapted_parameters() -> None:
    policy = make_policy(gym.spaces.Box(-1, 1, (2,)))
    names = adaptation.actor_parameter_names(policy)
    obs, actions, advantages = task_data(policy)
    adapted, _ = adaptation.inner_step(
        policy,
        adaptation.batch_parameters(adaptation.actor_parameters(policy, names), 3),
        obs,
        actions,
        advantages,
        1.0,
    )
    clone = adaptation.adapted_policy(policy, {k: v[1] for k, v in adapted.items()})
    probe = np.zeros((1, 3), dtype=np.float32)
    expected = adaptation.actor_outputs(policy, {k: v[1:2] for k, v in adapted.items()}, th.zeros(1, 1, 3))
    action, _ = clone.predict(probe, deterministic=True)
    np.testing.assert_allclose(action, np.clip(expected[0].detach().numpy(), -1, 1), atol=1e-6)
    assert not np.allclose(action, policy.predict(probe, deterministic=True)[0])
    pickle.dumps(clone)
    with pytest.raises(KeyError, match="not a parameter"):
        adaptation.adapted_policy(policy, {"no_such.weight": th.zeros(1)})
