"""The metaworld_plus preset: Meta-World+'s MAML-TRPO configuration (docs/guide/metaworld_plus.md), its Xavier-uniform
policy and its advantages divided by their variance."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th
from torch import nn

from sb3_maml import MAMLTRPO
from sb3_maml.app.config import CONFIGS, with_preset
from tests.helpers import TINY, point_nav


def test_the_preset_is_their_configuration_and_builds_their_285k_parameter_policy() -> None:
    config = with_preset(CONFIGS["paper"], "metaworld_plus")
    assert (config.max_episode_steps, config.iterations, config.meta_batch_size, config.episodes_per_task) == (
        500,
        100,
        20,
        10,
    )
    assert config.iterations * config.meta_batch_size * config.episodes_per_task * 500 * 2 == 20_000_000
    assert config.inner_lr == pytest.approx(0.1 / 20) and config.baseline == "linear"
    assert (config.protocol, config.deterministic_eval, config.final_test_tasks) == ("metaworld_plus", True, 200)
    assert config.metaworld_evaluator  # and Metaworld's own evaluator beside it
    model = MAMLTRPO(config.policy, "ML10-train-v0", seed=0, n_workers=1, **config.model_kwargs())
    actor = sum(p.numel() for n, p in model.policy.named_parameters() if n in model.actor_parameter_names)
    assert actor == 39 * 512 + 512 + 512 * 512 + 512 + 512 * 4 + 4 + 4  # 285,192
    assert model.normalize_advantage == "variance" and model.policy.log_std.tolist() == [0.0] * 4


def test_the_xavier_policy_starts_its_actor_xavier_uniform_with_zero_biases() -> None:
    model = MAMLTRPO("XavierMlpPolicy", point_nav(), seed=0, **{**TINY, "policy_kwargs": {"net_arch": [256, 256]}})  # type: ignore[arg-type]
    layers = [
        m
        for m in [*model.policy.mlp_extractor.policy_net.modules(), model.policy.action_net]
        if isinstance(m, nn.Linear)
    ]
    assert len(layers) == 3
    for layer in layers:
        bound = math.sqrt(6.0 / (layer.in_features + layer.out_features))
        weights = layer.weight.detach()
        assert float(weights.abs().max()) <= bound and float(weights.abs().max()) > 0.9 * bound
        assert float(weights.std()) == pytest.approx(bound / math.sqrt(3), rel=0.1)  # uniform on [-b, b]
        assert th.equal(layer.bias.detach(), th.zeros_like(layer.bias))
    orthogonal = MAMLTRPO("MlpPolicy", point_nav(), seed=0, **{**TINY, "policy_kwargs": {"net_arch": [256, 256]}})  # type: ignore[arg-type]
    assert float(orthogonal.policy.action_net.weight.detach().abs().max()) < 0.1  # SB3: orthogonal, gain 0.01


def test_advantages_divided_by_their_variance_are_the_std_normalised_ones_over_the_std() -> None:
    by_std = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", **TINY)  # type: ignore[arg-type]
    by_var = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", normalize_advantage="variance", **TINY)  # type: ignore[arg-type]
    raw = MAMLTRPO("MlpPolicy", point_nav(), seed=0, baseline="linear", normalize_advantage=False, **TINY)  # type: ignore[arg-type]
    phases = [model.collect_meta_batch()[0] for model in (by_std, by_var, raw)]
    for model in (by_std, by_var, raw):
        model.sampler.close()
    advantages = raw_advantages = phases[2].advantages.double()
    std, var = raw_advantages.std(dim=1, keepdim=True), raw_advantages.var(dim=1, keepdim=True)
    centred = advantages - advantages.mean(dim=1, keepdim=True)
    np.testing.assert_allclose(phases[0].advantages.double(), centred / (std + 1e-8), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(phases[1].advantages.double(), centred / (var + 1e-8), rtol=1e-4, atol=1e-6)


def test_another_advantage_normalisation_is_refused_naming_the_allowed_ones() -> None:
    with pytest.raises(ValueError, match=r"normalize_advantage must be True \(by the std\), 'variance' or False"):
        MAMLTRPO("MlpPolicy", point_nav(), normalize_advantage="std")  # type: ignore[arg-type]
