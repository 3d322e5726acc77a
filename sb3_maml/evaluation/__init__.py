"""Meta-evaluation: adapt a model to tasks for 0..K inner steps and measure returns and success after each.

- :mod:`~sb3_maml.evaluation.evaluate`: :func:`evaluate_adaptation` and the rollouts behind it, under either
  protocol of :mod:`~sb3_maml.evaluation.protocols` (the paper's, ``"ours"``, and Meta-World+'s);
- :mod:`~sb3_maml.evaluation.result`: :class:`AdaptationResult`;
- :mod:`~sb3_maml.evaluation.untrained`: the paper's untrained baseline;
- :mod:`~sb3_maml.evaluation.callbacks`: evaluation and checkpoints during training (SB3 callbacks);
- :mod:`~sb3_maml.evaluation.metaworld_agent`: a model as Metaworld's own evaluation's agent.
"""

from sb3_maml.evaluation.evaluate import (
    adaptation_rollouts,
    evaluate_adaptation,
    evaluation_sampler,
    single_env,
)
from sb3_maml.evaluation.result import AdaptationResult
from sb3_maml.evaluation.untrained import describe_untrained, evaluate_untrained, untrained_model

__all__ = [
    "AdaptationResult",
    "adaptation_rollouts",
    "describe_untrained",
    "evaluate_adaptation",
    "evaluate_untrained",
    "evaluation_sampler",
    "single_env",
    "untrained_model",
]
