"""Success curves over env steps: one multi-seed curve per variant (mean, min-max band, a thin line per seed)."""

from __future__ import annotations

import functools
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from numpy.typing import ArrayLike

from sb3_shiro.envs.blocks import block_outcomes
from sb3_shiro.plotting import style
from sb3_shiro.plotting.maze import maze_geometry
from sb3_shiro.plotting.run_logs import Run, goal_order
from sb3_shiro.plotting.style import goal_text, legend_below, short_steps, steps_axis, steps_list, variant_colors


@dataclass(frozen=True)
class SeedBand:
    """A multi-seed curve: its mean and min-max at the steps every seed was evaluated at."""

    steps: np.ndarray  # the steps all runs share (each run's own steps beyond them are drawn thin only)
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: tuple[int, ...]  # one per run, all distinct
    ends: tuple[int, ...]  # each run's last step


def align_seeds(
    steps_per_run: Sequence[ArrayLike],
    values_per_run: Sequence[ArrayLike],
    seeds: Sequence[int],
    names: Sequence[str] | None = None,
) -> SeedBand:
    """The mean and min-max over runs (one per seed) of a quantity evaluated at each run's own steps, on
    the steps they share.

    Refused (ValueError naming the runs): two runs of one seed (a mean over seeds counts each seed once),
    and runs on different grids (a step inside one run's span that another run was evaluated at and it was
    not: averaging them step by step would mix steps). Runs of different lengths on one grid are fine: the
    mean covers the steps all runs reached, so that it is over every seed wherever it is drawn.

    :param steps_per_run: each run's evaluation steps, strictly increasing
    :param values_per_run: each run's values at its steps (NaN where it has none: the mean has a gap there)
    :param seeds: each run's seed
    :param names: each run's name for the error messages (default ``seed N``)
    """
    names = [f"seed {s}" for s in seeds] if names is None else list(names)
    if not len(steps_per_run) == len(values_per_run) == len(seeds) == len(names):
        raise ValueError(
            f"one steps array, values array, seed and name per run: got {len(steps_per_run)} steps, "
            f"{len(values_per_run)} values, {len(seeds)} seeds and {len(names)} names"
        )
    if not steps_per_run:
        raise ValueError("no runs to draw")
    steps, values = [], []
    for name, s, v in zip(names, steps_per_run, values_per_run):
        s, v = np.asarray(s), np.asarray(v, dtype=np.float64)
        if s.ndim != 1 or s.shape != v.shape or len(s) == 0:
            raise ValueError(f"{name}: steps {s.shape} and values {v.shape} must be 1-D, non-empty and of one length")
        if not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
            raise ValueError(f"{name}: its steps must be finite and strictly increasing, got {steps_list(s, 8)}")
        steps.append(s)
        values.append(v)
    by_seed: dict[int, list[str]] = defaultdict(list)
    for name, seed in zip(names, seeds):
        by_seed[int(seed)].append(name)
    repeated = [f"seed {seed}: {', '.join(runs)}" for seed, runs in by_seed.items() if len(runs) > 1]
    if repeated:
        raise ValueError(
            "more than one run of a seed, and a mean over seeds counts each seed once ("
            + "; ".join(repeated)
            + "): draw them from separate folders, or move one away"
        )
    every = np.unique(np.concatenate(steps))
    gaps = []
    for name, s in zip(names, steps):
        missing = np.setdiff1d(every[(every >= s[0]) & (every <= s[-1])], s)
        if missing.size:
            gaps.append(f"{name} has none at {steps_list(missing)}")
    if gaps:
        raise ValueError(
            "runs evaluated at different steps cannot be averaged step by step (the others were evaluated "
            "there): " + "; ".join(gaps)
        )
    shared = functools.reduce(np.intersect1d, steps)
    if not shared.size:
        spans = ", ".join(f"{name} {int(s[0]):,}-{int(s[-1]):,}" for name, s in zip(names, steps))
        raise ValueError(f"no step at which every run was evaluated: {spans}")
    stacked = np.stack([v[np.isin(s, shared)] for s, v in zip(steps, values)])
    return SeedBand(
        shared,
        stacked.mean(0),
        stacked.min(0),
        stacked.max(0),
        tuple(int(s) for s in seeds),
        tuple(int(s[-1]) for s in steps),
    )


def point_marker(steps: np.ndarray) -> str | None:
    """A curve's marker: a dot where it has a single evaluation, which a line alone does not draw; none otherwise."""
    return "o" if len(steps) == 1 else None


