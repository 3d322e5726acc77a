"""Refactors and speed work change no result: short training runs end with exactly the parameters they ended with
before (pinned as digests of the final ``state_dict``).

A change that alters the numbers on purpose updates these digests in its own commit, saying why. History:

- pinned on the code before issues 10 and 11 (main at f7df6f7);
- re-pinned when the inner step got one definition (``adaptation.adapt_parameters``): before it, the outer step
  recomputed the adapted ``log_std`` with a differently rounded Gaussian log-density than collection used, so the
  two disagreed in the last bits. Now both compute SB3's rounding exactly. The outer step amplifies last-bit
  differences (CG on a Fisher matrix damped by 1e-5, then the line search): on the old code, changing
  ``inner_lr`` by one part in 10^7 moves the first iteration's KL from 0.001818 to 0.001824 and its surrogate
  gain by 3%; the refactor moved them as much (0.001850).
- re-pinned portably (issue 20): the digests before were those of one Intel machine's kernels (AVX-512), and an
  AMD EPYC (AVX2) ended every case elsewhere (``d1222d5e8d4b2b56`` for the second-order case). ATen, MKL, NumPy,
  OpenBLAS and glibc's libm each pick their code by the CPU. Each case now runs in a fresh interpreter under
  :data:`sb3_maml.common.global_state.PORTABLE_NUMERICS` (every one of them held to a path every x86-64 CPU has, one
  thread) on one core (a parallel sampler's outer step uses every usable core), and these are that mode's digests.
  The second-order case's ``5b36c91a3bb9a7cc`` was measured first on one AMD EPYC with ATen's default kernels and
  MKL's COMPATIBLE branch alone, and again on another AMD EPYC, both with those two alone and with the whole mode;
  there, adding NumPy's, OpenBLAS's or libm's variable one at a time to those two left the second-order, linear
  baseline and ML10 digests as they were, and every case gave the same digest on the code before issue 20's other
  changes (7a4e96b). Why an Intel CPU computes the same bits, not yet checked by a run there: its ATen and MKL
  paths are then the same SSE2 code as AMD's (MKL documents COMPATIBLE as the one branch that returns the same
  results on Intel and non-Intel CPUs), NumPy runs its baseline loops rather than its AVX-512 ones, OpenBLAS the
  same kernels, and libm its SSE2 variants. oneDNN is not called by these runs (``ONEDNN_VERBOSE`` prints
  nothing); every MKL call runs with ``CNR:COMPATIBLE`` (``MKL_VERBOSE``). The same runs with this AMD EPYC's own
  kernels end with the digests issue 20 reports for that kind of machine (``python -m
  benchmarks.portable_numerics`` prints both).
- the fisher-subsample case re-pinned (issue 38, from ``f5f34ebf3986c873``): ``fisher_subsample=k`` now takes
  every k-th sample of the inner steps too (their Hessians in the Fisher's Jacobian), at the full data's adapted
  parameters (``fisher.curvature_offsets``); before, only the post-adaptation samples were subsampled. Every
  other case kept its digest.

The digests hold for CPU torch 2.13 and the wheels this project pins, on any x86-64 CPU; another build of
torch, NumPy or glibc may round differently.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import subprocess
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maml import MAMLTRPO
from sb3_maml.common.global_state import PORTABLE_NUMERICS, portable_numerics_env
from sb3_maml.maml_trpo import fisher

pytestmark = pytest.mark.subprocess

ROOT = Path(__file__).resolve().parents[3]
MODULE = "tests.sb3_maml.maml_trpo.test_pinned_results"  # the child's program: python -m MODULE CASE

POINT_NAV: dict[str, Any] = {
    "seed": 3,
    "meta_batch_size": 4,
    "episodes_per_task": 2,
    "policy_kwargs": {"net_arch": {"pi": [16, 16], "vf": [8]}},
}
ML10: dict[str, Any] = {"seed": 1, "meta_batch_size": 2, "episodes_per_task": 1, "n_steps": 40}
SECOND_ORDER = "5b36c91a3bb9a7cc"
ONE_ULP_LARGER_INNER_LR = float(np.nextafter(np.float32(0.1), np.float32(1.0)))
"""The float32 just above 0.1: the inner step multiplies float32 gradients by ``inner_lr`` rounded to float32, so
the float64 just above 0.1 would be the same step."""


def digest(model: MAMLTRPO) -> str:
    h = hashlib.sha256()
    for name, value in sorted(model.policy.state_dict().items()):
        h.update(name.encode())
        h.update(value.detach().cpu().numpy().tobytes())
    if model.log_inner_lr is not None:  # learned step sizes are meta-parameters too (none: the digest as before)
        h.update(b"log_inner_lr")
        h.update(model.log_inner_lr.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def train(env: str, options: dict[str, Any], record_fisher: bool) -> dict[str, Any]:
    """Run one case in this process (the child :func:`run_cases` starts): 3 PointNav or 2 ML10 iterations on one
    core and one torch thread; the final parameters' digest, the ATen kernels used, whether the outer steps
    replayed a recorded Fisher pass, and the seconds ``learn`` took."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # a parallel sampler's outer step uses every core
    th.set_num_threads(1)
    default = fisher.TRACE_MIN_SAMPLES
    if record_fisher:
        fisher.TRACE_MIN_SAMPLES = 0  # record at any size: these runs are small
    try:
        return _train(env, options)
    finally:
        fisher.TRACE_MIN_SAMPLES = default


