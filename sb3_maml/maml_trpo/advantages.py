"""From rollouts to the tensors MAML steps on: baseline values, SB3's GAE, per-task normalisation."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import safe_mean

from sb3_maml.common.adaptation import policy_gradient_loss
from sb3_maml.common.baselines import Baseline, discounted_returns, episode_clock, fit_linear_baseline, fit_value_mlp
from sb3_maml.sampling.base import Rollouts

__all__ = ["Baseline", "PhaseBatch", "fit_value_network", "make_phase_batch", "meta_statistics"]


@dataclass
class PhaseBatch:
    """One phase of a meta-batch (before an inner step, or after the last), task-major tensors (T, N, ...)."""

    observations: th.Tensor
    actions: th.Tensor
    advantages: th.Tensor  # normalised per task if asked
    log_probs: th.Tensor  # at collection
    returns: th.Tensor  # GAE returns: the value network's regression targets
    rollouts: Rollouts  # the raw arrays and the episode statistics

    @property
    def policy_loss(self) -> th.Tensor:
        """Per-task REINFORCE loss of the collecting parameters on this data (T,): the paper's policy loss."""
        return policy_gradient_loss(self.log_probs, self.advantages)


def make_phase_batch(
    rollouts: Rollouts,
    policy: ActorCriticPolicy,
    baseline: Baseline,
    gamma: float,
    gae_lambda: float,
    normalize_advantage: bool | str,
) -> PhaseBatch:
    """Compute baseline values and GAE advantages for each task's column of ``rollouts``.

    The values come from the policy's value network (``"value"``), from a linear feature baseline fitted per
    task to that task's discounted returns (``"linear"``), or from a value MLP fitted to all the tasks'
    discounted returns with a time feature (``"fitted_value"``, :func:`~sb3_maml.common.baselines.fit_value_mlp`).
    GAE is SB3's ``RolloutBuffer.compute_returns_and_advantage`` with one
    buffer column per task, so advantages never mix tasks. Nothing is bootstrapped past an episode's end.
    """
    n_tasks, n_steps = rollouts.rewards.shape
    device = policy.device
    if baseline in ("linear", "fitted_value"):
        targets = discounted_returns(rollouts.rewards, rollouts.episode_starts, gamma)
        fit = fit_linear_baseline if baseline == "linear" else fit_value_mlp
        values = fit(rollouts.observations, episode_clock(rollouts.episode_starts), targets)
    else:
        with th.no_grad():
            flat_obs = th.as_tensor(rollouts.observations, device=device).reshape(n_tasks * n_steps, -1)
            if isinstance(policy.observation_space, spaces.Discrete):
                flat_obs = flat_obs.reshape(-1)
            values = policy.predict_values(flat_obs).reshape(n_tasks, n_steps).cpu().numpy()

    buffer = RolloutBuffer(
        n_steps,
        policy.observation_space,
        policy.action_space,
        device=device,
        gamma=gamma,
        gae_lambda=gae_lambda,
        n_envs=n_tasks,
    )
    buffer.rewards[:] = rollouts.rewards.T
    buffer.episode_starts[:] = rollouts.episode_starts.T
    buffer.values[:] = values.T
    buffer.full = True
    buffer.compute_returns_and_advantage(last_values=th.zeros(n_tasks), dones=np.ones(n_tasks))

    advantages = th.as_tensor(buffer.advantages.T.copy(), device=device)
    if normalize_advantage == "variance":  # metaworld-algorithms' MAML-TRPO divides by the variance (their utils.py)
        advantages = (advantages - advantages.mean(dim=1, keepdim=True)) / (advantages.var(dim=1, keepdim=True) + 1e-8)
    elif normalize_advantage:
        advantages = (advantages - advantages.mean(dim=1, keepdim=True)) / (advantages.std(dim=1, keepdim=True) + 1e-8)
    actions = th.as_tensor(rollouts.actions, device=device)
    if isinstance(policy.action_space, spaces.Discrete):
        actions = actions.reshape(n_tasks, n_steps)
    return PhaseBatch(
        observations=th.as_tensor(rollouts.observations, device=device),
        actions=actions,
        advantages=advantages,
        log_probs=th.as_tensor(rollouts.log_probs, device=device),
        returns=th.as_tensor(buffer.returns.T.copy(), device=device),
        rollouts=rollouts,
    )


def fit_value_network(
    policy: ActorCriticPolicy, phases: Sequence[PhaseBatch], epochs: int, batch_size: int, actor_names: Sequence[str]
) -> tuple[float, int]:
    """Regress the policy's value network on the GAE returns of every phase (Adam, shuffled minibatches).

    Only the value network moves: gradients of the actor's parameters are dropped, since the actor changes
    only by the trust-region step. A minibatch whose loss is not finite is skipped, so no NaN reaches the
    weights. :return: the mean minibatch loss (NaN if there were none) and the number of skipped minibatches.
    """
    obs = th.cat([p.observations.reshape(-1, *p.observations.shape[2:]) for p in phases])
    returns = th.cat([p.returns.reshape(-1) for p in phases])
    actor = set(actor_names)
    losses, skipped = [], 0
    for _ in range(epochs):
        for batch in th.randperm(len(returns), device=returns.device).split(batch_size):
            loss = th.nn.functional.mse_loss(policy.predict_values(obs[batch]).flatten(), returns[batch])
            if not bool(th.isfinite(loss)):
                skipped += 1
                continue
            policy.optimizer.zero_grad()
            loss.backward()
            for name, param in policy.named_parameters():
                if name in actor:
                    param.grad = None
            if not all(bool(th.isfinite(p.grad).all()) for p in policy.parameters() if p.grad is not None):
                skipped += 1
                continue
            policy.optimizer.step()
            losses.append(loss.item())
    return (float(np.mean(losses)) if losses else float("nan")), skipped


def meta_statistics(first: PhaseBatch, last: PhaseBatch) -> dict[str, float]:
    """The paper's curves: episode returns, successes and policy losses before and after adaptation, and
    the success of each family (``info["task_name"]``) before and after adaptation."""
    out = {}
    for label, phase in (("pre_adapt", first), ("post_adapt", last)):
        rollouts = phase.rollouts
        out[f"meta/{label}_return"] = safe_mean([r for task in rollouts.episode_returns for r in task])
        out[f"meta/{label}_success"] = safe_mean([s for task in rollouts.episode_successes for s in task])
        out[f"meta/{label}_loss"] = float(phase.policy_loss.mean())
        out[f"meta/{label}_unstable_steps"] = float(rollouts.unstable_steps)
        by_family: dict[str, list[float]] = defaultdict(list)
        for name, successes in zip(rollouts.task_names, rollouts.episode_successes, strict=True):
            if name is not None:
                by_family[name].extend(successes)
        for name, successes in sorted(by_family.items()):
            out[f"meta/{label}_success/{name}"] = safe_mean(successes)
    return out