def draw_seed_curves(
    ax: Axes,
    steps_per_run: Sequence[ArrayLike],
    values_per_run: Sequence[ArrayLike],
    seeds: Sequence[int],
    label: str,
    color=None,
    names: Sequence[str] | None = None,
) -> SeedBand:
    """One multi-seed curve in the paper's style, from arrays: the mean over seeds (thick, labelled with the
    number of seeds) with min-max shading, over the steps every run was evaluated at, and one thin line per
    run at its own steps (so a longer run shows beyond where the mean stops).

    What :func:`align_seeds` refuses (repeated seeds, different grids) raises its ValueError. Where runs end
    at different steps the label says up to where the mean goes: ``hiro (5 seeds; mean to 300k)``.

    :param ax: the axes to draw on
    :param steps_per_run: each run's evaluation steps, strictly increasing
    :param values_per_run: each run's values at its steps (a success rate, for instance)
    :param seeds: each run's seed
    :param label: the curve's legend label, to which the number of seeds is appended
    :param color: the curve's colour (default: the axes' next one)
    :param names: each run's name for error messages (default ``seed N``)
    :return: what was drawn, as numbers
    """
    band = align_seeds(steps_per_run, values_per_run, seeds, names)
    n = len(band.seeds)
    text = f"{label} ({n} seed{'s' if n > 1 else ''}"
    if n > 1 and len(set(band.ends)) > 1:
        text += f"; mean to {short_steps(band.steps[-1])}"
    marker = point_marker(band.steps)
    (line,) = ax.plot(band.steps, band.mean, color=color, lw=2.0 if n > 1 else 1.5, marker=marker, label=text + ")", zorder=3)
    if n > 1:
        color = line.get_color()
        ax.fill_between(band.steps, band.low, band.high, color=color, alpha=0.18, lw=0, zorder=1)
        for s, v in zip(steps_per_run, values_per_run):
            ax.plot(s, v, color=color, lw=0.7, alpha=0.55, zorder=2)
    return band


def _success_axes(ax: Axes, title: str) -> None:
    """Title, step axis and a success-rate axis from 0 to 1."""
    ax.set_title(title, fontsize=10)
    steps_axis(ax)
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)


def _draw_runs(ax: Axes, members: list[Run], values: Callable[[Run], np.ndarray], label: str, color) -> SeedBand:
    """:func:`draw_seed_curves` for run folders: their steps, ``values(run)``, seeds and paths."""
    return draw_seed_curves(
        ax,
        [m.timesteps for m in members],
        [values(m) for m in members],
        [m.seed for m in members],
        label,
        color,
        names=[m.path for m in members],
    )


def _success_title(env_id: str, members: list[Run]) -> str:
    """The overall success panel's title: the mean over the goals where every run was evaluated on the same."""
    goals = goal_order(members)
    if goals and all(r.goals is not None and [tuple(g) for g in r.goals.tolist()] == goals for r in members):
        return f"{env_id}: success rate, mean over goals {', '.join(goal_text(g) for g in goals)}"
    if any(r.goals is not None for r in members):
        return f"{env_id}: success over all evaluation episodes"
    return f"{env_id}: success rate"


def plot_success(runs: list[Run], out: str) -> str:
    """Success rate (over all evaluation episodes: the mean over goals where runs were evaluated on several)
    against env steps, per env a panel, per variant a multi-seed curve (:func:`draw_seed_curves`)."""
    missing = [r.path for r in runs if not r.has_successes]
    if missing:
        raise ValueError(f"no success records in {', '.join(missing)}: leave them out (plot_all does, and says so)")
    colors = variant_colors(runs)
    envs = sorted({r.env_id for r in runs})
    fig, axes = plt.subplots(1, len(envs), figsize=(5.2 * len(envs), 3.6), squeeze=False)
    for ax, env_id in zip(axes[0], envs):
        members = [r for r in runs if r.env_id == env_id]
        for variant in sorted({r.variant for r in members}):
            group = [r for r in members if r.variant == variant]
            _draw_runs(ax, group, lambda m: m.success_rate, variant, colors[(env_id, variant)])
        _success_axes(ax, _success_title(env_id, members))
    fig.tight_layout()
    legend_below(fig, axes[0], runs, ncol=min(len({r.variant for r in runs}), 2))
    return style.save_figure(fig, out, "success_rate.png")


