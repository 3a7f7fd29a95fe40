"""Command line for the paper's experiments.

    sb3-shiro train  --env ShiroPointMaze-v0 --variant shiro-hl-learned --timesteps 30000 --log-dir runs/demo
    sb3-shiro ablate --envs ShiroPointMaze-v0 --variants hiro shiro-hl-learned sac --seeds 0 1 2 --log-dir runs/grid
    sb3-shiro plot   runs/grid

``--variant sac`` (or the ``flat-sac`` command) trains SB3's plain SAC, the paper's non-hierarchical
baseline, logged and evaluated the same way.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

#: The evaluation env of each training env (the paper's fixed goal); the others evaluate on themselves.
EVAL_IDS = {"ShiroAntMaze-v0": "ShiroAntMazeEval-v0", "ShiroPointMaze-v0": "ShiroPointMazeEval-v0"}
FLAT_SAC = "sac"
DONE_FILE = "done.json"


def train_ids() -> list[str]:
    from sb3_shiro.envs import ENV_IDS

    return [e for e in ENV_IDS if e not in EVAL_IDS.values()]


def all_variants() -> list[str]:
    from sb3_shiro.hsac import VARIANTS

    return [*sorted(VARIANTS), FLAT_SAC]


def check_choices(envs: Sequence[str], variants: Sequence[str]) -> None:
    """Unknown names are refused with the list of valid ones."""
    for env in envs:
        if env not in train_ids():
            raise SystemExit(f"unknown env {env!r}; choose one of {train_ids()}")
    for variant in variants:
        if variant not in all_variants():
            raise SystemExit(f"unknown variant {variant!r}; choose one of {all_variants()}")


def build_env(config: dict[str, Any]):
    """The run's training VecEnv (string entry point, so SubprocVecEnv workers know the id)."""
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(f"sb3_shiro:{config['env']}", n_envs=config["n_envs"], seed=config["seed"])


def build_model(config: dict[str, Any], env):
    """HierarchicalSAC for a variant name, SB3's SAC for ``"sac"``; same env, nets and batch."""
    from stable_baselines3 import SAC

    from sb3_shiro.hsac import HierarchicalSAC

    common = dict(seed=config["seed"], learning_starts=config["learning_starts"], device=config["device"], verbose=0,
                  policy_kwargs=dict(net_arch=list(config["net_arch"])))
    if config["variant"] == FLAT_SAC:
        return SAC("MultiInputPolicy", env, learning_rate=3e-4, buffer_size=200_000, batch_size=100, **common)
    return HierarchicalSAC("GoalMlp", env, variant=config["variant"], low_zero_xy=config.get("low_zero_xy", False),
                           low_ent_coef=config.get("low_ent_coef"), low_kl_coef=config.get("low_kl_coef", 0.0),
                           low_kl_target=config.get("low_kl_target"), **common)


def resolve_eval_goals(flat: Sequence[float] | None, eval_env) -> list[list[float]] | None:
    """``--eval-goals`` (flat numbers, one goal after another) as goals of the eval env's goal dimension;
    none given: the env's ``eval_goals`` (HIRO's three for the U-mazes), else None (the env's own goals)."""
    goal_dim = eval_env.observation_space["desired_goal"].shape[0]
    if flat is None:
        goals = getattr(eval_env.unwrapped, "eval_goals", None)
        return None if goals is None else [[float(v) for v in g] for g in goals]
    if len(flat) == 0 or len(flat) % goal_dim:
        raise SystemExit(f"--eval-goals needs a multiple of the goal dimension ({goal_dim}) of numbers, got {len(flat)}: {list(flat)}")
    return [[float(v) for v in flat[i : i + goal_dim]] for i in range(0, len(flat), goal_dim)]


