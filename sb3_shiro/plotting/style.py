"""What every figure shares: saving, step and goal labels, colours per variant and run, the legend below."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from sb3_shiro.plotting.run_logs import Run


def save_figure(fig, out: str, name: str, dpi: int = 120) -> str:
    """Write ``out/name`` (cropped to what is drawn, legends outside the axes included) and close the
    figure; returns the path."""
    path = os.path.join(out, name)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def short_steps(step: float) -> str:
    """A step count as the axes write it: ``300k``, ``1.5M``."""
    from matplotlib.ticker import EngFormatter

    return EngFormatter(sep="")(step)


def steps_list(steps: np.ndarray, most: int = 4) -> str:
    """Steps for a message: ``2,000, 6,000 (and 3 more)``."""
    shown = ", ".join(f"{int(s):,}" for s in steps[:most])
    return shown + (f" (and {len(steps) - most} more)" if len(steps) > most else "")


def steps_axis(ax: Axes, fontsize: float | None = None) -> None:
    """An env-steps x axis with short tick labels (``200k``, ``1.5M``), which stay apart at millions of steps."""
    from matplotlib.ticker import EngFormatter

    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_xlabel("environment steps", fontsize=fontsize)


#: The legend's title on the success figures: what a curve's parts are.
SEED_CURVE_KEY = "mean over seeds, shaded: min-max, thin: each seed"


def legend_below(fig, axes, runs: Sequence[Run], ncol: int | None = None) -> None:
    """One legend for ``axes`` (their labelled lines, each label once) below the figure's panels, titled with
    what a curve's parts are where a variant of ``runs`` has several seeds."""
    handles: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    if handles:
        fig.legend(
            handles.values(),
            handles.keys(),
            loc="upper center",
            bbox_to_anchor=(0.5, 0.0),
            ncol=ncol or min(len(handles), 3),
            fontsize=8,
            title=SEED_CURVE_KEY if max(Counter((r.env_id, r.variant) for r in runs).values()) > 1 else None,
            title_fontsize=8,
            frameon=False,
        )


def variant_colors(runs: list[Run]) -> dict[tuple[str, str], Any]:
    """One colour per (env, variant), the same in the overall and the per-goal figure."""
    cmap = plt.get_cmap("tab10")
    colors = {}
    for env_id in sorted({r.env_id for r in runs}):
        for i, variant in enumerate(sorted({r.variant for r in runs if r.env_id == env_id})):
            colors[(env_id, variant)] = cmap(i % 10)
    return colors


def goal_text(goal: Sequence[float]) -> str:
    """``(16, 0)``."""
    return f"({', '.join(f'{float(v):g}' for v in goal)})"


def run_colors(runs: Sequence[Run]) -> list:
    """One colour per run: its variant's hue (as on the success figures), a shade of it per seed, so that
    the arms read apart and each run's lines match across panels."""
    from matplotlib.colors import to_rgb

    variant_color = variant_colors(list(runs))
    colors = []
    for r in runs:
        group = sorted({m.seed for m in runs if (m.env_id, m.variant) == (r.env_id, r.variant)})
        # from darker to lighter than the hue: a share of black or white mixed in
        t = group.index(r.seed) / (len(group) - 1) - 0.5 if len(group) > 1 else 0.0
        base = np.array(to_rgb(variant_color[(r.env_id, r.variant)]))
        colors.append(tuple(base * (1 + 0.9 * t) if t < 0 else base + (1 - base) * 0.9 * t))
    return colors
