"""Does the hierarchy learn the point maze? Trains variants side by side and prints success figures.

    python benchmarks/point_maze_learning.py --variants hiro shiro-hl-learned --seeds 0 --timesteps 40000

Each run is one worker process on one torch thread; evaluation is the paper's protocol on the fixed
goal (0, 16): deterministic episodes, success = distance < 5 on the last step.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def run_one(variant: str, seed: int, timesteps: int, eval_freq: int, net_arch: list[int], out: str) -> tuple[str, int, float]:
    import torch

    torch.set_num_threads(1)
    from sb3_shiro.cli import build_parser, train

    log_dir = os.path.join(out, f"{variant}_s{seed}")
    args = build_parser().parse_args(
        ["train", "--env", "ShiroPointMaze-v0", "--variant", variant, "--seed", str(seed), "--timesteps", str(timesteps),
         "--eval-freq", str(eval_freq), "--net-arch", *map(str, net_arch), "--log-dir", log_dir]
    )
    start = time.time()
    train(args)
    return log_dir, seed, time.time() - start


def first_reach(steps: np.ndarray, rate: np.ndarray, level: float) -> float:
    hit = np.flatnonzero(rate >= level)
    return float(steps[hit[0]]) if len(hit) else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=["hiro", "shiro-hl-learned"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--timesteps", type=int, default=40_000)
    parser.add_argument("--eval-freq", type=int, default=4000)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[64, 64])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default="runs/bench_point_maze")
    args = parser.parse_args()

    jobs = [(v, s) for v in args.variants for s in args.seeds]
    start = time.time()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {(v, s): pool.submit(run_one, v, s, args.timesteps, args.eval_freq, args.net_arch, args.out) for v, s in jobs}
        results = {key: f.result() for key, f in futures.items()}
    print(f"\n{len(jobs)} runs of {args.timesteps} steps in {time.time() - start:.0f} s wall ({args.workers} workers)\n")
    print(f"{'variant':<20} {'seed':>4} {'first 50%':>10} {'first 80%':>10} {'final':>6} {'best':>6} {'run s':>6}")
    for (variant, seed), (log_dir, _, secs) in results.items():
        data = np.load(os.path.join(log_dir, "evaluations.npz"))
        steps, rate = data["timesteps"], data["successes"].mean(axis=1)
        print(f"{variant:<20} {seed:>4} {first_reach(steps, rate, 0.5):>10.0f} {first_reach(steps, rate, 0.8):>10.0f} "
              f"{rate[-1]:>6.2f} {rate.max():>6.2f} {secs:>6.0f}")


if __name__ == "__main__":
    main()
