"""Size on disk of an AntMaze checkpoint at the paper's settings, at a given number of env steps.

    python benchmarks/checkpoint_size.py                      # 25k and 1M steps, shiro-hl-learned
    python benchmarks/checkpoint_size.py --steps 50000 --v1   # also the version 1 (pickled) buffer file

The model is the one ``sb3-shiro train --env ShiroAntMaze-v0 --variant VARIANT`` builds (its defaults: nets
300x300, low-level buffer 200k transitions, high-level buffer of the same capacity in segments, c = 10). Its
buffers get the rows a run holds after STEPS env steps (low level: min(STEPS, capacity) transitions; high
level: STEPS / c segments, capped by its capacity), written as synthetic values straight into their arrays
with the ring position set as ``add`` would leave it, and the library's ``save_checkpoint`` writes the folder.
Every file's size is printed, with the folder's apparent bytes and its disk usage (as ``du``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile

import torch as th
from stable_baselines3.common.save_util import save_to_pkl

from sb3_shiro import run_setup
from sb3_shiro.checkpoints import save_checkpoint
from sb3_shiro.cli import build_parser, run_config
from sb3_shiro.cli_options import hierarchy_variant
from sb3_shiro.common.arguments import at_least, existing_dir


def build_ant_model(variant: str):
    """The model of ``sb3-shiro train --env ShiroAntMaze-v0 --variant VARIANT`` with every other option default."""
    args = build_parser().parse_args(["train", "--env", "ShiroAntMaze-v0", "--variant", variant])
    config = {**run_config(args), "env": args.env, "variant": variant, "seed": 0, "log_dir": ""}
    config["device"] = "cpu"  # the files do not depend on it
    return run_setup.build_model(config, run_setup.build_env(config))


def fill(buffer, rows: int, generator: th.Generator) -> None:
    """Give ``buffer`` ``rows`` stored rows (capped by its capacity) of synthetic values, positioned as ``rows``
    calls of ``add`` would leave it."""
    held = min(rows, buffer.buffer_size)
    for name in buffer.FIELDS:
        field = getattr(buffer, name)
        if field.dtype.is_floating_point:
            field[:held] = th.randn(field[:held].shape, generator=generator)
        else:  # the high level's segment lengths: full segments
            field[:held] = getattr(buffer, "segment_len", 1)
    buffer.pos, buffer.full = rows % buffer.buffer_size, rows >= buffer.buffer_size


def usage(path: str) -> tuple[int, int]:
    """The apparent bytes and the disk usage (allocated blocks, as ``du``) of the files under ``path``."""
    apparent = used = 0
    for root, _, files in os.walk(path):
        for name in files:
            st = os.stat(os.path.join(root, name))
            apparent, used = apparent + st.st_size, used + st.st_blocks * 512
    return apparent, used


def mb(n: int) -> str:
    return f"{n / 1e6:,.1f} MB"


def measure(model, steps: int, out: str, v1: bool) -> None:
    """Fill the buffers as after ``steps`` env steps, write a checkpoint under ``out`` and print its sizes."""
    generator = th.Generator().manual_seed(steps)
    fill(model.replay_buffer, steps, generator)
    fill(model.high_replay_buffer, steps // model.subgoal_freq, generator)
    model.num_timesteps = steps
    model.kl_probe = model.replay_buffer.sample(model.kl_probe_size).obs.clone()  # as a run's KL probe
    path = save_checkpoint(model, out)
    low, high = model.replay_buffer.size(), model.high_replay_buffer.size()
    print(
        f"{steps:,} env steps: low level {low:,} of {model.buffer_size:,} transitions, high level {high:,} of "
        f"{model.high_buffer_size:,} segments"
    )
    for name in sorted(os.listdir(path)):
        print(f"  {name:<12} {mb(os.path.getsize(os.path.join(path, name))):>12}")
    apparent, used = usage(path)
    print(f"  {'folder':<12} {mb(apparent):>12}  ({apparent:,} bytes; du: {mb(used)})")
    if v1:  # what version 1 stored instead of buffers.bin: SB3's pickle of the whole buffers, every row of capacity
        old = os.path.join(out, "buffers.pkl")
        save_to_pkl(old, {"low": model.replay_buffer, "high": model.high_replay_buffer})
        size = os.path.getsize(old) + apparent - os.path.getsize(os.path.join(path, "buffers.bin"))
        print(f"  version 1 (buffers.pkl {mb(os.path.getsize(old))}): {mb(size)} ({size:,} bytes) at any step")
        os.remove(old)
    shutil.rmtree(path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--steps",
        type=at_least(1),
        nargs="+",
        default=[25_000, 1_000_000],
        help="env steps of the run (at least 1: the KL probe is drawn from the rows held)",
    )
    parser.add_argument("--variant", type=hierarchy_variant, default="shiro-hl-learned", help="the HierarchicalSAC preset")
    parser.add_argument("--v1", action="store_true", help="also the size of the version 1 checkpoint (pickled buffers)")
    parser.add_argument(
        "--dir", type=existing_dir, default=None, help="where to write the checkpoints (default: a temporary folder)"
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    model = build_ant_model(args.variant)
    out = tempfile.mkdtemp(prefix="checkpoint_size_", dir=args.dir)
    try:
        print(f"ShiroAntMaze-v0, {args.variant}, nets {model.policy_kwargs.get('net_arch')}, torch {th.__version__}")
        for steps in sorted(args.steps):
            measure(model, steps, out, args.v1)
    finally:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
