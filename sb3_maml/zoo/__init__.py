"""The RL Baselines3 Zoo's command line with ``maml_trpo`` added: ``python -m sb3_maml.zoo``.

rl_zoo3 checks ``--algo`` against its static ``ALGOS`` dict before it imports any ``--gym-packages``, and
has no plugin entry point, so an algorithm from outside needs a launcher: this one adds
:class:`~sb3_maml.MAMLTRPO` to that dict (which ``rl_zoo3``, ``rl_zoo3.train`` and ``rl_zoo3.exp_manager``
all share), registers the ML10 and ``MAML-PointNav-v0`` ids, and runs the zoo's own ``train()``.

For ``--algo maml_trpo`` it also

- reads this package's ``maml_trpo.yml`` (the paper's configuration for ``ML10-train-v0``, and
  ``MAML-PointNav-v0``) unless ``-conf/--conf-file`` names another file;
- turns the zoo's ``EvalCallback`` off (``--eval-freq -1``) unless ``--eval-freq`` is given: it scores the
  policy *before* adaptation, which says little of a meta-learner. The configuration's
  :class:`~sb3_maml.callbacks.MetaEvalCallback` evaluates held-out tasks after adaptation instead.

The launcher relies on rl_zoo3 internals, so the ``zoo`` extra pins the minor version it was tested with.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

ALGO = "maml_trpo"
CONFIG = Path(__file__).with_name("maml_trpo.yml")
"""The zoo configuration shipped with the package (also ``hyperparams/maml_trpo.yml`` in a clone)."""

TESTED = "2.9."
"""The rl_zoo3 minor version this launcher was written against."""

logger = logging.getLogger(__name__)


def _flag_given(argv: Sequence[str], *names: str) -> bool:
    return any(arg in names or arg.split("=", 1)[0] in names for arg in argv)


def zoo_arguments(argv: Sequence[str]) -> list[str]:
    """``argv`` with this launcher's defaults for ``--algo maml_trpo`` added (see the module's docstring)."""
    args = list(argv)
    algo = next((args[i + 1] for i, arg in enumerate(args[:-1]) if arg == "--algo"), None)
    algo = algo or next((arg.split("=", 1)[1] for arg in args if arg.startswith("--algo=")), None)
    if algo != ALGO:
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


def main(argv: Sequence[str] | None = None) -> None:
    """Run the zoo's ``train`` with ``maml_trpo`` available (arguments as for ``python -m rl_zoo3.train``)."""
    register()
    from rl_zoo3.train import train

    arguments = zoo_arguments(sys.argv[1:] if argv is None else argv)
    saved = sys.argv
    sys.argv = [f"{sys.executable} -m sb3_maml.zoo", *arguments]
    try:
        train()
    finally:
        sys.argv = saved
