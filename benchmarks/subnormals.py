"""Subnormal floats in a trained model, and what flushing them to zero does to the training step.

    python -m benchmarks.subnormals                       # train 20k updates without flushing, then time
    python -m benchmarks.subnormals --updates 5000 --blocks 20
    python -m benchmarks.subnormals --checkpoint RUN/checkpoints/step_450000 --updates 5000   # a trained model

Adam's running averages (``exp_avg``, ``exp_avg_sq``) of units that stopped receiving gradient decay
geometrically (x0.9 and x0.999 per update) into the subnormal float range, where x86 arithmetic is many
times slower. This script builds a paper-size ShiroAntMaze-v0 model, fills its buffers with warm-up data,
runs ``--updates`` gradient steps of the whole algorithm (low level every step, high level and
correction every 10) *without* flushing, printing the subnormal count of every parameter and optimiser
state as they grow. Then two copies of that state keep training, one without flushing and one with, in
alternating short blocks, and the per-step times of each pair of blocks give the speed-up. With
``--checkpoint`` the model is a saved one (a checkpoint folder: ``model.zip`` and ``buffers.bin``, e.g. of a
long AntMaze run, trained with flushing on and so free of subnormals) that trains on its own buffers.
``benchmarks/throughput.py --trained`` runs the same comparison after its throughput table.
"""

from __future__ import annotations

import argparse
import copy
import os
import tempfile
import time
from collections import defaultdict

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.checkpoints import buffer_file
from sb3_shiro.cli_options import hierarchy_variant
from sb3_shiro.common.arguments import at_least, existing_dir, given
from sb3_shiro.common.denormals import flush_denormal_enabled
from sb3_shiro.hsac.config import parse_variant

TINY = th.finfo(th.float32).tiny  # the smallest normal float32


def subnormal_count(t: th.Tensor) -> int:
    """How many entries of a float32 tensor are subnormal (non-zero and below the smallest normal)."""
    if t.dtype != th.float32:
        return 0
    return int(((t != 0) & (t.abs() < TINY)).sum())


def subnormal_table(model: HierarchicalSAC) -> dict[str, tuple[int, int]]:
    """``{"low critic params": (subnormal, total), "low critic adam": ..., ...}`` for both levels."""
    table: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for level in ("high", "low"):
        learner = getattr(model.policy, level)
        for name, module in learner.named_children():
            for p in module.parameters():
                row = table[f"{level} {name} params"]
                row[0] += subnormal_count(p.detach())
                row[1] += p.numel()
        for opt_name, opt in learner.optimizers().items():
            for state in opt.state.values():
                for key, value in state.items():
                    if isinstance(value, th.Tensor) and value.dim() > 0:
                        row = table[f"{level} {opt_name.replace('_optimizer', '')} adam {key}"]
                        row[0] += subnormal_count(value)
                        row[1] += value.numel()
    return {k: (v[0], v[1]) for k, v in table.items()}


def total_subnormals(model: HierarchicalSAC) -> int:
    return sum(n for n, _ in subnormal_table(model).values())


def print_table(model: HierarchicalSAC) -> None:
    for name, (n, total) in sorted(subnormal_table(model).items()):
        if total:
            print(f"  {name:<36} {n:>8} of {total:>8} subnormal ({100 * n / total:5.2f}%)")


def train_without_flushing(model: HierarchicalSAC, updates: int, report_every: int) -> None:
    """``updates`` gradient steps of the whole algorithm on the warm-up buffers, flushing off."""
    assert not flush_denormal_enabled(), "this process must start with flushing off"
    done = 0
    while done < updates:
        n = min(report_every, updates - done)
        start = time.perf_counter()
        model.train(gradient_steps=n, batch_size=model.batch_size)
        done += n
        print(
            f"  {done:>6} updates: {total_subnormals(model):>7} subnormal values, "
            f"{1000 * (time.perf_counter() - start) / n:.2f} ms per update",
            flush=True,
        )


