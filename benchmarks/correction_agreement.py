"""Does the fast off-policy correction pick the exact winner? Measured on the segments a model collects.

    python benchmarks/correction_agreement.py                      # a fresh model, early in training
    python benchmarks/correction_agreement.py runs/antmaze_s0/model.zip --collect 3000

Trains the model for ``--collect`` more steps (so that its high-level buffer holds segments of its own
policy, with the exploration noise of training), then scores ``--batches`` high-level batches with every
candidate in float32 (exact) and in bfloat16, and prints:

* how often the fast path (bf16, float32 re-check of the best two within 1%) picks the exact winner,
  how often bf16 alone would, how many segments were re-checked, and the time of each path;
* for the step-screening lever (score every candidate on the first ``m`` steps, finish only the best
  ``r``): its agreement with the exact winner and the share of rows it scores. It was not built: early
  in training no setting reached 99% even at 75% of the rows, and a trained model needed 64%.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.cli_options import model_file
from sb3_shiro.common.arguments import at_least, env_id
from sb3_shiro.hsac import correction


def collect(model_path: str | None, env_id: str, steps: int, seed: int) -> HierarchicalSAC:
    if model_path is None:
        model = HierarchicalSAC("GoalMlp", env_id, variant="shiro-hl-learned", learning_starts=2500, seed=seed)
        model.learn(2500 + steps)
    else:
        model = HierarchicalSAC.load(model_path, env=gym.make(env_id))
        model.set_random_seed(seed)
        model.learn(steps, reset_num_timesteps=False)
    return model


def step_scores(
    model: HierarchicalSAC, batches: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Per-step float32 and bf16 scores ``(n, K, c)`` of ``batches`` sampled batches, the fast path's
    winners and re-check mask on the same candidates, and the time per batch of the exact and the fast
    relabelling."""
    p = model.policy
    exact, approx, fast_best, rechecked = [], [], [], []
    times = {"float32": 0.0, "bfloat16": 0.0}
    th.manual_seed(seed)
    with th.no_grad():
        for _ in range(batches):
            s = model.high_replay_buffer.sample(model.high_batch_size)
            layout = p.low_layout
            start, end = layout.subgoal_values(s.seg_obs[:, 0]), layout.subgoal_values(s.next_obs)
            cands = correction.candidate_subgoals(s.subgoals, start, end, *p.subgoal_bounds, model.n_candidates)
            args = (p.low, layout, cands, s, model._correction_fitness)
            exact.append(correction.step_scores(*args).numpy())
            with th.autocast(device_type="cpu", dtype=th.bfloat16):
                approx.append(correction.step_scores(*args).float().numpy())
            best, close = correction.fast_scores(*args)
            fast_best.append(best.numpy())
            rechecked.append(close.numpy())
            for precision in times:
                t0 = time.perf_counter()
                correction.relabel_subgoals(
                    p.low, layout, s, p.subgoal_bounds, model.n_candidates, model._correction_fitness, precision
                )
                times[precision] += time.perf_counter() - t0
    return (
        np.concatenate(exact),
        np.concatenate(approx),
        np.concatenate(fast_best),
        np.concatenate(rechecked),
        times["float32"] / batches,
        times["bfloat16"] / batches,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "model", type=model_file, nargs="?", default=None, help="a saved HierarchicalSAC .zip (default: a fresh model)"
    )
    parser.add_argument("--env", type=env_id, default="ShiroAntMaze-v0")
    parser.add_argument("--collect", type=at_least(0), default=1000, help="training steps before measuring")
    parser.add_argument("--batches", type=at_least(1), default=30, help="high-level batches scored")
    parser.add_argument("--seed", type=at_least(0), default=0)
    args = parser.parse_args(argv)
    th.set_num_threads(1)

    model = collect(args.model, args.env, args.collect, args.seed)
    per_step, per_step_bf16, pick, close, t_exact, t_fast = step_scores(model, args.batches, args.seed)
    n, n_cand, c = per_step.shape
    exact = per_step.sum(-1)
    winner = exact.argmax(1)
    print(f"\n{n} segments from {args.model or 'a fresh model'} after {args.collect} more steps on {args.env}")
    print(
        f"winner: stored {np.mean(winner == 0):.1%}, s_(t+c) - s_t {np.mean(winner == 1):.1%}, "
        f"random draws {np.mean(winner >= 2):.1%}"
    )
    print(
        f"fast correction picks the exact winner in {np.sum(pick == winner)}/{n} ({np.mean(pick == winner):.2%}); "
        f"bf16 alone {np.mean(per_step_bf16.sum(-1).argmax(1) == winner):.2%}; re-checked {close.mean():.1%}"
    )
    print(f"time per batch: exact {1000 * t_exact:.1f} ms, fast {1000 * t_fast:.1f} ms")

    print("\nstep screening (not built): agreement with the exact winner (share of rows scored)")
    for m in (1, 2, 3, 4, 5):
        partial = per_step[:, :, :m].sum(-1)
        order = np.argsort(-partial, axis=1)
        cells = []
        for r in (2, 3, 4, 5):
            keep = order[:, :r]
            chosen = np.take_along_axis(keep, np.take_along_axis(exact, keep, 1).argmax(1)[:, None], 1)[:, 0]
            cells.append(f"r={r} {np.mean(chosen == winner):6.2%} ({(n_cand * m + r * (c - m)) / (n_cand * c):.0%})")
        print(f"  first {m} steps: " + "  ".join(cells))


if __name__ == "__main__":
    main()
