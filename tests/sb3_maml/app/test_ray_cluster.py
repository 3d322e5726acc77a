"""The README's Ray cluster recipe on a real head node: ``ray start --head``, then ``ml10-maml ... --ray-address auto``.

The head node runs in a throwaway home (its token in ``RAY_AUTH_TOKEN``) and temp dir, on free ports, and is stopped
by the fixture's finalizer whatever happens. It is stopped by killing its own processes (those whose command line
names its temp dir, and their children), not with ``ray stop``, which stops every Ray of the machine's user.
"""

from __future__ import annotations

import contextlib
import os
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
import torch as th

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


@pytest.fixture(scope="module")
def head_node(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """A 2-CPU head node started as the Ray guide's two head-node lines start it, in a new user's empty home (no
    ``~/.ray``, no ``RAY_AUTH_TOKEN``), adding only free ports and a temp dir of its own; yields the environment its
    drivers run with (that home, which now holds the generated token). One head serves the module's tests."""
    if not Path("/proc").is_dir():
        pytest.skip("finding the head node's processes needs /proc")
    from tests.fresh_home import new_user_environment

    home = tmp_path_factory.mktemp("ray-home") / "home"
    base = tempfile.mkdtemp(prefix="ray-head-")  # short: Ray's Unix sockets live under it (107 characters at most)
    env = {**new_user_environment(home), "RAY_TMPDIR": base, "PATH": f"{BIN}:{os.environ['PATH']}"}
    assert not (home / ".ray").exists() and "RAY_AUTH_TOKEN" not in env
    generate, start = guide_lines("head")
    assert generate.startswith("ray get-auth-token --generate") and start.startswith("ray start --head")
    gcs, client, agent, dashboard = free_ports(4)
    own = [f"--temp-dir={base}/ray", f"--port={gcs}", f"--ray-client-server-port={client}"]  # RAY_TMPDIR/ray: auto
    own += [f"--dashboard-agent-listen-port={agent}", f"--dashboard-port={dashboard}", "--disable-usage-stats"]
    try:
        for line, extra in ((generate, []), (start, own)):
            done = subprocess.run([*line.split(), *extra], env=env, capture_output=True, text=True, timeout=180)
            assert done.returncode == 0, f"{line}: {done.stderr[-2000:]}"
        assert (home / ".ray" / "auth_token").is_file()
        yield env
    finally:
        stop_head_node(base)
        shutil.rmtree(base, ignore_errors=True)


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


def guide_lines(name: str) -> list[str]:
    """The commands of the guide's snippet ``name`` (docs/guide/ray.md), comments and redirections dropped."""
    text = (Path(__file__).resolve().parents[3] / "docs" / "guide" / "ray.md").read_text()
    block = text.split(f"[start:{name}]", 1)[1].split(f"[end:{name}]", 1)[0]
    code = block.split("```bash", 1)[1].split("```", 1)[0]
    return [line.split("#", 1)[0].split(">", 1)[0].strip() for line in code.strip().splitlines()]


def test_the_guide_head_node_recipe_starts_in_a_fresh_home_and_runs_a_campaign_bitwise_as_locally(
    head_node: dict[str, str], tmp_path: Path
) -> None:
    """On the head the guide's lines started (the fixture), a campaign of two runs of 1 CPU each as two Ray tasks
    on its 2 CPUs: each run equals the same run done without Ray."""
    import json

    from sb3_maml import MAMLTRPO

    env = head_node
    options = (
        'env = "MAML-PointNav-v0", eval_env = "MAML-PointNav-v0", meta_batch_size = 2, episodes_per_task = 1, '
        "max_episode_steps = 10, eval_freq = 2, eval_tasks = 2, eval_episodes_per_step = 1, checkpoint_freq = 2"
    )
    plan = tmp_path / "plan.toml"
    plan.write_text(
        f'base = "smoke"\n[evaluation]\nfinal_num_inner_steps = 1\nfinal_test_tasks = 2\nfinal_train_tasks = 2\n'
        f'[[arm]]\nname = "a"\nseeds = [0, 1]\niterations = 2\noptions = {{ {options} }}\n'
    )
    campaign = [
        sys.executable,
        "-m",
        "sb3_maml.app.cli",
        "campaign",
        str(plan),
        "--n-workers",
        "1",
        "--no-progress-bar",
    ]
    on_ray = subprocess.run(
        [*campaign, "--out", str(tmp_path / "ray"), "--ray-address", "auto"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert on_ray.returncode == 0, on_ray.stderr[-3000:]
    assert "2 run(s) submitted to Ray, 1 CPU(s) each" in on_ray.stderr
    from sb3_maml.app.cli import main

    assert main(["campaign", str(plan), "--n-workers", "1", "--no-progress-bar", "--out", str(tmp_path / "local")]) == 0
    for seed in (0, 1):
        a, b = (MAMLTRPO.load(tmp_path / where / "a" / f"seed-{seed}" / "model.zip") for where in ("ray", "local"))
        for key, value in a.policy.state_dict().items():
            assert th.equal(b.policy.state_dict()[key], value), (seed, key)
    assert json.loads((tmp_path / "ray" / "campaign.json").read_text())["finished"]
