"""Where episodes end and which subgoals the high level picks, over the maze (the paper's position figures)."""

from __future__ import annotations

from collections import defaultdict

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from sb3_shiro.plotting import style
from sb3_shiro.plotting.maze import BLOCK_FINAL_STYLE, BLOCK_START_STYLE, CHASM_STYLE, draw_goal, draw_walls, maze_geometry
from sb3_shiro.plotting.run_logs import Run, episodes_per_goal
from sb3_shiro.plotting.style import goal_text, short_steps


def _episode_groups(run: Run) -> list[tuple[tuple[float, ...] | None, slice]]:
    """(goal, episode slice) per evaluation goal of ``run`` (one group, goal None, when it has none)."""
    if run.goals is None:
        return [(None, slice(None))]
    n = episodes_per_goal(run.path, "final_xy", run.final_xy.shape[1], len(run.goals))
    return [(tuple(float(v) for v in goal), slice(j * n, (j + 1) * n)) for j, goal in enumerate(run.goals)]


def _evaluation_index(run: Run, step: int | None) -> int | None:
    """The index of ``run``'s evaluation at ``step`` (None: its last one); None where it has none there."""
    if step is None:
        return len(run.timesteps) - 1 if len(run.timesteps) else None
    at = np.flatnonzero(run.timesteps == step)
    return int(at[0]) if at.size else None


def _position_points(runs: list[Run], which: str, step: int | None = None) -> dict[tuple[float, ...] | None, np.ndarray]:
    """The finite (x, y) points of each run's evaluation at ``step`` (None: its last) per goal, pooled over ``runs``:
    final positions (``which="final"``) or high-level subgoals (``"subgoals"``)."""
    points: dict[tuple[float, ...] | None, list[np.ndarray]] = defaultdict(list)
    for r in runs:
        k = _evaluation_index(r, step)
        if k is None:
            continue
        chosen = r.final_xy[k] if which == "final" else r.subgoals_xy[k]
        for goal, episodes in _episode_groups(r):
            pts = chosen[episodes].reshape(-1, 2)
            points[goal].append(pts[np.all(np.isfinite(pts), axis=1)])
    return {goal: np.concatenate(p) for goal, p in points.items()}


def _block_points(runs: list[Run], step: int | None = None) -> np.ndarray:
    """The movable blocks' final (x, y) in each run's evaluation at ``step`` (None: its last), pooled: ``(n, 2)``."""
    pts = [
        r.final_block_xyz[k].reshape(-1, 3)[:, :2]
        for r in runs
        if r.final_block_xyz is not None and (k := _evaluation_index(r, step)) is not None
    ]
    pts = np.concatenate(pts) if pts else np.zeros((0, 2))
    return pts[np.all(np.isfinite(pts), axis=1)]


def _last_steps_text(runs: list[Run]) -> str:
    """At which step the drawn evaluation was: ``at 1.5M``, or ``at 1.2M-1.5M`` when the seeds' last differ."""
    ends = sorted({int(r.timesteps[-1]) for r in runs})
    return f"at {short_steps(ends[0])}" + (f"-{short_steps(ends[-1])}" if len(ends) > 1 else "")


def _goal_colors(goals: list) -> dict:
    cmap = plt.get_cmap("tab10")
    return {goal: cmap(j % 10) for j, goal in enumerate(goals)}


def _draw_panel(ax: Axes, env_id: str, which: str, points: dict, color: dict, blocks: np.ndarray, title: str) -> None:
    """One position panel: the maze (walls, chasms, the blocks' start), the points per goal (final positions with
    their density contours), the blocks' final positions, each goal's success circle, x / y labels."""
    geometry = maze_geometry(env_id)
    draw_walls(ax, env_id, mark_goal=False)
    for goal, pts in points.items():
        ax.scatter(pts[:, 0], pts[:, 1], s=12, alpha=0.6, color=color[goal], zorder=3)
        if which == "final":
            _density_contour(ax, pts, color[goal])
        target = geometry.goal if goal is None else goal
        if target is not None:
            draw_goal(ax, target, color[goal], geometry.success_radius)
    if len(blocks):
        ax.scatter(blocks[:, 0], blocks[:, 1], zorder=4, **BLOCK_FINAL_STYLE)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x", fontsize=8)
    ax.set_ylabel("y", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.autoscale()


def _legend(fig, env_id: str, which: str, goals: list, color: dict, blocks: bool) -> None:
    """The position figures' legend below the panels: the goals' colours, the goal, its success circle, the
    density contours, and the maze's chasms and blocks where it has them."""
    geometry = maze_geometry(env_id)
    what = "final positions" if which == "final" else "subgoals (x, y)"
    handles = [
        Line2D([], [], ls="", marker="o", color=color[goal], label=what if goal is None else f"goal {goal_text(goal)}")
        for goal in goals
    ]
    handles.append(Line2D([], [], ls="", marker="*", markersize=11, color="0.7", markeredgecolor="k", label="goal"))
    if geometry.success_radius is not None:
        handles.append(Line2D([], [], ls="--", color="0.3", label=f"success: within {geometry.success_radius:g} of the goal"))
    if which == "final":
        handles.append(Line2D([], [], lw=1.0, color="0.3", label="density of final positions, per goal"))
    if geometry.chasms:
        handles.append(Patch(**CHASM_STYLE, label="chasm"))
    if geometry.blocks:
        handles.append(Patch(**BLOCK_START_STYLE, label="movable block at its start"))
    if blocks:
        marker = {k: v for k, v in BLOCK_FINAL_STYLE.items() if k not in ("s", "edgecolors", "linewidths")}
        handles.append(Line2D([], [], ls="", markeredgecolor="darkred", label="block at the episode's end", **marker))
    fig.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=min(len(handles), 3), fontsize=8, frameon=False
    )


