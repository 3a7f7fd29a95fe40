"""The appendix panels from ``progress.csv``: KL, temperatures, losses, subgoal distance and progress."""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from sb3_shiro.plotting import style
from sb3_shiro.plotting.run_logs import Run, progress_path, read_progress
from sb3_shiro.plotting.style import run_colors, steps_axis


class Panel(NamedTuple):
    """One diagnostics panel: its title, y label, and the ``progress.csv`` columns it draws (each with what
    its line style stands for, empty where the panel has one column)."""

    title: str
    ylabel: str
    columns: tuple[tuple[str, str], ...]


#: The appendix panels; a panel no run logged a column of is left out.
DIAGNOSTICS = (
    Panel("low-level KL between updates", "KL", (("train/low_kl", "per update"), ("train/low_kl_probe", "probe batch"))),
    Panel("low-level KL multiplier (constrained runs)", "multiplier", (("train/low_kl_multiplier", ""),)),
    Panel("temperatures", "entropy coefficient", (("train/high_ent_coef", "high level"), ("train/low_ent_coef", "low level"))),
    Panel("low-level policy loss", "loss", (("train/low_actor_loss", ""),)),
    Panel("high-level Q loss", "loss", (("train/high_critic_loss", ""),)),
    Panel("distance to subgoal", "distance", (("rollout/subgoal_dist", ""),)),
    Panel(
        "subgoal progress",
        "share of the distance closed",
        (("rollout/subgoal_progress", "all dims"), ("rollout/subgoal_progress_xy", "x, y")),
    ),
)


#: Columns drawn on a log axis (where every value drawn is positive): KLs of constrained and unconstrained
#: runs differ by orders of magnitude.
LOG_SCALE_COLUMNS = frozenset({"train/low_kl", "train/low_kl_probe", "train/low_kl_multiplier"})


#: Line styles of a panel's first, second, ... column (the colour is the run's).
COLUMN_STYLES = ("-", "--", ":")


#: The most diagnostics panels a row: read at README width.
DIAGNOSTICS_COLUMNS = 3


def diagnostics_columns(n_panels: int) -> int:
    """Panels a row for ``n_panels`` diagnostics panels: up to ``DIAGNOSTICS_COLUMNS``, four as 2 x 2."""
    return 2 if n_panels == 4 else min(n_panels, DIAGNOSTICS_COLUMNS)


def _log_axis(ax: Axes) -> None:
    """A log y axis with short labels (``0.02``, ``1e-05``): the decades, and 2 and 5 of each where the
    axis spans under two decades (else a short one shows a single label)."""
    from matplotlib.ticker import FuncFormatter

    ax.set_yscale("log")
    low, high = ax.get_ylim()
    few = np.log10(high / low) < 2

    def minor(value: float, _pos) -> str:
        mantissa = round(value / 10 ** np.floor(np.log10(value)))
        return f"{value:.2g}" if few and mantissa in (2, 5) else ""

    ax.yaxis.set_major_formatter(FuncFormatter(lambda value, _pos: f"{value:.2g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))


def _row_major(handles: list, ncol: int) -> list:
    """``handles`` reordered so that a legend of ``ncol`` columns (filled column by column) reads row by row."""
    nrow = -(-len(handles) // ncol)
    grid = [handles[i * ncol : (i + 1) * ncol] for i in range(nrow)]
    return [row[c] for c in range(ncol) for row in grid if c < len(row)]


def _logged(cols: dict[str, np.ndarray], key: str) -> bool:
    """Whether ``progress.csv``'s columns hold a finite value of ``key`` at a known step."""
    steps = cols.get("time/total_timesteps")
    return steps is not None and key in cols and bool((np.isfinite(cols[key]) & np.isfinite(steps)).any())


def plot_diagnostics(runs: list[Run], out: str) -> list[str]:
    """The appendix panels (KL, temperatures, losses, subgoal distance) against env steps, per env a grid of
    :func:`diagnostics_columns` panels a row: only the panels some run logged, one colour per run (the same
    in every panel), a line style per column where a panel has several; no figure where no run has a
    ``progress.csv`` (or ``progress.csv.gz``)."""
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
        logs = []
        for r in runs:
            path = progress_path(r.path)
            if r.env_id == env_id and path is not None:
                cols = read_progress(path)
                if any(_logged(cols, key) for panel in DIAGNOSTICS for key, _ in panel.columns):
                    logs.append((r, cols))
        panels = [p for p in DIAGNOSTICS if any(_logged(cols, key) for _, cols in logs for key, _ in p.columns)]
        if not panels:
            continue
        ncols = diagnostics_columns(len(panels))
        nrows = -(-len(panels) // ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 2.7 * nrows), squeeze=False)
        for ax in axes.flat[len(panels) :]:
            ax.remove()
        colors = run_colors([r for r, _ in logs])
        for ax, panel in zip(axes.flat, panels):
            ax.set_title(panel.title, fontsize=9)
            styles = {}
            for color, (_, cols) in zip(colors, logs):
                for (key, what), line_style in zip(panel.columns, COLUMN_STYLES):
                    if _logged(cols, key):
                        ok = np.isfinite(cols[key]) & np.isfinite(cols["time/total_timesteps"])
                        ax.plot(cols["time/total_timesteps"][ok], cols[key][ok], color=color, ls=line_style, lw=1)
                        styles[what] = line_style
            if any(k in LOG_SCALE_COLUMNS for k, _ in panel.columns) and all((ln.get_ydata() > 0).all() for ln in ax.lines):
                _log_axis(ax)
            if len(panel.columns) > 1:  # which line style is which column
                ax.legend(handles=[Line2D([], [], color="0.3", ls=s, label=w) for w, s in styles.items()], fontsize=7)
            ax.set_ylabel(panel.ylabel, fontsize=8)
            ax.tick_params(which="both", labelsize=7)
            steps_axis(ax, fontsize=8)
        fig.tight_layout()
        handles = [Line2D([], [], color=c, lw=2, label=f"{r.variant} seed {r.seed}") for c, (r, _) in zip(colors, logs)]
        ncol = min(max(Counter(r.variant for r, _ in logs).values()), 5)  # a row per variant, where it has at most 5 runs
        fig.legend(
            handles=_row_major(handles, ncol),
            loc="upper center",
            bbox_to_anchor=(0.5, 0.0),
            ncol=ncol,
            fontsize=8,
            frameon=False,
        )
        paths.append(style.save_figure(fig, out, f"diagnostics_{env_id}.png", dpi=110))
    return paths
