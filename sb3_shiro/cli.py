"""Command line for the paper's experiments.

    sb3-shiro train  --env ShiroPointMaze-v0 --variant shiro-hl-learned --timesteps 30000 --log-dir runs/demo
    sb3-shiro ablate --envs ShiroPointMaze-v0 --variants hiro shiro-hl-learned sac --seeds 0 1 2 --log-dir runs/grid
    sb3-shiro plot   runs/grid

A variant is a HierarchicalSAC preset, optionally with other learner kinds for its levels
(``shiro-hl-learned+low=crossq``, ``hiro+high=sac+low=tqc``), or a flat baseline: ``sac`` (or the
``flat-sac`` command) trains SB3's plain SAC, the paper's non-hierarchical baseline, and ``tqc`` / ``crossq``
sb3-contrib's TQC / CrossQ, all logged and evaluated the same way.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from collections.abc import Sequence
from typing import Any

from sb3_shiro.hsac.levels import FLAT_BASELINES, all_variants, parse_variant  # noqa: F401  (all_variants: the CLI's)

#: The evaluation env of each training env (the paper's fixed goal); the others evaluate on themselves.
EVAL_IDS = {"ShiroAntMaze-v0": "ShiroAntMazeEval-v0", "ShiroPointMaze-v0": "ShiroPointMazeEval-v0"}
FLAT_SAC = "sac"
DONE_FILE = "done.json"
LOCK_FILE = "run.lock"
#: The logs of a run (besides TensorBoard's events files), moved aside when a resume must start afresh.
LOG_FILES = ("progress.csv", "evaluations.npz")
#: The options that ``train --resume`` accepts: the others come from the run's config.json.
RESUME_OPTIONS = ("resume", "timesteps", "verbose", "progress_bar", "status_every")


def train_ids() -> list[str]:
    from sb3_shiro.envs import ENV_IDS

    return [e for e in ENV_IDS if e not in EVAL_IDS.values()]


def is_registered(env: str) -> bool:
    """Whether ``env`` is a Gymnasium id known once ``sb3_shiro`` (and with it gymnasium-robotics) is imported."""
    import gymnasium

    import sb3_shiro  # noqa: F401  (registers our ids and gymnasium-robotics')

    return env in gymnasium.registry


def check_choices(envs: Sequence[str], variants: Sequence[str]) -> None:
    """Unknown names are refused with the list of valid ones (any registered Gymnasium id works as an env,
    e.g. gymnasium-robotics' PointMaze_UMaze-v3)."""
    for env in envs:
        if env not in train_ids() and not is_registered(env):
            raise SystemExit(
                f"unknown env {env!r}; choose one of {train_ids()} or a registered Gymnasium id "
                "(e.g. gymnasium-robotics' PointMaze_UMaze-v3, AntMaze_UMaze-v5)"
            )
    for variant in variants:
        try:
            parse_variant(variant)
        except ValueError as err:
            raise SystemExit(str(err)) from None


def build_env(config: dict[str, Any]):
    """The run's training VecEnv (string entry point, so SubprocVecEnv workers know the id), each env's
    observations checked against its space; flattened after the check for CrossQ, which has no policy for Dict
    observations."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_shiro.common.env_checks import ObservationShapeCheck

    wrapper = _checked_flat_env if config["variant"] == "crossq" else ObservationShapeCheck
    return make_vec_env(f"sb3_shiro:{config['env']}", n_envs=config["n_envs"], seed=config["seed"], wrapper_class=wrapper)


def _checked_flat_env(env):
    """``ObservationShapeCheck`` on the Dict observations, then gymnasium's ``FlattenObservation``."""
    from gymnasium.wrappers import FlattenObservation

    from sb3_shiro.common.env_checks import ObservationShapeCheck

    return FlattenObservation(ObservationShapeCheck(env))


def build_model(config: dict[str, Any], env):
    """HierarchicalSAC for a variant name; SB3's SAC, sb3-contrib's TQC or CrossQ for a flat baseline (their
    own defaults, with the run's nets, batch 100, buffer 200k and warm-up); same env."""
    from sb3_shiro.hsac import HierarchicalSAC

    common = dict(
        seed=config["seed"],
        learning_starts=config["learning_starts"],
        device=config["device"],
        verbose=0,
        policy_kwargs=dict(net_arch=list(config["net_arch"])),
    )
    variant = config["variant"]
    if variant in FLAT_BASELINES:
        flat = dict(buffer_size=200_000, batch_size=100, **common)
        if variant == FLAT_SAC:
            from stable_baselines3 import SAC

            return SAC("MultiInputPolicy", env, learning_rate=3e-4, **flat)
        if variant == "tqc":
            from sb3_contrib import TQC

            return TQC("MultiInputPolicy", env, **flat)
        from sb3_contrib import CrossQ

        return CrossQ("MlpPolicy", env, **flat)
    preset, learners = parse_variant(variant)
    subgoal = {k: config[k] for k in ("subgoal_key", "subgoal_indices", "subgoal_limits") if config.get(k) is not None}
    return HierarchicalSAC(
        "GoalMlp",
        env,
        variant=preset,
        low_zero_xy=config.get("low_zero_xy", False),
        low_ent_coef=config.get("low_ent_coef"),
        low_kl_coef=config.get("low_kl_coef", 0.0),
        low_kl_target=config.get("low_kl_target"),
        **learners,
        **subgoal,
        **common,
    )


def resolve_eval_goals(flat: Sequence[float] | None, eval_env) -> list[list[float]] | None:
    """``--eval-goals`` (flat numbers, one goal after another) as goals of the eval env's goal dimension;
    none given: the env's ``eval_goals`` (HIRO's three for the U-mazes), else None (the env's own goals)."""
    goal_dim = eval_env.observation_space["desired_goal"].shape[0]
    if flat is None:
        goals = getattr(eval_env.unwrapped, "eval_goals", None)
        return None if goals is None else [[float(v) for v in g] for g in goals]
    if len(flat) == 0 or len(flat) % goal_dim:
        raise SystemExit(
            f"--eval-goals needs a multiple of the goal dimension ({goal_dim}) of numbers, got {len(flat)}: {list(flat)}"
        )
    return [[float(v) for v in flat[i : i + goal_dim]] for i in range(0, len(flat), goal_dim)]


def code_revision() -> str | None:
    """The git commit this package runs from (``+dirty`` with uncommitted changes); None outside a checkout."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(
            ["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", here, "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


def make_logger(log_dir: str, verbose: bool, resume_step: int | None, eval_period: int | None = None):
    """CSV + TensorBoard (+ stdout) logger; on a resume the CSV is continued, cut back to ``resume_step``
    (evaluations once each), and TensorBoard drops the earlier events past that step."""
    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    from sb3_shiro.log_formats import AppendingCSVOutputFormat, TensorBoardOutputFormat

    formats = [
        AppendingCSVOutputFormat(os.path.join(log_dir, "progress.csv"), resume_step, eval_period),
        TensorBoardOutputFormat(log_dir, None if resume_step is None else resume_step + 1),
    ]
    if verbose:
        formats.insert(0, HumanOutputFormat(sys.stdout))
    return Logger(log_dir, formats)


class RunRefused(RuntimeError):
    """A run that cannot be started or resumed as asked (the message says why)."""


class RunLocked(RunRefused):
    """Another process is writing the run folder."""


class RunLock:
    """One writer per run folder: an exclusive ``flock`` on ``LOG_DIR/run.lock``, held while the run trains.
    The kernel releases it when the process ends, however it ends, so a killed run never blocks its resume."""

    def __init__(self, folder: str) -> None:
        self.folder, self.path = folder, os.path.join(folder, LOCK_FILE)
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        try:
            import fcntl
        except ImportError:  # not a POSIX system
            import warnings

            warnings.warn(f"no fcntl here: {self.folder!r} is not locked against a second writer", stacklevel=2)
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunLocked(
                f"{self.folder!r} is in use by another sb3-shiro process ({holder}): a run folder takes "
                "one writer at a time; wait for it to end (or stop it) and resume then"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None


def _read_json(path: str) -> dict[str, Any] | None:
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def _write_json(path: str, data: dict[str, Any]) -> None:
    """Write ``data`` atomically (a kill leaves the old file or the new one)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _nothing_to_do(log_dir: str, done: dict[str, Any], timesteps: int | None) -> bool:
    """A finished run is left alone unless ``timesteps`` asks for more steps; says so."""
    if timesteps is not None and timesteps > done["timesteps"]:
        return False
    more = "" if timesteps is None else f"; --timesteps {timesteps} asks for no more"
    print(f"{log_dir} is finished ({DONE_FILE}: {done['timesteps']} steps){more}: nothing to do", flush=True)
    return True


def _set_aside_logs(log_dir: str) -> str | None:
    """Move the logs of an attempt that cannot be resumed into ``LOG_DIR/restarted_<n>/`` (not deleted)."""
    names = [n for n in sorted(os.listdir(log_dir)) if n in LOG_FILES or n.startswith("events.out.tfevents")]
    if not names:
        return None
    n = 1
    while os.path.exists(os.path.join(log_dir, f"restarted_{n}")):
        n += 1
    target = os.path.join(log_dir, f"restarted_{n}")
    os.makedirs(target)
    for name in names:
        os.replace(os.path.join(log_dir, name), os.path.join(target, name))
    return target


def _final_checkpoint_missing(log_dir: str, done: dict[str, Any]) -> str:
    from sb3_shiro.checkpoints import complete_checkpoints

    found = complete_checkpoints(os.path.join(log_dir, "checkpoints"))
    if not found:
        return f"{log_dir} finished at {done['timesteps']} steps without checkpoints (no --checkpoint-every)"
    return (
        f"{log_dir} finished at {done['timesteps']} steps, but its latest checkpoint is at step {found[-1][0]} "
        f"(runs of older sb3-shiro versions wrote none at the end); to redo it from step {found[-1][0]}, remove "
        f"{os.path.join(log_dir, DONE_FILE)} and resume with --timesteps"
    )


def train_run(config: dict[str, Any], resume: bool = False, timesteps: int | None = None) -> str:
    """One run: logs (CSV, TensorBoard), evaluations, checkpoints, the model and its config under
    ``log_dir``, which it locks (``RunLocked`` if another process holds it).

    ``resume=True`` continues from the newest intact checkpoint there (falling back past corrupt ones,
    which are renamed ``corrupt_step_N``; none intact: from scratch, the old logs moved to
    ``restarted_<n>/``). A finished run (``done.json``) is left alone unless ``timesteps`` asks for more,
    which continues from its final checkpoint. ``timesteps`` (with ``resume``): a new total for the run.
    """
    log_dir = config["log_dir"]
    done_path = os.path.join(log_dir, DONE_FILE)
    if resume and (done := _read_json(done_path)) is not None and _nothing_to_do(log_dir, done, timesteps):
        return log_dir  # before the lock: a finished run's folder is not touched at all
    os.makedirs(log_dir, exist_ok=True)
    with RunLock(log_dir):
        return _train_locked(config, resume, timesteps)


def _train_locked(config: dict[str, Any], resume: bool, timesteps: int | None) -> str:
    """``train_run`` under the run's lock: check everything, then build or load the model, train, and record."""
    import gymnasium as gym
    import torch

    import sb3_shiro
    from sb3_shiro.checkpoints import complete_checkpoints, remove_stale_temporaries, set_aside

    log_dir = config["log_dir"]
    done_path, config_path = os.path.join(log_dir, DONE_FILE), os.path.join(log_dir, "config.json")
    ckpt_dir = _checkpoint_dir(config)
    done = _read_json(done_path) if resume else None  # again, under the lock
    if done is not None and _nothing_to_do(log_dir, done, timesteps):
        return log_dir
    if not resume and os.path.exists(config_path):
        raise SystemExit(
            f"{log_dir!r} already holds a run (config.json): continue it with "
            f"`train --resume {log_dir}`, or choose another --log-dir"
        )
    if done is not None and not any(step == done["timesteps"] for step, _ in complete_checkpoints(ckpt_dir)):
        raise SystemExit(f"cannot continue: {_final_checkpoint_missing(log_dir, done)}")
    if config.get("threads"):
        torch.set_num_threads(config["threads"])
    eval_env = gym.make(f"sb3_shiro:{EVAL_IDS.get(config['env'], config['env'])}")
    if not resume:  # the goals are recorded resolved, so that a resume evaluates on the same ones
        config = {**config, "eval_goals": resolve_eval_goals(config.get("eval_goals"), eval_env)}
    env = build_env(config)
    model, checkpoint, corrupt = _latest_checkpoint(config, env) if resume else (None, None, [])
    if done is not None and (model is None or model.num_timesteps != done["timesteps"]):
        raise SystemExit(f"cannot continue: the final checkpoint of {log_dir} (step {done['timesteps']}) is corrupt")
    total = config["timesteps"] if timesteps is None else timesteps
    if model is not None and total < model.num_timesteps:
        raise SystemExit(f"--timesteps {total}: {log_dir} is already at step {model.num_timesteps} (checkpoint {checkpoint})")
    # every check passed: from here on the folder changes
    remove_stale_temporaries(ckpt_dir, all_stale=True)  # the lock is ours: no other writer exists
    for path, _ in corrupt:
        print(f"  {path} renamed to {set_aside(path)}", flush=True)
    if model is None:
        if resume:
            moved = _set_aside_logs(log_dir)
            moved_note = f" (the earlier logs moved to {moved})" if moved else ""
            print(f"no intact checkpoint under {ckpt_dir}: starting {log_dir} from scratch{moved_note}", flush=True)
        model = build_model(config, env)
    else:
        print(f"resuming {log_dir} from {checkpoint} ({model.num_timesteps} steps)", flush=True)
    if not resume or total != config["timesteps"]:
        config = {**config, "timesteps": total}
        recorded = {"sb3_shiro_version": sb3_shiro.__version__, "sb3_shiro_commit": code_revision()} if not resume else {}
        _write_json(config_path, {**(_read_json(config_path) or {}), **config, **recorded})
    if done is not None:
        os.remove(done_path)  # running again: no longer finished
    eval_period = max(1, config["eval_freq"] // config["n_envs"])
    model.set_logger(
        make_logger(
            log_dir, config.get("verbose", False), model.num_timesteps if checkpoint else None, eval_period * config["n_envs"]
        )
    )
    callbacks, progress_bar = _run_callbacks(config, eval_env, eval_period, resumed=checkpoint is not None)
    start = time.time()
    model.learn(
        total - model.num_timesteps,
        callback=callbacks,
        progress_bar=progress_bar,
        log_interval=config["log_interval"],
        reset_num_timesteps=checkpoint is None,
    )
    _finish_run(config, model, callbacks[0], start, total)
    return log_dir


def _checkpoint_dir(config: dict[str, Any]) -> str:
    """Where the run's checkpoints live."""
    return os.path.join(config["log_dir"], "checkpoints")


def _checkpoints_on(config: dict[str, Any]) -> bool:
    """Whether the run writes checkpoints (hierarchies with ``checkpoint_every``; flat baselines never do)."""
    return config["variant"] not in FLAT_BASELINES and bool(config.get("checkpoint_every"))


def _latest_checkpoint(config: dict[str, Any], env) -> tuple[Any, str | None, list[tuple[str, str]]]:
    """The newest intact checkpoint of the run: (model, its path, the corrupt ones skipped); (None, None, [...])
    where none is intact. Unreadable checkpoint folders end the run with a message."""
    from sb3_shiro.checkpoints import load_latest_checkpoint

    try:
        model, checkpoint, corrupt = load_latest_checkpoint(
            _checkpoint_dir(config), env, variant=parse_variant(config["variant"])[0], device=config["device"]
        )
    except (ValueError, FileNotFoundError) as err:
        raise SystemExit(f"cannot resume {config['log_dir']}: {err}") from None
    for path, reason in corrupt:
        print(f"skipping checkpoint {path}: {reason}", flush=True)
    return model, checkpoint, corrupt


def _run_callbacks(config: dict[str, Any], eval_env, eval_period: int, resumed: bool) -> tuple[list, bool]:
    """The run's callbacks (evaluation first; a status line, KL, temperatures and checkpoints as configured)
    and whether to show a progress bar."""
    from sb3_shiro.callbacks import HierarchyEvalCallback, KLDivergenceCallback, StatusLineCallback, TemperatureCallback
    from sb3_shiro.checkpoints import HierarchyCheckpointCallback

    callbacks = [
        HierarchyEvalCallback(
            eval_env,
            eval_freq=eval_period,
            n_eval_episodes=config["eval_episodes"],
            log_path=config["log_dir"],
            seed=config["seed"] + 10_000,
            resume=resumed,
            eval_goals=config.get("eval_goals"),
            verbose=0,
        )
    ]
    progress_bar = config.get("progress_bar", False) or sys.stdout.isatty()
    if not progress_bar and config.get("status_every", 0):  # not a terminal: one line every N steps instead of a bar
        callbacks.append(StatusLineCallback(config["status_every"], eval_callback=callbacks[0]))
    if config["variant"] not in FLAT_BASELINES:
        callbacks += [KLDivergenceCallback(), TemperatureCallback()]
    if _checkpoints_on(config):
        keep = config.get("keep_checkpoints", 3)
        callbacks.append(HierarchyCheckpointCallback(config["checkpoint_every"], _checkpoint_dir(config), keep))
    return callbacks, progress_bar


def _finish_run(config: dict[str, Any], model, eval_callback, start: float, total: int) -> None:
    """Save the trained model and a final checkpoint (hierarchies with checkpoints on), write ``done.json`` (its
    ``seconds`` count from ``start``, the training's ``time.time()``, to here) and print the run's summary."""
    from sb3_shiro.checkpoints import checkpoint_now, complete_checkpoints

    log_dir, ckpt_dir = config["log_dir"], _checkpoint_dir(config)
    model.logger.close()  # flushes the TensorBoard events still queued
    model.save(os.path.join(log_dir, "model"))
    if _checkpoints_on(config) and not any(step == model.num_timesteps for step, _ in complete_checkpoints(ckpt_dir)):
        checkpoint_now(model, ckpt_dir, config.get("keep_checkpoints", 3))  # the final state, to continue from exactly
    seconds = time.time() - start
    done = {"timesteps": model.num_timesteps, "seconds": seconds}
    if hasattr(model, "high_replay_buffer"):
        done.update(low_transitions=model.replay_buffer.size(), high_segments=model.high_replay_buffer.size())
    _write_json(os.path.join(log_dir, DONE_FILE), done)
    results = eval_callback.results["successes"]
    final = results[-1].mean() if results else float("nan")
    print(
        f"{config['variant']} on {config['env']} (seed {config['seed']}): {total} steps in {seconds:.0f} s, "
        f"final success {final:.2f} -> {log_dir}",
        flush=True,
    )


def _run_config(args: argparse.Namespace, env: str, variant: str, seed: int, log_dir: str) -> dict[str, Any]:
    return dict(
        env=env,
        variant=variant,
        seed=seed,
        log_dir=log_dir,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        learning_starts=args.learning_starts,
        net_arch=args.net_arch,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        log_interval=args.log_interval,
        device=args.device,
        threads=args.threads,
        verbose=getattr(args, "verbose", False),
        progress_bar=getattr(args, "progress_bar", False),
        checkpoint_every=0 if variant in FLAT_BASELINES else args.checkpoint_every,
        keep_checkpoints=args.keep_checkpoints,
        eval_goals=args.eval_goals,
        low_zero_xy=args.low_zero_xy,
        subgoal_key=args.subgoal_key,
        subgoal_indices=args.subgoal_indices,
        subgoal_limits=args.subgoal_limits,
        low_ent_coef=args.low_ent_coef,
        low_kl_coef=args.low_kl_coef,
        low_kl_target=args.low_kl_target,
        status_every=getattr(args, "status_every", 0),
    )


def check_low_level_options(args: argparse.Namespace, variants: Sequence[str]) -> None:
    """The low-level and subgoal options make sense (before any run folder is written) and are refused for the
    flat baselines, which have no low level and no subgoals."""
    from sb3_shiro.common.level_spec import check_kl_options

    try:
        check_kl_options(args.low_kl_coef, args.low_kl_target, 1.0)
    except ValueError as err:
        raise SystemExit(f"--low-kl-coef / --low-kl-target: {err}") from None
    given = [
        flag
        for flag, on in (
            ("--low-zero-xy", args.low_zero_xy),
            ("--low-ent-coef", args.low_ent_coef is not None),
            ("--low-kl-coef", args.low_kl_coef != 0),
            ("--low-kl-target", args.low_kl_target is not None),
            ("--subgoal-key", getattr(args, "subgoal_key", None)),
            ("--subgoal-indices", getattr(args, "subgoal_indices", None)),
            ("--subgoal-limits", getattr(args, "subgoal_limits", None)),
        )
        if on
    ]
    flat = [v for v in variants if v in FLAT_BASELINES]
    if given and flat:
        raise SystemExit(
            f"{', '.join(given)} is for HierarchicalSAC variants (the flat {flat[0]} baseline has no "
            "low level and no subgoals)"
        )


def _resume_config(args: argparse.Namespace) -> dict[str, Any]:
    """The run's config.json, after refusing the options a resume cannot honour (it uses the run's own)."""
    path = os.path.join(args.resume, "config.json")
    if not os.path.exists(path):
        raise SystemExit(f"--resume {args.resume!r}: no config.json there (not a run folder)")
    with open(path) as f:
        config = json.load(f)
    refused = sorted(given_options(args) - set(RESUME_OPTIONS))
    if refused:
        shown = ", ".join(f"--{d.replace('_', '-')} (the run's: {config.get(d, 'none')!r})" for d in refused)
        raise SystemExit(
            f"--resume {args.resume!r} continues the run with its own config.json; refused: {shown}. "
            "With --resume only --timesteps (a new total), --verbose, --progress-bar and --status-every can be given"
        )
    config.pop("sb3_shiro_version", None)
    config["log_dir"] = args.resume
    return config


def cmd_train(args: argparse.Namespace) -> None:
    try:
        if getattr(args, "resume", None):
            config = _resume_config(args)
            timesteps = args.timesteps if "timesteps" in given_options(args) else None
            config.update(
                verbose=args.verbose,
                progress_bar=getattr(args, "progress_bar", False),
                status_every=getattr(args, "status_every", config.get("status_every", 0)),
            )
            train_run(config, resume=True, timesteps=timesteps)
            return
        check_choices([args.env], [args.variant])
        if args.variant in FLAT_BASELINES:
            if args.checkpoint_every:
                raise SystemExit(f"--checkpoint-every is for HierarchicalSAC variants, not the flat {args.variant} baseline")
        check_low_level_options(args, [args.variant])
        train_run(_run_config(args, args.env, args.variant, args.seed, args.log_dir))
    except RunLocked as err:
        raise SystemExit(str(err)) from None


def cmd_flat_sac(args: argparse.Namespace) -> None:
    args.variant = FLAT_SAC
    cmd_train(args)


def grid_runs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The grid's run configs; one folder per run: ``LOG_DIR/ENV/VARIANT/seed_S``."""
    return [
        _run_config(args, env, variant, seed, os.path.join(args.log_dir, env, variant, f"seed_{seed}"))
        for env in args.envs
        for variant in args.variants
        for seed in args.seeds
    ]


def _config_differences(recorded: dict[str, Any], config: dict[str, Any]) -> list[str]:
    """The options of ``config`` that a resume of the run recorded in ``recorded`` could not honour."""
    differs = []
    for key, value in config.items():
        if key in RESUME_OPTIONS or key == "log_dir" or key not in recorded:
            continue
        if key == "eval_goals":  # recorded resolved: compare what the grid's value resolves to
            import gymnasium as gym

            value = resolve_eval_goals(value, gym.make(f"sb3_shiro:{EVAL_IDS.get(config['env'], config['env'])}"))
        if value != recorded[key] and not (isinstance(value, (list, tuple)) and list(value) == recorded[key]):
            differs.append(f"--{key.replace('_', '-')} {value!r} (the run's: {recorded[key]!r})")
    return differs


def _grid_worker(config: dict[str, Any]) -> tuple[str, str | None]:
    """One grid run, resumed (with its config.json) if an earlier attempt was interrupted: ``(log_dir,
    None)``, or ``(log_dir, why)`` where another process holds the run folder or the grid's options
    differ from the run's (only ``--timesteps``, a new total, may)."""
    log_dir = config["log_dir"]
    try:
        recorded = _read_json(os.path.join(log_dir, "config.json"))
        if recorded is None:
            return train_run(config), None
        differs = _config_differences(recorded, config)
        if differs:
            raise RunRefused(f"{log_dir!r} was started with other options; refused: {', '.join(differs)}")
        recorded.pop("sb3_shiro_version", None)
        run = {**recorded, "log_dir": log_dir, "verbose": config["verbose"], "progress_bar": config["progress_bar"]}
        timesteps = config["timesteps"] if config["timesteps"] != recorded["timesteps"] else None
        return train_run(run, resume=True, timesteps=timesteps), None
    except RunRefused as err:
        print(f"skipped: {err}", flush=True)
        return log_dir, str(err)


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
    results = _run_grid(args, todo)
    locked = [why for _, why in results if why is not None]
    if locked:
        raise SystemExit(f"{len(locked)} of the grid's runs were not run:\n" + "\n".join(locked))
    return [log_dir for log_dir, _ in results]


def _run_grid(args: argparse.Namespace, todo: list[dict[str, Any]]) -> list[tuple[str, str | None]]:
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
    """The options every training command shares (one ``add_argument`` a line, hence its length)."""
    p.add_argument("--timesteps", type=int, default=30_000)
    p.add_argument("--n-envs", type=int, default=1)
    p.add_argument("--learning-starts", type=int, default=2500)
    p.add_argument("--net-arch", type=int, nargs="+", default=[300, 300])
    p.add_argument("--eval-freq", type=int, default=5000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation goal")
    p.add_argument(
        "--eval-goals",
        type=float,
        nargs="+",
        default=None,
        metavar="X",
        help="goals to evaluate on, one after another (e.g. 16 0 16 16 0 16); default: the env's "
        "(HIRO's three AntMaze goals for the U-mazes)",
    )
    p.add_argument(
        "--low-zero-xy",
        action="store_true",
        help="zero x, y in the low level's input, as HIRO's official code does (default: it sees them)",
    )
    p.add_argument(
        "--low-ent-coef",
        type=_ent_coef_arg,
        default=None,
        metavar="ALPHA",
        help="the low level's SAC temperature: a number (constant), 'auto' or 'auto_<init>' (default: the variant's)",
    )
    p.add_argument(
        "--low-kl-coef",
        type=float,
        default=0.0,
        metavar="C",
        help="soft KL constraint: each low-level actor step minimises its loss plus C * KL(pi_new || pi_old) (0: off)",
    )
    p.add_argument(
        "--low-kl-target",
        type=float,
        default=None,
        metavar="EPS",
        help="hard KL constraint: a learned multiplier holds the mean KL per low-level actor update at or below EPS",
    )
    p.add_argument(
        "--subgoal-key",
        choices=("observation", "achieved_goal"),
        default=None,
        help="observation key the subgoal dims index into (default: observation; achieved_goal for gymnasium-robotics' mazes)",
    )
    p.add_argument(
        "--subgoal-indices",
        type=int,
        nargs="+",
        default=None,
        metavar="I",
        help="subgoal dims of that key (default: the env's declaration, else all of its dims)",
    )
    p.add_argument(
        "--subgoal-limits",
        type=float,
        nargs="+",
        default=None,
        metavar="L",
        help="half-range of each subgoal dim (default: the env's subgoal_space)",
    )
    p.add_argument("--log-interval", type=int, default=4, help="episodes between log dumps")
    p.add_argument("--device", default="auto")
    p.add_argument("--threads", type=int, default=1, help="torch threads per run (runs in parallel want 1 each)")
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=0,
        help="env steps between checkpoints (model, buffers, random states; 0: none)",
    )
    p.add_argument("--keep-checkpoints", type=int, default=3, help="complete checkpoints kept per run")


def _ent_coef_arg(text: str) -> float | str:
    """A temperature as ``HierarchicalSAC`` takes it: a float, or ``auto`` / ``auto_<init>`` kept as text."""
    from sb3_shiro.common.level_spec import parse_ent_coef

    try:
        _, learned = parse_ent_coef(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text if learned else float(text)


def _add_train_options(t: argparse.ArgumentParser, command: str) -> None:
    t.add_argument("--env", default="ShiroPointMaze-v0")
    if command == "train":
        t.add_argument(
            "--variant",
            default="shiro-hl-learned",
            help="a HierarchicalSAC preset (PRESET+low=KIND / +high=KIND: another learner kind for a "
            "level: sac, td3, crossq, tqc), or a flat baseline: sac, tqc, crossq",
        )
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--log-dir", default="runs/demo")
    _add_run_options(t)
    t.add_argument("--progress-bar", action="store_true", help="SB3's progress bar (default on a terminal)")
    t.add_argument(
        "--status-every",
        type=int,
        default=10_000,
        metavar="N",
        help="without a progress bar, print a one-line status every N env steps (0: none)",
    )
    t.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR from its newest intact checkpoint, with its config.json (only "
        "--timesteps, a new total, --verbose, --progress-bar and --status-every can be given); a finished run is "
        "left alone unless --timesteps asks for more steps",
    )
    t.add_argument("--verbose", action="store_true", help="also print the SB3 log table")


def given_options(args: argparse.Namespace) -> set[str]:
    """The options of a train / flat-sac command line that were given (not left at their defaults); for
    ``args`` not parsed by ``main``, those whose value differs from the default."""
    probe = argparse.ArgumentParser(add_help=False)
    _add_train_options(probe, getattr(args, "command", "train"))
    defaults = vars(probe.parse_args([]))
    argv = getattr(args, "argv", None)
    if argv is None:
        return {dest for dest, default in defaults.items() if getattr(args, dest, default) != default}
    unset = object()  # attributes already in the namespace are not given their defaults
    parsed = probe.parse_known_args(argv[1:], namespace=argparse.Namespace(**dict.fromkeys(defaults, unset)))[0]
    return {dest for dest, value in vars(parsed).items() if value is not unset}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sb3-shiro", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, func, help_text in (
        ("train", cmd_train, "train one variant on one env"),
        ("flat-sac", cmd_flat_sac, "train SB3's flat SAC baseline on one env"),
    ):
        t = sub.add_parser(name, help=help_text)
        _add_train_options(t, name)
        t.set_defaults(func=func)
    a = sub.add_parser("ablate", help="the grid envs x variants x seeds, resumable, in parallel")
    a.add_argument("--envs", nargs="+", default=["ShiroPointMaze-v0"])
    a.add_argument(
        "--variants",
        nargs="+",
        default=["hiro", "shiro-hl-learned"],
        help="presets (PRESET+low=KIND for another low-level learner) and flat baselines (sac, tqc, crossq)",
    )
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
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # for given_options
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
