"""The paper's figures, drawn from run folders alone: ours (``config.json`` + ``evaluations.npz``) and rl-zoo3's
(``evaluations.npz`` of SB3's EvalCallback + ``ENV/args.yml`` and ``ENV/config.yml``).

:func:`draw_seed_curves` draws one multi-seed curve from plain arrays (mean, min-max band, a thin line per
seed), for results that exist only as tables; :func:`plot_all` draws every figure of ``sb3-shiro plot``.
"""

from __future__ import annotations

import functools
import json
import os
import sys
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle
from numpy.typing import ArrayLike

from sb3_shiro.common.run_files import CONFIG_FILE, EVALUATIONS_FILE, PROGRESS_FILE


@dataclass
class Run:
    """One training run's evaluations."""

    path: str
    env_id: str
    variant: str  # the preset, with the run's low-level overrides appended (``run_label``)
    seed: int
    timesteps: np.ndarray
    success_rate: np.ndarray
    final_xy: np.ndarray  # (n_evals, episodes, 2)
    subgoals_xy: np.ndarray  # (n_evals, episodes, decisions, 2)
    successes: np.ndarray | None = None  # (n_evals, episodes), goal-major when ``goals`` is set
    goals: np.ndarray | None = None  # (n_goals, goal_dim): the evaluation goals, None: the env's own

    def success_by_goal(self) -> np.ndarray:
        """``(n_evals, n_goals)`` success rates, one column per evaluation goal."""
        if self.goals is None or self.successes is None:
            raise ValueError(f"{self.path}: its evaluations.npz has no per-goal evaluations")
        per_goal = _episodes_per_goal(self.path, "successes", self.successes.shape[1], len(self.goals))
        return self.successes.reshape(len(self.successes), len(self.goals), per_goal).mean(-1)

    @property
    def has_successes(self) -> bool:
        """Whether the run recorded successes (a zoo run whose env reports no ``is_success`` has none)."""
        return self.successes is not None and self.successes.size > 0


def _episodes_per_goal(path: str, what: str, n_episodes: int, n_goals: int) -> int:
    """Episodes per goal of a goal-major array of ``n_episodes`` episodes an evaluation; ValueError naming the
    run folder where they do not split evenly over its ``n_goals`` goals (each goal has as many episodes)."""
    if n_goals < 1 or n_episodes % n_goals:
        raise ValueError(
            f"{path}: evaluations.npz holds {n_episodes} episodes an evaluation in {what!r}, which do not split "
            f"evenly over its {n_goals} goals"
        )
    return n_episodes // n_goals


def run_label(config: dict) -> str:
    """The run's variant and the low-level settings that set it apart from the preset (temperature, KL
    constraint, x, y zeroed, the stored next subgoal), so that runs of one preset with different settings are
    drawn as different lines."""
    parts = [config["variant"]]
    if config.get("low_ent_coef") is not None:
        parts.append(f"alpha_low {config['low_ent_coef']}")
    if config.get("low_kl_coef"):
        parts.append(f"KL coef {config['low_kl_coef']:g}")
    if config.get("low_kl_target") is not None:
        parts.append(f"KL <= {config['low_kl_target']:g}")
    if config.get("low_zero_xy"):
        parts.append("x, y zeroed")
    if config.get("low_next_subgoal", "transition") != "transition":
        parts.append(f"next subgoal {config['low_next_subgoal']}")
    return ", ".join(parts)


def zoo_variant_label(config: dict) -> str:
    """A zoo run's variant in the command line's spelling (its ``config.yml``: the preset, ``+high=`` / ``+low=``
    for learner kinds it sets, ``+code`` for ``reference: shiro-code``)."""
    parts = [str(config.get("variant", "shiro-hl-learned"))]
    parts += [f"{level}={config[f'{level}_learner']}" for level in ("high", "low") if config.get(f"{level}_learner")]
    if config.get("reference") == "shiro-code":
        parts.append("code")
    return "+".join(parts)