def load_trained(path: str, seed: int) -> HierarchicalSAC:
    model = HierarchicalSAC.load(
        os.path.join(path, "model.zip"), env=make_vec_env("ShiroAntMaze-v0", n_envs=1, seed=seed), flush_denormal=False
    )
    model.load_replay_buffer(buffer_file(path))
    model.learn(1, reset_num_timesteps=False)  # logger and learning state set up, past learning_starts
    return model


def paired_timing(path: str, blocks: int, block_updates: int, seed: int) -> tuple[np.ndarray, np.ndarray, HierarchicalSAC]:
    """Seconds per gradient step of two copies of the trained state, one trained without flushing and
    one with, in alternating blocks of ``block_updates`` (fine-grained pairs: machine load hits both alike)."""
    plain, flushed = load_trained(path, seed), load_trained(path, seed)
    times = np.zeros((2, blocks))
    for b in range(blocks):
        order = (0, 1) if b % 2 == 0 else (1, 0)
        for which in order:
            model = (plain, flushed)[which]
            th.set_flush_denormal(bool(which))
            try:
                start = time.perf_counter()
                model.train(gradient_steps=block_updates, batch_size=model.batch_size)
                times[which, b] = (time.perf_counter() - start) / block_updates
            finally:
                th.set_flush_denormal(False)
    return times[0], times[1], plain


def adam_step_timing(model: HierarchicalSAC, rounds: int = 40, steps: int = 5) -> tuple[float, float, int]:
    """Median ms of the low critic's Adam step alone, without and with flushing, from the model's own
    optimiser state and one real gradient (restored before every timing); and its subnormal count."""
    low = model.policy.low
    batch = model.replay_buffer.sample(model.batch_size)
    with th.no_grad():
        next_q = low.critic_target(batch.next_obs, low.actor_target(batch.next_obs)).min(0).values
    q = low.critic(batch.obs, batch.actions)
    target = (batch.rewards + model.gamma * (1.0 - batch.dones) * next_q).expand_as(q)
    low.critic_optimizer.zero_grad()
    th.nn.functional.smooth_l1_loss(q, target).backward()
    params = [p for p in low.critic.parameters()]
    saved_params = [p.detach().clone() for p in params]
    saved_state = copy.deepcopy(low.critic_optimizer.state_dict())
    count = sum(subnormal_count(v) for st in low.critic_optimizer.state.values() for v in st.values() if v.dim() > 0)
    times: dict[bool, list[float]] = {False: [], True: []}
    for r in range(rounds):
        for flush in (False, True) if r % 2 == 0 else (True, False):
            with th.no_grad():
                for p, v in zip(params, saved_params):
                    p.copy_(v)
            low.critic_optimizer.load_state_dict(saved_state)
            th.set_flush_denormal(flush)
            try:
                start = time.perf_counter()
                for _ in range(steps):
                    low.critic_optimizer.step()
                times[flush].append((time.perf_counter() - start) / steps)
            finally:
                th.set_flush_denormal(False)
    return 1000 * float(np.median(times[False])), 1000 * float(np.median(times[True])), count


def flush_comparison(
    model: HierarchicalSAC, updates: int, report_every: int, blocks: int, block_updates: int, seed: int
) -> None:
    """Train ``model`` ``updates`` steps without flushing, print its subnormal counts, then time two copies
    of that state without and with flushing, side by side, and the low critic's Adam step alone."""
    print(f"{updates} updates on {model.replay_buffer.size()} low-level transitions, no flushing")
    train_without_flushing(model, updates, report_every)
    print("subnormal values after training:")
    print_table(model)
    with tempfile.TemporaryDirectory() as tmp:
        model.save(os.path.join(tmp, "model.zip"))
        model.save_replay_buffer(buffer_file(tmp))
        print(f"\ntwo copies of that state, {blocks} alternating blocks of {block_updates} updates each:")
        off, on, plain = paired_timing(tmp, blocks, block_updates, seed)
    ratios = off / on
    q1, q3 = np.percentile(ratios, [25, 75])
    print(
        f"ms per gradient step (low update every step, high update + correction every 10th), median of blocks: "
        f"{1000 * np.median(off):.2f} without flushing, {1000 * np.median(on):.2f} with it; speed-up "
        f"x{np.median(ratios):.2f} (median of the paired blocks, quartiles {q1:.2f}-{q3:.2f})"
    )
    print(f"subnormal values in the unflushed copy after the timing: {total_subnormals(plain)}")
    off_ms, on_ms, count = adam_step_timing(model)
    print(
        f"the low critic's Adam step alone ({count} subnormal values in its state): {off_ms:.3f} ms without "
        f"flushing, {on_ms:.3f} ms with it (x{off_ms / on_ms:.2f})"
    )