def _train(env: str, options: dict[str, Any]) -> dict[str, Any]:
    if env == "ML10":
        model = MAMLTRPO("MlpPolicy", "ML10-train-v0", **ML10, **{"n_workers": 1, **options})
        iterations = 2
    else:
        point_nav = gym.make("MAML-PointNav-v0", max_episode_steps=10)
        model = MAMLTRPO("MlpPolicy", point_nav, **POINT_NAV, **{"n_workers": 1, **options})
        iterations = 3
    start = time.perf_counter()
    model.learn(iterations * model.steps_per_iteration)
    return {
        "digest": digest(model),
        "cpu_capability": th.backends.cpu.get_cpu_capability(),
        "replayed_recording": bool(fisher.TangentMap._recordings.get(model.policy)),
        "seconds": time.perf_counter() - start,
    }


def child_environment(portable: bool) -> dict[str, str]:
    """The environment of a child that imports this checkout: under the portable numerics mode, or without any
    of its variables (this machine's own kernels)."""
    environment = {name: value for name, value in os.environ.items() if name not in PORTABLE_NUMERICS}
    environment["PYTHONPATH"] = os.pathsep.join(sys.path)
    return portable_numerics_env(environment) if portable else environment


def run_cases(cases: dict[str, dict[str, Any]], portable: bool = True) -> dict[str, dict[str, Any]]:
    """:func:`train` for each case (``{"env", "options", "record_fisher"}``), one after another in one fresh
    interpreter, started under the portable numerics mode (or, with ``portable`` false, without it: this machine's
    own kernels). The libraries read the mode when they load, so it cannot be set in this process, which has
    loaded them. A case that raised gives ``{"error": its traceback}``, and the others still run."""
    done = subprocess.run(
        [sys.executable, "-m", MODULE, json.dumps(cases)],
        cwd=ROOT,
        env=child_environment(portable),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results: dict[str, dict[str, Any]] = json.loads(done.stdout.splitlines()[-1])
    for result in results.values():
        if portable and "error" not in result:
            assert result["cpu_capability"] == "DEFAULT", f"ATen ran its {result['cpu_capability']} kernels instead"
    return results


def run_case(env: str, options: dict[str, Any], record_fisher: bool = False, portable: bool = True) -> dict[str, Any]:
    """One case of :func:`run_cases`, alone in its interpreter."""
    return run_cases({"case": {"env": env, "options": options, "record_fisher": record_fisher}}, portable)["case"]


def child_main(cases: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    results = {}
    for name, case in cases.items():
        try:
            results[name] = train(**case)
        except Exception:
            results[name] = {"error": traceback.format_exc()}
    return results


PINNED = [
    pytest.param("PointNav", {}, False, SECOND_ORDER, id="second order"),
    pytest.param("PointNav", {"n_workers": 2}, False, SECOND_ORDER, id="two workers"),
    pytest.param("PointNav", {"baseline": "linear"}, False, "a38a5911935c4c21", id="linear baseline"),
    pytest.param("PointNav", {"first_order": True}, False, "1ce148c26b3891ea", id="first order"),
    pytest.param("PointNav", {"num_inner_steps": 2}, False, "c8376ee56da1a1f2", id="two inner steps"),
    pytest.param("ML10", {}, False, "6b827be8fe11c277", id="ML10"),
    pytest.param("PointNav", {}, True, SECOND_ORDER, id="recorded Fisher, second order"),
    pytest.param("PointNav", {"first_order": True}, True, "1ce148c26b3891ea", id="recorded Fisher, first order"),
    pytest.param("PointNav", {"num_inner_steps": 2}, True, "c8376ee56da1a1f2", id="recorded Fisher, two inner steps"),
    # Pinned 2026-12-22 (issue 37), the step sizes in the digest: every option a preset or a lever turns on.
    pytest.param("PointNav", {"learn_inner_lr": True}, False, "a115c93286fd470d", id="learned step sizes"),
    pytest.param(
        "PointNav",
        {"baseline": "linear", "num_inner_steps": 2, "learn_inner_lr": True},
        True,
        "23c550cc4c8b1770",
        id="tuned",
    ),
    pytest.param("PointNav", {"fisher_subsample": 2}, False, "dbc0f2ffea7aaee1", id="fisher subsample"),
    pytest.param("PointNav", {"adapt_log_std": False}, False, "681f895f45ea4588", id="log_std not adapted"),
    pytest.param("PointNav", {"num_inner_steps": 0}, False, "01d958c4dc9422c2", id="multi-task control"),
    pytest.param("PointNav", {"inner_objective": "lvc"}, True, "020a1154a394ccb5", id="lvc inner objective"),
    pytest.param("PointNav", {"inequality_coef": 0.5}, False, "a34e2431dcefe615", id="inequality penalty"),
    pytest.param("PointNav", {"adapted_tensors": "head"}, False, "37f519f8f4c8e894", id="head only"),
    pytest.param("PointNav", {"adapted_tensors": "body"}, False, "d9f755b9ceb010ae", id="body only"),
    # Meta-World+'s advantages (issue 38): the linear baseline, divided by the variance, their inner step
    pytest.param(
        "PointNav",
        {"baseline": "linear", "normalize_advantage": "variance", "inner_lr": 0.005},
        False,
        "324046544519d12f",
        id="advantages over their variance",
    ),
]


ONE_ULP_LARGER = {"env": "PointNav", "options": {"inner_lr": ONE_ULP_LARGER_INNER_LR}, "record_fisher": False}


@pytest.fixture(scope="module")
def pinned_runs() -> dict[str, dict[str, Any]]:
    """Every case of :data:`PINNED`, and the one-ulp-larger step, one after another in one portable child: each
    case must end with its digest whatever ran before it in the process (the first runs as it would alone; the
    digests were pinned one case per interpreter)."""
    cases = {
        param.id: dict(zip(("env", "options", "record_fisher"), param.values[:3], strict=True)) for param in PINNED
    }
    return run_cases({**cases, "one ulp larger": ONE_ULP_LARGER})


@pytest.mark.parametrize(("env", "options", "record_fisher", "expected"), PINNED)
def test_short_runs_end_with_the_pinned_parameters_on_every_x86_64_cpu(
    env: str,
    options: dict[str, Any],
    record_fisher: bool,
    expected: str,
    pinned_runs: dict[str, dict[str, Any]],
    request: pytest.FixtureRequest,
) -> None:
    result = pinned_runs[request.node.callspec.id]
    assert "error" not in result, result.get("error")
    if record_fisher:
        assert result["replayed_recording"], "the run did not replay a recording"
    assert result["digest"] == expected


def test_a_one_ulp_larger_inner_step_ends_with_other_parameters(pinned_runs: dict[str, dict[str, Any]]) -> None:
    assert pinned_runs["one ulp larger"]["digest"] != SECOND_ORDER


def test_the_reproducibility_page_exports_the_portable_numerics_mode() -> None:
    page = ROOT / "docs" / "guide" / "reproducibility.md"
    statement = re.search(r"^export ATEN_CPU_CAPABILITY=(?:.*\\\n)*.*$", page.read_text(), re.MULTILINE)
    assert statement is not None, f"{page} has no line exporting the portable numerics mode"
    words = shlex.split(statement.group().replace("\\\n", " "))
    assert words[0] == "export"
    assert dict(word.split("=", 1) for word in words[1:]) == PORTABLE_NUMERICS


if __name__ == "__main__":
    print(json.dumps(child_main(json.loads(sys.argv[1]))))