def _load_yaml(path: str) -> dict:
    """An rl-zoo3 ``args.yml`` / ``config.yml`` (OrderedDict dumps), read without running arbitrary tags."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def ordered(loader, node):
        return dict(pair for item in loader.construct_sequence(node, deep=True) for pair in item)

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    with open(path) as f:
        return yaml.load(f, Loader=Loader) or {}


def _zoo_run_info(root: str, folders: list[str]) -> tuple[str, str, int] | None:
    """``(env, variant, seed)`` of an rl-zoo3 run folder (its ``ENV/args.yml``), or None if it is not one."""
    for name in folders:
        args_path = os.path.join(root, name, "args.yml")
        if os.path.exists(args_path):
            args = _load_yaml(args_path)
            config_path = os.path.join(root, name, "config.yml")
            config = _load_yaml(config_path) if os.path.exists(config_path) else {}
            algo = str(args.get("algo", "zoo"))
            variant = zoo_variant_label(config) if algo == "hsac" else algo
            return str(args.get("env", name)), variant, int(args.get("seed") or 0)
    return None


def _read_run(root: str, env_id: str, variant: str, seed: int) -> Run:
    data = np.load(os.path.join(root, EVALUATIONS_FILE))
    n = len(data["timesteps"])
    # a zoo run whose env reports no ``is_success`` has no successes; neither has it positions or subgoals
    successes = data["successes"].astype(bool) if "successes" in data else None
    rate = successes.mean(axis=1) if successes is not None and successes.size else np.full(n, np.nan)
    final_xy = data["final_xy"] if "final_xy" in data else np.zeros((n, 0, 2))
    subgoals_xy = data["subgoals_xy"] if "subgoals_xy" in data else np.zeros((n, 0, 0, 2))
    if "goals" in data:
        for what, episodes in (("successes", successes), ("final_xy", final_xy), ("subgoals_xy", subgoals_xy)):
            if episodes is not None and episodes.shape[1]:
                _episodes_per_goal(root, what, episodes.shape[1], len(data["goals"]))
    return Run(
        root,
        env_id,
        variant,
        seed,
        data["timesteps"],
        rate,
        final_xy,
        subgoals_xy,
        successes,
        data["goals"] if "goals" in data else None,
    )


#: What a run's ``config.json`` must hold for the figures.
CONFIG_KEYS = ("env", "variant")

Folders = str | os.PathLike | Sequence[str | os.PathLike]


def _folders(dirs: Folders) -> list[str]:
    """``dirs`` as a list of folders: a single str or path is one folder (not its characters)."""
    return [os.fspath(dirs)] if isinstance(dirs, (str, os.PathLike)) else [os.fspath(d) for d in dirs]


def _read_config(path: str) -> dict:
    """A run's ``config.json``; ValueError naming the file where it is not an object with :data:`CONFIG_KEYS`."""
    with open(path) as f:
        cfg = json.load(f)
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: not a run's config (a JSON object), got a {type(cfg).__name__}")
    missing = [key for key in CONFIG_KEYS if key not in cfg]
    if missing:
        raise ValueError(f"{path}: a run's config needs {', '.join(map(repr, missing))}, which it lacks")
    return cfg


def find_runs(dirs: Folders) -> list[Run]:
    """Every run folder under ``dirs`` (one folder, or several): ``config.json`` + ``evaluations.npz`` (ours), or
    ``evaluations.npz`` + ``ENV/args.yml`` (rl-zoo3's, algo ``hsac`` labelled by its variant, others by the algo)."""
    dirs = _folders(dirs)
    runs = []
    for top in dirs:
        if not os.path.isdir(top):
            raise FileNotFoundError(f"{top!r} is not a folder")
        for root, folders, files in os.walk(top):
            if EVALUATIONS_FILE not in files:
                continue
            if CONFIG_FILE in files:
                cfg = _read_config(os.path.join(root, CONFIG_FILE))
                runs.append(_read_run(root, cfg["env"], run_label(cfg), int(cfg.get("seed") or 0)))
            elif (info := _zoo_run_info(root, folders)) is not None:
                runs.append(_read_run(root, *info))
    if not runs:
        raise FileNotFoundError(
            f"no runs (config.json or an rl-zoo3 ENV/args.yml, with evaluations.npz) found under {list(dirs)}"
        )
    return sorted(runs, key=lambda r: (r.env_id, r.variant, r.seed))


class MazeGeometry(NamedTuple):
    """What the position figures draw of an env: its fixed walls, its evaluation goal, its success radius."""

    walls: tuple[tuple[float, float, float, float], ...]  # (x_min, y_min, x_max, y_max) each
    goal: tuple[float, ...] | None  # None: it has no fixed evaluation goal
    success_radius: float | None  # distance to the goal that counts as success (None: the env does not say)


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
            walls = tuple(tuple(float(v) for v in rect) for rect in u.wall_rects())
            return MazeGeometry(walls, tuple(float(v) for v in u.eval_goal), float(u.success_radius))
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


def draw_walls(ax: Axes, env_id: str, mark_goal: bool = True) -> None:
    """The maze's fixed walls as grey rectangles (from the env's own geometry), and its evaluation goal."""
    geometry = maze_geometry(env_id)
    for x0, y0, x1, y1 in geometry.walls:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.6", zorder=0))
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


