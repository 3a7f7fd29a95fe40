"""Pieces shared by the Ant and point mazes: the distance reward, success and input checks."""

from __future__ import annotations

import numpy as np
from gymnasium_robotics.core import GoalEnv

#: HIRO's success criterion: L2 distance to the goal below 5 (on the last step of the episode).
SUCCESS_RADIUS = 5.0


def goal_distance(achieved_goal, desired_goal) -> np.ndarray:
    """L2 distance over the last axis; works on single goals (shape (d,)) and batches (shape (N, d)).

    The sum of squares is formed coordinate by coordinate (no BLAS, no pairwise summation), so that a
    scalar implementation doing the same float operations in the same order gives identical bits.
    """
    d = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
    if d.ndim == 0 or d.shape[-1] == 0:
        raise ValueError(f"goals must have a non-empty last axis, got shape {d.shape}")
    s = d[..., 0] * d[..., 0]
    for k in range(1, d.shape[-1]):
        s = s + d[..., k] * d[..., k]
    return np.sqrt(s)


def negative_distance_reward(achieved_goal, desired_goal) -> np.ndarray:
    """HIRO's task reward ``-||achieved - desired||`` (vectorised, see :func:`goal_distance`)."""
    return -goal_distance(achieved_goal, desired_goal)


def check_action(action, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``action`` as a float64 array; ValueError on a wrong shape or a NaN / inf entry."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action {action!r} is not a numeric array, expected shape {shape}") from exc
    if a.shape != shape:
        raise ValueError(f"action has shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action contains NaN or inf: {a}")
    return a


def as_goal(goal, dim: int, name: str = "goal") -> np.ndarray:
    """A user-given goal as a finite float64 array of shape (dim,)."""
    g = np.array(goal, dtype=np.float64).reshape(-1) if np.ndim(goal) <= 1 else None
    if g is None or g.shape != (dim,):
        raise ValueError(f"{name} has shape {np.shape(goal)}, expected ({dim},)")
    if not np.isfinite(g).all():
        raise ValueError(f"{name} contains NaN or inf: {g}")
    return g


class DistanceGoalEnv(GoalEnv):
    """GoalEnv with HIRO's task reward: minus the distance, never terminated (only the registration's
    TimeLimit truncates), vectorised over leading axes."""

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        """``-||achieved_goal - desired_goal||``, vectorised over leading axes."""
        return negative_distance_reward(achieved_goal, desired_goal)

    def compute_terminated(self, achieved_goal, desired_goal, info):
        """Never: HIRO episodes only end by the time limit."""
        shape = np.shape(achieved_goal)[:-1]
        return np.zeros(shape, dtype=bool) if shape else False

    def compute_truncated(self, achieved_goal, desired_goal, info):
        """Never from the env itself: the registration's TimeLimit truncates."""
        shape = np.shape(achieved_goal)[:-1]
        return np.zeros(shape, dtype=bool) if shape else False