def code_revision() -> str | None:
    """The git commit this package runs from (``+dirty`` with uncommitted changes); None outside a checkout."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


def make_logger(log_dir: str, verbose: bool, resume_step: int | None):
    """CSV + TensorBoard (+ stdout) logger; on a resume the CSV is continued, cut back to ``resume_step``."""
    from stable_baselines3.common.logger import HumanOutputFormat, Logger, TensorBoardOutputFormat

    from sb3_shiro.log_formats import AppendingCSVOutputFormat

    formats = [AppendingCSVOutputFormat(os.path.join(log_dir, "progress.csv"), resume_step),
               TensorBoardOutputFormat(log_dir)]
    if verbose:
        formats.insert(0, HumanOutputFormat(sys.stdout))
    return Logger(log_dir, formats)


def train_run(config: dict[str, Any], resume: bool = False) -> str:
    """One run: logs (CSV, TensorBoard), evaluations, checkpoints, the model and its config under
    ``log_dir``. ``resume=True`` continues from the latest complete checkpoint there (if any)."""
    import gymnasium as gym
    import torch

    import sb3_shiro
    from sb3_shiro.callbacks import HierarchyEvalCallback, KLDivergenceCallback, TemperatureCallback
    from sb3_shiro.checkpoints import HierarchyCheckpointCallback, latest_checkpoint, load_checkpoint

    if config.get("threads"):
        torch.set_num_threads(config["threads"])
    log_dir = config["log_dir"]
    os.makedirs(log_dir, exist_ok=True)
    ckpt_dir = os.path.join(log_dir, "checkpoints")
    checkpoint = latest_checkpoint(ckpt_dir) if resume else None
    eval_env = gym.make(f"sb3_shiro:{EVAL_IDS.get(config['env'], config['env'])}")
    if not resume:  # the goals are recorded resolved, so that a resume evaluates on the same ones
        config = {**config, "eval_goals": resolve_eval_goals(config.get("eval_goals"), eval_env)}
        with open(os.path.join(log_dir, "config.json"), "w") as f:
            json.dump({**config, "sb3_shiro_version": sb3_shiro.__version__, "sb3_shiro_commit": code_revision()}, f, indent=2)
    env = build_env(config)
    if checkpoint is not None:  # the checkpoint's model only: no fresh model (and buffers) built first
        model = load_checkpoint(checkpoint, env, variant=config["variant"], device=config["device"])
        print(f"resuming {log_dir} from {checkpoint} ({model.num_timesteps} steps)", flush=True)
    else:
        if resume:
            print(f"no complete checkpoint under {ckpt_dir}: starting {log_dir} from scratch", flush=True)
        model = build_model(config, env)
    model.set_logger(make_logger(log_dir, config.get("verbose", False), model.num_timesteps if checkpoint else None))
    callbacks = [HierarchyEvalCallback(eval_env, eval_freq=max(1, config["eval_freq"] // config["n_envs"]),
                                       n_eval_episodes=config["eval_episodes"], log_path=log_dir, seed=config["seed"] + 10_000,
                                       resume=checkpoint is not None, eval_goals=config.get("eval_goals"), verbose=0)]
    if config["variant"] != FLAT_SAC:
        callbacks += [KLDivergenceCallback(), TemperatureCallback()]
        if config.get("checkpoint_every"):
            callbacks.append(HierarchyCheckpointCallback(config["checkpoint_every"], ckpt_dir, config.get("keep_checkpoints", 3)))
    start = time.time()
    model.learn(config["timesteps"] - model.num_timesteps, callback=callbacks, progress_bar=config.get("progress_bar", False),
                log_interval=config["log_interval"], reset_num_timesteps=checkpoint is None)
    model.save(os.path.join(log_dir, "model"))
    seconds = time.time() - start
    done = {"timesteps": model.num_timesteps, "seconds": seconds}
    if hasattr(model, "high_replay_buffer"):
        done.update(low_transitions=model.replay_buffer.size(), high_segments=model.high_replay_buffer.size())
    with open(os.path.join(log_dir, DONE_FILE), "w") as f:
        json.dump(done, f)
    final = callbacks[0].results["successes"][-1].mean() if callbacks[0].results["successes"] else float("nan")
    print(f"{config['variant']} on {config['env']} (seed {config['seed']}): {config['timesteps']} steps in {seconds:.0f} s, "
          f"final success {final:.2f} -> {log_dir}", flush=True)
    return log_dir


def _run_config(args: argparse.Namespace, env: str, variant: str, seed: int, log_dir: str) -> dict[str, Any]:
    return dict(env=env, variant=variant, seed=seed, log_dir=log_dir, timesteps=args.timesteps, n_envs=args.n_envs,
                learning_starts=args.learning_starts, net_arch=args.net_arch, eval_freq=args.eval_freq,
                eval_episodes=args.eval_episodes, log_interval=args.log_interval, device=args.device,
                threads=args.threads, verbose=getattr(args, "verbose", False),
                progress_bar=getattr(args, "progress_bar", False),
                checkpoint_every=0 if variant == FLAT_SAC else args.checkpoint_every,
                keep_checkpoints=args.keep_checkpoints, eval_goals=args.eval_goals, low_zero_xy=args.low_zero_xy,
                low_ent_coef=args.low_ent_coef, low_kl_coef=args.low_kl_coef, low_kl_target=args.low_kl_target)


def check_low_level_options(args: argparse.Namespace, variants: Sequence[str]) -> None:
    """The low-level options make sense (before any run folder is written) and are refused for the flat SAC
    baseline, which has no low level."""
    from sb3_shiro.common.learners import check_kl_options

    try:
        check_kl_options(args.low_kl_coef, args.low_kl_target, 1.0)
    except ValueError as err:
        raise SystemExit(f"--low-kl-coef / --low-kl-target: {err}") from None
    given = [flag for flag, on in (("--low-zero-xy", args.low_zero_xy), ("--low-ent-coef", args.low_ent_coef is not None),
                                   ("--low-kl-coef", args.low_kl_coef != 0), ("--low-kl-target", args.low_kl_target is not None)) if on]
    if given and FLAT_SAC in variants:
        raise SystemExit(f"{', '.join(given)}: options of the HierarchicalSAC low level, not of the flat SAC baseline "
                         f"(variant {FLAT_SAC!r})")


def cmd_train(args: argparse.Namespace) -> None:
    if getattr(args, "resume", None):
        path = os.path.join(args.resume, "config.json")
        if not os.path.exists(path):
            raise SystemExit(f"--resume {args.resume!r}: no config.json there (not a run folder)")
        with open(path) as f:
            config = json.load(f)
        config.pop("sb3_shiro_version", None)
        config["log_dir"] = args.resume
        train_run(config, resume=True)
        return
    check_choices([args.env], [args.variant])
    if args.checkpoint_every and args.variant == FLAT_SAC:
        raise SystemExit("--checkpoint-every is for HierarchicalSAC variants, not the flat SAC baseline")
    check_low_level_options(args, [args.variant])
    train_run(_run_config(args, args.env, args.variant, args.seed, args.log_dir))


def cmd_flat_sac(args: argparse.Namespace) -> None:
    args.variant = FLAT_SAC
    cmd_train(args)


def grid_runs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The grid's run configs; one folder per run: ``LOG_DIR/ENV/VARIANT/seed_S``."""
    return [
        _run_config(args, env, variant, seed, os.path.join(args.log_dir, env, variant, f"seed_{seed}"))
        for env in args.envs for variant in args.variants for seed in args.seeds
    ]


