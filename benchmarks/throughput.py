"""Env steps/s of HierarchicalSAC against SB3's flat SAC, side by side in one process on one thread.

    python benchmarks/throughput.py                       # paper settings on ShiroAntMaze-v0
    python benchmarks/throughput.py --steps 1000 --rounds 3

Both algorithms: nets (300, 300), batch 100, one low-level (resp. SAC) gradient step per env step;
the hierarchy also updates its high level and runs the off-policy correction every 10 steps. Each
algorithm is warmed up (buffers filled, training started), then timed in alternating rounds so that
machine noise hits both alike. Also prints a per-step breakdown of the hierarchy's time.
"""

from __future__ import annotations

import argparse
import functools
import time
from collections import defaultdict

import numpy as np
import torch as th
from stable_baselines3 import SAC

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.hsac import correction


class Timers:
    """Accumulated wall time of wrapped callables."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)

    def wrap(self, owner, name: str, label: str, module_level: bool = False) -> None:
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[label] += time.perf_counter() - start

        setattr(owner, name, timed)


def make_hsac(variant: str, warmup: int, seed: int) -> HierarchicalSAC:
    return HierarchicalSAC("GoalMlp", "ShiroAntMaze-v0", variant=variant, learning_starts=warmup, seed=seed)


def make_sac(warmup: int, seed: int) -> SAC:
    return SAC("MultiInputPolicy", "ShiroAntMaze-v0", learning_rate=1e-3, buffer_size=200_000, batch_size=100,
               learning_starts=warmup, policy_kwargs=dict(net_arch=[300, 300]), seed=seed)


def timed_learn(model, steps: int) -> float:
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--warmup", type=int, default=2500, help="random-action steps before training starts")
    parser.add_argument("--steps", type=int, default=1000, help="timed env steps per round and algorithm")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--variants", nargs="+", default=["shiro-hl-learned", "hiro"])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    models = {"sac": make_sac(args.warmup, args.seed)}
    for v in args.variants:
        models[v] = make_hsac(v, args.warmup, args.seed)
    timers = Timers()
    breakdown_model = models[args.variants[0]]
    for name, model in models.items():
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
    timers.wrap(correction, "relabel_subgoals", "correction")
    import sb3_shiro.hsac.hsac as hsac_module

    hsac_module.relabel_subgoals = correction.relabel_subgoals

    elapsed: dict[str, list[float]] = defaultdict(list)
    for _ in range(args.rounds):
        for name, model in models.items():
            elapsed[name].append(timed_learn(model, args.steps))
    rates = {name: args.steps / np.array(t) for name, t in elapsed.items()}
    print(f"\nthroughput on ShiroAntMaze-v0, {args.threads} thread(s), {args.rounds} rounds x {args.steps} steps")
    print(f"{'algorithm':<20} {'steps/s (median)':>17} {'min':>7} {'max':>7} {'ratio to SAC':>13}")
    base = np.median(rates["sac"])
    for name, r in rates.items():
        print(f"{name:<20} {np.median(r):>17.1f} {r.min():>7.1f} {r.max():>7.1f} {np.median(r) / base:>13.2f}")

    n = args.rounds * args.steps
    total_ms = 1000 * sum(elapsed[args.variants[0]]) / n
    print(f"\nbreakdown of {args.variants[0]} per env step ({total_ms:.2f} ms in all):")
    accounted = 0.0
    for label in ("env", "action selection", "store transition", "low buffer sample", "low update",
                  "high buffer sample", "correction", "high update"):
        ms = 1000 * timers.total[label] / n
        if label not in ("low buffer sample", "high buffer sample", "correction", "high update"):
            accounted += ms
        print(f"  {label:<20} {ms:7.3f} ms  {100 * ms / total_ms:5.1f}%")
    high_ms = 1000 * (timers.total["high buffer sample"] + timers.total["correction"] + timers.total["high update"]) / n
    accounted += high_ms + 1000 * timers.total["low buffer sample"] / n
    print(f"  {'other (SB3 loop)':<20} {total_ms - accounted:7.3f} ms  {100 * (total_ms - accounted) / total_ms:5.1f}%")


if __name__ == "__main__":
    main()
