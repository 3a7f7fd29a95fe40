"""Pieces shared by the Ant and point mazes: the distance reward, success, input checks and the goal task."""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_shiro.common.checks import check_bool, check_float, check_int


def drop_adroit_notice(text: str) -> str:
    """``text`` without the lines of gymnasium-robotics' import-time notice that its Adroit envs' v1 rewards changed."""
    lines = text.splitlines(keepends=True)
    return "".join(line for line in lines if not ("AdroitHand" in line and "reward functions were updated" in line))


def import_gymnasium_robotics() -> None:
    """Import gymnasium-robotics (it registers its envs), without the Adroit reward notice it prints to
    stderr on every import (about envs this package never uses); anything else it prints still shows."""
    if "gymnasium_robotics" in sys.modules:
        return
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            import gymnasium_robotics  # noqa: F401
    finally:
        sys.stderr.write(drop_adroit_notice(captured.getvalue()))


import_gymnasium_robotics()
from gymnasium_robotics.core import GoalEnv  # noqa: E402

#: HIRO's success criterion: L2 distance to the goal below 5 (on the last step of the episode).
SUCCESS_RADIUS = 5.0
#: HIRO's AntMaze evaluation goals (its official code): the U-maze's three far cell centres; (0, 16),
#: the end of the U, is the one the papers report
U_MAZE_EVAL_GOALS: tuple[tuple[float, ...], ...] = ((16.0, 0.0), (16.0, 16.0), (0.0, 16.0))
#: HIRO's AntMaze training goals: uniform over the U-maze's whole square, x, y in [-4, 20] (``maze_layouts.MAZE``)
U_MAZE_TRAIN_GOAL_LOW, U_MAZE_TRAIN_GOAL_HIGH = (-4.0, -4.0), (20.0, 20.0)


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
    """A user-given goal as a finite float64 array of shape (dim,); ValueError naming ``name`` otherwise."""
    try:
        g = np.array(goal, dtype=np.float64).reshape(-1) if np.ndim(goal) <= 1 else None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} {goal!r} is not a sequence of {dim} numbers") from exc
    if g is None or g.shape != (dim,):
        raise ValueError(f"{name} has shape {np.shape(goal)}, expected ({dim},)")
    if not np.isfinite(g).all():
        raise ValueError(f"{name} contains NaN or inf: {g}")
    return g


def check_env_options(*, non_negative: Mapping[str, float], pixels: Mapping[str, int]) -> None:
    """``ValueError`` naming the keyword for a negative, NaN or infinite scale (a NaN one would silently mean none, an
    infinite one NaN observations) or an image size that is no whole number of at least 1 (``int()`` would truncate it)."""
    for name, value in non_negative.items():
        check_float(name, value, 0.0)
    for name, value in pixels.items():
        check_int(name, value)


def goal_observation_space(obs_dim: int, goal_dim: int) -> spaces.Dict:
    """The GoalEnv observation space: unbounded float64 ``observation``, ``achieved_goal``, ``desired_goal``."""
    return spaces.Dict(
        {
            "observation": spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64),
            "achieved_goal": spaces.Box(-np.inf, np.inf, (goal_dim,), np.float64),
            "desired_goal": spaces.Box(-np.inf, np.inf, (goal_dim,), np.float64),
        }
    )


class DistanceGoalEnv(GoalEnv):
    """GoalEnv with HIRO's task reward: minus the distance, never terminated (only the registration's
    TimeLimit truncates), vectorised over leading axes.

    It also holds the goal task both mazes share: subclasses set the class attributes below, call
    ``_init_goal_task`` in ``__init__`` and take each episode's goal from ``_episode_goal``.
    """

    #: task goal used for evaluation (and for training when ``train_goal_low`` is None)
    default_eval_goal: tuple[float, ...] = (0.0, 16.0)
    #: goals the CLI evaluates on by default (HIRO's three AntMaze goals for the U-mazes); the first
    #: ``default_eval_goal`` only where a maze has one task
    eval_goals: tuple[tuple[float, ...], ...] = ((0.0, 16.0),)
    #: training goals are drawn from U(train_goal_low, train_goal_high); None = always the eval goal
    train_goal_low: tuple[float, ...] | None = None
    train_goal_high: tuple[float, ...] | None = None
    #: observation dimensions that form the achieved goal
    goal_indices: tuple[int, ...] = (0, 1)

    def _init_goal_task(self, eval_mode: bool, goal: Sequence[float] | None, render_mode: str | None) -> None:
        """Check ``render_mode`` and set the evaluation goal, the eval mode, the fixed goal and the success radius."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.eval_goal = np.array(self.default_eval_goal, dtype=np.float64)
        self.eval_mode = check_bool("eval_mode", eval_mode)
        self._fixed_goal = as_goal(goal, len(self.goal_indices)) if goal is not None else None
        self.success_radius = SUCCESS_RADIUS
        self.goal = self.eval_goal.copy()

    def wall_rects(self) -> list[tuple[float, float, float, float]]:
        """The maze's fixed walls as (x_min, y_min, x_max, y_max) in world coordinates (the plots draw them)."""
        raise NotImplementedError

    @staticmethod
    def _goal_option(options: dict[str, Any] | None) -> Any:
        """The ``goal`` reset option (None when absent); ValueError on any other option."""
        options = dict(options or {})
        requested = options.pop("goal", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; supported: ['goal']")
        return requested

    def _episode_goal(self, requested: Any = None) -> np.ndarray:
        """This episode's goal: ``requested`` (the reset option), else the fixed goal, else the evaluation
        goal (eval mode, or no training box), else a draw from the training box."""
        if requested is not None:
            return as_goal(requested, len(self.goal_indices))
        if self._fixed_goal is not None:
            return self._fixed_goal.copy()
        if self.eval_mode or self.train_goal_low is None:
            return self.eval_goal.copy()
        return self.np_random.uniform(self.train_goal_low, self.train_goal_high).astype(np.float64)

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
