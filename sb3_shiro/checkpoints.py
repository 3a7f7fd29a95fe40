"""Checkpoints that survive a kill, and exact resumption from them.

A checkpoint is a folder ``step_<N>`` holding the model (``model.zip``: both levels, temperatures,
optimisers, counters), both replay buffers (``buffers.pkl``) and ``state.pkl`` (torch, numpy and Python
random states, the KL probe batch, the env seed used at the checkpoint). It is written under a temporary
name and renamed when complete, so a killed process never leaves a checkpoint that a resume would load;
the last ``keep_last`` are kept.

Checkpoints are taken at an episode boundary, between two rollouts (after the step's training): there the
env is reseeded with a seed derived from the run's seed and step and reset, so a resumed run, which
does the same reseed and reset, continues exactly as the uninterrupted one (same parameters at the end).
With ``n_envs > 1`` the other envs' episodes are cut there: their open high-level segments are stored as
truncated (bootstrapped) segments, so no transition is lost.
"""

from __future__ import annotations

import os
import pickle
import random
import shutil
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

PREFIX = "step_"
COMPLETE = "COMPLETE"
STATE_VERSION = 1


def checkpoint_seed(seed: int | None, step: int) -> int:
    """The env seed used at the checkpoint of ``step`` (both by the run and by its resumption)."""
    return int(((seed or 0) * 1_000_003 + step) % (2**31 - 1))


def complete_checkpoints(root: str) -> list[tuple[int, str]]:
    """``(step, folder)`` of every complete checkpoint under ``root``, oldest first."""
    if not os.path.isdir(root):
        return []
    found = []
    for name in os.listdir(root):
        path = os.path.join(root, name)
        if name.startswith(PREFIX) and os.path.exists(os.path.join(path, COMPLETE)):
            try:
                found.append((int(name[len(PREFIX):]), path))
            except ValueError:
                continue
    return sorted(found)


def latest_checkpoint(root: str) -> str | None:
    """The newest complete checkpoint folder, or None."""
    found = complete_checkpoints(root)
    return found[-1][1] if found else None


def _rng_state() -> dict[str, Any]:
    return {"torch": th.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "cuda": th.cuda.get_rng_state_all() if th.cuda.is_available() else None}


def _set_rng_state(state: dict[str, Any]) -> None:
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if state.get("cuda") is not None and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["cuda"])


def restart_episodes(model, env_seed: int) -> None:
    """Close open segments, reseed and reset the training env: the common start of run and resumption."""
    model.flush_open_segments()
    env = model.get_env()
    env.seed(env_seed)
    model._last_obs = env.reset()
    model._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
    model._reset_rollout_state()


def save_checkpoint(model, root: str, keep_last: int = 3) -> str:
    """Write ``root/step_<num_timesteps>`` atomically; returns its path. Call ``restart_episodes`` first."""
    step = model.num_timesteps
    final = os.path.join(root, f"{PREFIX}{step}")
    tmp = os.path.join(root, f".tmp_{PREFIX}{step}_{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    model.save(os.path.join(tmp, "model.zip"))
    model.save_replay_buffer(os.path.join(tmp, "buffers.pkl"))
    state = {
        "version": STATE_VERSION,
        "num_timesteps": step,
        "variant": getattr(model, "variant", None),
        "env_seed": checkpoint_seed(model.seed, step),
        "rng": _rng_state(),
        "kl_probe": None if model._kl_probe is None else model._kl_probe.cpu(),
    }
    with open(os.path.join(tmp, "state.pkl"), "wb") as f:
        pickle.dump(state, f)
        f.flush()
        os.fsync(f.fileno())
    with open(os.path.join(tmp, COMPLETE), "w") as f:
        f.write(str(step))
    if os.path.exists(final):  # a rerun reaching the same step replaces it
        shutil.rmtree(final)
    os.replace(tmp, final)
    for _, old in complete_checkpoints(root)[:-keep_last]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def load_checkpoint(path: str, env, variant: str | None = None, device: str = "auto"):
    """The model of a checkpoint folder, with its buffers, random states and env position restored.

    ``variant`` (if given) must match the checkpoint's: resuming a run with another variant is refused.
    """
    from sb3_shiro.hsac import HierarchicalSAC

    if not os.path.exists(os.path.join(path, COMPLETE)):
        raise ValueError(f"{path!r} is not a complete checkpoint (no {COMPLETE} marker): it was cut off while being written")
    try:
        with open(os.path.join(path, "state.pkl"), "rb") as f:
            state = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError) as err:
        raise ValueError(f"{path!r}: unreadable checkpoint state ({err})") from None
    if not isinstance(state, dict) or state.get("version") != STATE_VERSION:
        raise ValueError(f"{path!r}: not a checkpoint of this sb3_shiro version")
    if variant is not None and state["variant"] != variant:
        raise ValueError(f"{path!r} is a checkpoint of variant {state['variant']!r}, not {variant!r}")
    model = HierarchicalSAC.load(os.path.join(path, "model.zip"), env=env, device=device, variant=state["variant"])
    model.load_replay_buffer(os.path.join(path, "buffers.pkl"))
    if model.num_timesteps != state["num_timesteps"]:
        raise ValueError(f"{path!r}: model at step {model.num_timesteps} but state at step {state['num_timesteps']}")
    restart_episodes(model, state["env_seed"])
    _set_rng_state(state["rng"])  # after load: building the model reseeded the global generators
    if state["kl_probe"] is not None:
        model._kl_probe = state["kl_probe"].to(model.device)
    return model


class HierarchyCheckpointCallback(BaseCallback):
    """Every ``save_freq`` env steps, at the next episode boundary, write a checkpoint (see the module).

    :param save_freq: env steps between checkpoints
    :param save_path: folder of the ``step_<N>`` checkpoints
    :param keep_last: how many complete checkpoints to keep
    """

    def __init__(self, save_freq: int, save_path: str, keep_last: int = 3, verbose: int = 0) -> None:
        super().__init__(verbose)
        if save_freq < 1 or keep_last < 1:
            raise ValueError(f"save_freq and keep_last must be >= 1, got {save_freq}, {keep_last}")
        self.save_freq, self.save_path, self.keep_last = int(save_freq), save_path, int(keep_last)
        self._next = 0
        self.saved: list[str] = []

    def _init_callback(self) -> None:
        if not hasattr(self.model, "flush_open_segments"):
            raise TypeError(f"HierarchyCheckpointCallback needs a HierarchicalSAC model, got {type(self.model).__name__}")
        os.makedirs(self.save_path, exist_ok=True)
        self._next = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        # between rollouts: the last step is stored and trained on; checkpoint at an episode end
        dones = self.locals.get("dones")
        if self.model.num_timesteps < self._next or dones is None or not np.any(dones):
            return
        restart_episodes(self.model, checkpoint_seed(self.model.seed, self.model.num_timesteps))
        path = save_checkpoint(self.model, self.save_path, self.keep_last)
        self.saved.append(path)
        self._next = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq
        if self.verbose:
            print(f"checkpoint at {self.model.num_timesteps} steps: {path}")
