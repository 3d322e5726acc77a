"""An adapter so that Metaworld's own evaluator runs on our models.

For a meta-trained ``model`` (a :class:`~sb3_maml.MAMLTRPO`)::

    import gymnasium as gym
    from metaworld.evaluation import metalearning_evaluation

    envs = gym.make_vec("Meta-World/ML10-test", seed=0, max_episode_steps=150)
    success, mean_return, per_family = metalearning_evaluation(MetaWorldAgent(model), envs, num_evals=10)

:class:`MetaWorldAgent` satisfies ``metaworld.evaluation.MetaLearningAgent``: ``adapt_action`` samples
from each env's current parameters, ``step`` stores the transitions, ``adapt`` takes one inner step per
env on them (the model's own inner step and baseline), and ``eval_action`` acts with the adapted
parameters. The env receives actions clipped to [-1, 1], but the inner step adapts on the sampled,
unclipped actions (handed to Metaworld's evaluator and back in ``aux_policy_outputs["raw_actions"]``), whose
log-probabilities the policy gradient needs, as training's inner step does. Metaworld's evaluator counts
successes differently from :func:`sb3_maml.evaluation.evaluate_adaptation`: it turns on
``terminate_on_success`` for evaluation and tallies per family until each family has its episodes, so
envs that succeed early reset and are counted again; its success rates come out higher than ours for the
same model.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch as th

from sb3_maml.common import adaptation
from sb3_maml.common.adaptation import Params
from sb3_maml.sampling import Rollouts

if TYPE_CHECKING:
    from metaworld.evaluation import Timestep

    from sb3_maml.maml_trpo import MAMLTRPO


class MetaWorldAgent:
    """``metaworld.evaluation.MetaLearningAgent`` over a :class:`~sb3_maml.MAMLTRPO` model.

    :param model: the meta-trained model (not modified).
    :param deterministic: act with the adapted policies' means in ``eval_action`` instead of sampling.
    """

    def __init__(self, model: MAMLTRPO, deterministic: bool = False) -> None:
        self.model = model
        self.deterministic = deterministic
        self._params: Params | None = None
        self._transitions: list[Timestep] = []
        self._adaptations = 0

    def init(self) -> None:
        """Start a new evaluation: every env acts with the meta-learned initialisation again."""
        self._params = None
        self._transitions = []
        self._adaptations = 0  # inner steps taken since init: which learned step sizes the next one uses

    def _current_params(self, n_envs: int) -> Params:
        if self._params is None or next(iter(self._params.values())).shape[0] != n_envs:
            theta = adaptation.actor_parameters(self.model.policy, self.model.actor_parameter_names)
            self._params = adaptation.batch_parameters(theta, n_envs)
        return self._params

    def _act(self, observations: np.ndarray, deterministic: bool) -> tuple[np.ndarray, np.ndarray]:
        params = self._current_params(len(observations))
        with th.no_grad():
            obs = th.as_tensor(np.asarray(observations, dtype=np.float32), device=self.model.device).unsqueeze(1)
            dist = adaptation.distribution(self.model.policy, params, obs)
            actions = dist.mode() if deterministic else dist.distribution.sample()
            log_probs = adaptation.log_prob(dist, actions)
        return actions.squeeze(1).cpu().numpy(), log_probs.squeeze(1).cpu().numpy()

    @property
    def adapted_params(self) -> Params | None:
        """The parameters each env acts with, batched over the envs (None before the first action)."""
        return self._params

    def adapt_action(self, observations: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Sampled actions, clipped to the action space for the env; the unclipped ones and their
        log-probabilities travel in the auxiliary outputs (``raw_actions``, ``log_probs``) to :meth:`adapt`."""
        actions, log_probs = self._act(observations, deterministic=False)
        return np.clip(actions, -1.0, 1.0), {"raw_actions": actions, "log_probs": log_probs}

    def step(self, timestep: Timestep) -> None:
        self._transitions.append(timestep)

    def adapt(self) -> None:
        """One inner step per env on the transitions stored since the last ``adapt`` (or ``init``), on the
        unclipped actions whose log-probabilities were stored."""
        if not self._transitions:
            raise RuntimeError("adapt() needs transitions: call adapt_action() and step() first")
        n_envs = len(self._transitions[0].observation)
        done = np.array([np.logical_or(t.terminated, t.truncated) for t in self._transitions], dtype=np.float32)
        starts = np.zeros_like(done)
        starts[0] = 1.0
        starts[1:] = done[:-1]
        rollouts = Rollouts(
            observations=self._stacked(lambda t: t.observation),
            actions=self._stacked(lambda t: t.aux_policy_outputs["raw_actions"]),
            rewards=self._stacked(lambda t: t.reward),
            episode_starts=starts.T.copy(),
            log_probs=self._stacked(lambda t: t.aux_policy_outputs["log_probs"]),
        )
        self._params = self.model.adapt(rollouts, self._current_params(n_envs), step=self._adaptations)
        self._adaptations += 1
        self._transitions = []

    def _stacked(self, field: Callable[[Timestep], np.ndarray]) -> np.ndarray:
        """One field of the stored transitions as a task-major (n_envs, steps, ...) float32 array."""
        return np.stack([field(t) for t in self._transitions], axis=1).astype(np.float32)

    def eval_action(self, observations: np.ndarray) -> np.ndarray:
        actions, _ = self._act(observations, deterministic=self.deterministic)
        return np.clip(actions, -1.0, 1.0)

    def reset(self, env_mask: np.ndarray) -> None:
        """Nothing to reset: the policy keeps no state between steps."""
