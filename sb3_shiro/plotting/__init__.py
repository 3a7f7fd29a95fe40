"""The paper's figures, drawn from run folders alone: ours (``config.json`` + ``evaluations.npz``) and rl-zoo3's
(``evaluations.npz`` of SB3's EvalCallback + ``ENV/args.yml`` and ``ENV/config.yml``).

:func:`draw_seed_curves` draws one multi-seed curve from plain arrays (mean, min-max band, a thin line per
seed), for results that exist only as tables; :func:`plot_all` draws every figure of ``sb3-shiro plot``. The
figures live by kind: ``curves`` (success over steps), ``positions`` (final positions and subgoals over the maze),
``diagnostics`` (``progress.csv``'s panels), with what they share in ``style``, ``maze`` and ``run_logs``.
"""

from __future__ import annotations

import os
import sys

from sb3_shiro.plotting.curves import (
    SeedBand,
    align_seeds,
    block_measures,
    draw_seed_curves,
    plot_block_story,
    plot_success,
    plot_success_by_goal,
)
from sb3_shiro.plotting.diagnostics import DIAGNOSTICS, Panel, diagnostics_columns, plot_diagnostics
from sb3_shiro.plotting.maze import MazeGeometry, draw_goal, draw_walls, maze_geometry
from sb3_shiro.plotting.positions import plot_position_stages, plot_positions, stage_steps
from sb3_shiro.plotting.run_logs import (
    CONFIG_KEYS,
    Folders,
    Run,
    as_folders,
    find_runs,
    goal_order,
    progress_path,
    read_progress,
    run_label,
    zoo_variant_label,
)
from sb3_shiro.plotting.style import SEED_CURVE_KEY, run_colors, steps_axis

__all__ = [
    "CONFIG_KEYS",
    "DIAGNOSTICS",
    "SEED_CURVE_KEY",
    "Folders",
    "MazeGeometry",
    "Panel",
    "Run",
    "SeedBand",
    "align_seeds",
    "block_measures",
    "diagnostics_columns",
    "draw_goal",
    "draw_seed_curves",
    "draw_walls",
    "find_runs",
    "goal_order",
    "maze_geometry",
    "plot_all",
    "plot_block_story",
    "plot_diagnostics",
    "plot_position_stages",
    "plot_positions",
    "plot_success",
    "plot_success_by_goal",
    "progress_path",
    "read_progress",
    "run_colors",
    "run_label",
    "stage_steps",
    "steps_axis",
    "zoo_variant_label",
]


def plot_all(dirs: Folders, out: str | None = None) -> list[str]:
    """Every figure for the runs under ``dirs`` (one folder, or several); written to ``out`` (default: the first
    dir). Runs without success records are left out of the success figures, with a note on stderr naming them."""
    dirs = as_folders(dirs)
    runs = find_runs(dirs)
    out = out or dirs[0]
    os.makedirs(out, exist_ok=True)
    scored = [r for r in runs if r.has_successes]
    if len(scored) < len(runs):
        unscored = [r.path for r in runs if not r.has_successes]
        print(
            f"note: {len(unscored)} run(s) have no success records (their env reports no is_success) and are left "
            f"out of the success figures: {', '.join(unscored)}",
            file=sys.stderr,
        )
    return [
        *([plot_success(scored, out)] if scored else []),
        *plot_success_by_goal(scored, out),
        *plot_block_story(scored, out),
        *plot_positions(runs, out, "final"),
        *plot_position_stages(runs, out),
        *plot_positions(runs, out, "subgoals"),
        *plot_diagnostics(runs, out),
    ]
