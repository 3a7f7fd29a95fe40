"""A cheap point-mass version of HIRO's AntMaze (pure numpy / Python floats, no MuJoCo).

Same U-maze grid as AntMaze (``maze_layouts.MAZE``), cell size 8, start at the origin, evaluation
goal (0, 16), training goals U([-4, 20]^2), success = distance < 5.

- ``observation`` = ``[x, y, 0.001 * t]`` (float64, the time feature mirrors the Ant's last entry),
  ``achieved_goal`` = (x, y), ``desired_goal`` = the goal; subgoal dims (0, 1), limits +-10.
- action Box(-1, 1, (2,), float32) = displacement of ``max_step`` (1.0) world units per unit action
  along each axis; out-of-range actions are clipped to [-1, 1] (NaN / inf / wrong shape: ValueError).
- Motion: x first, then y; each axis move stops at the first wall face it would cross, so the
  point slides along walls and never enters or crosses one (walls are closed rectangles, the point
  may touch their faces). Optional Gaussian action noise (``action_noise_std``, default 0).
- Start: uniform in [-c, c]^2 for ``reset_noise_scale`` c (default 0.1), at most half a cell (4): the start
  cell is centred at the origin with its walls on its border, so no start is inside one.
- Geometry of the greedy trap: going straight up from (0, 0) stops at the face y = 4 of the wall
  [-4, 12] x [4, 12], 12 units from (0, 16), so a straight-line greedy policy fails; every point of
  the lower corridor (y <= 4) is at least 12 from the goal, the disc of radius 5 is only reachable
  through the upper corridor, i.e. by going around the U (about 43 units, 43 steps at full speed).
- ``render_mode="rgb_array"``: a small numpy raster (walls grey, goal red, point blue).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

import sb3_shiro.envs.maze_layouts as ml
from sb3_shiro.envs.goal_utils import (
    U_MAZE_EVAL_GOALS,
    U_MAZE_TRAIN_GOAL_HIGH,
    U_MAZE_TRAIN_GOAL_LOW,
    DistanceGoalEnv,
    check_action,
    check_env_options,
    goal_observation_space,
)

POINT_SUBGOAL_HIGH = np.array([10.0, 10.0], dtype=np.float32)


def _slide(p: float, d: float, q: float, walls: Sequence[tuple[float, float, float, float]]) -> float:
    """Where a move from ``p`` by ``d`` along one axis, at ``q`` on the other, ends: ``p + d``, or the first wall face
    it would cross. ``walls`` give each wall as (lo, q_lo, hi, q_hi): its extent along the move, then across it."""
    if d == 0.0:
        return p
    end = p + d
    for lo, q_lo, hi, q_hi in walls:
        if q_lo < q < q_hi:
            if d > 0.0:
                if p <= lo < end:
                    end = lo
            elif end < hi <= p:
                end = hi
    return end


class ShiroPointMazeEnv(DistanceGoalEnv):
    """Point mass in HIRO's U-maze; ``eval_mode=True`` (or id ``ShiroPointMazeEval-v0``) = goal (0, 16)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    subgoal_indices: tuple[int, ...] = (0, 1)
    eval_goals = U_MAZE_EVAL_GOALS
    train_goal_low, train_goal_high = U_MAZE_TRAIN_GOAL_LOW, U_MAZE_TRAIN_GOAL_HIGH

    def __init__(
        self,
        *,
        eval_mode: bool = False,
        goal: Sequence[float] | None = None,
        render_mode: str | None = None,
        max_step: float = 1.0,
        action_noise_std: float = 0.0,
        reset_noise_scale: float = 0.1,
        pixels_per_unit: int = 4,
    ) -> None:
        if not (math.isfinite(max_step) and max_step > 0):
            raise ValueError(f"max_step must be finite and > 0, got {max_step}")
        check_env_options(
            non_negative={"action_noise_std": action_noise_std, "reset_noise_scale": reset_noise_scale},
            pixels={"pixels_per_unit": pixels_per_unit},
        )
        # the start is drawn from [-c, c]^2 around the start cell's centre (the origin), whose walls lie on the
        # cell's border, half a cell away: a larger c could start the point inside one
        if reset_noise_scale > ml.CELL_SIZE / 2:
            raise ValueError(
                f"reset_noise_scale must be <= {ml.CELL_SIZE / 2:g} (half the cell size {ml.CELL_SIZE:g}), so that the "
                f"start stays in the start cell and out of its walls, got {reset_noise_scale}"
            )
        self._init_goal_task(eval_mode, goal, render_mode)
        self.max_step = float(max_step)
        self.action_noise_std = float(action_noise_std)
        self.reset_noise_scale = float(reset_noise_scale)
        self.pixels_per_unit = int(pixels_per_unit)

        self.maze_structure = ml.MAZE
        self.cell_size = ml.CELL_SIZE
        # x moves are tested against column runs of walls, y moves against row runs (see
        # maze_layouts.merged_wall_rects): no seams between adjacent wall cells, few tests per step.
        self._rects_x = self._merged("cols")
        self._rects_y = self._merged("rows")
        self._rects_y_across = tuple((y0, x0, y1, x1) for x0, y0, x1, y1 in self._rects_y)  # as _slide takes them

        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = goal_observation_space(3, 2)
        self.subgoal_space = spaces.Box(-POINT_SUBGOAL_HIGH, POINT_SUBGOAL_HIGH, dtype=np.float32)

        self._x = 0.0
        self._y = 0.0
        self._t = 0
        self._gx, self._gy = float(self.goal[0]), float(self.goal[1])
        self._background = None

    # ------------------------------------------------------------------ geometry
    def wall_rects(self) -> list[tuple[float, float, float, float]]:
        """Fixed walls as (x_min, y_min, x_max, y_max), one per wall cell, in world coordinates."""
        return ml.wall_rects(self.maze_structure, self.cell_size)

    def _merged(self, along: str) -> tuple[tuple[float, float, float, float], ...]:
        return tuple(tuple(float(v) for v in r) for r in ml.merged_wall_rects(self.maze_structure, self.cell_size, along))

    def in_wall(self, x: float, y: float) -> bool:
        """True if (x, y) lies in the interior of the union of the walls (faces do not count)."""
        return any(x0 < x < x1 and y0 < y < y1 for x0, y0, x1, y1 in self._rects_x + self._rects_y) or all(
            self._cell_is_wall(x + sx, y + sy) for sx in (-1e-9, 1e-9) for sy in (-1e-9, 1e-9)
        )

    def _cell_is_wall(self, x: float, y: float) -> bool:
        i_r, j_r = ml.find_robot(self.maze_structure)
        i = int(np.floor(y / self.cell_size + 0.5)) + i_r
        j = int(np.floor(x / self.cell_size + 0.5)) + j_r
        s = self.maze_structure
        return not (0 <= i < len(s) and 0 <= j < len(s[i])) or s[i][j] == ml.WALL

    @property
    def position(self) -> np.ndarray:
        return np.array([self._x, self._y])

    def set_position(self, x: float, y: float) -> None:
        """Teleport the point (for tests and scripted starts); refuses positions inside a wall."""
        x, y = float(x), float(y)
        if self.in_wall(x, y):
            raise ValueError(f"position ({x}, {y}) is inside a wall")
        self._x, self._y = x, y

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        episode_goal = self._goal_option(options)
        c = self.reset_noise_scale
        if c > 0:
            nx, ny = self.np_random.uniform(-c, c, 2)
            self._x, self._y = float(nx), float(ny)
        else:
            self._x, self._y = 0.0, 0.0
        self._t = 0
        self.goal = self._episode_goal(episode_goal)
        self._gx, self._gy = float(self.goal[0]), float(self.goal[1])
        obs, info = self._obs_info()
        return obs, info

    def step(self, action):
        if type(action) is np.ndarray and action.shape == (2,):
            ax = float(action[0])
            ay = float(action[1])
        else:
            a = check_action(action, (2,))
            ax, ay = float(a[0]), float(a[1])
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(f"action contains NaN or inf: [{ax}, {ay}]")
        ax = max(-1.0, min(ax, 1.0))
        ay = max(-1.0, min(ay, 1.0))
        dx = ax * self.max_step
        dy = ay * self.max_step
        if self.action_noise_std > 0.0:
            nx, ny = self.np_random.normal(0.0, self.action_noise_std, 2)
            dx += float(nx)
            dy += float(ny)

        x = _slide(self._x, dx, self._y, self._rects_x)  # x move at fixed y
        self._x, self._y = x, _slide(self._y, dy, x, self._rects_y_across)  # then y at the new x
        self._t += 1
        obs, info = self._obs_info()
        return obs, -info["distance"], False, False, info

    def _obs_info(self):
        x, y = self._x, self._y
        ddx = x - self._gx
        ddy = y - self._gy
        # same float operations, same order as goal_utils.goal_distance -> reward == compute_reward
        dist = math.sqrt(ddx * ddx + ddy * ddy)
        obs = {
            "observation": np.array((x, y, 0.001 * self._t)),
            "achieved_goal": np.array((x, y)),
            "desired_goal": self.goal.copy(),
        }
        return obs, {"is_success": dist < self.success_radius, "distance": dist}

    # ------------------------------------------------------------------ rendering
    def _extent(self):
        rects = ml.cell_rects(self.maze_structure, lambda c: True, self.cell_size)
        return min(r[0] for r in rects), min(r[1] for r in rects), max(r[2] for r in rects), max(r[3] for r in rects)

    def _to_pixel(self, x: float, y: float) -> tuple[float, float]:
        x_min, _, _, y_max = self._extent_cache
        p = self.pixels_per_unit
        return (y_max - y) * p, (x - x_min) * p  # (row, col)

    def _draw_disc(self, img: np.ndarray, x: float, y: float, radius: float, color) -> None:
        r, c = self._to_pixel(x, y)
        rad = radius * self.pixels_per_unit
        h, w = img.shape[:2]
        r0, r1 = max(int(r - rad), 0), min(int(r + rad) + 2, h)
        c0, c1 = max(int(c - rad), 0), min(int(c + rad) + 2, w)
        if r0 >= r1 or c0 >= c1:
            return
        rr, cc = np.ogrid[r0:r1, c0:c1]
        mask = (rr + 0.5 - r) ** 2 + (cc + 0.5 - c) ** 2 <= rad * rad
        img[r0:r1, c0:c1][mask] = color

    def render(self):
        if self.render_mode is None:
            return None
        if self._background is None:
            self._extent_cache = self._extent()
            x_min, y_min, x_max, y_max = self._extent_cache
            p = self.pixels_per_unit
            h, w = round((y_max - y_min) * p), round((x_max - x_min) * p)
            bg = np.full((h, w, 3), 255, dtype=np.uint8)
            for x0, y0, x1, y1 in self.wall_rects():
                r0, c0 = self._to_pixel(x0, y1)
                r1, c1 = self._to_pixel(x1, y0)
                bg[round(r0) : round(r1), round(c0) : round(c1)] = (100, 100, 100)
            self._background = bg
        img = self._background.copy()
        self._draw_disc(img, self._gx, self._gy, 1.0, (220, 30, 30))
        self._draw_disc(img, self._x, self._y, 0.75, (30, 60, 220))
        return img
