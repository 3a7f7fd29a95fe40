"""Env steps/s of HierarchicalSAC against SB3's flat SAC, side by side in one process on one thread.

    python benchmarks/throughput.py                       # paper settings on ShiroAntMaze-v0
    python benchmarks/throughput.py --steps 1000 --rounds 3
    python benchmarks/throughput.py --variants hiro+low=crossq hiro+low=tqc --rounds 3 --steps 200 --skip-memory
    python benchmarks/throughput.py --trained --trained-checkpoint RUN/checkpoints/step_450000 --trained-updates 5000

``--variants`` takes the CLI's names: a preset, optionally with other learner kinds (``PRESET+low=KIND``).

Both algorithms: nets (300, 300), batch 100, one low-level (resp. SAC) gradient step per env step;
the hierarchy also updates its high level and runs the off-policy correction every 10 steps. Each
algorithm is warmed up (buffers filled, training started), then timed in alternating rounds so that
machine noise hits both alike. Also prints a per-step breakdown of the hierarchy's time.

A model timed soon after warm-up carries no subnormal floats yet; ``--trained`` then also trains a model (a
saved checkpoint with ``--trained-checkpoint``, else a fresh one) for ``--trained-updates`` steps without
flushing subnormals, prints the subnormal count of every parameter and optimiser state, and times the step
with and without flushing side by side (``benchmarks/subnormals.py``).
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from collections import defaultdict

import numpy as np
import torch as th
from stable_baselines3 import SAC

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.cli_options import hierarchy_variant
from sb3_shiro.common.arguments import at_least, given
from sb3_shiro.hsac import correction
from sb3_shiro.hsac.config import parse_variant

try:  # run as ``python benchmarks/throughput.py`` or as ``python -m benchmarks.throughput``
    from subnormals import OPTIONS as SUBNORMAL_OPTIONS
    from subnormals import add_arguments as add_subnormal_arguments
    from subnormals import checkpoint_problem, flush_comparison, model_to_study
except ImportError:
    from benchmarks.subnormals import OPTIONS as SUBNORMAL_OPTIONS
    from benchmarks.subnormals import add_arguments as add_subnormal_arguments
    from benchmarks.subnormals import checkpoint_problem, flush_comparison, model_to_study


class Timers:
    """Accumulated wall time of wrapped callables."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)

    def wrap(self, owner, name: str, label: str, only_if=None) -> None:
        """Time ``owner.name``; ``only_if(*args)`` restricts the timing to some calls."""
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            if only_if is not None and not only_if(*args):
                return fn(*args, **kwargs)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[label] += time.perf_counter() - start

        setattr(owner, name, timed)


def make_hsac(variant: str, warmup: int, seed: int, buffer_size: int = 200_000) -> HierarchicalSAC:
    """``variant``: a preset, or ``PRESET+high=KIND+low=KIND`` as on the command line."""
    preset, learners = parse_variant(variant)
    return HierarchicalSAC(
        "GoalMlp", "ShiroAntMaze-v0", variant=preset, learning_starts=warmup, seed=seed, buffer_size=buffer_size, **learners
    )


def make_sac(warmup: int, seed: int) -> SAC:
    return SAC(
        "MultiInputPolicy",
        "ShiroAntMaze-v0",
        learning_rate=1e-3,
        buffer_size=200_000,
        batch_size=100,
        learning_starts=warmup,
        policy_kwargs=dict(net_arch=[300, 300]),
        seed=seed,
    )


