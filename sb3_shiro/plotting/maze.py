"""The maze drawn under the position figures: walls, the evaluation goal and its success circle."""

from __future__ import annotations

import functools
import sys
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Rectangle

from sb3_shiro.envs.blocks import BlockRule

Rect = tuple[float, float, float, float]  # (x_min, y_min, x_max, y_max)


class MazeGeometry(NamedTuple):
    """What the position figures draw of an env: its fixed walls, its evaluation goal, its success radius, and
    where it has them its chasms (AntFall) and movable blocks (their start footprints, start centres and the
    rules of when one counts as moved out of the way)."""

    walls: tuple[Rect, ...]
    goal: tuple[float, ...] | None  # None: it has no fixed evaluation goal
    success_radius: float | None  # distance to the goal that counts as success (None: the env does not say)
    chasms: tuple[Rect, ...] = ()
    blocks: tuple[Rect, ...] = ()
    block_starts: tuple[tuple[float, float, float], ...] = ()
    block_rules: tuple[BlockRule, ...] = ()


@functools.cache
def maze_geometry(env_id: str) -> MazeGeometry:
    """The env's fixed walls, evaluation goal and success radius, read once per id: ours declare them (the
    radius is ``envs.goal_utils.SUCCESS_RADIUS``); gymnasium-robotics' mazes give their cell map (no single
    goal or radius); other envs have no walls."""
    import gymnasium as gym
    from gymnasium_robotics.envs.maze import maze, maze_v4

    from sb3_shiro.envs.goal_utils import DistanceGoalEnv  # importing sb3_shiro registers the ids

    try:
        env = gym.make(env_id)
    except (ImportError, gym.error.Error) as err:  # a module:Id env whose module is not importable here, ...
        print(
            f"note: the position figures of {env_id} are drawn without its walls and goal: the env cannot be made "
            f"here ({type(err).__name__}: {err})",
            file=sys.stderr,
        )
        return MazeGeometry((), None, None)
    try:
        u = env.unwrapped
        if isinstance(u, DistanceGoalEnv):

            def rects(of) -> tuple[Rect, ...]:
                return tuple(tuple(float(v) for v in rect) for rect in of)

            return MazeGeometry(
                rects(u.wall_rects()),
                tuple(float(v) for v in u.eval_goal),
                float(u.success_radius),
                rects(u.chasm_rects()) if hasattr(u, "chasm_rects") else (),
                rects(u.movable_block_rects()) if hasattr(u, "movable_block_rects") else (),
                tuple(tuple(float(v) for v in xyz) for xyz in getattr(u, "block_starts", ())),
                tuple(getattr(u, "block_rules", ())),
            )
        if not isinstance(u, (maze.MazeEnv, maze_v4.MazeEnv)):  # maze.py: AntMaze v3; maze_v4.py: AntMaze v4, v5, PointMaze v3
            return MazeGeometry((), None, None)
        cells_of = u.maze
        half = cells_of.maze_size_scaling / 2
        walls = []
        for row, cells in enumerate(cells_of.maze_map):
            for col, cell in enumerate(cells):
                if cell == 1:
                    x, y = (float(v) for v in cells_of.cell_rowcol_to_xy(np.array([row, col])))
                    walls.append((x - half, y - half, x + half, y + half))
        return MazeGeometry(tuple(walls), None, None)
    finally:
        env.close()


#: How the maze's parts are drawn (the position figures' legends use the same).
CHASM_STYLE = dict(facecolor="0.15", edgecolor="0.15", hatch="//", alpha=0.35, lw=0)
BLOCK_START_STYLE = dict(fill=False, edgecolor="tab:red", ls="--", lw=1.3)
BLOCK_FINAL_STYLE = dict(marker="s", s=14, color="tab:red", alpha=0.55, edgecolors="darkred", linewidths=0.4)


def draw_walls(ax: Axes, env_id: str, mark_goal: bool = True) -> None:
    """The maze's fixed walls as grey rectangles (from the env's own geometry), its chasms hatched dark, the
    movable blocks' start footprints as dashed red outlines, and its evaluation goal."""
    geometry = maze_geometry(env_id)
    for x0, y0, x1, y1 in geometry.walls:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.6", zorder=0))
    for x0, y0, x1, y1 in geometry.chasms:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, zorder=0, **CHASM_STYLE))
    for x0, y0, x1, y1 in geometry.blocks:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, zorder=2, **BLOCK_START_STYLE))
    if mark_goal and geometry.goal is not None:
        draw_goal(ax, geometry.goal, "gold", geometry.success_radius)
    ax.set_aspect("equal")
    ax.autoscale()


def draw_goal(ax: Axes, goal: Sequence[float], color, radius: float | None) -> Circle | None:
    """A goal as a star, and the circle within which an episode's end counts as a success (none if
    ``radius`` is None); returns the circle."""
    ax.plot(goal[0], goal[1], marker="*", color=color, markersize=14, markeredgecolor="k", ls="", zorder=6)
    if radius is None:
        return None
    circle = Circle((goal[0], goal[1]), radius, fill=False, ls="--", lw=1.2, edgecolor=color, zorder=5)
    ax.add_patch(circle)
    return circle
