"""The multi-task control (``num_inner_steps=0``): multi-task TRPO with MAML's policy, baseline and outer step,
evaluated after the same inner steps as MAML."""

from __future__ import annotations

import dataclasses

import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.app.config import CONFIGS, PRESETS, with_preset
from sb3_maml.common import adaptation
from sb3_maml.evaluation import evaluate_adaptation
from tests.helpers import TINY, point_nav


def control(**overrides: object) -> MAMLTRPO:
    return MAMLTRPO("MlpPolicy", point_nav(), **{**TINY, "seed": 0, "num_inner_steps": 0, **overrides})  # type: ignore[arg-type]


def test_the_control_collects_one_phase_per_iteration_and_trains() -> None:
    model = control()
    assert model.steps_per_iteration == 4 * 20  # 4 tasks x 2 episodes x 10 steps, no post-adaptation phase
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(2 * model.steps_per_iteration)
    assert model.iterations_done == 2
    assert any(not th.equal(v, before[k]) for k, v in model.policy.state_dict().items() if k.startswith("action"))


def test_the_controls_outer_step_is_trpo_on_the_unadapted_policy() -> None:
    """With no inner step, the adapted policies the outer step differentiates are the policy itself."""
    model = control()
    assert model.collect_meta_batch()
    assert len(model.phases) == 1
    phase = model.phases[0]
    params = model.initial_parameters(4)
    adapted, losses = adaptation.adapt_parameters(model.policy, params, [], model.inner_lr)
    assert losses == [] and all(th.equal(adapted[k], params[k]) for k in params)
    with th.no_grad():
        dist = adaptation.distribution(model.policy, params, phase.observations)
    th.testing.assert_close(adaptation.log_prob(dist, phase.actions), phase.log_probs)


def test_the_control_is_evaluated_after_inner_steps_like_maml() -> None:
    model = control()
    model.learn(model.steps_per_iteration)
    result = evaluate_adaptation(model, point_nav(), n_tasks=2, num_inner_steps=2, episodes_per_step=1, seed=3)
    assert result.returns.shape == (2, 3)
    assert not (result.returns[:, 0] == result.returns[:, 2]).all()  # the inner steps moved the policy


def test_the_multitask_preset_is_the_tuned_preset_without_an_inner_step() -> None:
    config = with_preset(CONFIGS["paper"], "multitask")
    tuned = with_preset(CONFIGS["paper"], "tuned")
    assert config.num_inner_steps == 0 and not config.learn_inner_lr
    assert dataclasses.replace(config, num_inner_steps=tuned.num_inner_steps, preset="tuned") == dataclasses.replace(
        tuned, learn_inner_lr=False
    )
    assert config.reported_steps == 1 and tuned.reported_steps == tuned.num_inner_steps
    assert PRESETS["multitask"]["baseline"] == PRESETS["tuned"]["baseline"]
    assert config.model_kwargs()["num_inner_steps"] == 0
