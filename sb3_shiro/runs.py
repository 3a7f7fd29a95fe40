"""Run folders: what a run is built from, and its folder's life from the first write to ``done.json``.

A run is described by its config, a dict saved as ``LOG_DIR/config.json``: the env, the variant (a
``HierarchicalSAC`` preset, ``PRESET+low=KIND``, or a flat baseline), the seed, the budget, the nets, the
evaluation, the checkpoints and the hierarchy's options (``HIERARCHY_OPTIONS``). ``train_run`` trains one:

* a new run is built (envs, evaluation goals, model) before anything is written, so a config that cannot
  work is refused with the folder untouched; then the folder is locked (``RunLock``: one writer at a time),
  ``config.json`` is written (with the package's version and commit), and the run trains, evaluating,
  logging (CSV, TensorBoard) and checkpointing (hierarchies with ``checkpoint_every``);
* at its end the model is saved, a final checkpoint written, and ``done.json`` records the steps;
* ``resume=True`` continues from the newest intact checkpoint (falling back past corrupt ones; none intact:
  from scratch, the old logs moved aside) with the run's own config; a finished run is left alone unless a
  new total asks for more steps.

``run_grid`` runs many configs (``grid_configs``: ``LOG_DIR/ENV/VARIANT/seed_S``) in worker processes or as
Ray tasks, resuming interrupted runs and skipping finished ones; a run that cannot run, or fails, is reported
and the others go on. Refusals are ``RunRefused`` (the message says why); ``BadOptions`` among them are the
command line's fault (an unknown name, an env of the wrong kind, a missing or impossible option). A fresh run
that fails before its ``config.json`` is written leaves nothing behind; one that fails later stays resumable.
"""

from __future__ import annotations

import os
import shutil
import socket
import sys
import time
from collections.abc import Sequence
from typing import Any

import torch as th

import sb3_shiro
from sb3_shiro.callbacks import (
    HierarchyEvalCallback,
    KLDivergenceCallback,
    StatusLineCallback,
    TemperatureCallback,
)
from sb3_shiro.checkpoints import (
    KEEP_LAST,
    HierarchyCheckpointCallback,
    checkpoint_now,
    complete_checkpoints,
    load_latest_checkpoint,
    remove_stale_temporaries,
    set_aside,
)
from sb3_shiro.common.files import naming, read_json, temporary, write_json
from sb3_shiro.common.run_files import CHECKPOINTS_DIR, CONFIG_FILE, DONE_FILE, EVALUATIONS_FILE, LOCK_FILE, PROGRESS_FILE
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.levels import FLAT_BASELINES
from sb3_shiro.run_setup import (
    BadOptions,
    RunLocked,
    RunRefused,
    build_env,
    build_model,
    check_env,
    check_eval_env,
    code_revision,
    make_eval_env,
    make_logger,
    resolve_eval_goals,
)

#: The logs of a run (besides TensorBoard's events files), moved aside when a resume must start afresh.
LOG_FILES = (PROGRESS_FILE, EVALUATIONS_FILE)
#: The temporaries of the run's atomic writes that a kill can leave (the evaluations' own: its callback removes it).
LEFTOVERS = tuple(temporary(name) for name in (CONFIG_FILE, DONE_FILE, PROGRESS_FILE))
#: The config entries a resumed run may change (a new total, and how it reports); the others are the run's.
RESUMABLE = ("timesteps", "verbose", "progress_bar", "status_every")
#: Options added after runs were recorded without them: such a run ran with this value.
ADDED_OPTIONS = {"low_next_subgoal": "transition"}


