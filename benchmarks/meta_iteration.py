"""MAML-TRPO meta-iterations at the paper's configuration, with 1 and N sampler workers, side by side.

    python -m benchmarks.meta_iteration [--workers 1 2] [--iterations 1] [--env ML10-train-v0]
        [--sampler process ray ray-cluster] [--against DIR [--repeats 2]]

Paper configuration: 20 tasks x 10 episodes x 150 steps, before and after one inner step (60,000 env steps
per iteration), second-order outer step with 10 conjugate-gradient iterations. Each worker count runs in a
fresh process; start-up (model, envs, workers) is included in the iteration's time. Printed: the split
between sampling and learner, env steps/s with its ratio to one stock Metaworld env on the same families
(harmonic mean over the families, measured in the same run), and peak memory (the main process and all
its descendants: workers, and Ray's own processes where it started them; from /proc's VmHWM).

Then, for each run, where an iteration's seconds go: the workers' env stepping (Metaworld, the meta-env's
wrappers, Monitor; with ``--split-env``, split further into physics, reward, observation and the rest by the
shares of a cProfile of one worker-like collection, :mod:`benchmarks.sampler_profile`), the batched policy,
the collection loop, transfers between processes and waiting (the sampling wall-clock minus the workers' mean
busy time), and the learner. Worker seconds are per worker (summed over the workers, divided by their number).

``--sampler`` compares backends: ``process`` (ProcessSampler), ``ray`` (RaySampler on a local Ray it
starts) and ``ray-cluster`` (RaySampler on a two-node ``ray.cluster_utils.Cluster`` on this machine, one
CPU per worker spread over the nodes; its start-up includes the cluster's). With more than one, a last
table gives each backend's start-up, per-iteration sampling time and sampling steps/s as ratios to the
process sampler's with the same number of workers, measured in the same run, and whether the policy's
parameters after the run are bitwise those of the process sampler's run (a digest of the ``state_dict``). Each
run's row ends with that digest too, to compare commits: speed work must leave it unchanged.

``--against DIR`` measures another checkout (a ``git archive`` export or worktree of an older commit) beside this
one in the same run, each worker count ``--repeats`` times in turn (this, the other, this, ...): the median
seconds per iteration of each (start-up apart), their ratio, and whether both end with the same parameters.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import ml10_gym
from benchmarks._timing import harmonic_mean, stock_rate

SAMPLERS = ("process", "ray", "ray-cluster")


def peak_rss_mb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``, from /proc's parent links."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child_pid in children.get(todo.pop(), []):
            found.append(child_pid)
            todo.append(child_pid)
    return found


def tree_peak_rss_mb() -> float:
    total = peak_rss_mb()
    for pid in descendants(os.getpid()):
        with contextlib.suppress(OSError):  # gone meanwhile
            total += peak_rss_mb(pid)
    return total


def start_cluster(workers: int) -> Any:
    """A two-node Ray cluster on this machine, ``workers`` CPUs over the two nodes, and connect to it."""
    import ray
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": (workers + 1) // 2, "include_dashboard": False})
    cluster.add_node(num_cpus=max(1, workers // 2))
    cluster.wait_for_nodes()
    ray.init(address=cluster.address)
    return cluster


def child(workers: int, iterations: int, env_id: str, sampler: str = "process") -> None:
    import torch as th
    from stable_baselines3.common.logger import configure

    from sb3_maml import MAMLTRPO

    th.set_num_threads(1)
    start = time.perf_counter()
    cluster = start_cluster(workers) if sampler == "ray-cluster" else None
    sampler_class = None
    if sampler != "process":
        from sb3_maml.sampling import RaySampler

        sampler_class = RaySampler
    model = MAMLTRPO("MlpPolicy", env_id, seed=0, n_workers=workers, sampler_class=sampler_class)
    model.set_logger(configure(None, []))
    model.sampler  # noqa: B018  # starts the workers: part of start-up
    startup = time.perf_counter() - start
    sampling, learner = [], []
    parts = {"env": 0.0, "policy": 0.0, "loop": 0.0}
    for _ in range(iterations):
        t = time.perf_counter()
        model.collect_meta_batch()
        sampling.append(time.perf_counter() - t)
        for phase in model.phases:
            for key in parts:
                parts[key] += phase.rollouts.seconds.get(key, 0.0)
        t = time.perf_counter()
        model.train()
        learner.append(time.perf_counter() - t)
    memory = tree_peak_rss_mb()
    digest = hashlib.sha256()
    for name, value in sorted(model.policy.state_dict().items()):
        digest.update(name.encode() + value.numpy().tobytes())
    model.sampler.close()
    if cluster is not None:
        import ray

        ray.shutdown()
        cluster.shutdown()
    steps = model.steps_per_iteration * iterations
    print(
        json.dumps(
            {
                "sampler": sampler,
                "workers": workers,
                "startup_s": startup,
                "sampling_s": sum(sampling),
                "learner_s": sum(learner),
                "steps": steps,
                "peak_memory_mb": memory,
                "digest": digest.hexdigest()[:12],
                "worker_s": parts,
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts to compare (default 1 2)")
    parser.add_argument("--iterations", type=int, default=1, help="meta-iterations per run (default 1)")
    parser.add_argument("--env", default="ML10-train-v0", help="meta-env id (default ML10-train-v0)")
    parser.add_argument(
        "--sampler",
        nargs="+",
        choices=SAMPLERS,
        default=["process"],
        help="backends to compare (default process; ray and ray-cluster need the ray extra)",
    )
    parser.add_argument(
        "--split-env",
        action="store_true",
        help="split the workers' env time by the shares of a profiled collection (about a minute more)",
    )
    parser.add_argument("--against", type=Path, help="another checkout to measure beside this one, in turn")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each checkout with --against (default 2)")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child, args.iterations, args.env, args.sampler[0])
        return
    one_env = harmonic_mean([stock_rate(f, 2000) for f in ml10_gym.TRAIN_TASKS])
    print(f"one stock env, training families (harmonic mean): {one_env:,.0f} steps/s")
    if args.against is not None:
        compare_checkouts(args.against, args.workers, args.iterations, args.env, args.repeats, one_env)
        return
    results: Results = {}
    for sampler in args.sampler:
        if len(args.sampler) > 1:
            print(f"sampler: {sampler}")
        print(
            f"{'workers':>7}{'start-up s':>11}{'sampling s':>11}{'learner s':>10}{'learner %':>10}"
            f"{'steps/s':>9}{'x one env':>10}{'peak MB':>9}  parameters"
        )
        for workers in args.workers:
            r = run_child(Path(__file__).resolve().parents[1], workers, args.iterations, args.env, sampler)
            results[sampler, workers] = r
            total = r["startup_s"] + r["sampling_s"] + r["learner_s"]
            rate = r["steps"] / total
            print(
                f"{workers:>7}{r['startup_s']:>11.1f}{r['sampling_s']:>11.1f}{r['learner_s']:>10.1f}"
                f"{100 * r['learner_s'] / total:>9.0f}%{rate:>9,.0f}{rate / one_env:>10.2f}"
                f"{r['peak_memory_mb']:>9.0f}  {r['digest']}"
            )
    shares = env_shares() if args.split_env else None
    print_breakdown(results, args.iterations, shares)
    if len(args.sampler) > 1 and "process" in args.sampler:
        print_ratios(results, args.sampler, args.workers, args.iterations)


def run_child(checkout: Path, workers: int, iterations: int, env_id: str, sampler: str = "process") -> dict[str, Any]:
    """One child run of ``checkout``'s own ``benchmarks.meta_iteration`` in a fresh interpreter."""
    command = [sys.executable, "-m", "benchmarks.meta_iteration", "--child", str(workers)]
    command += ["--iterations", str(iterations), "--env", env_id, "--sampler", sampler]
    environment = {**os.environ, "PYTHONPATH": str(checkout)}
    out = subprocess.run(command, cwd=checkout, env=environment, capture_output=True, text=True, check=True)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def compare_checkouts(
    against: Path, workers: list[int], iterations: int, env_id: str, repeats: int, one_env: float
) -> None:
    """This checkout and ``against``, in turn, ``repeats`` times per worker count: per-iteration seconds."""
    import statistics

    here = Path(__file__).resolve().parents[1]
    checkouts = {"this checkout": here, str(against): against.resolve()}
    print(f"per iteration (median of {repeats} runs of {iterations} iterations each, start-up apart)")
    header = f"{'checkout':<36}{'workers':>8}{'iteration s':>12}{'sampling s':>11}{'learner s':>10}{'x one env':>10}"
    print(f"{header}  parameters")
    for count in workers:
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name in checkouts}
        for _ in range(repeats):
            for name, checkout in checkouts.items():
                runs[name].append(run_child(checkout, count, iterations, env_id))
        seconds = {}
        for name, rs in runs.items():
            seconds[name] = statistics.median((r["sampling_s"] + r["learner_s"]) / iterations for r in rs)
            sampling = statistics.median(r["sampling_s"] / iterations for r in rs)
            learner = statistics.median(r["learner_s"] / iterations for r in rs)
            rate = rs[0]["steps"] / iterations / seconds[name]
            digests = sorted({r["digest"] for r in rs})
            print(
                f"{name:<36}{count:>8}{seconds[name]:>12.2f}{sampling:>11.2f}{learner:>10.2f}{rate / one_env:>10.2f}"
                f"  {', '.join(digests)}"
            )
        mine, theirs = runs["this checkout"][0]["digest"], runs[str(against)][0]["digest"]
        print(
            f"{'':<36}{count:>8}  this checkout takes {seconds['this checkout'] / seconds[str(against)]:.2f}x the "
            f"other's wall time per iteration; parameters {'the same' if mine == theirs else 'DIFFERENT'}"
        )


