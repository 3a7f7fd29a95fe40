"""Where episodes end and which subgoals the high level picks, over the maze (the paper's position figures)."""

from __future__ import annotations

from collections import defaultdict

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from sb3_shiro.plotting import style
from sb3_shiro.plotting.maze import draw_goal, draw_walls, maze_geometry
from sb3_shiro.plotting.run_logs import Run, episodes_per_goal
from sb3_shiro.plotting.style import goal_text, short_steps


def _episode_groups(run: Run) -> list[tuple[tuple[float, ...] | None, slice]]:
    """(goal, episode slice) per evaluation goal of ``run`` (one group, goal None, when it has none)."""
    if run.goals is None:
        return [(None, slice(None))]
    n = episodes_per_goal(run.path, "final_xy", run.final_xy.shape[1], len(run.goals))
    return [(tuple(float(v) for v in goal), slice(j * n, (j + 1) * n)) for j, goal in enumerate(run.goals)]


def _position_points(runs: list[Run], which: str) -> dict[tuple[float, ...] | None, np.ndarray]:
    """The finite (x, y) points of each run's last evaluation per goal (pooled over ``runs``): final positions
    (``which="final"``) or high-level subgoals (``"subgoals"``)."""
    points: dict[tuple[float, ...] | None, list[np.ndarray]] = defaultdict(list)
    for r in runs:
        last = r.final_xy[-1] if which == "final" else r.subgoals_xy[-1]
        for goal, episodes in _episode_groups(r):
            pts = last[episodes].reshape(-1, 2)
            points[goal].append(pts[np.all(np.isfinite(pts), axis=1)])
    return {goal: np.concatenate(p) for goal, p in points.items()}


def _last_steps_text(runs: list[Run]) -> str:
    """At which step the drawn evaluation was: ``at 1.5M``, or ``at 1.2M-1.5M`` when the seeds' last differ."""
    ends = sorted({int(r.timesteps[-1]) for r in runs})
    return f"at {short_steps(ends[0])}" + (f"-{short_steps(ends[-1])}" if len(ends) > 1 else "")


def plot_positions(runs: list[Run], out: str, which: str = "final") -> list[str]:
    """Final positions (``which="final"``, with density contours per goal) or high-level subgoals
    (``"subgoals"``) of the last evaluation of each run, over the maze walls: one figure per env, one panel
    per variant (its seeds pooled), one colour per evaluation goal, each goal's success circle (the env's
    success radius), the legend outside the maze. Variants without a point (flat runs have no subgoals) get
    no panel, an env without any no figure."""
    if which not in ("final", "subgoals"):
        raise ValueError(f"which must be 'final' or 'subgoals', got {which!r}")
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
        geometry = maze_geometry(env_id)
        panels = []
        for variant in sorted({r.variant for r in runs if r.env_id == env_id}):
            members = [r for r in runs if r.env_id == env_id and r.variant == variant]
            points = _position_points(members, which)
            if any(len(p) for p in points.values()):
                panels.append((variant, members, points))
        if not panels:
            continue
        what = "final positions" if which == "final" else "subgoals (x, y)"
        goals = list(dict.fromkeys(goal for _, _, points in panels for goal in points))
        cmap = plt.get_cmap("tab10")
        color = {goal: cmap(j % 10) for j, goal in enumerate(goals)}
        cols = min(len(panels), 3)
        rows = -(-len(panels) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * rows), squeeze=False)
        for ax in axes.flat[len(panels) :]:
            ax.remove()
        for ax, (variant, members, points) in zip(axes.flat, panels):
            draw_walls(ax, env_id, mark_goal=False)
            for goal, pts in points.items():
                ax.scatter(pts[:, 0], pts[:, 1], s=12, alpha=0.6, color=color[goal], zorder=3)
                if which == "final":
                    _density_contour(ax, pts, color[goal])
                target = geometry.goal if goal is None else goal
                if target is not None:
                    draw_goal(ax, target, color[goal], geometry.success_radius)
            n = len({r.seed for r in members})
            ax.set_title(
                f"{variant} ({n} seed{'s' if n > 1 else ''}): {what}\nlast evaluation {_last_steps_text(members)}", fontsize=9
            )
            ax.autoscale()
        handles = [
            Line2D([], [], ls="", marker="o", color=color[goal], label=what if goal is None else f"goal {goal_text(goal)}")
            for goal in goals
        ]
        handles.append(Line2D([], [], ls="", marker="*", markersize=11, color="0.7", markeredgecolor="k", label="goal"))
        if geometry.success_radius is not None:
            handles.append(
                Line2D([], [], ls="--", color="0.3", label=f"success: within {geometry.success_radius:g} of the goal")
            )
        if which == "final":
            handles.append(Line2D([], [], lw=1.0, color="0.3", label="density of final positions, per goal"))
        fig.tight_layout()
        fig.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 0.0),
            ncol=min(len(handles), 3),
            fontsize=8,
            frameon=False,
        )
        paths.append(style.save_figure(fig, out, f"{which}_xy_{env_id}.png"))
    return paths


def _density_contour(ax: Axes, pts: np.ndarray, color, bins: int = 24) -> None:
    """Contours of a smoothed 2-D histogram of the points (where they end up, the paper's Figure 4)."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 3:
        return
    x0, y0 = pts.min(0) - 4
    x1, y1 = pts.max(0) + 4
    hist, xe, ye = np.histogram2d(pts[:, 0], pts[:, 1], bins=bins, range=[[x0, x1], [y0, y1]])
    kernel = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0  # separable binomial smoothing
    for axis in (0, 1):
        hist = np.apply_along_axis(lambda v: np.convolve(v, kernel, mode="same"), axis, hist)
    if hist.max() <= 0:
        return
    xc, yc = (xe[:-1] + xe[1:]) / 2, (ye[:-1] + ye[1:]) / 2
    ax.contour(xc, yc, hist.T / hist.max(), levels=[0.15, 0.4, 0.75], colors=[color], linewidths=0.9, zorder=4)