def timed_learn(model, steps: int) -> float:
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--warmup", type=at_least(0), default=2500, help="random-action steps before training starts")
    parser.add_argument("--steps", type=at_least(1), default=300, help="timed env steps per round and algorithm")
    parser.add_argument("--rounds", type=at_least(1), default=15)
    parser.add_argument(
        "--variants",
        type=hierarchy_variant,
        nargs="+",
        default=["shiro-hl-learned", "hiro"],
        help="presets, or PRESET+low=KIND (KIND: sac, td3, crossq, tqc)",
    )
    parser.add_argument("--threads", type=at_least(1), default=1)
    parser.add_argument(
        "--seed",
        type=at_least(0),
        default=0,
        help="seed of the timed models (the memory measurement's process uses seed 0: the buffers' size, not their "
        "values, sets its peak)",
    )
    parser.add_argument("--agreement-batches", type=at_least(1), default=20, help="high-level batches of the correction check")
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument(
        "--trained",
        action="store_true",
        help="also time a trained model with and without flushing subnormals (see --trained-*)",
    )
    add_subnormal_arguments(parser, prefix="trained-")
    args = parser.parse_args(argv)
    if not args.trained:
        unused = given(parser, args, (f"trained_{option}" for option in SUBNORMAL_OPTIONS))
        if unused:
            parser.error(f"{', '.join(unused)} {'applies' if len(unused) == 1 else 'apply'} only with --trained")
    elif args.trained_checkpoint is not None and (problem := checkpoint_problem(args.trained_checkpoint)):
        parser.error(f"argument --trained-checkpoint: {problem}")
    th.set_num_threads(args.threads)

    models = {"sac": make_sac(args.warmup, args.seed)}
    for v in args.variants:
        models[v] = make_hsac(v, args.warmup, args.seed)
    timers = Timers()
    breakdown_model = models[args.variants[0]]
    for model in models.values():
        model.learn(args.warmup + 200)  # fill, start training, warm up the kernels
    # instrument the first hierarchical model only (the others run untouched)
    m = breakdown_model
    timers.wrap(m.env, "step", "env")
    timers.wrap(m, "_sample_action", "action selection")
    timers.wrap(m, "_store_transition", "store transition")
    timers.wrap(m.policy.low, "update", "low update")
    timers.wrap(m.policy.high, "update", "high update")
    timers.wrap(m.replay_buffer, "sample", "low buffer sample")
    timers.wrap(m.high_replay_buffer, "sample", "high buffer sample")
    timers.wrap(correction, "relabel_subgoals", "correction", only_if=lambda low, *rest: low is m.policy.low)
    import sb3_shiro.hsac.hsac as hsac_module

    hsac_module.relabel_subgoals = correction.relabel_subgoals

    elapsed: dict[str, list[float]] = defaultdict(list)
    for _ in range(args.rounds):
        for name, model in models.items():
            elapsed[name].append(timed_learn(model, args.steps))
    rates = {name: args.steps / np.array(t) for name, t in elapsed.items()}
    print(f"\nthroughput on ShiroAntMaze-v0, {args.threads} thread(s), {args.rounds} rounds x {args.steps} steps")
    # each round times every algorithm back to back: the per-round ratio cancels slow drifts of the machine
    print(
        f"{'algorithm':<30} {'steps/s (median)':>17} {'min':>7} {'max':>7} {'ratio to SAC':>13}   (median of the per-round ratios)"
    )
    for name, r in rates.items():
        ratios = r / rates["sac"]
        q1, q3 = np.percentile(ratios, [25, 75])
        print(
            f"{name:<30} {np.median(r):>17.1f} {r.min():>7.1f} {r.max():>7.1f} {np.median(ratios):>13.2f}   "
            f"quartiles {q1:.2f}-{q3:.2f}"
        )

    n = args.rounds * args.steps
    total_ms = 1000 * sum(elapsed[args.variants[0]]) / n
    print(f"\nbreakdown of {args.variants[0]} per env step ({total_ms:.2f} ms in all):")
    accounted = 0.0
    for label in (
        "env",
        "action selection",
        "store transition",
        "low buffer sample",
        "low update",
        "high buffer sample",
        "correction",
        "high update",
    ):
        ms = 1000 * timers.total[label] / n
        if label not in ("low buffer sample", "high buffer sample", "correction", "high update"):
            accounted += ms
        print(f"  {label:<20} {ms:7.3f} ms  {100 * ms / total_ms:5.1f}%")
    high_ms = 1000 * (timers.total["high buffer sample"] + timers.total["correction"] + timers.total["high update"]) / n
    accounted += high_ms + 1000 * timers.total["low buffer sample"] / n
    print(f"  {'other (SB3 loop)':<20} {total_ms - accounted:7.3f} ms  {100 * (total_ms - accounted) / total_ms:5.1f}%")

    agreement(m, batches=args.agreement_batches)
    full_buffer_rate(m, args.steps, elapsed[args.variants[0]])
    if not args.skip_memory:
        memory_of_full_run(args.variants[0])
    if args.trained:
        print("\nsubnormal floats in a trained model, and the step with and without flushing them:")
        model = model_to_study(args.variants[0], args.warmup, args.seed, args.trained_checkpoint)
        flush_comparison(
            model, args.trained_updates, args.trained_report_every, args.trained_blocks, args.trained_block_updates, args.seed
        )


