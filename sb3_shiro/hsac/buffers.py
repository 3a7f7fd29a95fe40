"""HIRO's two replay buffers, stored as preallocated float32 tensors on the training device.

* ``LowLevelBuffer``: one row per env step, holding the low level's input (observation and the
  subgoal it was given) before and after the step, the scaled action, the intrinsic reward and
  whether the env terminated (a time-limit end is not terminal, so it bootstraps).
* ``HighLevelBuffer``: one row per c-step segment: start observation and goal, the subgoal, the
  scaled sum of env rewards, end observation and goal, whether it ended in a terminal state, and
  the c low-level (observation, action) pairs the off-policy correction needs. Segments cut short
  by an episode end keep their true length in ``seg_len``; rows past it are padding. Its "observations"
  are the high level's states: ``[observation, achieved_goal]`` with ``subgoal_key="achieved_goal"``.

Rows are sampled uniformly with replacement, like SB3's buffers.
"""

from __future__ import annotations

import functools
from typing import ClassVar, NamedTuple

import numpy as np
import torch as th

from sb3_shiro.learners.base import LevelBatch

#: What each stored field holds, for error messages (the env's field a bad value most likely came from).
FIELD_NAMES = {
    "low-level transition": {
        "obs": "low-level input: observation and subgoal",
        "actions": "action",
        "rewards": "intrinsic reward -||s + g - s'||",
        "next_obs": "next low-level input: next observation and subgoal",
    },
    "high-level segment": {
        "obs": "observation at the segment's start",
        "goals": "desired goal at the segment's start",
        "subgoals": "subgoal",
        "rewards": "reward: the env's rewards summed over the segment",
        "next_obs": "observation at the segment's end",
        "next_goals": "desired goal at the segment's end",
        "seg_obs": "observations inside the segment",
        "seg_actions": "actions inside the segment",
    },
}


def _check_finite(name: str, **arrays: np.ndarray) -> None:
    for key, value in arrays.items():
        if not np.isfinite(value).all():
            raise ValueError(
                f"{name}: non-finite values (NaN or inf) in {key!r} ({FIELD_NAMES[name][key]}) reached the replay buffer"
            )


def check_env_step(new_obs: dict[str, np.ndarray], rewards: np.ndarray | None, step: int, where: str = "") -> None:
    """Refuse a step whose observation, achieved or desired goal or reward holds NaN or inf, naming the
    field, before anything of it is stored in either buffer; ``where`` (e.g. ``"from reset() "``) says which
    call returned it, for the observations of a reset, which are checked the same way."""
    for key in ("observation", "achieved_goal", "desired_goal"):
        if key in new_obs and not np.isfinite(new_obs[key]).all():
            raise ValueError(_bad_env_value(key.replace("_", " "), new_obs[key], step, where))
    if rewards is not None and not np.isfinite(rewards).all():
        raise ValueError(_bad_env_value("reward", rewards, step, where))


def check_intrinsic_reward(distances: np.ndarray, observation: np.ndarray, step: int) -> None:
    """Refuse finite observations too large for float32 arithmetic, where the intrinsic reward overflows."""
    if np.isinf(distances).any():
        raise ValueError(
            f"the env returned an observation at step {step} with values up to "
            f"{float(np.max(np.abs(observation))):.3g} in magnitude: the intrinsic reward -||s + g - s'|| "
            "overflows float32 (inf); refused before it reached the replay buffers"
        )


def _bad_env_value(field: str, values: np.ndarray, step: int, where: str) -> str:
    shown = np.ravel(values)[:8].tolist()  # (floats: only they can be non-finite)
    return (
        f"the env returned a non-finite {field} (NaN or inf) {where}at step {step}: {shown}; refused before it "
        "reached the replay buffers"
    )


def _filled_rows_finite(buffer: _RingBuffer, label: str) -> None:
    """Every filled row of every float field finite (a check on loaded buffers); ValueError naming the field."""
    n = buffer.size()
    for key in FIELD_NAMES[label]:
        values = getattr(buffer, key)[:n]
        if not bool(th.isfinite(values).all()):
            raise ValueError(f"{label} buffer: non-finite values (NaN or inf) in {key!r} ({FIELD_NAMES[label][key]})")