def env_shares() -> dict[str, float]:
    """The env rows of a profiled worker-like collection, as shares of their sum."""
    from benchmarks.sampler_profile import ENV_ROWS, profile_collection

    rows = profile_collection(1500, 10)[0]
    total = sum(rows[name] for name in ENV_ROWS)
    return {name: rows[name] / total for name in ENV_ROWS}


def print_breakdown(results: Results, n: int, shares: dict[str, float] | None) -> None:
    """Where an iteration's seconds go, per run (per iteration, start-up apart)."""
    print(f"where an iteration's seconds go (mean of {n}; worker seconds per worker)")
    for (sampler, workers), r in results.items():
        parts = {k: v / workers / n for k, v in r["worker_s"].items()}
        sampling, learner = r["sampling_s"] / n, r["learner_s"] / n
        rows = {"env (workers)": parts["env"]}
        if shares is not None:
            rows.update({f"  {name}": parts["env"] * share for name, share in shares.items()})
        rows["policy (workers)"] = parts["policy"]
        rows["collection loop (workers)"] = parts["loop"]
        rows["transfers and waiting"] = sampling - sum(parts.values())
        rows["learner"] = learner
        total = sampling + learner
        print(f"  {sampler}, {workers} worker(s): {total:.1f} s per iteration")
        for name, seconds in rows.items():
            print(f"    {name:44}{seconds:>7.2f} s{100 * seconds / total:>6.1f}%")


