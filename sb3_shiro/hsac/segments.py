"""The rollout's hierarchy state: per env, the subgoal the low level pursues and the open segment of up to c
steps that becomes one high-level transition when it closes (``SegmentTracker``), and the subgoal statistics
logged under ``rollout/`` (``SubgoalStats``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_shiro.hsac.buffers import HighLevelBuffer


class SegmentTracker:
    """Per env: the current subgoal and the open segment (its goal, its starting subgoal, the summed env
    reward, and the high-level states and low-level actions of its steps so far).

    ``HierarchicalSAC`` asks which envs need a new subgoal (``due``), starts their segments (``start``),
    records every step (``record``, which says which segments end there) and stores ending segments in the
    high-level buffer (``close``). A closed segment's padding rows are zeroed, so stored segments shorter than
    c (episode ends) hold zeros past their length.

    :param n_envs: number of envs
    :param state_dim: size of a high-level state row
    :param goal_dim: size of the env's goal
    :param subgoal_dim: number of subgoal dims
    :param action_dim: size of a low-level action
    :param subgoal_freq: c, the steps of a full segment
    """

    def __init__(
        self, n_envs: int, state_dim: int, goal_dim: int, subgoal_dim: int, action_dim: int, subgoal_freq: int
    ) -> None:
        self.subgoal_freq = subgoal_freq
        self.subgoal = np.zeros((n_envs, subgoal_dim), dtype=np.float32)
        self.length = np.zeros(n_envs, dtype=np.int64)  # 0: a new subgoal is due
        self.goal = np.zeros((n_envs, goal_dim), dtype=np.float32)
        self.start_subgoal = np.zeros((n_envs, subgoal_dim), dtype=np.float32)
        self.reward = np.zeros(n_envs)  # float64 (numpy's default): the summed env reward
        self.states = np.zeros((n_envs, subgoal_freq, state_dim), dtype=np.float32)
        self.actions = np.zeros((n_envs, subgoal_freq, action_dim), dtype=np.float32)
        # the step in flight: what ``_sample_action`` acted on, read back by ``_store_transition``
        self.last_state = np.zeros((n_envs, state_dim), dtype=np.float32)  # its high-level state
        self.last_values = np.zeros((n_envs, subgoal_dim), dtype=np.float32)  # its subgoal dims' values
        self.last_low_input = np.zeros((n_envs, 0), dtype=np.float32)  # the low level's input (set each step)
        # the next segment's subgoal, where it was chosen as its predecessor ended (``low_next_subgoal="new"``)
        self.next_subgoal = np.zeros((n_envs, subgoal_dim), dtype=np.float32)
        self.chosen = np.zeros(n_envs, dtype=bool)

    @property
    def due(self) -> np.ndarray:
        """Envs whose next step starts a segment (a new subgoal is due)."""
        return self.length == 0

    @property
    def open(self) -> np.ndarray:
        """Envs with a segment of at least one step."""
        return self.length > 0

    def start(self, envs: np.ndarray, subgoals: np.ndarray, goals: np.ndarray) -> None:
        """Open segments for ``envs`` (a mask) with their new subgoals and the env goals they serve."""
        self.subgoal[envs] = subgoals
        self.start_subgoal[envs] = subgoals
        self.goal[envs] = goals
        self.reward[envs] = 0.0

    def record(self, states: np.ndarray, actions: np.ndarray, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """Append one step of every env (the high-level state the step started from, the low-level action, the
        env reward); returns the mask of segments that end with it (c steps, or the episode's end)."""
        rows = np.arange(len(self.length))
        self.states[rows, self.length] = states
        self.actions[rows, self.length] = actions
        self.reward += rewards
        self.length += 1
        return (self.length >= self.subgoal_freq) | np.asarray(dones, dtype=bool)

    def close(
        self,
        envs: np.ndarray,
        next_states: np.ndarray,
        next_goals: np.ndarray,
        terminated: np.ndarray,
        buffer: HighLevelBuffer,
        reward_scale: float,
    ) -> None:
        """Store the segments of ``envs`` (a mask; the other arrays hold those envs' rows only) as high-level
        transitions, their reward the summed env reward times ``reward_scale``, and start them afresh."""
        buffer.add(
            self.states[envs, 0],
            self.goal[envs],
            self.start_subgoal[envs],
            reward_scale * self.reward[envs],
            next_states,
            next_goals,
            terminated,
            self.length[envs],
            self.states[envs],
            self.actions[envs],
        )
        self.length[envs] = 0
        self.states[envs] = 0.0
        self.actions[envs] = 0.0


class SubgoalStats:
    """The rollout's subgoal statistics between two log dumps: the mean distance ``||s + g - s'||`` the
    intrinsic reward penalises (``rollout/subgoal_dist``), and the share of each ended period's start distance
    to its subgoal that the low level closed, on all subgoal dims and on x, y (``rollout/subgoal_progress``,
    ``rollout/subgoal_progress_xy``)."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Forget what was gathered (after a dump)."""
        self.dist_sum, self.dist_n = 0.0, 0
        self.progress = {"all": np.zeros(2), "xy": np.zeros(2)}  # (closed distance, start distance)

    def state(self) -> dict[str, Any]:
        """What was gathered since the last dump (a copy), for a checkpoint."""
        return {"dist_sum": self.dist_sum, "dist_n": self.dist_n, "progress": {k: v.copy() for k, v in self.progress.items()}}

    def load_state(self, state: dict[str, Any]) -> None:
        """Take up ``state()`` of another run (a resumed one)."""
        self.dist_sum, self.dist_n = float(state["dist_sum"]), int(state["dist_n"])
        self.progress = {k: np.array(v, dtype=np.float64) for k, v in state["progress"].items()}

    def add_distances(self, dist: np.ndarray) -> None:
        """One step's distances to the subgoal, one per env."""
        self.dist_sum += float(dist.sum())
        self.dist_n += len(dist)

    def add_progress(self, start: np.ndarray, end: np.ndarray) -> None:
        """Ending periods: ``start`` is the subgoal chosen at each one's start (its distance from there), ``end``
        what is left of it at the end (s_0 + g - s_c), on all subgoal dims and on x, y (the first two)."""
        measures = [("all", slice(None))]
        if start.shape[1] >= 2:  # x, y: the first two subgoal dims (none for a 1-D subgoal)
            measures.append(("xy", slice(2)))
        for key, dims in measures:
            d0 = np.linalg.norm(start[:, dims], axis=1)
            d1 = np.linalg.norm(end[:, dims], axis=1)
            self.progress[key] += np.array([float((d0 - d1).sum()), float(d0.sum())])

    def progress_share(self, key: str) -> float | None:
        """The closed share of the start distance on ``"all"`` dims or ``"xy"`` (None: no period ended)."""
        closed, start = self.progress[key]
        return closed / start if start > 0 else None

    def record(self, logger) -> None:
        """Record the statistics gathered since the last call on an SB3 logger, and start afresh."""
        if self.dist_n:
            logger.record("rollout/subgoal_dist", self.dist_sum / self.dist_n)
        for key, name in (("all", "rollout/subgoal_progress"), ("xy", "rollout/subgoal_progress_xy")):
            share = self.progress_share(key)
            if share is not None:
                logger.record(name, share)
        self.clear()
