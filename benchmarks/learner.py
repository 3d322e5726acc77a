"""The learner of a preset: the outer step with eager and with recorded tangents, side by side with sampling.

    python -m benchmarks.learner [--preset paper] [--repeats 3] [--threads 2] [--fisher-subsample 1 5 10]

Collects one meta-batch of the preset's configuration (the paper's: 20 tasks x 10 episodes x 150 steps, two phases;
``metaworld_plus``: 500 steps and a 2x512 policy; worker processes), and prints how long that took beside one stock
Metaworld env's steps/s (reach, measured in the same run): the sampling time an outer step is compared with. Then
it times ``MAMLTRPO.outer_step`` on it ``--repeats`` times each way, alternating: with the
forward-mode pass of each Fisher-vector product run by ``torch.func.jvp`` (eager) and replayed from a
recording (:class:`sb3_maml.maml_trpo.fisher.TangentMap`, the default at this size; its one-time recording is
printed apart). Both give bitwise the same step (checked here). Also printed: the matrix-product FLOPs of one
Fisher-vector product, counted by torch's profiler, and the rate of a batched product of the policy's largest
layer, which together give the compute floor of the 12 products an outer step takes.

``--fisher-subsample K ...`` then times the outer step (recorded tangents) with the Fisher-vector products on
every K-th sample of every phase (``MAMLTRPO(fisher_subsample=K)``), the values in turn within each repeat, with
each one's ratio to K=1, its ratio to the sampling time, and how far its step lands from K=1's (the relative
distance of the parameters), with its KL and surrogate improvement beside K=1's.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.logger import configure
from torch.profiler import profile

from benchmarks._timing import stock_rate
from sb3_maml import MAMLTRPO
from sb3_maml.app.config import CONFIGS, PRESETS, with_preset
from sb3_maml.maml_trpo import fisher, trust_region


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="outer steps timed each way (default 3)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads of the outer step (default 2)")
    parser.add_argument(
        "--fisher-subsample", type=int, nargs="+", default=[], metavar="K", help="Fisher subsamples (e.g. 1 5 10)"
    )
    parser.add_argument("--preset", default="paper", choices=list(PRESETS), help="the configuration (default paper)")
    parser.add_argument(
        "--subsample-only",
        action="store_true",
        help="only the --fisher-subsample comparison (skips eager against recorded and the FLOP count: at 2x512, "
        "each exact outer step takes minutes)",
    )
    args = parser.parse_args()
    if args.subsample_only and not args.fisher_subsample:
        parser.error("--subsample-only needs --fisher-subsample K ...")
    config = with_preset(CONFIGS["paper"], args.preset)
    env = gym.make(config.env, max_episode_steps=config.max_episode_steps)
    model = MAMLTRPO(config.policy, env, seed=0, n_workers=2, **config.model_kwargs())
    model.set_logger(configure(None, []))
    model.collect_meta_batch()  # starts the workers; the timed one below is the second
    start = time.perf_counter()
    model.collect_meta_batch()
    sampling = time.perf_counter() - start
    model.sampler.close()
    stock = stock_rate("reach", 3000)
    print(f"preset {args.preset}: {sum(p.numel() for p in model.policy.parameters())} policy parameters")
    print(f"sampling one meta-batch ({model.steps_per_iteration} env steps, 2 workers): {sampling:.1f} s")
    print(f"one stock Metaworld env (reach), same run: {stock:.0f} steps/s")
    phases, state = list(model.phases), {k: v.clone() for k, v in model.policy.state_dict().items()}
    th.set_num_threads(args.threads)

    def outer_step(record: bool, subsample: int = 1) -> tuple[float, th.Tensor, tuple[float, float]]:
        fisher.TRACE_MIN_SAMPLES = 0 if record else 10**12
        model.fisher_subsample = subsample
        model.policy.load_state_dict(state)
        th.manual_seed(0)  # the conjugate-gradient solver's start
        start = time.perf_counter()
        result = model.outer_step()
        improvement, kl = result.improvement, result.kl
        seconds = time.perf_counter() - start
        return seconds, trust_region.flatten([p.detach().clone() for p in model.policy.parameters()]), (kl, improvement)

    if args.subsample_only:
        start_params = trust_region.flatten([p.detach().clone() for p in model.policy.parameters()])
        subsampled(outer_step, sorted(set(args.fisher_subsample) | {1}), args.repeats, start_params, sampling)
        return
    outer_step(False)  # warm-up: thread pool, allocator
    start = time.perf_counter()
    outer_step(True)
    first_recorded = time.perf_counter() - start
    times: dict[bool, list[float]] = {False: [], True: []}
    results = {}
    for _ in range(args.repeats):
        for record in (False, True):
            seconds, results[record], _ = outer_step(record)
            times[record].append(seconds)
    eager, recorded = statistics.median(times[False]), statistics.median(times[True])
    print(f"outer step, median of {args.repeats}, {args.threads} threads (sampling {sampling:.1f} s):")
    print(f"  eager tangents     {eager:6.2f} s  ({' '.join(f'{t:.2f}' for t in times[False])})")
    recorded_times = " ".join(f"{t:.2f}" for t in times[True])
    print(f"  recorded tangents  {recorded:6.2f} s  ({recorded_times}): {eager / recorded:.2f}x")
    print(f"  first outer step with recording (records once per run): {first_recorded:.2f} s")
    print(f"  same parameters after the step: {bool(th.equal(results[False], results[True]))}")

    post = phases[-1]
    own = dict(model.policy.named_parameters())
    like = [own[n] for n in model.actor_parameter_names]
    theta = trust_region.flatten([p.detach() for p in like])
    outputs = fisher.AdaptedOutputs(
        model.policy,
        model.actor_parameter_names,
        like,
        model.adapted_parameter_names,
        phases[:-1],
        post.observations,
        model.inner_lr,
        True,
    )  # with learned sizes, the FLOPs of the same products at the fixed size
    product = fisher.fisher_vector_product(outputs, theta, 1e-5, record=True)
    vector = th.ones_like(theta)
    product(vector)
    with profile(with_flops=True) as prof:
        product(vector)
    flops = sum(e.flops for e in prof.key_averages() if e.flops)
    tasks, samples, width = post.observations.shape[0], post.observations.shape[1], max(config.policy_net)
    x, w = th.randn(tasks, samples, width), th.randn(tasks, width, width)
    th.bmm(x, w)
    start = time.perf_counter()
    for _ in range(10):
        th.bmm(x, w)
    rate = 2 * tasks * samples * width * width * 10 / (time.perf_counter() - start)
    floor = 12 * flops / rate
    print(f"one Fisher-vector product: {flops / 1e9:.1f} GFLOP of matrix products")
    shape = f"({tasks}, {samples}, {width}) x ({width}, {width})"
    print(f"batched {shape} products: {rate / 1e9:.0f} GFLOP/s on {args.threads} threads")
    print(f"floor of 12 products at that rate: {floor:.2f} s (the recorded outer step is {recorded / floor:.1f}x it)")
    if args.fisher_subsample:
        model.policy.load_state_dict(state)
        start = trust_region.flatten([p.detach().clone() for p in model.policy.parameters()])
        subsampled(outer_step, sorted(set(args.fisher_subsample) | {1}), args.repeats, start, sampling)


def subsampled(outer_step: Any, values: list[int], repeats: int, start: th.Tensor, sampling: float) -> None:
    """The outer step with the Fisher on every K-th sample, the values in turn within each repeat."""
    for k in values:
        outer_step(True, k)  # records each shape once
    times: dict[int, list[float]] = {k: [] for k in values}
    steps, kls, gains = {}, {}, {}
    for _ in range(repeats):
        for k in values:
            seconds, steps[k], (kls[k], gains[k]) = outer_step(True, k)
            times[k].append(seconds)
    full = statistics.median(times[1])
    print(f"outer step with the Fisher on every K-th sample (median of {repeats}, recorded tangents):")
    for k in values:
        median = statistics.median(times[k])
        apart = float((steps[k] - steps[1]).norm() / (steps[1] - start).norm().clamp_min(1e-30))
        print(
            f"  K={k:<3} {median:6.2f} s  {median / full:.2f}x K=1's time, {median / sampling:.2f}x sampling's; "
            f"lands {apart:.3f} of K=1's step away; KL {kls[k]:.5f}, surrogate gain {gains[k]:.3g}"
        )


if __name__ == "__main__":
    main()