class HighLevelSamples(NamedTuple):
    """A batch of high-level segments (subgoals in absolute units, actions scaled)."""

    obs: th.Tensor
    goals: th.Tensor
    subgoals: th.Tensor
    rewards: th.Tensor
    next_obs: th.Tensor
    next_goals: th.Tensor
    dones: th.Tensor
    seg_len: th.Tensor
    seg_obs: th.Tensor
    seg_actions: th.Tensor


class _RingBuffer:
    """Shared bookkeeping: fixed capacity, write position, fill level, uniform sampling.

    ``FIELDS`` names the stored tensors (one row per transition or segment) and ``init_args`` the constructor's
    sizes, which is all a buffer file (``buffer_file``) needs to write a buffer and to rebuild it.
    """

    FIELDS: ClassVar[tuple[str, ...]] = ()

    def __init__(self, buffer_size: int, device: th.device | str) -> None:
        if int(buffer_size) < 1:
            raise ValueError(f"buffer_size must be >= 1, got {buffer_size!r}")
        self.buffer_size = int(buffer_size)
        self.device = th.device(device)
        self.pos = 0
        self.full = False

    def size(self) -> int:
        return self.buffer_size if self.full else self.pos

    def _rows(self, n: int) -> slice | th.Tensor:
        """Where the next ``n`` rows go (and advance): a slice, or an index tensor where they wrap."""
        if n > self.buffer_size:
            raise ValueError(f"cannot add {n} rows at once to a buffer of size {self.buffer_size}")
        start, end = self.pos, self.pos + n
        self.full = self.full or end >= self.buffer_size
        self.pos = end % self.buffer_size
        if end <= self.buffer_size:  # pragma: no mutate: a slice is cheaper than an index (same rows), once per env step
            return slice(start, end)
        return ((th.arange(n) + start) % self.buffer_size).to(self.device)  # pragma: no mutate: CUDA takes CPU indices too

    def _sample_indices(self, batch_size: int) -> th.Tensor:
        if self.size() == 0:
            raise RuntimeError(f"{type(self).__name__} is empty: nothing to sample")
        return th.randint(self.size(), (batch_size,), device=self.device)  # from 0

    def init_args(self) -> dict[str, int]:
        """The constructor's sizes (``buffer_size`` and the dims), without the device."""
        raise NotImplementedError

    def _tensor(self, array: np.ndarray, dtype: type = np.float32) -> th.Tensor:
        """Rows as a tensor of the buffer's device and dtype (an indexed write, where the ring wraps, needs both)."""
        return th.as_tensor(np.asarray(array, dtype=dtype), device=self.device)

    def to(self, device: th.device | str) -> None:
        """Move every stored tensor to ``device`` (after loading a buffer saved elsewhere)."""
        self.device = th.device(device)
        for key, value in vars(self).items():
            if isinstance(value, th.Tensor):
                setattr(self, key, value.to(self.device))


class LowLevelBuffer(_RingBuffer):
    """Low-level transitions; ``obs`` rows are the low level's input ``[observation, subgoal]``."""

    FIELDS = ("obs", "next_obs", "actions", "rewards", "dones")

    def __init__(self, buffer_size: int, input_dim: int, action_dim: int, device: th.device | str = "cpu") -> None:
        super().__init__(buffer_size, device)
        self.input_dim, self.action_dim = input_dim, action_dim
        n = self.buffer_size
        self.obs = th.zeros(n, input_dim, device=self.device)
        self.next_obs = th.zeros(n, input_dim, device=self.device)
        self.actions = th.zeros(n, action_dim, device=self.device)
        self.rewards = th.zeros(n, device=self.device)
        self.dones = th.zeros(n, device=self.device)

    def init_args(self) -> dict[str, int]:
        return dict(buffer_size=self.buffer_size, input_dim=self.input_dim, action_dim=self.action_dim)

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray, dones: np.ndarray) -> None:
        """Store one row per env: ``obs`` (n, input_dim), ``actions`` (n, action_dim) scaled, ..."""
        _check_finite("low-level transition", obs=obs, actions=actions, rewards=rewards, next_obs=next_obs)
        rows = self._rows(len(obs))
        self.obs[rows] = self._tensor(obs)
        self.next_obs[rows] = self._tensor(next_obs)
        self.actions[rows] = self._tensor(actions)
        self.rewards[rows] = self._tensor(rewards).reshape(-1)
        self.dones[rows] = self._tensor(dones).reshape(-1)

    def check_finite(self) -> None:
        """ValueError naming the field if a stored row holds NaN or inf (after loading a buffer file)."""
        _filled_rows_finite(self, "low-level transition")

    def sample(self, batch_size: int) -> LevelBatch:
        idx = self._sample_indices(batch_size)
        take = functools.partial(th.index_select, dim=0, index=idx)  # 4x faster than t[idx] on a CPU
        return LevelBatch(take(self.obs), take(self.actions), take(self.rewards), take(self.next_obs), take(self.dones))


