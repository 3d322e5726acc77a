"""The README's Ray cluster recipe on a real head node: ``ray start --head``, then ``ml10-maml ... --ray-address auto``.

The head node runs in a throwaway home (its token in ``RAY_AUTH_TOKEN``) and temp dir, on free ports, and is stopped
by the fixture's finalizer whatever happens. It is stopped by killing its own processes (those whose command line
names its temp dir, and their children), not with ``ray stop``, which stops every Ray of the machine's user.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("ray")
pytestmark = [pytest.mark.slow, pytest.mark.ray, pytest.mark.subprocess]

BIN = Path(sys.executable).parent


def free_ports(n: int) -> list[int]:
    sockets = [socket.socket() for _ in range(n)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    return ports


def processes_naming(marker: str) -> set[int]:
    """The processes whose command line contains ``marker``, and their descendants (Ray renames its workers)."""
    parents: dict[int, int] = {}
    named = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):  # it exited meanwhile
            continue
        if marker in command:
            named.add(int(entry.name))
    found, grown = set(named), True
    while grown:
        children = {pid for pid, parent in parents.items() if parent in found} - found
        found |= children
        grown = bool(children)
    return found


def stop_head_node(temp_dir: str) -> None:
    """Kill the head node's processes (TERM, then KILL after 5 s) and wait until none is left."""
    for sig, grace in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 10.0)):
        pids = processes_naming(temp_dir)
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):  # it exited meanwhile
                os.kill(pid, sig)
        deadline = time.monotonic() + grace
        while processes_naming(temp_dir) and time.monotonic() < deadline:
            time.sleep(0.2)
    assert not processes_naming(temp_dir), "the head node's processes did not stop"


@pytest.fixture
def head_node(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[dict[str, str]]:
    """A 2-CPU head node as the README starts it; yields the environment its driver runs with."""
    if not Path("/proc").is_dir():
        pytest.skip("finding the head node's processes needs /proc")
    home = tmp_path / "home"
    home.mkdir()
    base = tempfile.mkdtemp(prefix="ray-head-")  # short: Ray's Unix sockets live under it (107 characters at most)
    request.addfinalizer(lambda: shutil.rmtree(base, ignore_errors=True))
    request.addfinalizer(lambda: stop_head_node(base))
    env = {**os.environ, "HOME": str(home), "RAY_TMPDIR": base, "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    for name in ("RAY_ADDRESS", "RAY_AUTH_MODE"):
        env.pop(name, None)
    gcs, client, agent, dashboard = free_ports(4)
    subprocess.run(
        [
            str(BIN / "ray"),
            "start",
            "--head",
            "--num-cpus=2",
            "--include-dashboard=false",
            f"--temp-dir={base}/ray",  # where `--ray-address auto` looks (RAY_TMPDIR/ray)
            f"--port={gcs}",  # free ports: another Ray on this machine keeps the default ones
            f"--ray-client-server-port={client}",
            f"--dashboard-agent-listen-port={agent}",
            f"--dashboard-port={dashboard}",
            "--disable-usage-stats",
        ],
        env=env,
        check=True,
        capture_output=True,
        timeout=180,
    )
    yield env


def test_the_readme_cluster_recipe_trains_with_as_many_workers_as_the_head_node_has_cpus(
    head_node: dict[str, str], tmp_path: Path
) -> None:
    # The README's command on a smaller budget: the held-out evaluation at iteration 0, then a training iteration
    # on the same 2 CPUs, then the evaluation after it.
    ml10_maml = [sys.executable, "-m", "sb3_maml.app.cli"]  # the `ml10-maml` command, of the code under test
    command = [*ml10_maml, "train", "--config", "smoke", "--iterations", "1", "--meta-batch-size", "2"]
    command += ["--eval-tasks", "2", "--out", str(tmp_path / "r"), "--sampler", "ray", "--ray-address", "auto"]
    command += ["--n-workers", "2", "--no-progress-bar"]
    done = subprocess.run(command, env=head_node, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "meta-eval after 1 iterations" in done.stderr, done.stderr[-3000:]
    assert (tmp_path / "r" / "model.zip").exists()
