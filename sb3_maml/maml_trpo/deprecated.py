"""Public names of ``MAMLTRPO`` kept for one release after they moved, each warning where it is called."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

from stable_baselines3.common.type_aliases import GymEnv

from sb3_maml.adaptation import Params
from sb3_maml.sampling import Rollouts


class DeprecatedMethods:
    """Mixed into :class:`~sb3_maml.maml_trpo.MAMLTRPO`."""

    def adaptation_rollouts(
        self,
        tasks: Sequence[Any],
        env: GymEnv | str | None = None,
        num_steps: int | None = None,
        n_steps: int | None = None,
        seed: int | None = None,
        deterministic: bool = False,
    ) -> tuple[list[Rollouts], Params]:
        """Deprecated: :func:`sb3_maml.evaluation.adaptation_rollouts` ``(model, tasks, ...)``, which this calls.

        Evaluation is a layer above the algorithm (as SB3's ``evaluate_policy``); this alias stays for one release.
        """
        warnings.warn(
            "MAMLTRPO.adaptation_rollouts is deprecated: use sb3_maml.evaluation.adaptation_rollouts(model, ...)",
            DeprecationWarning,
            stacklevel=2,
        )
        from sb3_maml import evaluation  # the one import of a layer above: the deprecated alias (setup.cfg)

        return evaluation.adaptation_rollouts(self, tasks, env, num_steps, n_steps, seed, deterministic)  # type: ignore[arg-type]