def _grid_worker(config: dict[str, Any]) -> str:
    """One grid run: resumed from its checkpoints if an earlier attempt was interrupted."""
    return train_run(config, resume=os.path.exists(os.path.join(config["log_dir"], "config.json")))


def cmd_ablate(args: argparse.Namespace) -> list[str]:
    """Run the grid, skipping finished runs (their folder has ``done.json``) and resuming interrupted
    ones from their latest checkpoint; returns the folders run."""
    check_choices(args.envs, args.variants)
    check_low_level_options(args, args.variants)
    runs = grid_runs(args)
    todo = [r for r in runs if not os.path.exists(os.path.join(r["log_dir"], DONE_FILE))]
    print(f"{len(runs)} runs in the grid, {len(runs) - len(todo)} finished, {len(todo)} to run ({args.backend})", flush=True)
    if not todo:
        return []
    if args.backend == "ray":
        try:
            import ray
        except ImportError:
            raise SystemExit("--backend ray needs Ray: pip install 'sb3-shiro[sweep]'") from None
        ray.init(address=args.address) if args.address else ray.init(num_cpus=args.workers)
        remote = ray.remote(num_cpus=1)(_grid_worker)
        return list(ray.get([remote.remote(r) for r in todo]))
    if args.workers == 1:
        return [_grid_worker(r) for r in todo]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=args.workers, mp_context=mp.get_context("spawn")) as pool:
        return list(pool.map(_grid_worker, todo))