# ------------------------------------------------------------------------------------------------
# the run folder
class RunLock:
    """One writer per run folder: an exclusive ``flock`` on ``LOG_DIR/run.lock``, held while the run trains.
    The kernel releases it when the process ends, however it ends, so a killed run never blocks its resume.
    The lock file names its holder (pid and host) once the run ``claim``s the folder, after every check has
    passed, so that a refused command leaves the previous holder's name there."""

    def __init__(self, folder: str) -> None:
        self.folder, self.path = folder, os.path.join(folder, LOCK_FILE)
        self._fd: int | None = None
        self.created = False  # whether this lock made the lock file

    def __enter__(self) -> RunLock:
        try:
            import fcntl
        except ImportError:  # not a POSIX system
            import warnings

            warnings.warn(f"no fcntl here: {self.folder!r} is not locked against a second writer", stacklevel=2)
            return self
        self.created = not os.path.exists(self.path)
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
        self._fd = fd
        return self

    def claim(self) -> None:
        """Write this process's pid and host into the lock file: the run now writes the folder."""
        if self._fd is not None:
            with naming(self.path):
                os.ftruncate(self._fd, 0)
                os.pwrite(self._fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None


def _refuse_if_in_use(log_dir: str) -> None:
    """``RunLocked`` where another process holds ``log_dir``'s lock; the folder is left as it is (no lock file made)."""
    if os.path.exists(os.path.join(log_dir, LOCK_FILE)):
        with RunLock(log_dir):
            pass


def read_config(log_dir: str) -> dict[str, Any] | None:
    """The config a run folder records (as a resume uses it: its version entry dropped, its ``log_dir`` the
    folder's), or None where the folder holds no run."""
    config = read_json(os.path.join(log_dir, CONFIG_FILE))
    if config is None:
        return None
    config.pop("sb3_shiro_version", None)
    return {**config, "log_dir": log_dir}


def _checkpoint_dir(config: dict[str, Any]) -> str:
    """Where the run's checkpoints live."""
    return os.path.join(config["log_dir"], CHECKPOINTS_DIR)


def _checkpoints_on(config: dict[str, Any]) -> bool:
    """Whether the run writes checkpoints (hierarchies with ``checkpoint_every``; flat baselines never do)."""
    return config["variant"] not in FLAT_BASELINES and bool(config.get("checkpoint_every"))


def _has_checkpoint_at(config: dict[str, Any], step: int) -> bool:
    return any(s == step for s, _ in complete_checkpoints(_checkpoint_dir(config)))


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
    found = complete_checkpoints(os.path.join(log_dir, CHECKPOINTS_DIR))
    if not found:
        return f"{log_dir} finished at {done['timesteps']} steps without checkpoints (no --checkpoint-every)"
    return (
        f"{log_dir} finished at {done['timesteps']} steps, but its latest checkpoint is at step {found[-1][0]} (none at its end); "
        f"to redo it from step {found[-1][0]}, remove {os.path.join(log_dir, DONE_FILE)} and resume with --timesteps"
    )


# ------------------------------------------------------------------------------------------------
# one run
def train_run(config: dict[str, Any], resume: bool = False, timesteps: int | None = None) -> str:
    """One run: logs (CSV, TensorBoard), evaluations, checkpoints, the model and its config under
    ``log_dir`` (see the module); ``RunRefused`` (``RunLocked`` where another process holds the folder) for a
    run that cannot start or resume as asked. ``timesteps`` (with ``resume``): a new total for the run."""
    log_dir = config["log_dir"]
    config_path = os.path.join(log_dir, CONFIG_FILE)
    if resume:
        done = read_json(os.path.join(log_dir, DONE_FILE))
        if done is not None and _nothing_to_do(log_dir, done, timesteps):
            return log_dir  # before the lock: a finished run's folder is not touched at all
        try:  # a module:Id env's module must still be importable
            check_env(config["env"])
        except BadOptions as err:
            raise BadOptions(f"cannot resume {log_dir!r} (the env of its {CONFIG_FILE}): {err}") from None
        with RunLock(log_dir) as lock:
            return _resume_locked(config, timesteps, lock)
    already = f"{log_dir!r} already holds a run (config.json): continue it with `train --resume {log_dir}`, or choose another --log-dir"
    # a folder in use (a writer holds its lock file), or holding a run, is refused before the run is built
    _refuse_if_in_use(log_dir)
    if os.path.exists(config_path):
        raise RunRefused(already)
    check_budget(config)
    check_eval_freq(config)
    _set_threads(config)
    eval_env = make_eval_env(config["env"])
    # the goals are recorded resolved, so that a resume evaluates on the same ones
    given_goals = config.get("eval_goals")
    config = {**config, "eval_goals": resolve_eval_goals(given_goals, eval_env)}
    # the env's own goals are its by construction: only given ones are tried
    check_eval_env(config["env"], None if given_goals is None else config["eval_goals"])
    env = build_env(config)
    try:
        model = build_model(config, env)
    except ValueError as err:  # an option that cannot work with this env: refused before the folder is touched
        raise BadOptions(f"--env {config['env']}: {err}") from None
    created = not os.path.isdir(log_dir)
    try:
        os.makedirs(log_dir, exist_ok=True)
        with RunLock(log_dir) as lock:
            try:
                if os.path.exists(config_path):  # again, under the lock
                    raise RunRefused(already)
                lock.claim()
                _remove_leftovers(config)
                recorded = {"sb3_shiro_version": sb3_shiro.__version__, "sb3_shiro_commit": code_revision()}
                write_json(config_path, {**config, **recorded})
            except BaseException:
                if lock.created and not created:  # under the lock: no other process holds this file
                    os.remove(lock.path)
                raise
            _train(config, model, eval_env, checkpoint=None, total=config["timesteps"])
    except BaseException:
        if created and not os.path.exists(config_path):  # failed before it was a run: nothing half-made is left
            shutil.rmtree(log_dir, ignore_errors=True)
        raise
    return log_dir


def _remove_leftovers(config: dict[str, Any]) -> None:
    """Remove what killed writers left: temporaries of the run's files and of its checkpoints (the caller holds the
    run's lock, so no other writer exists)."""
    for name in LEFTOVERS:
        path = os.path.join(config["log_dir"], name)
        if os.path.exists(path):
            os.remove(path)
    remove_stale_temporaries(_checkpoint_dir(config), all_stale=True)


def check_budget(config: dict[str, Any]) -> None:
    """``BadOptions`` for a budget at or below the warm-up (``learning_starts``): no update would happen."""
    if config["timesteps"] <= config["learning_starts"]:
        raise BadOptions(
            f"--timesteps {config['timesteps']} is at or below --learning-starts {config['learning_starts']}: the "
            "run would end in its warm-up of random actions, without a single update; give more steps or a "
            "shorter warm-up"
        )


def check_eval_freq(config: dict[str, Any]) -> None:
    """``BadOptions`` for an ``eval_freq`` above the budget (``timesteps``: no evaluation would run, so the run
    would report no success), or one that is no multiple of ``n_envs``: the envs step together, so the
    evaluations would come at another period than the one asked for."""
    freq, n_envs = config["eval_freq"], config["n_envs"]
    if freq > config["timesteps"]:
        raise BadOptions(
            f"--eval-freq {freq} is above --timesteps {config['timesteps']}: the run would end before its first "
            f"evaluation, with no evaluations.npz and no success rate to report; give an --eval-freq of at most "
            f"{config['timesteps']}, or more steps"
        )
    if freq % n_envs:
        period = max(1, freq // n_envs) * n_envs
        raise BadOptions(
            f"--eval-freq {freq} is no multiple of --n-envs {n_envs}: the {n_envs} envs step together, so the "
            f"evaluations would come every {period} steps; give a multiple"
        )


def _set_threads(config: dict[str, Any]) -> None:
    if config.get("threads"):
        th.set_num_threads(config["threads"])


def _resume_locked(config: dict[str, Any], timesteps: int | None, lock: RunLock) -> str:
    """``train_run(resume=True)`` under the run's ``lock``: check everything, then claim the folder, load (or
    build) the model and train."""
    log_dir = config["log_dir"]
    done_path, config_path = os.path.join(log_dir, DONE_FILE), os.path.join(log_dir, CONFIG_FILE)
    done = read_json(done_path)  # again, under the lock
    if done is not None and _nothing_to_do(log_dir, done, timesteps):
        return log_dir
    if done is not None and not _has_checkpoint_at(config, done["timesteps"]):
        raise RunRefused(f"cannot continue: {_final_checkpoint_missing(log_dir, done)}")
    _set_threads(config)
    eval_env = make_eval_env(config["env"])
    env = build_env(config)
    model, checkpoint, corrupt = None, None, []
    try:
        if os.path.isdir(_checkpoint_dir(config)):  # absent: the run stopped before its first checkpoint
            model, checkpoint, corrupt = load_latest_checkpoint(
                _checkpoint_dir(config), env, variant=config["variant"], device=config["device"]
            )
    except (ValueError, FileNotFoundError) as err:
        raise RunRefused(f"cannot resume {log_dir}: {err}") from None
    for path, reason in corrupt:
        print(f"skipping checkpoint {path}: {reason}", flush=True)
    if done is not None and (model is None or model.num_timesteps != done["timesteps"]):
        raise RunRefused(f"cannot continue: the final checkpoint of {log_dir} (step {done['timesteps']}) is corrupt")
    total = config["timesteps"] if timesteps is None else timesteps
    if model is not None and total < model.num_timesteps:
        raise RunRefused(f"--timesteps {total}: {log_dir} is already at step {model.num_timesteps} (checkpoint {checkpoint})")
    # every check passed: from here on the folder changes
    lock.claim()
    _remove_leftovers(config)
    for path, _ in corrupt:
        print(f"  {path} renamed to {set_aside(path)}", flush=True)
    if model is None:
        moved = _set_aside_logs(log_dir)
        moved_note = f" (the earlier logs moved to {moved})" if moved else ""
        print(f"no intact checkpoint under {_checkpoint_dir(config)}: starting {log_dir} from scratch{moved_note}", flush=True)
        model = build_model(config, env)
    else:
        print(f"resuming {log_dir} from {checkpoint} ({model.num_timesteps} steps)", flush=True)
    if total != config["timesteps"]:
        config = {**config, "timesteps": total}
        write_json(config_path, {**(read_json(config_path) or {}), **config})
    if done is not None:
        os.remove(done_path)  # running again: no longer finished
    _train(config, model, eval_env, checkpoint, total)
    return log_dir


def _train(config: dict[str, Any], model, eval_env, checkpoint: str | None, total: int) -> None:
    """Train ``model`` (fresh, or loaded from ``checkpoint``) to ``total`` steps with the run's logger and
    callbacks, then finish the run."""
    eval_period = max(1, config["eval_freq"] // config["n_envs"])
    resume_step = model.num_timesteps if checkpoint else None
    model.set_logger(make_logger(config["log_dir"], config.get("verbose", False), resume_step))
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


def _run_callbacks(config: dict[str, Any], eval_env, eval_period: int, resumed: bool) -> tuple[list, bool]:
    """The run's callbacks (evaluation first; a status line, KL, temperatures and checkpoints as configured)
    and whether to show a progress bar."""
    callbacks = [
        HierarchyEvalCallback(
            eval_env,
            eval_freq=eval_period,
            n_eval_episodes=config["eval_episodes"],
            log_path=config["log_dir"],
            seed=config["seed"] + 10_000,
            resume=resumed,
            eval_goals=config.get("eval_goals"),
            verbose=1,  # a line per evaluation
        )
    ]
    progress_bar = config.get("progress_bar")
    if progress_bar is None:  # not chosen: SB3's bar on a terminal, the status lines elsewhere
        progress_bar = sys.stdout.isatty()
    if not progress_bar and config.get("status_every", 0):  # one line every N steps instead of a bar
        callbacks.append(StatusLineCallback(config["status_every"], eval_callback=callbacks[0]))
    if config["variant"] not in FLAT_BASELINES:
        callbacks += [KLDivergenceCallback(), TemperatureCallback()]
    if _checkpoints_on(config):
        keep = config.get("keep_checkpoints", KEEP_LAST)
        callbacks.append(HierarchyCheckpointCallback(config["checkpoint_every"], _checkpoint_dir(config), keep))
    return callbacks, progress_bar


def _finish_run(config: dict[str, Any], model, eval_callback, start: float, total: int) -> None:
    """Save the trained model and a final checkpoint (hierarchies with checkpoints on), write ``done.json`` and print
    the run's summary. ``done.json``'s ``seconds``: a hierarchy's ``training_seconds`` (the time in ``learn`` of
    every attempt, each up to the checkpoint the next one resumed from); a flat baseline's from ``start``."""
    log_dir = config["log_dir"]
    model.logger.close()  # flushes the TensorBoard events still queued
    with naming(os.path.join(log_dir, "model.zip")):
        model.save(os.path.join(log_dir, "model"))
    if _checkpoints_on(config) and not _has_checkpoint_at(config, model.num_timesteps):
        # the final state, to continue from exactly
        checkpoint_now(model, _checkpoint_dir(config), config.get("keep_checkpoints", KEEP_LAST))
    # a hierarchy counts every attempt (its model carries the seconds of those it was resumed from), a flat
    # baseline (never resumed) this one
    seconds = model.training_seconds if isinstance(model, HierarchicalSAC) else time.time() - start
    done = {"timesteps": model.num_timesteps, "seconds": seconds}
    if isinstance(model, HierarchicalSAC):
        done.update(low_transitions=model.replay_buffer.size(), high_segments=model.high_replay_buffer.size())
    write_json(os.path.join(log_dir, DONE_FILE), done)
    results = eval_callback.results["successes"]
    final = results[-1].mean() if results else float("nan")
    print(
        f"{config['variant']} on {config['env']} (seed {config['seed']}): {total} steps in {seconds:.0f} s, "
        f"final success {final:.2f} -> {log_dir}",
        flush=True,
    )


# ------------------------------------------------------------------------------------------------
# grids
def grid_configs(
    base: dict[str, Any], envs: Sequence[str], variants: Sequence[str], seeds: Sequence[int], root: str
) -> list[dict[str, Any]]:
    """The grid's run configs (``base`` for each env, variant and seed); one folder per run:
    ``ROOT/ENV/VARIANT/seed_S``. A flat baseline's run writes no checkpoints."""
    return [
        {
            **base,
            "env": env,
            "variant": variant,
            "seed": seed,
            "log_dir": run_folder(root, env, variant, seed),
            "checkpoint_every": 0 if variant in FLAT_BASELINES else base.get("checkpoint_every", 0),
        }
        for env in envs
        for variant in variants
        for seed in seeds
    ]


def config_differences(recorded: dict[str, Any], config: dict[str, Any]) -> list[str]:
    """The options of ``config`` that a resume of the run recorded in ``recorded`` could not honour."""
    differs = []
    recorded = {**ADDED_OPTIONS, **recorded}
    for key, value in config.items():
        if key in RESUMABLE or key == "log_dir" or key not in recorded:
            continue
        if key == "eval_goals":  # recorded resolved: compare what the grid's value resolves to
            value = resolve_eval_goals(value, make_eval_env(config["env"]))
        if value != recorded[key] and not (isinstance(value, (list, tuple)) and list(value) == recorded[key]):
            differs.append(f"--{key.replace('_', '-')} {value!r} (the run's: {recorded[key]!r})")
    return differs


def run_folder(root: str, env: str, variant: str, seed: int) -> str:
    """A run's folder under ``root``: ``ROOT/ENV/VARIANT/seed_S`` (a grid's, and ``train``'s default under ``runs``)."""
    return os.path.join(root, env, variant, f"seed_{seed}")


def start_or_continue(config: dict[str, Any], reporting: Sequence[str] = ("verbose", "progress_bar", "status_every")) -> str:
    """Train the run of ``config`` in its folder, or continue the run the folder holds (with its config.json) if it
    was started with the same options: resumed if an earlier attempt was interrupted, left alone (it says so) if it
    is finished, unless ``timesteps`` asks for more; ``RunLocked`` where another process holds the folder (before
    any comparison), ``RunRefused`` where the options differ from the run's (only ``timesteps``, a new total, and
    the ``reporting`` entries, taken from ``config``, may)."""
    log_dir = config["log_dir"]
    recorded = read_config(log_dir)
    if recorded is None:
        return train_run(config)
    _refuse_if_in_use(log_dir)  # a live writer is refused as such, whatever the options asked
    differs = config_differences(recorded, config)
    if differs:
        raise RunRefused(
            f"{log_dir!r} was started with other options; refused: {', '.join(differs)} (continue it with "
            f"`train --resume {log_dir}`, or choose another --log-dir)"
        )
    run = {**recorded, **{key: config[key] for key in reporting if key in config}}
    timesteps = config["timesteps"] if config["timesteps"] != recorded["timesteps"] else None
    return train_run(run, resume=True, timesteps=timesteps)


def grid_run(config: dict[str, Any]) -> tuple[str, str | None]:
    """One run of a grid (``start_or_continue``): ``(log_dir, None)``, or ``(log_dir, why)`` where it is refused."""
    try:
        return start_or_continue(config, reporting=("verbose", "progress_bar")), None
    except RunRefused as err:
        print(f"skipped: {err}", flush=True)
        return config["log_dir"], str(err)


def finished(config: dict[str, Any]) -> bool:
    """Whether the run's folder holds a finished run (``done.json``)."""
    return os.path.exists(os.path.join(config["log_dir"], DONE_FILE))


def run_grid(
    configs: list[dict[str, Any]], backend: str = "process", workers: int = 1, address: str | None = None
) -> list[tuple[str, str | None]]:
    """Run the configs (``grid_run`` each), ``workers`` at a time in worker processes (``backend="process"``)
    or as Ray tasks (``"ray"``: the cluster at ``address``, else a local Ray with ``workers`` CPUs, started and
    stopped here); returns ``(log_dir, None)`` per run done and ``(log_dir, why)`` per run refused or failed
    (an exception inside a run ends that run only)."""
    if backend == "ray":
        try:
            import ray
        except ImportError:
            raise RunRefused("--backend ray needs Ray: pip install 'sb3-shiro[sweep]'") from None
        started = not ray.is_initialized()
        if started:
            ray.init(address=address) if address else ray.init(num_cpus=workers)
        try:
            remote = ray.remote(num_cpus=1)(grid_run)
            pending = [(c["log_dir"], remote.remote(c)) for c in configs]
            return [_outcome(log_dir, lambda ref=ref: ray.get(ref)) for log_dir, ref in pending]
        finally:
            if started:
                ray.shutdown()
    if workers == 1:
        return [_outcome(c["log_dir"], lambda c=c: grid_run(c)) for c in configs]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        pending = [(c["log_dir"], pool.submit(grid_run, c)) for c in configs]
        return [_outcome(log_dir, future.result) for log_dir, future in pending]


def _outcome(log_dir: str, result) -> tuple[str, str | None]:
    """What ``result()`` (a run of the grid) returns, or ``(log_dir, why)`` where it raised."""
    try:
        return result()
    except Exception as err:  # a run's own failure (Ray wraps it in a RayTaskError): the others go on
        cause = getattr(err, "cause", None) or err
        why = f"{log_dir!r} failed: {type(cause).__name__}: {cause}"
        print(f"failed: {why}", flush=True)
        return log_dir, why