def agreement(model: HierarchicalSAC, batches: int) -> None:
    """How often the fast (bf16 + float32 re-check) correction picks the exact float32 winner."""
    same = total = 0
    times = {"float32": 0.0, "bfloat16": 0.0}
    p = model.policy
    for b in range(batches):
        s = model.high_replay_buffer.sample(model.high_batch_size)
        winners = {}
        for precision in ("float32", "bfloat16"):
            with th.random.fork_rng():
                th.manual_seed(b)  # the same candidates for both
                start = time.perf_counter()
                res = correction.relabel_subgoals(
                    p.low, p.low_layout, s, p.subgoal_bounds, model.n_candidates, model._correction_fitness, precision
                )
                times[precision] += time.perf_counter() - start
            winners[precision] = res.best_index
        same += int((winners["float32"] == winners["bfloat16"]).sum())
        total += winners["float32"].numel()
    print(
        f"\ncorrection: fast picks the exact winner in {same}/{total} segments ({100 * same / total:.2f}%); "
        f"{1000 * times['float32'] / batches:.1f} ms exact vs {1000 * times['bfloat16'] / batches:.1f} ms fast per batch "
        f"(x{times['float32'] / times['bfloat16']:.2f})"
    )


def fill_synthetic(model: HierarchicalSAC) -> None:
    """Both buffers at capacity: the rows collected so far repeated to the end (realistic values, so
    the correction does as much work as on real data; random rows where nothing was collected)."""
    for buf in (model.replay_buffer, model.high_replay_buffer):
        n = buf.size()
        for value in vars(buf).values():
            if isinstance(value, th.Tensor) and value.dim() > 0 and value.shape[0] == buf.buffer_size:
                if n > 0:  # in place, block by block: no temporary as large as the buffer
                    for start in range(n, buf.buffer_size, n):
                        stop = min(start + n, buf.buffer_size)
                        value[start:stop] = value[: stop - start]
                elif value.is_floating_point():
                    value.uniform_(-1, 1)
        buf.pos, buf.full = 0, True
    if model.high_replay_buffer.seg_len.max() == 0:
        model.high_replay_buffer.seg_len.fill_(model.subgoal_freq)


def full_buffer_rate(model: HierarchicalSAC, steps: int, before: list[float], rounds: int = 5) -> None:
    """Steps/s with both buffers at capacity (median of ``rounds`` timings) against the partly filled rounds."""
    fill_synthetic(model)
    times = [timed_learn(model, steps) for _ in range(rounds)]
    print(
        f"full 200k buffers: {steps / np.median(times):.1f} steps/s (median of {rounds} x {steps} steps) "
        f"vs {steps / np.median(before):.1f} with partly filled buffers"
    )


def memory_of_full_run(variant: str) -> None:
    """Peak RSS of a fresh process holding one paper-size model with both buffers full, after training."""
    import subprocess
    import sys

    def peak_mb(buffer_size: int) -> float:
        code = (
            "import torch; torch.set_num_threads(1)\n"
            "import sb3_shiro, benchmarks.throughput as tp\n"
            f"m = tp.make_hsac({variant!r}, 100, 0, buffer_size={buffer_size})\n"
            "m.learn(200); tp.fill_synthetic(m); m.learn(300, reset_num_timesteps=False)\n"
            # VmHWM: this process's own peak; ru_maxrss can carry the parent's peak across fork and exec
            "print(int(open('/proc/self/status').read().split('VmHWM:')[1].split()[0]) / 1024)\n"
        )
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
        )
        return float(out.stdout.strip().splitlines()[-1])

    full, tiny = peak_mb(200_000), peak_mb(1000)
    print(
        f"peak memory of a full-size {variant} run (both buffers at 200k): {full:.0f} MB "
        f"({tiny:.0f} MB with 1k buffers: the buffers take {full - tiny:.0f} MB)"
    )


if __name__ == "__main__":
    main()