def _save(fig, out: str, name: str, dpi: int = 120) -> str:
    """Write ``out/name`` (cropped to what is drawn, legends outside the axes included) and close the
    figure; returns the path."""
    path = os.path.join(out, name)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def _short_steps(step: float) -> str:
    """A step count as the axes write it: ``300k``, ``1.5M``."""
    from matplotlib.ticker import EngFormatter

    return EngFormatter(sep="")(step)


def _steps_list(steps: np.ndarray, most: int = 4) -> str:
    """Steps for a message: ``2,000, 6,000 (and 3 more)``."""
    shown = ", ".join(f"{int(s):,}" for s in steps[:most])
    return shown + (f" (and {len(steps) - most} more)" if len(steps) > most else "")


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
            raise ValueError(f"{name}: its steps must be finite and strictly increasing, got {_steps_list(s, 8)}")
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
            gaps.append(f"{name} has none at {_steps_list(missing)}")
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
        text += f"; mean to {_short_steps(band.steps[-1])}"
    (line,) = ax.plot(band.steps, band.mean, color=color, lw=2.0 if n > 1 else 1.5, label=text + ")", zorder=3)
    if n > 1:
        color = line.get_color()
        ax.fill_between(band.steps, band.low, band.high, color=color, alpha=0.18, lw=0, zorder=1)
        for s, v in zip(steps_per_run, values_per_run):
            ax.plot(s, v, color=color, lw=0.7, alpha=0.55, zorder=2)
    return band


def steps_axis(ax: Axes, fontsize: float | None = None) -> None:
    """An env-steps x axis with short tick labels (``200k``, ``1.5M``), which stay apart at millions of steps."""
    from matplotlib.ticker import EngFormatter

    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_xlabel("environment steps", fontsize=fontsize)


def _success_axes(ax: Axes, title: str) -> None:
    """Title, step axis and a success-rate axis from 0 to 1."""
    ax.set_title(title, fontsize=10)
    steps_axis(ax)
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)


#: The legend's title on the success figures: what a curve's parts are.
SEED_CURVE_KEY = "mean over seeds, shaded: min-max, thin: each seed"


def _legend_below(fig, axes, runs: Sequence[Run], ncol: int | None = None) -> None:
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


def _variant_colors(runs: list[Run]) -> dict[tuple[str, str], Any]:
    """One colour per (env, variant), the same in the overall and the per-goal figure."""
    cmap = plt.get_cmap("tab10")
    colors = {}
    for env_id in sorted({r.env_id for r in runs}):
        for i, variant in enumerate(sorted({r.variant for r in runs if r.env_id == env_id})):
            colors[(env_id, variant)] = cmap(i % 10)
    return colors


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


def _goal_text(goal: Sequence[float]) -> str:
    """``(16, 0)``."""
    return f"({', '.join(f'{float(v):g}' for v in goal)})"


def goal_order(runs: Sequence[Run]) -> list[tuple[float, ...]]:
    """The evaluation goals of ``runs`` in the order they were evaluated in (as each run's ``evaluations.npz``
    records them: HIRO's (16, 0), (16, 16), (0, 16) on the U-mazes), each once; runs without goals add none."""
    order: dict[tuple[float, ...], None] = {}
    for r in runs:
        for goal in [] if r.goals is None else r.goals:
            order.setdefault(tuple(float(v) for v in goal), None)
    return list(order)


def _success_title(env_id: str, members: list[Run]) -> str:
    """The overall success panel's title: the mean over the goals where every run was evaluated on the same."""
    goals = goal_order(members)
    if goals and all(r.goals is not None and [tuple(g) for g in r.goals.tolist()] == goals for r in members):
        return f"{env_id}: success rate, mean over goals {', '.join(_goal_text(g) for g in goals)}"
    if any(r.goals is not None for r in members):
        return f"{env_id}: success over all evaluation episodes"
    return f"{env_id}: success rate"


