"""Deprecated alias of :mod:`sb3_maml.sampling.process` for one release
(``worker.py`` is the workers' program; this is the backend that starts them).

Importing it warns; every public name of :mod:`sb3_maml.sampling.process` is here too.
"""

import warnings

from sb3_maml.sampling.process import *  # noqa: F403

warnings.warn(
    "sb3_maml.sampling.workers is deprecated: import from sb3_maml.sampling.process",
    DeprecationWarning,
    stacklevel=2,
)
