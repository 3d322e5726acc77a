"""Learned inner step sizes (Meta-SGD per tensor, per step): the inner step, the outer step through them, saving."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_maml import MAMLTRPO
from sb3_maml.common import adaptation
from sb3_maml.evaluation import adaptation_rollouts
from sb3_maml.maml_trpo import fisher, outer_step, trust_region
from sb3_maml.maml_trpo.advantages import make_phase_batch
from tests.helpers import TINY, point_nav, setup_problem


def learned(**overrides: object) -> MAMLTRPO:
    return MAMLTRPO("MlpPolicy", point_nav(), **{**TINY, "seed": 0, "learn_inner_lr": True, **overrides})  # type: ignore[arg-type]


def test_step_sizes_at_the_fixed_rate_adapt_as_the_fixed_rate_does() -> None:
    policy, names, like, inner, _, _ = setup_problem(gym.spaces.Box(-1, 1, (2,)), n_inner=2)
    params = adaptation.batch_parameters(dict(zip(names, like, strict=True)), 3)
    fixed, _ = adaptation.adapt_parameters(policy, params, inner, 0.1)
    log_sizes = adaptation.initial_log_step_sizes(0.1, 2, len(names)).to(th.float64)
    sized, _ = adaptation.adapt_parameters(policy, params, inner, 0.1, log_step_sizes=log_sizes)
    for name in names:
        th.testing.assert_close(sized[name], fixed[name])


def test_each_tensor_and_step_moves_by_its_own_step_size() -> None:
    policy, names, like, inner, _, _ = setup_problem(gym.spaces.Box(-1, 1, (2,)), n_inner=2)
    params = adaptation.batch_parameters(dict(zip(names, like, strict=True)), 3)
    frozen = names.index("action_net.weight")
    log_sizes = adaptation.initial_log_step_sizes(0.1, 1, len(names)).to(th.float64)
    log_sizes[0, frozen] = -80.0  # a step size of 1e-35: that tensor stays where it is
    sized, _ = adaptation.adapt_parameters(policy, params, inner[:1], 0.1, log_step_sizes=log_sizes)
    th.testing.assert_close(sized["action_net.weight"], params["action_net.weight"])
    assert not th.allclose(sized["action_net.bias"], params["action_net.bias"])
    # A second step past the learned rows uses the last row; ``first_step`` picks the row.
    two = adaptation.initial_log_step_sizes(0.1, 2, len(names)).to(th.float64)
    two[1] = math.log(0.3)
    second, _ = adaptation.adapt_parameters(policy, params, inner[:1], 0.1, log_step_sizes=two, first_step=1)
    fixed, _ = adaptation.adapt_parameters(policy, params, inner[:1], 0.3)
    for name in names:
        th.testing.assert_close(second[name], fixed[name])


@pytest.mark.parametrize("second_order", [True, False], ids=["second order", "first order"])
def test_the_outer_steps_fisher_products_cover_the_step_sizes_exactly(second_order: bool) -> None:
    policy, names, like, inner, post_obs, theta = setup_problem(gym.spaces.Box(-1, 1, (2,)), n_inner=2)
    log_sizes = adaptation.initial_log_step_sizes(0.1, 2, len(names)).to(th.float64)
    all_names, all_like = [*names, outer_step.STEP_SIZE_NAME], [*like, log_sizes]
    full = th.cat([theta, log_sizes.flatten()])
    outputs = fisher.AdaptedOutputs(
        policy, all_names, all_like, names, inner, post_obs, 0.1, second_order, outer_step.STEP_SIZE_NAME
    )

    with th.no_grad():
        old_outputs, old_log_std = outputs(full)
    old = adaptation.action_distribution(policy, {"log_std": old_log_std}, old_outputs)
    candidate = full.clone().requires_grad_(True)
    new_outputs, new_log_std = outputs(candidate)
    new = adaptation.action_distribution(policy, {"log_std": new_log_std}, new_outputs)
    reference = trust_region.fisher_vector_product(adaptation.kl_per_sample(old, new).mean(), [candidate], 0.0)
    vector = th.randn(full.shape, generator=th.Generator().manual_seed(1), dtype=th.float64)
    product = fisher.fisher_vector_product(outputs, full, damping=0.0, record=False)(vector)
    th.testing.assert_close(product, reference(vector), rtol=1e-9, atol=1e-12)
    sizes_part = product[theta.numel() :]
    assert bool((sizes_part != 0).any()), "the step sizes must be in the trust region's metric"


def test_learned_step_sizes_change_in_training_and_are_logged(tmp_path: Path) -> None:
    model = learned(num_inner_steps=2)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    start = model.inner_step_sizes
    assert len(start) == 2
    assert all(math.isclose(size, 0.1, rel_tol=1e-6) for sizes in start for size in sizes.values())
    model.learn(3 * model.steps_per_iteration)
    assert model.inner_step_sizes != start
    assert all(size > 0 for sizes in model.inner_step_sizes for size in sizes.values())
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"train/inner_lr/0/log_std", "train/inner_lr/1/action_net.weight"} <= set(header)


def test_a_saved_model_keeps_its_learned_step_sizes_and_adapts_with_them(tmp_path: Path) -> None:
    model = learned()
    model.learn(2 * model.steps_per_iteration)
    model.save(tmp_path / "model.zip")
    loaded = MAMLTRPO.load(tmp_path / "model.zip", env=point_nav())
    assert loaded.inner_step_sizes == model.inner_step_sizes
    assert loaded.log_inner_lr is not None and model.log_inner_lr is not None
    assert th.equal(loaded.log_inner_lr, model.log_inner_lr)


def test_the_learned_step_sizes_are_what_adapt_uses() -> None:
    model = learned()
    model.learn(2 * model.steps_per_iteration)
    assert model.log_inner_lr is not None
    rollouts, _ = adaptation_rollouts(model, model.sample_tasks(2), num_inner_steps=0, seed=5)
    params = model.initial_parameters(2)
    phase = make_phase_batch(
        rollouts[0], model.policy, model.baseline, model.gamma, model.gae_lambda, model.normalize_advantage
    )
    expected, _ = adaptation.adapt_parameters(
        model.policy,
        params,
        [phase],
        model.inner_lr,
        False,
        model.adapted_parameter_names,
        model.log_inner_lr.exp().log(),
    )
    adapted = model.adapt(rollouts[0], params)
    for name in model.adapted_parameter_names:
        th.testing.assert_close(adapted[name], expected[name])
    fixed, _ = adaptation.adapt_parameters(
        model.policy, params, [phase], model.inner_lr, False, model.adapted_parameter_names
    )
    assert not all(th.allclose(adapted[name], fixed[name]) for name in model.adapted_parameter_names)


def test_fixed_step_sizes_are_not_saved_as_a_variable(tmp_path: Path) -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), **TINY)  # type: ignore[arg-type]
    assert model.log_inner_lr is None
    model.save(tmp_path / "model.zip")
    assert not load_from_zip_file(tmp_path / "model.zip", load_data=False)[2]  # no PyTorch variables
    assert model.inner_step_sizes == [dict.fromkeys(model.adapted_parameter_names, 0.1)]


def test_set_parameters_from_a_saved_file_restores_the_learned_step_sizes(tmp_path: Path) -> None:
    trained = learned()
    trained.learn(2 * trained.steps_per_iteration)
    trained.save(tmp_path / "model.zip")
    fresh = learned(seed=1)
    assert fresh.log_inner_lr is not None and trained.log_inner_lr is not None
    assert not th.equal(fresh.log_inner_lr, trained.log_inner_lr)
    fresh.set_parameters(str(tmp_path / "model.zip"))
    assert th.equal(fresh.log_inner_lr, trained.log_inner_lr)
    other = learned(num_inner_steps=2)
    with pytest.raises(ValueError, match="shape"):
        other.set_parameters(str(tmp_path / "model.zip"))


def test_the_multi_task_control_is_evaluated_and_filmed_after_one_step_by_default() -> None:
    control = MAMLTRPO("MlpPolicy", point_nav(), **{**TINY, "num_inner_steps": 0})  # type: ignore[arg-type]
    assert control.reported_steps == 1 and learned(num_inner_steps=2).reported_steps == 2
    rollouts, _ = adaptation_rollouts(control, control.sample_tasks(2), seed=0)
    assert len(rollouts) == 2  # before, and after one step


def test_a_dropout_policy_still_runs_its_batched_forward_pass_but_is_never_recorded() -> None:
    model = MAMLTRPO("MlpPolicy", point_nav(), **TINY)  # type: ignore[arg-type]
    model.policy.mlp_extractor.policy_net.append(th.nn.Dropout(0.0))
    assert adaptation._mlp_plan(model.policy, strict=False) is not None
    assert not adaptation.is_plain_mlp(model.policy)
    model.learn(model.steps_per_iteration)  # the outer step runs (HEAD ran such policies; vmap would refuse)


# Carrying learned step sizes between models: the right behaviour or a clear error before anything changes ---------


def _policy_state(model: MAMLTRPO) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def _trained_sizes(tmp_path: Path) -> tuple[MAMLTRPO, Path]:
    model = learned()
    with th.no_grad():
        model.log_inner_lr.fill_(math.log(0.062))  # type: ignore[union-attr]
    path = tmp_path / "learned.zip"
    model.save(path)
    return model, path


def test_a_learned_size_file_into_a_fixed_size_model_is_refused_before_its_policy_changes(tmp_path: Path) -> None:
    _, path = _trained_sizes(tmp_path)
    fixed = MAMLTRPO("MlpPolicy", point_nav(), **{**TINY, "seed": 1})  # type: ignore[arg-type]
    before = _policy_state(fixed)
    with pytest.raises(ValueError, match=r"learned inner step sizes \(1, \d+\).*fixed inner_lr=0.1"):
        fixed.set_parameters(str(path))
    assert all(th.equal(v, fixed.policy.state_dict()[k]) for k, v in before.items())


def test_set_parameters_of_get_parameters_carries_the_step_sizes(tmp_path: Path) -> None:
    source, _ = _trained_sizes(tmp_path)
    target = learned(seed=5)
    target.set_parameters(source.get_parameters())
    assert th.equal(target.log_inner_lr, source.log_inner_lr)  # type: ignore[arg-type]
    assert target.inner_step_sizes[0] == pytest.approx(dict.fromkeys(target.adapted_parameter_names, 0.062))


def test_step_sizes_of_another_shape_are_refused_before_the_policy_is_overwritten(tmp_path: Path) -> None:
    _, path = _trained_sizes(tmp_path)
    two_steps = learned(num_inner_steps=2, seed=1)
    before = _policy_state(two_steps)
    with pytest.raises(ValueError, match=r"shape \(1, \d+\).*this model's have \(2, \d+\)"):
        two_steps.set_parameters(str(path))
    assert all(th.equal(v, two_steps.policy.state_dict()[k]) for k, v in before.items())


def test_loading_with_more_inner_steps_than_the_file_learned_sizes_for_is_refused(tmp_path: Path) -> None:
    _, path = _trained_sizes(tmp_path)
    with pytest.raises(ValueError, match=r"shape \(1, \d+\).*\(3, \d+\)"):
        MAMLTRPO.load(path, num_inner_steps=3)


def test_loading_a_learned_size_file_as_fixed_size_is_refused_with_a_clear_error(tmp_path: Path) -> None:
    _, path = _trained_sizes(tmp_path)
    with pytest.raises(ValueError, match=r"learned its inner step sizes .* without learn_inner_lr=False"):
        MAMLTRPO.load(path, learn_inner_lr=False)


def test_the_control_lists_the_fixed_step_it_is_evaluated_with() -> None:
    control = MAMLTRPO("MlpPolicy", point_nav(), **{**TINY, "num_inner_steps": 0, "inner_lr": 0.003})  # type: ignore[arg-type]
    assert control.inner_step_sizes == [dict.fromkeys(control.adapted_parameter_names, 0.003)]


def test_parameters_out_of_the_policy_order_are_refused_with_learned_sizes_not_only_under_asserts() -> None:
    model = learned()
    params = model.initial_parameters(2)
    shuffled = dict(reversed(list(params.items())))
    phase = model.collect_meta_batch()[0]
    with pytest.raises(ValueError, match="must come in the policy's order"):
        model.adapt(phase.rollouts, shuffled)
    model.sampler.close()
