"""Deprecated alias of :mod:`sb3_maml.evaluation_protocols` for one release
(``ml10_gym.protocol`` is the meta-env protocol; these are evaluation protocols).

Importing it warns; every public name of :mod:`sb3_maml.evaluation_protocols` is here too.
"""

import warnings

from sb3_maml.evaluation_protocols import *  # noqa: F403

warnings.warn(
    "sb3_maml.protocols is deprecated: import from sb3_maml.evaluation_protocols",
    DeprecationWarning,
    stacklevel=2,
)
