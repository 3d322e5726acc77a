"""The RL Baselines3 Zoo's command line with ``maml_trpo`` added: ``python -m sb3_maml.app.zoo``.

rl_zoo3 checks ``--algo`` against its static ``ALGOS`` dict before it imports any ``--gym-packages``, and
has no plugin entry point, so an algorithm from outside needs a launcher: this one adds
:class:`~sb3_maml.MAMLTRPO` to that dict (which ``rl_zoo3``, ``rl_zoo3.train`` and ``rl_zoo3.exp_manager``
all share), registers the ML10 and ``MAML-PointNav-v0`` ids, and runs the zoo's own ``train()``.

For ``--algo maml_trpo`` it also

- reads this package's ``maml_trpo.yml`` (the paper's configuration for ``ML10-train-v0``, and
  ``MAML-PointNav-v0``) unless ``-conf/--conf-file`` names another file;
- turns the zoo's ``EvalCallback`` off (``--eval-freq -1``) unless ``--eval-freq`` is given: it scores the
  policy *before* adaptation, which says little of a meta-learner. The configuration's
  :class:`~sb3_maml.evaluation.callbacks.MetaEvalCallback` evaluates held-out tasks after adaptation instead.

The zoo's ``enjoy`` and ``record_video`` run through it too (``python -m sb3_maml.app.zoo enjoy ...``,
``python -m sb3_maml.app.zoo record_video ...``, with their usual options). For ``--algo maml_trpo`` a meta-learned
policy is shown *after adaptation*, as ``ml10-maml video`` does: each of the zoo's envs gets a task of its own
(drawn from ``--env`` with ``--seed``), the model adapts to it with its inner step (``--num-inner-steps K``,
default the model's ``reported_steps``, 1 for the multi-task control; 0 shows the meta-learned initialisation,
before adaptation) on sampled
episodes of a separate env, and the zoo then acts with the adapted policy on that task. A log line says which.

The launcher relies on rl_zoo3 internals, so the ``zoo`` extra pins the minor version it was tested with.
"""

from __future__ import annotations

import argparse
import logging
import runpy
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

ALGO = "maml_trpo"
CONFIG = Path(__file__).with_name("maml_trpo.yml")
"""The zoo configuration, shipped with the package: the one copy."""

TESTED = "2.9."
"""The rl_zoo3 minor version this launcher was written against."""

logger = logging.getLogger(__name__)


def _flag_given(argv: Sequence[str], *names: str) -> bool:
    return any(arg in names or arg.split("=", 1)[0] in names for arg in argv)


def _algo(argv: Sequence[str]) -> str | None:
    """The ``--algo`` that ``argv`` gives, if any."""
    args = list(argv)
    algo = next((args[i + 1] for i, arg in enumerate(args[:-1]) if arg == "--algo"), None)
    return algo or next((arg.split("=", 1)[1] for arg in args if arg.startswith("--algo=")), None)


def zoo_arguments(argv: Sequence[str]) -> list[str]:
    """``argv`` with this launcher's defaults for ``--algo maml_trpo`` added (see the module's docstring)."""
    args = list(argv)
    if _algo(args) != ALGO:
        return args
    if not _flag_given(args, "-conf", "--conf-file"):
        args += ["--conf-file", str(CONFIG)]
    if not _flag_given(args, "--eval-freq"):
        args += ["--eval-freq", "-1"]
    return args


def register() -> None:
    """Add ``maml_trpo`` to rl_zoo3's ``ALGOS``.

    :raises ImportError: if rl_zoo3 is not installed, naming the extra.
    """
    try:
        import rl_zoo3.utils
    except ImportError as error:
        raise ImportError(f"the zoo launcher needs rl_zoo3: pip install 'ml10-maml[zoo]' ({error})") from error
    import sb3_maml  # registers the ML10 and MAML-PointNav-v0 ids

    version = metadata.version("rl_zoo3")
    if not version.startswith(TESTED):
        logger.warning("rl_zoo3 %s: this launcher was tested with %sx; it patches rl_zoo3 internals", version, TESTED)
    rl_zoo3.utils.ALGOS[ALGO] = sb3_maml.MAMLTRPO


COMMANDS = ("train", "enjoy", "record_video")
"""The zoo's commands this launcher runs; without one it trains, as ``python -m rl_zoo3.train`` does."""


def main(argv: Sequence[str] | None = None) -> None:
    """Run one of the zoo's :data:`COMMANDS` with ``maml_trpo`` available (arguments as for the zoo's own command,
    e.g. ``python -m rl_zoo3.train``), ``train`` if the first argument names none."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    command = arguments.pop(0) if arguments and arguments[0] in COMMANDS else "train"
    register()
    if command == "train":
        from rl_zoo3.train import train

        _run_as_zoo(command, zoo_arguments(arguments), train)
        return
    if _algo(arguments) == ALGO:
        logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
        arguments = _act_after_adaptation(arguments)
    if command == "enjoy":
        from rl_zoo3.enjoy import enjoy

        _run_as_zoo(command, arguments, enjoy)
    else:  # record_video runs under ``if __name__ == "__main__"``
        _run_as_zoo(command, arguments, lambda: runpy.run_module("rl_zoo3.record_video", run_name="__main__"))


def _run_as_zoo(command: str, arguments: list[str], run: Callable[[], object]) -> None:
    """``run()`` one of the zoo's commands with ``sys.argv`` as that command reads it."""
    saved = sys.argv
    sys.argv = [f"{sys.executable} -m sb3_maml.app.zoo {command}", *arguments]
    try:
        run()
    finally:
        sys.argv = saved