def plot_success(runs: list[Run], out: str) -> str:
    """Success rate (over all evaluation episodes: the mean over goals where runs were evaluated on several)
    against env steps, per env a panel, per variant a multi-seed curve (:func:`draw_seed_curves`)."""
    missing = [r.path for r in runs if not r.has_successes]
    if missing:
        raise ValueError(f"no success records in {', '.join(missing)}: leave them out (plot_all does, and says so)")
    colors = _variant_colors(runs)
    envs = sorted({r.env_id for r in runs})
    fig, axes = plt.subplots(1, len(envs), figsize=(5.2 * len(envs), 3.6), squeeze=False)
    for ax, env_id in zip(axes[0], envs):
        members = [r for r in runs if r.env_id == env_id]
        for variant in sorted({r.variant for r in members}):
            group = [r for r in members if r.variant == variant]
            _draw_runs(ax, group, lambda m: m.success_rate, variant, colors[(env_id, variant)])
        _success_axes(ax, _success_title(env_id, members))
    fig.tight_layout()
    _legend_below(fig, axes[0], runs, ncol=min(len({r.variant for r in runs}), 2))
    return _save(fig, out, "success_rate.png")


def plot_success_by_goal(runs: list[Run], out: str) -> list[str]:
    """Per env whose runs were evaluated on several goals: one panel per goal in the order evaluated
    (:func:`goal_order`), one multi-seed success curve per variant; ``success_by_goal_ENV.png``."""
    colors = _variant_colors(runs)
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
            _success_axes(ax, f"goal {_goal_text(goal)}")
        fig.suptitle(f"{env_id}: success rate per evaluation goal", fontsize=11)
        fig.tight_layout()
        _legend_below(fig, axes[0], members, ncol=min(len({r.variant for r in members}), 3))
        paths.append(_save(fig, out, f"success_by_goal_{env_id}.png"))
    return paths


def _episode_groups(run: Run) -> list[tuple[tuple[float, ...] | None, slice]]:
    """(goal, episode slice) per evaluation goal of ``run`` (one group, goal None, when it has none)."""
    if run.goals is None:
        return [(None, slice(None))]
    n = _episodes_per_goal(run.path, "final_xy", run.final_xy.shape[1], len(run.goals))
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
    return f"at {_short_steps(ends[0])}" + (f"-{_short_steps(ends[-1])}" if len(ends) > 1 else "")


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
            Line2D([], [], ls="", marker="o", color=color[goal], label=what if goal is None else f"goal {_goal_text(goal)}")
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
        paths.append(_save(fig, out, f"{which}_xy_{env_id}.png"))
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
    """Panels a row for ``n_panels`` diagnostics panels: up to :data:`DIAGNOSTICS_COLUMNS`, four as 2 x 2."""
    return 2 if n_panels == 4 else min(n_panels, DIAGNOSTICS_COLUMNS)


def read_progress(path: str) -> dict[str, np.ndarray]:
    """SB3's ``progress.csv`` as columns of floats (empty cells become NaN)."""
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    columns: dict[str, np.ndarray] = {}
    for key in rows[0].keys() if rows else ():
        columns[key] = np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows])
    return columns


def run_colors(runs: Sequence[Run]) -> list:
    """One colour per run: its variant's hue (as on the success figures), a shade of it per seed, so that
    the arms read apart and each run's lines match across panels."""
    from matplotlib.colors import to_rgb

    variant_color = _variant_colors(list(runs))
    colors = []
    for r in runs:
        group = sorted({m.seed for m in runs if (m.env_id, m.variant) == (r.env_id, r.variant)})
        # from darker to lighter than the hue: a share of black or white mixed in
        t = group.index(r.seed) / (len(group) - 1) - 0.5 if len(group) > 1 else 0.0
        base = np.array(to_rgb(variant_color[(r.env_id, r.variant)]))
        colors.append(tuple(base * (1 + 0.9 * t) if t < 0 else base + (1 - base) * 0.9 * t))
    return colors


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
    ``progress.csv``."""
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
        logs = []
        for r in runs:
            path = os.path.join(r.path, PROGRESS_FILE)
            if r.env_id == env_id and os.path.exists(path):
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
                for (key, what), style in zip(panel.columns, COLUMN_STYLES):
                    if _logged(cols, key):
                        ok = np.isfinite(cols[key]) & np.isfinite(cols["time/total_timesteps"])
                        ax.plot(cols["time/total_timesteps"][ok], cols[key][ok], color=color, ls=style, lw=1)
                        styles[what] = style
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
        paths.append(_save(fig, out, f"diagnostics_{env_id}.png", dpi=110))
    return paths


def plot_all(dirs: Folders, out: str | None = None) -> list[str]:
    """Every figure for the runs under ``dirs`` (one folder, or several); written to ``out`` (default: the first
    dir). Runs without success records are left out of the success figures, with a note on stderr naming them."""
    dirs = _folders(dirs)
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
        *plot_positions(runs, out, "final"),
        *plot_positions(runs, out, "subgoals"),
        *plot_diagnostics(runs, out),
    ]
