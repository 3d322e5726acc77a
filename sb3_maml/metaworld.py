"""Deprecated alias of :mod:`sb3_maml.metaworld_agent` for one release
(the old name shadowed the ``metaworld`` library it adapts).

Importing it warns; every public name of :mod:`sb3_maml.metaworld_agent` is here too.
"""

import warnings

from sb3_maml.metaworld_agent import *  # noqa: F403

warnings.warn(
    "sb3_maml.metaworld is deprecated: import from sb3_maml.metaworld_agent",
    DeprecationWarning,
    stacklevel=2,
)