Results = dict[tuple[str, int], dict[str, Any]]


def print_ratios(results: Results, samplers: list[str], workers: list[int], n: int) -> None:
    """Each backend against the process sampler with as many workers, measured in the same run."""
    print(f"per iteration ({n} measured), and as a ratio to the process sampler with as many workers")
    print(
        f"{'sampler':>12}{'workers':>8}{'start-up s':>11}{'x proc':>7}{'sampling s':>11}{'x proc':>7}"
        f"{'sampling steps/s':>17}{'x proc':>7}{'peak MB':>8}{'x proc':>7}  parameters"
    )
    for sampler in samplers:
        for count in workers:
            r, p = results[sampler, count], results["process", count]
            sampling, rate = r["sampling_s"] / n, r["steps"] / r["sampling_s"]
            print(
                f"{sampler:>12}{count:>8}{r['startup_s']:>11.1f}{r['startup_s'] / p['startup_s']:>7.2f}"
                f"{sampling:>11.1f}{r['sampling_s'] / p['sampling_s']:>7.2f}{rate:>17,.0f}"
                f"{rate / (p['steps'] / p['sampling_s']):>7.2f}{r['peak_memory_mb']:>8.0f}"
                f"{r['peak_memory_mb'] / p['peak_memory_mb']:>7.2f}"
                f"  {r['digest']} ({'same as' if r['digest'] == p['digest'] else 'DIFFERENT from'} process)"
            )


if __name__ == "__main__":
    main()
