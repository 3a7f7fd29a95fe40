"""Checkpoints that survive a kill, verified on load, and exact resumption from them.

A checkpoint is a folder ``step_<N>`` holding the model (``model.zip``: both levels, temperatures,
optimisers, counters), both replay buffers (``buffers.bin``: their filled rows only, see ``buffer_file``) and
``state.pkl`` (torch, numpy and Python random states, the KL probe batch, the env seed used at the checkpoint,
the buffers' write positions, and what the logs gathered since their last dump: ``log_state``). Checkpoints
of manifest version 1 (before buffer files held only their filled rows) hold ``buffers.pkl``, the pickled
whole-capacity buffers, instead, and a state without the logs'; they load as before.
It is written under a temporary name (``.tmp_*``), every file and the folder are fsynced, and it is renamed
when complete; its ``COMPLETE`` marker holds a manifest (size and SHA-256 of every file), which loading
checks before it unpickles anything. The last ``keep_last`` are kept; older ones are renamed before they
are deleted, so a kill while pruning never leaves a half-deleted ``step_<N>``; ``.tmp_*`` leftovers of
killed writers are removed when checkpointing starts again.

A checkpoint that fails its checks raises ``CorruptCheckpointError`` (a ``ValueError`` naming the file
and the reason); ``load_latest_checkpoint`` then falls back to the next older one. A checkpoint whose
``COMPLETE`` holds only its step (written before manifests existed) cannot be verified and is refused with a
plain ``ValueError`` that says how to recover (``LegacyCheckpointError``), not skipped.

Checkpoints are taken at an episode boundary, between two rollouts (after the step's training): there the
env is reseeded with a seed derived from the run's seed and step and reset, so a resumed run, which
does the same reseed and reset, continues exactly as the uninterrupted one (same parameters at the end).
With ``n_envs > 1`` the other envs' episodes are cut there: their open high-level segments are stored as
truncated (bootstrapped) segments, so no transition is lost.

Loading unpickles ``state.pkl`` (and a version 1 ``buffers.pkl``) and the model's cloudpickled entries, which can run any
code hidden in them: load only checkpoints you trust.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import random
import shutil
import warnings
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_shiro.common.checks import check_int
from sb3_shiro.common.files import naming
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.model_file import check_model_file, saved_config

PREFIX = "step_"
COMPLETE = "COMPLETE"
TMP_PREFIX = ".tmp_"
CORRUPT_PREFIX = "corrupt_"
STATE_VERSION = 2
#: The state versions this code reads: 1 (before the logs' pending state was kept) and 2.
STATE_VERSIONS = (1, 2)
MANIFEST_VERSION = 2
#: The buffer file of each manifest version (1: the pickled whole-capacity buffers of older versions).
BUFFER_FILES = {1: "buffers.pkl", 2: "buffers.bin"}
#: The files of a checkpoint of each manifest version.
FILES = {version: ("model.zip", buffers, "state.pkl") for version, buffers in BUFFER_FILES.items()}
#: How many complete checkpoints a run keeps (the newest).
KEEP_LAST = 3
#: Checkpoint periods past a due checkpoint without an episode end before the callback warns.
NO_EPISODE_END_PERIODS = 3


class CorruptCheckpointError(ValueError):
    """A checkpoint whose files are missing, cut off, changed or inconsistent (the message names the file)."""


class _OtherVariant(ValueError):
    """A checkpoint of another variant than the one asked for."""


class LegacyCheckpointError(ValueError):
    """A checkpoint without a manifest (written by an sb3-shiro before manifests): its files cannot be verified."""


def buffer_file(path: str) -> str:
    """The replay buffer file of a checkpoint folder: ``buffers.bin``, or a version 1 checkpoint's ``buffers.pkl``
    (the newest version's name where neither exists yet)."""
    for name in reversed(BUFFER_FILES.values()):
        if os.path.exists(os.path.join(path, name)):
            return os.path.join(path, name)
    return os.path.join(path, BUFFER_FILES[MANIFEST_VERSION])


def checkpoint_seed(seed: int | None, step: int) -> int:
    """The env seed used at the checkpoint of ``step`` (both by the run and by its resumption)."""
    return int(((seed or 0) * 1_000_003 + step) % (2**31 - 1))


def checkpoint_folders(root: str) -> list[tuple[int, str]]:
    """``(step, folder)`` of every ``step_<N>`` folder under ``root``, complete or not, oldest first."""
    if not os.path.isdir(root):
        return []
    found = []
    for name in os.listdir(root):
        step = name[len(PREFIX) :]
        if name.startswith(PREFIX) and step.isdigit() and os.path.isdir(os.path.join(root, name)):
            found.append((int(step), os.path.join(root, name)))
    return sorted(found)


def complete_checkpoints(root: str) -> list[tuple[int, str]]:
    """``(step, folder)`` of every checkpoint under ``root`` with a ``COMPLETE`` marker, oldest first
    (its files are verified when it is loaded)."""
    return [(step, path) for step, path in checkpoint_folders(root) if os.path.exists(os.path.join(path, COMPLETE))]


def corrupt_folders(root: str) -> list[str]:
    """The ``corrupt_step_<N>[.<n>]`` folders under ``root`` (checkpoints set aside), oldest first."""
    if not os.path.isdir(root):
        return []
    found = []
    for name in os.listdir(root):
        step, _, n = name[len(CORRUPT_PREFIX + PREFIX) :].partition(".")
        if name.startswith(CORRUPT_PREFIX + PREFIX) and step.isdigit() and (n.isdigit() or not n):
            found.append(((int(step), int(n or 1)), os.path.join(root, name)))
    return [path for _, path in sorted(found)]


# ----------------------------------------------------------------------------------------------
# writing: fsynced files, a manifest, renames
def _fsync_dir(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _describe(path: str) -> dict[str, Any]:
    """Size and SHA-256 of a written file, which is flushed to disk first."""
    with open(path, "rb") as f:
        os.fsync(f.fileno())  # works on a read-only descriptor
    size, sha256 = _digest(path)
    return {"size": size, "sha256": sha256}


def _remove_tree(path: str) -> None:
    """Delete a folder by renaming it to a ``.tmp_`` name first: a kill halfway leaves only a leftover
    that the next start removes, never a partly deleted checkpoint under its real name."""
    root, name = os.path.split(path)
    doomed = os.path.join(root, f"{TMP_PREFIX}del_{name}_{os.getpid()}")
    os.replace(path, doomed)
    shutil.rmtree(doomed, ignore_errors=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(root: str, all_stale: bool = False) -> list[str]:
    """Delete the ``.tmp_*`` folders under ``root`` left by killed writers (named ``..._<pid>``: those of
    live processes other than this one are kept, unless ``all_stale``: the caller holds the run's lock,
    so no other writer exists); returns the names removed."""
    if not os.path.isdir(root):
        return []
    removed = []
    for name in sorted(os.listdir(root)):
        if not name.startswith(TMP_PREFIX):
            continue
        pid = name.rsplit("_", 1)[-1]
        if not all_stale and pid.isdigit() and int(pid) != os.getpid() and _pid_alive(int(pid)):
            continue
        path = os.path.join(root, name)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.remove(path)
        removed.append(name)
    return removed


def set_aside(path: str) -> str:
    """Rename a checkpoint that failed its checks to ``corrupt_step_<N>`` (kept for inspection, never
    loaded; the next checkpoint's pruning keeps only the newest such folder); returns the new path."""
    root, name = os.path.split(os.path.normpath(path))
    target, n = os.path.join(root, CORRUPT_PREFIX + name), 1
    while os.path.exists(target):
        n += 1
        target = os.path.join(root, f"{CORRUPT_PREFIX}{name}.{n}")
    os.replace(path, target)
    return target


def _rng_state() -> dict[str, Any]:
    return {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "cuda": th.cuda.get_rng_state_all() if th.cuda.is_available() else None,
    }


def _set_rng_state(state: dict[str, Any]) -> None:
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if state.get("cuda") is not None and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(model: HierarchicalSAC, root: str, keep_last: int = KEEP_LAST) -> str:
    """Write ``root/step_<num_timesteps>`` atomically, with its manifest; returns its path. Call the model's
    ``restart_episodes`` first (``checkpoint_now`` does both). A failed write (a full disk) leaves nothing."""
    keep_last = check_int("keep_last", keep_last)
    step = model.num_timesteps
    final = os.path.join(root, f"{PREFIX}{step}")
    tmp = os.path.join(root, f"{TMP_PREFIX}{PREFIX}{step}_{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    try:
        with naming(final):  # a failed write (a full disk, a folder made read-only or removed) names where
            model.save(os.path.join(tmp, "model.zip"))
            model.save_replay_buffer(os.path.join(tmp, BUFFER_FILES[MANIFEST_VERSION]))
            with open(os.path.join(tmp, "state.pkl"), "wb") as f:
                pickle.dump(_checkpoint_state(model), f)
            files = {n: _describe(os.path.join(tmp, n)) for n in FILES[MANIFEST_VERSION]}
            manifest = {"version": MANIFEST_VERSION, "step": step, "files": files}
            with open(os.path.join(tmp, COMPLETE), "w") as f:
                json.dump(manifest, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            _fsync_dir(tmp)
            if os.path.exists(final):  # a rerun reaching the same step replaces it
                _remove_tree(final)
            os.replace(tmp, final)
            _fsync_dir(root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for _, old in complete_checkpoints(root)[:-keep_last]:
        _remove_tree(old)
    for old in corrupt_folders(root)[:-1]:  # the newest set-aside checkpoint is kept for inspection
        _remove_tree(old)
    return final


def checkpoint_now(model: HierarchicalSAC, root: str, keep_last: int = KEEP_LAST) -> str:
    """Cut the episodes (reseed and reset the env, as a resumption does) and write a checkpoint."""
    model.restart_episodes(checkpoint_seed(model.seed, model.num_timesteps))
    return save_checkpoint(model, root, keep_last)


def _checkpoint_state(model: HierarchicalSAC) -> dict[str, Any]:
    return {
        "version": STATE_VERSION,
        "num_timesteps": model.num_timesteps,
        "variant": model.variant,
        "env_seed": checkpoint_seed(model.seed, model.num_timesteps),
        "rng": _rng_state(),
        "kl_probe": None if model.kl_probe is None else model.kl_probe.cpu(),
        "buffer_positions": {"low": _position(model.replay_buffer), "high": _position(model.high_replay_buffer)},
        "log": model.log_state(),
    }


def _position(buffer) -> list[int]:
    return [int(buffer.pos), int(buffer.full)]


# ----------------------------------------------------------------------------------------------
# loading: verify, then unpickle
def _digest(path: str) -> tuple[int, str]:
    digest, size = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 22):
            digest.update(chunk)
            size += len(chunk)
    return size, digest.hexdigest()


def verify_checkpoint(path: str) -> dict[str, Any]:
    """Check every file of a checkpoint against its manifest (size, then SHA-256); returns the manifest.
    CorruptCheckpointError naming the file; LegacyCheckpointError for a ``COMPLETE`` without a manifest."""
    marker = os.path.join(path, COMPLETE)
    if not os.path.exists(marker):
        raise CorruptCheckpointError(
            f"{path!r} is not a complete checkpoint (no {COMPLETE} marker): it was cut off while being written, "
            "or its marker was removed"
        )
    try:
        with open(marker, "rb") as f:
            text = f.read().decode()
        if text.strip().isdigit():
            raise LegacyCheckpointError(
                f"{path!r} was written by an sb3-shiro before checkpoint manifests (its {COMPLETE} holds only the "
                "step): its files cannot be verified, so it is not loaded. Continue the run with the sb3-shiro that "
                "wrote it (config.json's sb3_shiro_commit), or take the model alone with "
                f"HierarchicalSAC.load({os.path.join(path, 'model.zip')!r}) (no replay buffers: not an exact resume)"
            )
        manifest = json.loads(text)
        files, step, version = manifest["files"], int(manifest["step"]), manifest["version"]
    except LegacyCheckpointError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise CorruptCheckpointError(f"{marker!r}: unreadable manifest ({type(err).__name__}: {err})") from None
    name = os.path.basename(os.path.normpath(path))
    if name.startswith(PREFIX) and name[len(PREFIX) :].isdigit() and int(name[len(PREFIX) :]) != step:
        raise CorruptCheckpointError(f"{marker!r} is the manifest of step {step}, not of this folder's step")
    if type(version) is not int or version not in FILES:  # a list or dict would not even hash
        raise CorruptCheckpointError(f"{marker!r}: a manifest of version {version!r}, not one of {sorted(FILES)}")
    for file in FILES[version]:
        entry, where = files.get(file) if isinstance(files, dict) else None, os.path.join(path, file)
        if not isinstance(entry, dict) or "size" not in entry or "sha256" not in entry:
            raise CorruptCheckpointError(f"{marker!r}: the manifest does not describe {file}")
        if not os.path.isfile(where):
            raise CorruptCheckpointError(f"{where!r} is missing")
        size = os.path.getsize(where)
        if size != entry["size"]:
            raise CorruptCheckpointError(f"{where!r} has {size} bytes, but {entry['size']} were written: cut off or changed")
        if _digest(where)[1] != entry["sha256"]:
            raise CorruptCheckpointError(f"{where!r} changed since it was written (its SHA-256 differs from the manifest)")
    return manifest


def _read_state(path: str) -> dict[str, Any]:
    """``state.pkl`` of a verified checkpoint (an intact file that cannot be read is no corruption: a
    ``ValueError``, with no fallback to older checkpoints)."""
    file = os.path.join(path, "state.pkl")
    try:
        with open(file, "rb") as f:
            state = pickle.load(f)
    except Exception as err:  # a damaged pickle raises almost anything (EOFError, MemoryError, UnicodeDecodeError, ...)
        raise ValueError(f"{file!r}: unreadable checkpoint state ({type(err).__name__}: {err})") from None
    if not isinstance(state, dict) or state.get("version") not in STATE_VERSIONS:
        raise ValueError(f"{file!r}: not a checkpoint state of this sb3_shiro version")
    required = {"num_timesteps", "variant", "env_seed", "rng", "kl_probe", "buffer_positions"}
    missing = required.union(["log"] if state["version"] >= 2 else []) - set(state)
    if missing:
        raise ValueError(f"{file!r}: checkpoint state without {sorted(missing)}")
    positions = state["buffer_positions"]
    pairs = isinstance(positions, dict) and {"low", "high"} <= set(positions)
    if not pairs or not all(isinstance(positions[k], (list, tuple)) and len(positions[k]) == 2 for k in ("low", "high")):
        raise ValueError(f"{file!r}: checkpoint state whose buffer_positions are not the low and high buffers'")
    return state


def _check_buffers(model, state: dict[str, Any], file: str) -> None:
    """The buffers loaded from ``file`` belong to the state's step (their recorded write positions) and hold
    finite values only."""
    step = state["num_timesteps"]
    low, high = model.replay_buffer, model.high_replay_buffer
    recorded = state["buffer_positions"]
    expected = {"low": list(recorded["low"]), "high": list(recorded["high"])}
    got = {"low": _position(low), "high": _position(high)}
    if got != expected:
        raise CorruptCheckpointError(
            f"{file!r} does not belong to this checkpoint of step {step}: its buffers hold {low.size()} low-level "
            f"transitions and {high.size()} segments (write positions, full: {got}, expected {expected})"
        )
    for buffer in (low, high):
        try:
            buffer.check_finite()
        except ValueError as err:
            raise CorruptCheckpointError(f"{file!r}: {err}") from None


def load_checkpoint(path: str, env, variant: str | None = None, device: str = "auto"):
    """The model of a checkpoint folder, with its buffers, random states and env position restored.

    The files are verified against the manifest first; a damaged checkpoint raises
    ``CorruptCheckpointError``, one that is intact but cannot be used here (another variant, spaces that
    differ from ``env``'s, no manifest: ``LegacyCheckpointError``) a plain ``ValueError``. ``variant`` (if
    given, a name as the command line writes it) must be the checkpoint's.
    """
    if not os.path.isdir(path):
        raise FileNotFoundError(f"no checkpoint folder at {path!r}")
    buffers = os.path.join(path, BUFFER_FILES[verify_checkpoint(path)["version"]])
    state = _read_state(path)
    model_file = os.path.join(path, "model.zip")
    try:  # the zip is checked first (``check_model_file``), and ``load`` checks it again
        data = check_model_file(model_file) if variant is not None else None
        if data is not None and not saved_config(data).same_variant(variant, data["variant"]):
            raise _OtherVariant(f"{path!r} is a checkpoint of variant {state['variant']!r}, not {variant!r}")
        model = HierarchicalSAC.load(model_file, env=env, device=device)
    except _OtherVariant:
        raise
    except Exception as err:
        raise ValueError(f"{model_file!r} cannot be loaded ({type(err).__name__}: {err})") from err
    model.load_replay_buffer(buffers)
    if model.num_timesteps != state["num_timesteps"]:
        raise CorruptCheckpointError(
            f"{path!r}: model.zip is at step {model.num_timesteps} but state.pkl at step {state['num_timesteps']}"
        )
    _check_buffers(model, state, buffers)
    model.restart_episodes(state["env_seed"])
    _set_rng_state(state["rng"])  # after load: building the model reseeded the global generators
    if state["kl_probe"] is not None:
        model.kl_probe = state["kl_probe"].to(model.device)
    if "log" in state:  # version 1 kept none: the first row after its resume averages from the resume on
        model.restore_log_state(state["log"])
    return model


class ResumePoint(NamedTuple):
    """What ``load_latest_checkpoint`` found: the model (None: no intact checkpoint), its folder, and the
    newer checkpoints that failed their checks, as ``(folder, reason)``."""

    model: Any
    path: str | None
    corrupt: list[tuple[str, str]]


def load_latest_checkpoint(root: str, env, variant: str | None = None, device: str = "auto") -> ResumePoint:
    """Load the newest checkpoint under ``root`` that passes its checks, falling back past corrupt ones
    (``CorruptCheckpointError``); other errors (another variant, an env that does not fit) propagate. Every
    ``step_<N>`` folder without a ``COMPLETE`` marker, older ones included, is reported among the corrupt. An
    existing folder without checkpoints gives no model; a ``root`` that does not exist raises FileNotFoundError."""
    if not os.path.isdir(root):
        missing = "does not exist" if not os.path.exists(root) else "is not a folder"
        raise FileNotFoundError(f"checkpoint folder {root!r} {missing}")
    model, found, corrupt = None, None, []
    for _, path in reversed(checkpoint_folders(root)):
        complete = os.path.exists(os.path.join(path, COMPLETE))
        if found is not None and complete:
            continue  # older than the one loaded: not read
        try:
            if found is None:
                model, found = load_checkpoint(path, env, variant=variant, device=device), path
            else:
                verify_checkpoint(path)  # raises: it has no marker
        except CorruptCheckpointError as err:
            corrupt.append((path, str(err)))
    return ResumePoint(model, found, corrupt)


class HierarchyCheckpointCallback(BaseCallback):
    """Every ``save_freq`` env steps, at the next episode boundary, write a checkpoint (see the module).

    Checkpoints wait for an episode end: if none comes for ``NO_EPISODE_END_PERIODS`` periods past a due
    checkpoint (an env that never truncates), it warns once. ``.tmp_*`` leftovers of killed writers are
    removed when training starts.

    :param save_freq: env steps between checkpoints
    :param save_path: folder of the ``step_<N>`` checkpoints
    :param keep_last: how many complete checkpoints to keep
    """

    def __init__(self, save_freq: int, save_path: str, keep_last: int = KEEP_LAST, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.save_freq, self.save_path = check_int("save_freq", save_freq), save_path
        self.keep_last = check_int("keep_last", keep_last)
        self._next = 0
        self._warned = False
        self.saved: list[str] = []

    def _init_callback(self) -> None:
        if not isinstance(self.model, HierarchicalSAC):
            raise TypeError(f"HierarchyCheckpointCallback needs a HierarchicalSAC model, got {type(self.model).__name__}")
        step = self.model.num_timesteps
        later = [path for at, path in complete_checkpoints(self.save_path) if at > step]
        if later:  # another run's, or a later point of this one: pruning would delete them, or this run's own
            raise ValueError(
                f"save_path {self.save_path!r} holds checkpoints beyond this model's step {step} "
                f"({', '.join(os.path.basename(p) for p in later)}): give another folder, or resume from the latest"
            )
        os.makedirs(self.save_path, exist_ok=True)
        remove_stale_temporaries(self.save_path)
        self._next = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        # between rollouts: the last step is stored and trained on; checkpoint at an episode end
        step = self.model.num_timesteps
        if step < self._next:
            return
        dones = self.locals.get("dones")
        if dones is None or not np.any(dones):
            if not self._warned and step >= self._next + NO_EPISODE_END_PERIODS * self.save_freq:
                self._warned = True
                warnings.warn(
                    f"the checkpoint due at step {self._next} is still not taken at step {step}: checkpoints "
                    "wait for an episode end (between rollouts), and none came; does the env end its "
                    "episodes (a time limit)?",
                    stacklevel=2,
                )
            return
        path = checkpoint_now(self.model, self.save_path, self.keep_last)
        self.saved.append(path)
        self._next = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq
        if self.verbose:
            print(f"checkpoint at {self.model.num_timesteps} steps: {path}")
