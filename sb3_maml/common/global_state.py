"""Process-global state that training touches: the global random generators SB3 seeds, torch's threads, and the
numerics mode the native libraries pick by CPU.

One definition each of capturing and restoring the generators (:meth:`MAMLTRPO.save`/``load`` carry them in the
model), of running a block without disturbing them (evaluations, bootstrap intervals), and of the environment that
makes results bitwise the same on every x86-64 CPU (:data:`PORTABLE_NUMERICS`).
"""

from __future__ import annotations

import contextlib
import os
import random
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch as th


def capture_rng_states() -> dict[str, Any]:
    """The states of the global generators SB3 seeds: torch, numpy's legacy global and Python's ``random``."""
    return {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002  # the legacy global is what SB3 seeds
        "python": random.getstate(),
    }


def restore_rng_states(states: dict[str, Any]) -> None:
    """Put the global generators back as :func:`capture_rng_states` found them."""
    th.set_rng_state(states["torch"])
    np.random.set_state(states["numpy"])  # noqa: NPY002
    random.setstate(states["python"])


@contextlib.contextmanager
def preserved_global_rngs() -> Iterator[None]:
    """Run a block without disturbing the global generators training draws from (torch, numpy, random)."""
    states = capture_rng_states()
    try:
        yield
    finally:
        restore_rng_states(states)


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run a block with ``n`` torch intra-op threads, then restore the previous number."""
    previous = th.get_num_threads()
    th.set_num_threads(n)
    try:
        yield
    finally:
        th.set_num_threads(previous)


PORTABLE_NUMERICS: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "default",  # ATen's kernels built for plain x86-64, not its AVX2/AVX-512 ones (Sleef)
    "MKL_CBWR": "COMPATIBLE",  # MKL's one SSE2 path without rcpps/rsqrtps: the same on Intel and AMD
    "ONEDNN_MAX_CPU_ISA": "SSE41",  # oneDNN's JIT kernels (unused by MLPs on CPU; convolutions would use them)
    "OPENBLAS_CORETYPE": "Prescott",  # NumPy's OpenBLAS (least squares of the linear baseline): SSE3 kernels
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",  # NumPy's baseline loops (np.exp, ...)
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-FMA4",  # glibc's libm: its SSE2 exp/log/pow, not its FMA ones
    "OMP_NUM_THREADS": "1",  # a fixed thread count: reductions split by threads round by the count
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}
"""The environment under which training gives the same bits on every x86-64 CPU the wheels run on (Intel with
AVX-512, AMD with AVX2, older ones), for the same versions of the wheels and of glibc: every library that picks its
code by the CPU it runs on is held to one path that every such CPU has. The libraries read these variables when
they load, so they must be in the environment before Python starts (``export`` them, or pass
:func:`portable_numerics_env` to a subprocess); setting them in ``os.environ`` after ``import torch`` does
nothing. A parallel sampler's outer step uses every usable core (torch threads), so the same bits also need the
same number of usable cores (``taskset -c 0`` for one). The cost, and what else is and is not bitwise:
docs/guide/reproducibility.md.
"""


def portable_numerics_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with :data:`PORTABLE_NUMERICS` over it: the ``env`` of a
    subprocess that should compute the bits every x86-64 CPU computes.

    >>> env = portable_numerics_env({"PATH": "/usr/bin"})
    >>> env["PATH"], env["ATEN_CPU_CAPABILITY"], env["MKL_CBWR"]
    ('/usr/bin', 'default', 'COMPATIBLE')
    """
    return {**(os.environ if base is None else base), **PORTABLE_NUMERICS}
