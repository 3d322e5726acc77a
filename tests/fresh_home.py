"""The suite runs as a new user would: no state from earlier runs, and nothing written into the user's home. The root
``conftest.py`` gives the whole session a home directory of its own (:func:`isolate_session`), under a temporary
directory that is deleted at the end, before anything is collected: caches that libraries keep in the home
(``~/.cache/ml10_gym``'s goal tables, matplotlib's font cache, ``~/.cache/huggingface``, Ray's
``~/.ray/auth_token``, Jupyter's runtime files) are made there, and the variables in :data:`USER_STATE` that could
point a library at the user's own state or at a running Ray cluster are removed. Ray's sockets and logs go to
``RAY_TMPDIR`` under the same directory, and the empty folders SB3's logger makes (``SB3_LOGDIR``) too. A program a
test starts as a user would (a README block, the CLI, a launch form of the design card) gets a fresh, empty home of
its own (:func:`new_user_environment`), so what it prints on first use does not depend on which tests ran before it.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

USER_STATE = (
    "XDG_CACHE_HOME",
    "XDG_CONFIG_HOME",
    "XDG_DATA_HOME",
    "XDG_STATE_HOME",
    "MPLCONFIGDIR",
    "ML10_GYM_CACHE",
    "HF_HOME",
    "HF_HUB_CACHE",
    "HUGGINGFACE_HUB_CACHE",
    "HF_TOKEN",
    "HF_TOKEN_PATH",
    "TORCH_HOME",
    "IPYTHONDIR",
    "JUPYTER_CONFIG_DIR",
    "JUPYTER_DATA_DIR",
    "JUPYTER_RUNTIME_DIR",
    "RAY_ADDRESS",
    "RAY_AUTH_MODE",
    "RAY_AUTH_TOKEN",
    "RAY_AUTH_TOKEN_PATH",
)
"""Variables that point libraries elsewhere than the home directory (XDG directories, caches, tokens, a running
Ray cluster). A new user has none of them: without them every library keeps its state under ``HOME``, and Ray
starts a local instance with token authentication, making its token on first use."""


def isolate_session() -> Path:
    """Give this process (and the processes it starts) a fresh temporary home, without :data:`USER_STATE`, and
    Ray's files in the same temporary directory; return that directory (delete it with :func:`remove`)."""
    # A short path: Ray's Unix sockets under RAY_TMPDIR are limited to 107 characters.
    root = Path(tempfile.mkdtemp(prefix="ml10-maml-tests-"))
    for name in USER_STATE:
        os.environ.pop(name, None)
    os.environ["HOME"] = str(_made(root / "home"))
    os.environ["RAY_TMPDIR"] = str(_made(root / "ray"))
    # SB3's logger makes a folder for every learn() without a log folder of its own (an empty
    # $TMPDIR/SB3-<date-time>; over a thousand a suite): the session's go here, and are deleted with it.
    os.environ["SB3_LOGDIR"] = str(_made(root / "sb3"))
    return root


def remove(root: Path) -> None:
    """Delete what :func:`isolate_session` made (Ray may still be closing files in it: what remains is left)."""
    shutil.rmtree(root, ignore_errors=True)


def new_user_environment(home: Path) -> dict[str, str]:
    """The environment of a program that a test starts as a new user would: this process's, with ``home`` (created
    empty if missing) as the home directory, and this process's ``sys.path`` as ``PYTHONPATH`` so that it imports
    this checkout wherever it runs."""
    return {**os.environ, "HOME": str(_made(home)), "PYTHONPATH": os.pathsep.join(sys.path)}


def _made(directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    return directory
