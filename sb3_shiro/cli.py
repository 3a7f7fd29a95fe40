"""Command line: ``sb3-shiro train`` one run, ``sb3-shiro plot`` the figures of finished runs."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence

import gymnasium as gym
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

import sb3_shiro
from sb3_shiro.callbacks import HierarchyEvalCallback
from sb3_shiro.envs import ENV_IDS
from sb3_shiro.hsac import DEFAULT_VARIANT, VARIANTS, HierarchicalSAC

#: The evaluation env of each training env (the paper's fixed goal); the others evaluate on themselves.
EVAL_IDS = {"ShiroAntMaze-v0": "ShiroAntMazeEval-v0", "ShiroPointMaze-v0": "ShiroPointMazeEval-v0"}


def _train_ids() -> list[str]:
    return [e for e in ENV_IDS if e not in EVAL_IDS.values()]


def train(args: argparse.Namespace) -> str:
    """Train one variant on one env; write logs, evaluations, the model and its config to ``log_dir``."""
    if args.env not in _train_ids():
        raise SystemExit(f"unknown env {args.env!r}; choose one of {_train_ids()}")
    if args.variant not in VARIANTS:
        raise SystemExit(f"unknown variant {args.variant!r}; choose one of {sorted(VARIANTS)}")
    os.makedirs(args.log_dir, exist_ok=True)
    config = {k: v for k, v in vars(args).items() if k != "func"}
    config["sb3_shiro_version"] = sb3_shiro.__version__
    with open(os.path.join(args.log_dir, "config.json"), "w") as f:
        json.dump(config, f, indent=2)
    env = make_vec_env(f"sb3_shiro:{args.env}", n_envs=args.n_envs, seed=args.seed)
    model = HierarchicalSAC(
        "GoalMlp", env, variant=args.variant, seed=args.seed, learning_starts=args.learning_starts,
        policy_kwargs=dict(net_arch=args.net_arch), device=args.device, verbose=0,
    )
    model.set_logger(configure(args.log_dir, ["stdout", "csv", "tensorboard"] if args.verbose else ["csv", "tensorboard"]))
    eval_env = gym.make(f"sb3_shiro:{EVAL_IDS.get(args.env, args.env)}")
    callback = HierarchyEvalCallback(
        eval_env, eval_freq=max(1, args.eval_freq // args.n_envs), n_eval_episodes=args.eval_episodes, log_path=args.log_dir
    )
    start = time.time()
    model.learn(args.timesteps, callback=callback, progress_bar=args.progress_bar, log_interval=args.log_interval)
    model.save(os.path.join(args.log_dir, "model"))
    print(f"trained {args.variant} on {args.env} for {args.timesteps} steps in {time.time() - start:.0f} s -> {args.log_dir}")
    return args.log_dir


def plot(args: argparse.Namespace) -> list[str]:
    from sb3_shiro.plotting import plot_all

    try:
        paths = plot_all(args.dirs, args.out)
    except FileNotFoundError as err:
        raise SystemExit(str(err)) from None
    for p in paths:
        print(p)
    return paths


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-shiro", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train one variant on one env")
    t.add_argument("--env", default="ShiroPointMaze-v0", help=f"one of {_train_ids()}")
    t.add_argument("--variant", default=DEFAULT_VARIANT, help=f"one of {sorted(VARIANTS)}")
    t.add_argument("--timesteps", type=int, default=30_000)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--log-dir", default="runs/demo")
    t.add_argument("--n-envs", type=int, default=1)
    t.add_argument("--learning-starts", type=int, default=2500)
    t.add_argument("--net-arch", type=int, nargs="+", default=[300, 300])
    t.add_argument("--eval-freq", type=int, default=5000, help="env steps between evaluations")
    t.add_argument("--eval-episodes", type=int, default=10)
    t.add_argument("--log-interval", type=int, default=4, help="episodes between log dumps")
    t.add_argument("--device", default="auto")
    t.add_argument("--progress-bar", action="store_true")
    t.add_argument("--verbose", action="store_true", help="also print the SB3 log table")
    t.set_defaults(func=train)
    p = sub.add_parser("plot", help="draw the figures of the runs under the given folders")
    p.add_argument("dirs", nargs="+")
    p.add_argument("--out", default=None, help="folder for the PNGs (default: the first dir)")
    p.set_defaults(func=plot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