def cmd_plot(args: argparse.Namespace) -> list[str]:
    from sb3_shiro.plotting import plot_all

    try:
        paths = plot_all(args.dirs, args.out)
    except FileNotFoundError as err:
        raise SystemExit(str(err)) from None
    for p in paths:
        print(p)
    return paths


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--timesteps", type=int, default=30_000)
    p.add_argument("--n-envs", type=int, default=1)
    p.add_argument("--learning-starts", type=int, default=2500)
    p.add_argument("--net-arch", type=int, nargs="+", default=[300, 300])
    p.add_argument("--eval-freq", type=int, default=5000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation goal")
    p.add_argument("--eval-goals", type=float, nargs="+", default=None, metavar="X",
                   help="goals to evaluate on, one after another (e.g. 16 0 16 16 0 16); default: the env's "
                        "(HIRO's three AntMaze goals for the U-mazes)")
    p.add_argument("--low-zero-xy", action="store_true",
                   help="zero x, y in the low level's input, as HIRO's official code does (default: it sees them)")
    p.add_argument("--low-ent-coef", type=_ent_coef_arg, default=None, metavar="ALPHA",
                   help="the low level's SAC temperature: a number (constant), 'auto' or 'auto_<init>' (default: the variant's)")
    p.add_argument("--low-kl-coef", type=float, default=0.0, metavar="C",
                   help="soft KL constraint: each low-level actor step minimises its loss plus C * KL(pi_new || pi_old) (0: off)")
    p.add_argument("--low-kl-target", type=float, default=None, metavar="EPS",
                   help="hard KL constraint: a learned multiplier holds the mean KL per low-level actor update at or below EPS")
    p.add_argument("--log-interval", type=int, default=4, help="episodes between log dumps")
    p.add_argument("--device", default="auto")
    p.add_argument("--threads", type=int, default=1, help="torch threads per run (runs in parallel want 1 each)")
    p.add_argument("--checkpoint-every", type=int, default=0,
                   help="env steps between checkpoints (model, buffers, random states; 0: none)")
    p.add_argument("--keep-checkpoints", type=int, default=3, help="complete checkpoints kept per run")


def _ent_coef_arg(text: str) -> float | str:
    """A temperature as ``HierarchicalSAC`` takes it: a float, or ``auto`` / ``auto_<init>`` kept as text."""
    from sb3_shiro.common.learners import parse_ent_coef

    try:
        _, learned = parse_ent_coef(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text if learned else float(text)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-shiro", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, func, help_text in (("train", cmd_train, "train one variant on one env"),
                                  ("flat-sac", cmd_flat_sac, "train SB3's flat SAC baseline on one env")):
        t = sub.add_parser(name, help=help_text)
        t.add_argument("--env", default="ShiroPointMaze-v0")
        if name == "train":
            t.add_argument("--variant", default="shiro-hl-learned", help="a HierarchicalSAC preset, or 'sac'")
        t.add_argument("--seed", type=int, default=0)
        t.add_argument("--log-dir", default="runs/demo")
        _add_run_options(t)
        t.add_argument("--progress-bar", action="store_true")
        t.add_argument("--resume", default=None, metavar="DIR",
                       help="continue the run in DIR from its latest complete checkpoint (its config.json is used)")
        t.add_argument("--verbose", action="store_true", help="also print the SB3 log table")
        t.set_defaults(func=func)
    a = sub.add_parser("ablate", help="the grid envs x variants x seeds, resumable, in parallel")
    a.add_argument("--envs", nargs="+", default=["ShiroPointMaze-v0"])
    a.add_argument("--variants", nargs="+", default=["hiro", "shiro-hl-learned"])
    a.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    a.add_argument("--log-dir", default="runs/ablate")
    a.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel runs (default: cores)")
    a.add_argument("--backend", choices=("process", "ray"), default="process")
    a.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray)")
    _add_run_options(a)
    a.set_defaults(func=cmd_ablate)
    p = sub.add_parser("plot", help="draw the paper's figures from the runs under the given folders")
    p.add_argument("dirs", nargs="+")
    p.add_argument("--out", default=None, help="folder for the PNGs (default: the first dir)")
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