def model_to_study(variant: str, warmup: int, seed: int, checkpoint: str | None) -> HierarchicalSAC:
    """The saved model of ``checkpoint`` with its buffers, or a fresh paper-size AntMaze model after
    ``warmup`` random steps; flushing off either way."""
    if checkpoint is not None:
        problem = checkpoint_problem(checkpoint)
        if problem:
            raise SystemExit(f"--checkpoint {problem}")
        model = load_trained(checkpoint, seed)
        print(f"{checkpoint}: a model trained for {model.num_timesteps} env steps")
        return model
    preset, learners = parse_variant(variant)
    model = HierarchicalSAC(
        "GoalMlp", "ShiroAntMaze-v0", variant=preset, learning_starts=warmup, seed=seed, flush_denormal=False, **learners
    )
    model.learn(warmup + 1)  # buffers filled with warm-up data, logger set up, one update done
    print(f"{variant}: a fresh model after {warmup} warm-up steps")
    return model


def checkpoint_problem(path: str) -> str | None:
    """What a checkpoint folder lacks (``'PATH': no model.zip ...``), or None: checked before any work."""
    files = (os.path.join(path, "model.zip"), buffer_file(path))
    missing = [os.path.basename(f) for f in files if not os.path.exists(f)]
    if missing:
        return f"{path!r}: no {' or '.join(missing)} there (a checkpoint folder has both)"
    return None


#: the comparison's options (``add_arguments``' destinations, before a prefix)
OPTIONS = ("checkpoint", "updates", "report_every", "blocks", "block_updates")


def add_arguments(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """The comparison's options (``prefix``: e.g. ``trained-`` where another script hosts them)."""
    parser.add_argument(
        f"--{prefix}checkpoint",
        type=existing_dir,
        default=None,
        metavar="DIR",
        help="a checkpoint folder (model.zip, buffers.bin) to study instead of a fresh model",
    )
    parser.add_argument(
        f"--{prefix}updates", type=at_least(0), default=20_000, help="gradient steps without flushing before timing"
    )
    parser.add_argument(
        f"--{prefix}report-every", type=at_least(1), default=2500, help="print the subnormal count every N of those steps"
    )
    parser.add_argument(f"--{prefix}blocks", type=at_least(1), default=60, help="timed blocks per copy")
    parser.add_argument(f"--{prefix}block-updates", type=at_least(1), default=10, help="gradient steps per timed block")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--variant", type=hierarchy_variant, default="shiro-hl-learned", help="a preset, or PRESET+low=KIND (the CLI's names)"
    )
    parser.add_argument("--warmup", type=at_least(0), default=5000, help="random-action steps that fill the buffers")
    parser.add_argument("--seed", type=at_least(0), default=0)
    add_arguments(parser)
    args = parser.parse_args(argv)
    if args.checkpoint is not None:
        if problem := checkpoint_problem(args.checkpoint):
            parser.error(f"argument --checkpoint: {problem}")
        unused = given(parser, args, ("variant", "warmup"))
        if unused:
            parser.error(f"{', '.join(unused)} build a fresh model: with --checkpoint the saved one is studied")
    th.set_num_threads(1)
    model = model_to_study(args.variant, args.warmup, args.seed, args.checkpoint)
    flush_comparison(model, args.updates, args.report_every, args.blocks, args.block_updates, args.seed)


if __name__ == "__main__":
    main()
