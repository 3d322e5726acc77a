"""What a :class:`~sb3_maml.sampling.process.ProcessSampler` worker runs: ``python -m sb3_maml.sampling.worker FD``.

It imports this package and nothing of the user's: the user's script is never re-run, guarded or not. Over the
connection on file descriptor ``FD`` it says ``hello`` once imported; the parent then sends its ``sys.path`` and a
cloudpickled ``(env_factory, policy)``; the worker builds one env at once (so that a factory that cannot be
unpickled or called fails at start-up, with its traceback sent back as ``failed``), says ``ready``, then serves
requests:

- ``("collect", (tasks, params, n_steps, seed, deterministic))`` -> ``("ok", (Rollouts, RecordedSteps))`` (the
  rollouts and the step hook's calls, to replay) or ``("error", text)``;
- ``("close", None)`` -> closes its envs and exits.

Any other command is answered with an error. The worker exits when the connection closes (its parent is gone).
It exits with :func:`os._exit` once its envs are closed and its output flushed, as multiprocessing's forked
children do: the interpreter's teardown of torch, MuJoCo and Metaworld, which nothing needs then, is most of the
time a worker takes to stop (``python -m benchmarks.first_step`` prints the stop beside the start-up).
"""

from __future__ import annotations

import os
import signal
import sys
import traceback
from multiprocessing.connection import Connection
from typing import Any

HELLO, FAILED, READY = "hello", "failed", "ready"


def main(fd: int) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the workers
    conn = Connection(fd)
    if not _send(conn, (HELLO, None)):  # this package is imported: the parent may send the payload now
        return 1
    try:
        sys_path, payload = conn.recv()
        sys.path[:] = sys_path  # the parent's: modules next to its script import here too
        sampler = _start(payload)
    except (EOFError, OSError):  # the parent is gone
        return 1
    except BaseException:  # bootstrapping failed: the parent raises this text
        _send(conn, (FAILED, traceback.format_exc()))
        return 1
    if not _send(conn, (READY, None)):
        return 1
    return _serve(conn, sampler)


def _start(payload: bytes) -> Any:
    import cloudpickle
    import torch as th

    from sb3_maml.sampling.local import LocalSampler

    th.set_num_threads(1)
    factory, policy = cloudpickle.loads(payload)
    sampler = LocalSampler(factory, policy)
    sampler.reserve(1)
    return sampler


def _serve(conn: Connection, sampler: Any) -> int:
    import torch as th

    from sb3_maml.sampling.base import RecordedSteps

    while True:
        try:
            command, data = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            break
        if command == "close":
            break
        reply: tuple[str, Any]
        if command == "collect":
            tasks, params, n_steps, seed, deterministic = data
            try:
                torch_params = {k: th.as_tensor(v) for k, v in params.items()}
                steps = RecordedSteps()
                rollouts = sampler.collect(tasks, torch_params, n_steps, steps, seed, deterministic)
                reply = ("ok", (rollouts, steps))
            except Exception as error:  # report, keep serving: the parent decides
                reply = ("error", f"{type(error).__name__}: {error}")
        else:
            reply = ("error", f"unknown command {command!r}; a worker understands 'collect' and 'close'")
        if not _send(conn, reply):
            break
    sampler.close()
    return 0


def _send(conn: Connection, message: tuple[str, Any]) -> bool:
    try:
        conn.send(message)
    except (BrokenPipeError, OSError):  # the parent is gone
        return False
    return True


def exit_now(code: int) -> None:
    """Flush the output and end the process without the interpreter's teardown."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    exit_now(main(int(sys.argv[1])))