class AdaptedAgent:
    """What the zoo's ``enjoy`` and ``record_video`` act with for ``maml_trpo``: per env of the zoo's VecEnv, the
    policy adapted to that env's task (or the model's own policy, with 0 adaptation steps)."""

    def __init__(self, policies: Sequence[Any]) -> None:
        self.policies = list(policies)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, None]:
        """One action per env, each from that env's policy (``state`` and ``episode_start`` are not used: the
        policies are feed-forward)."""
        pairs = zip(self.policies, observation, strict=True)
        return np.stack([policy.predict(obs, deterministic=deterministic)[0] for policy, obs in pairs]), None


@dataclass
class _Adaptation:
    """Between the zoo's two calls: the tasks :func:`create_test_env` gave its envs, for the model's ``load``."""

    steps: int | None
    env_id: str = ""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    tasks: list[Any] = field(default_factory=list)

    def create_test_env(self, make: Callable[..., Any]) -> Callable[..., Any]:
        """The zoo's ``create_test_env``, also giving each env a task of ``env_id`` (drawn with ``seed``)."""

        def create(env_id: str, n_envs: int = 1, seed: int = 0, **kwargs: Any) -> Any:
            import gymnasium as gym

            env = make(env_id, n_envs=n_envs, seed=seed, **kwargs)
            self.env_id, self.seed = env_id, seed
            self.env_kwargs = {k: v for k, v in (kwargs.get("env_kwargs") or {}).items() if k != "render_mode"}
            tasks_env = gym.make(env_id, **self.env_kwargs)
            tasks_env.reset(seed=seed)
            self.tasks = list(tasks_env.unwrapped.sample_tasks(n_envs))  # type: ignore[attr-defined]
            tasks_env.close()
            for index, task in enumerate(self.tasks):
                env.env_method("set_task", task, indices=index)  # from the first reset on
            return env

        return create

    def load(self, path: str, *, device: Any = "auto", **ignored: Any) -> AdaptedAgent:
        """The saved model, adapted to the envs' tasks (the zoo's ``custom_objects`` and ``env`` are not needed)."""
        import gymnasium as gym

        from sb3_maml import MAMLTRPO
        from sb3_maml.app.config import Sampling
        from sb3_maml.evaluation import adaptation_rollouts

        model = MAMLTRPO.load(path, device=device)
        Sampling(n_workers=1).apply(model)  # a few tasks: in this process
        steps = model.reported_steps if self.steps is None else self.steps
        if steps == 0:
            logger.info("maml_trpo acts before adaptation: the meta-learned initialisation (--num-inner-steps 0)")
            return AdaptedAgent([model.policy] * len(self.tasks))
        adapt_env = gym.make(self.env_id, **self.env_kwargs)
        try:
            _, params = adaptation_rollouts(model, self.tasks, env=adapt_env, num_inner_steps=steps, seed=self.seed)
        finally:
            adapt_env.close()
        logger.info(
            "maml_trpo acts after %d inner step(s) on each env's task (%s), adapted on %d sampled episode(s) per "
            "step from seed %d (--num-inner-steps 0: before adaptation)",
            steps,
            ", ".join(map(_describe, self.tasks)),
            model.episodes_per_task,
            self.seed,
        )
        return AdaptedAgent([model.adapted_policy(params, task_index=i) for i in range(len(self.tasks))])


def _describe(task: Any) -> str:
    """An ML10 task as its family and goal index, any other as ``str`` gives it."""
    if hasattr(task, "family") and hasattr(task, "goal_index"):
        return f"{task.family} goal {task.goal_index}"
    return str(task)


def _act_after_adaptation(arguments: list[str]) -> list[str]:
    """Make the zoo's ``enjoy`` and ``record_video`` act with adapted policies (:class:`_Adaptation`); return the
    arguments left for the zoo."""
    from sb3_maml.app.cli.options import NON_NEGATIVE_INT

    parser = argparse.ArgumentParser(prog=f"{sys.executable} -m sb3_maml.app.zoo", add_help=False)
    parser.add_argument("--num-inner-steps", type=NON_NEGATIVE_INT, default=None)
    options, rest = parser.parse_known_args(arguments)
    adaptation = _Adaptation(options.num_inner_steps)

    import rl_zoo3.enjoy
    import rl_zoo3.utils

    # record_video imports create_test_env from rl_zoo3.utils when it runs; enjoy imported it already
    rl_zoo3.utils.create_test_env = adaptation.create_test_env(rl_zoo3.utils.create_test_env)
    rl_zoo3.enjoy.create_test_env = rl_zoo3.utils.create_test_env
    rl_zoo3.utils.ALGOS[ALGO] = adaptation  # type: ignore[assignment]  # the zoo only calls its load
    return rest