class HighLevelBuffer(_RingBuffer):
    """High-level c-step segments with the low-level steps inside them."""

    FIELDS = ("obs", "goals", "subgoals", "rewards", "next_obs", "next_goals", "dones", "seg_len", "seg_obs", "seg_actions")

    def __init__(
        self,
        buffer_size: int,
        obs_dim: int,
        goal_dim: int,
        subgoal_dim: int,
        action_dim: int,
        segment_len: int,
        device: th.device | str = "cpu",
    ) -> None:
        super().__init__(buffer_size, device)
        self.obs_dim, self.goal_dim, self.subgoal_dim = obs_dim, goal_dim, subgoal_dim
        self.action_dim, self.segment_len = action_dim, segment_len
        n, d = self.buffer_size, self.device
        self.obs = th.zeros(n, obs_dim, device=d)
        self.goals = th.zeros(n, goal_dim, device=d)
        self.subgoals = th.zeros(n, subgoal_dim, device=d)
        self.rewards = th.zeros(n, device=d)
        self.next_obs = th.zeros(n, obs_dim, device=d)
        self.next_goals = th.zeros(n, goal_dim, device=d)
        self.dones = th.zeros(n, device=d)
        self.seg_len = th.zeros(n, dtype=th.long, device=d)
        self.seg_obs = th.zeros(n, segment_len, obs_dim, device=d)
        self.seg_actions = th.zeros(n, segment_len, action_dim, device=d)

    def init_args(self) -> dict[str, int]:
        return dict(
            buffer_size=self.buffer_size,
            obs_dim=self.obs_dim,
            goal_dim=self.goal_dim,
            subgoal_dim=self.subgoal_dim,
            action_dim=self.action_dim,
            segment_len=self.segment_len,
        )

    def add(
        self,
        obs: np.ndarray,
        goals: np.ndarray,
        subgoals: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        next_goals: np.ndarray,
        dones: np.ndarray,
        seg_len: np.ndarray,
        seg_obs: np.ndarray,
        seg_actions: np.ndarray,
    ) -> None:
        """Store ``n`` finished segments (leading dimension n on every argument)."""
        seg_len = np.ravel(seg_len)
        if np.any(seg_len < 1) or np.any(seg_len > self.segment_len):
            raise ValueError(f"segment lengths must lie in [1, {self.segment_len}], got {seg_len.tolist()}")
        _check_finite(
            "high-level segment",
            obs=obs,
            goals=goals,
            subgoals=subgoals,
            rewards=rewards,
            next_obs=next_obs,
            next_goals=next_goals,
            seg_obs=seg_obs,
            seg_actions=seg_actions,
        )
        rows = self._rows(len(obs))
        self.obs[rows] = self._tensor(obs)
        self.goals[rows] = self._tensor(goals)
        self.subgoals[rows] = self._tensor(subgoals)
        self.rewards[rows] = self._tensor(rewards).reshape(-1)
        self.next_obs[rows] = self._tensor(next_obs)
        self.next_goals[rows] = self._tensor(next_goals)
        self.dones[rows] = self._tensor(dones).reshape(-1)
        self.seg_len[rows] = self._tensor(seg_len, np.int64)
        self.seg_obs[rows] = self._tensor(seg_obs)
        self.seg_actions[rows] = self._tensor(seg_actions)

    def check_finite(self) -> None:
        """ValueError naming the field if a stored segment holds NaN or inf (after loading a buffer file)."""
        _filled_rows_finite(self, "high-level segment")

    def sample(self, batch_size: int) -> HighLevelSamples:
        idx = self._sample_indices(batch_size)
        take = functools.partial(th.index_select, dim=0, index=idx)
        return HighLevelSamples(
            take(self.obs),
            take(self.goals),
            take(self.subgoals),
            take(self.rewards),
            take(self.next_obs),
            take(self.next_goals),
            take(self.dones),
            take(self.seg_len),
            take(self.seg_obs),
            take(self.seg_actions),
        )