def plot_success_by_goal(runs: list[Run], out: str) -> list[str]:
    """Per env whose runs were evaluated on several goals: one panel per goal in the order evaluated
    (:func:`goal_order`), one multi-seed success curve per variant; ``success_by_goal_ENV.png``."""
    colors = variant_colors(runs)
    paths = []
    for env_id in sorted({r.env_id for r in runs if r.goals is not None}):
        members = [r for r in runs if r.env_id == env_id and r.goals is not None]
        goals = goal_order(members)
        fig, axes = plt.subplots(1, len(goals), figsize=(4.4 * len(goals), 3.6), squeeze=False)
        for ax, goal in zip(axes[0], goals):
            for variant in sorted({r.variant for r in members}):
                having = [r for r in members if r.variant == variant and goal in [tuple(g) for g in r.goals.tolist()]]
                if having:
                    col = {id(r): [tuple(g) for g in r.goals.tolist()].index(goal) for r in having}
                    _draw_runs(
                        ax, having, lambda m, col=col: m.success_by_goal()[:, col[id(m)]], variant, colors[(env_id, variant)]
                    )
            _success_axes(ax, f"goal {goal_text(goal)}")
        fig.suptitle(f"{env_id}: success rate per evaluation goal", fontsize=11)
        fig.tight_layout()
        legend_below(fig, axes[0], members, ncol=min(len({r.variant for r in members}), 3))
        paths.append(style.save_figure(fig, out, f"success_by_goal_{env_id}.png"))
    return paths


#: Line styles of the block rules after the first (the first, the primary measure, is solid).
RULE_STYLES = ("--", ":", "-.")


def block_measures(run: Run) -> dict[str, np.ndarray]:
    """Per evaluation of ``run``, the share of its episodes whose first movable block ended meeting each of its env's
    block rules (``{rule name: (n_evals,)}``, in the rules' order; empty for a run without block positions)."""
    geometry = maze_geometry(run.env_id)
    if run.final_block_xyz is None or not geometry.block_rules:
        return {}
    outcomes = block_outcomes(geometry.block_rules, geometry.block_starts[0], run.final_block_xyz)
    return {name: np.nanmean(v, axis=1) for name, v in outcomes.items()}


def plot_block_story(runs: list[Run], out: str) -> list[str]:
    """Per env with a movable block: success over steps (a multi-seed curve per variant) above the block's story,
    the share of evaluation episodes whose block ended out of the way (the env's first block rule, solid, a
    multi-seed curve) and meeting its other rules (dashed, dotted: mean over seeds); ``block_ENV.png``."""
    colors = variant_colors(runs)
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
        members = [r for r in runs if r.env_id == env_id and block_measures(r)]
        if not members:
            continue
        rules = maze_geometry(env_id).block_rules
        fig, (ax, ax_block) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True, gridspec_kw=dict(height_ratios=[3, 2]))
        for variant in sorted({r.variant for r in members}):
            group = [r for r in members if r.variant == variant]
            color = colors[(env_id, variant)]
            _draw_runs(ax, group, lambda m: m.success_rate, variant, color)
            measures = [block_measures(r) for r in group]
            draw_seed_curves(
                ax_block, [r.timesteps for r in group], [m[rules[0].name] for m in measures], [r.seed for r in group],
                variant, color, names=[r.path for r in group],
            )  # fmt: skip
            for rule, line_style in zip(rules[1:], RULE_STYLES):
                band = align_seeds([r.timesteps for r in group], [m[rule.name] for m in measures], [r.seed for r in group])
                ax_block.plot(
                    band.steps, band.mean, color=color, ls=line_style, lw=1.1, marker=point_marker(band.steps), mfc="none"
                )
        _success_axes(ax, _success_title(env_id, members))
        ax.set_xlabel("")
        ax.grid(alpha=0.3)
        ax_block.set_title(f"the block: {rules[0].name}, {rules[0].meaning}", fontsize=8)
        ax_block.set_ylabel("share of episodes", fontsize=9)
        ax_block.set_ylim(-0.02, 1.02)
        ax_block.grid(alpha=0.3)
        steps_axis(ax_block)
        key = [Line2D([], [], color="0.3", lw=1.5, label=f"{rules[0].name} (solid)")]
        key += [
            Line2D([], [], color="0.3", ls=line_style, lw=1.1, label=f"{rule.name}: {rule.meaning}")
            for rule, line_style in zip(rules[1:], RULE_STYLES)
        ]
        fig.tight_layout()
        legend_below(fig, [ax], members, ncol=2)
        fig.legend(handles=key, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=1, fontsize=7, frameon=False)
        paths.append(style.save_figure(fig, out, f"block_{env_id}.png"))
    return paths
