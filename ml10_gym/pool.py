"""Metaworld envs shared by the ML10 meta-envs of a process (:class:`EnvPool`).

A meta-env steps one Metaworld env at a time, the one of its episode's family. Kept per meta-env, those envs
add up: a sampler's column meets every family over a run, so 10 columns kept 100 MuJoCo models (2.6 GB in a
worker at the end of a paper run). Lent from a pool for as long as a meta-env's episodes stay in one family,
they number the most episodes of one family running at once, per family.

Lending changes no result. A Metaworld reset with the task's random vector frozen (as ``set_task`` leaves it)
is a function of the task alone: ``mj_resetData`` erases every earlier episode, and the Python-side state
the reset does not rewrite is the task's (set again by ``set_task`` when an env is lent for another task).
``tests/ml10_gym/test_pool.py`` checks that episodes are bitwise those of envs kept per meta-env.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Loan:
    """The env a meta-env holds: lent for ``key`` (a family and how its envs are built) and set to ``task``."""

    key: Hashable
    env: Any
    task: Any = None


@dataclass
class EnvPool:
    """Idle envs by key, lent to the meta-envs that join the pool; all closed when the last one leaves.

    A meta-env :meth:`join` s once (with a holder of its :class:`Loan`, released when the meta-env closes or is
    collected), :meth:`borrow` s an env for an episode's family and :meth:`give_back` s it when its episodes move
    to another family. Of the idle envs of a key, the one last set to the wanted task is lent first: it
    restores its reset instead of simulating it.
    """

    idle: dict[Hashable, list[Loan]] = field(default_factory=dict)
    members: int = 0
    built: int = 0
    """Envs built over the pool's life (for tests and benchmarks)."""
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def join(self, owner: object, holder: list[Loan]) -> Callable[[], None]:
        """Count ``owner`` in; returns the call that gives back what ``holder`` holds and counts it out (run at
        most once, also when ``owner`` is collected)."""
        with self._lock:
            self.members += 1
        return weakref.finalize(owner, self._leave, holder)

    def borrow(self, key: Hashable, task: Any, build: Callable[[], Any]) -> Loan:
        """An idle env of ``key`` (the one set to ``task`` if there is one), else a new one from ``build``."""
        with self._lock:
            idle = self.idle.get(key, [])
            match = next((i for i in range(len(idle) - 1, -1, -1) if idle[i].task == task), len(idle) - 1)
            if idle:
                return idle.pop(match)
            self.built += 1
        return Loan(key, build())

    def give_back(self, loan: Loan) -> None:
        with self._lock:
            self.idle.setdefault(loan.key, []).append(loan)

    def _leave(self, holder: list[Loan]) -> None:
        for loan in holder:
            self.give_back(loan)
        holder.clear()
        with self._lock:
            self.members -= 1
            closing = [] if self.members else [loan for loans in self.idle.values() for loan in loans]
            if closing:
                self.idle.clear()
        for loan in closing:
            loan.env.close()


SHARED = EnvPool()
"""The pool of this process's meta-envs that do not render (renderers hold a GL context each: those meta-envs
keep their own envs)."""