def plot_positions(runs: list[Run], out: str, which: str = "final") -> list[str]:
    """Final positions (``which="final"``, with density contours per goal, and the movable blocks' final positions
    where the env has one) or high-level subgoals (``"subgoals"``) of the last evaluation of each run, over the
    maze (walls, chasms, the blocks' start): one figure per env, one panel per variant (its seeds pooled), one
    colour per evaluation goal, each goal's success circle (the env's success radius), the legend outside the
    maze. Variants without a point (flat runs have no subgoals) get no panel, an env without any no figure."""
    if which not in ("final", "subgoals"):
        raise ValueError(f"which must be 'final' or 'subgoals', got {which!r}")
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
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
        color = _goal_colors(goals)
        cols = min(len(panels), 3)
        rows = -(-len(panels) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * rows), squeeze=False)
        for ax in axes.flat[len(panels) :]:
            ax.remove()
        any_blocks = False
        for ax, (variant, members, points) in zip(axes.flat, panels):
            blocks = _block_points(members) if which == "final" else np.zeros((0, 2))
            any_blocks |= len(blocks) > 0
            n = len({r.seed for r in members})
            title = f"{variant} ({n} seed{'s' if n > 1 else ''}): {what}\nlast evaluation {_last_steps_text(members)}"
            _draw_panel(ax, env_id, which, points, color, blocks, title)
        fig.tight_layout()
        _legend(fig, env_id, which, goals, color, any_blocks)
        paths.append(style.save_figure(fig, out, f"{which}_xy_{env_id}.png"))
    return paths


def stage_steps(runs: list[Run], stages: int = 4) -> list[int]:
    """Up to ``stages`` evaluation steps that every run in ``runs`` was evaluated at, spread over the span they share
    (a quarter, half, three quarters and all of it, for four): where the position figures look in on training."""
    shared = None
    for r in runs:
        shared = set(r.timesteps.tolist()) if shared is None else shared & set(r.timesteps.tolist())
    steps = np.array(sorted(shared or ()), dtype=np.int64)
    if not len(steps):
        return []
    picks = [steps[max(0, int(np.ceil(len(steps) * (k + 1) / stages)) - 1)] for k in range(stages)]
    return [int(s) for s in dict.fromkeys(picks)]


def plot_position_stages(runs: list[Run], out: str, stages: int = 4) -> list[str]:
    """The paper's final-position picture at several stages of training: per env, a row per variant (its seeds
    pooled) and a column per stage (:func:`stage_steps`), each panel the ant's final positions (scatter and density
    contours, a colour per goal) over the maze (walls, chasms, the blocks' start), the blocks' final positions and
    each goal's success circle; ``stages_ENV.png``. Envs whose runs recorded no final positions get none."""
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
        members = [r for r in runs if r.env_id == env_id and r.final_xy.shape[1]]
        steps = stage_steps(members, stages)
        if not steps:
            continue
        variants = sorted({r.variant for r in members})
        goals = list(dict.fromkeys(goal for r in members for goal, _ in _episode_groups(r)))
        color = _goal_colors(goals)
        fig, axes = plt.subplots(len(variants), len(steps), figsize=(3.3 * len(steps), 3.5 * len(variants)), squeeze=False)
        any_blocks = False
        for row, variant in zip(axes, variants):
            group = [r for r in members if r.variant == variant]
            n = len({r.seed for r in group})
            for ax, step in zip(row, steps):
                blocks = _block_points(group, step)
                any_blocks |= len(blocks) > 0
                title = f"{variant} ({n} seed{'s' if n > 1 else ''})\nat {short_steps(step)} steps"
                _draw_panel(ax, env_id, "final", _position_points(group, "final", step), color, blocks, title)
        fig.suptitle(f"{env_id}: final positions of the evaluation episodes over training", fontsize=10)
        fig.tight_layout(h_pad=2.0)  # room between a row's x labels and the next row's two-line titles
        _legend(fig, env_id, "final", goals, color, any_blocks)
        paths.append(style.save_figure(fig, out, f"stages_{env_id}.png"))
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
