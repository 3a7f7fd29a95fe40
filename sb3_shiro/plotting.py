"""The paper's figures, drawn from run folders alone (``config.json`` + ``evaluations.npz``)."""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402


@dataclass
class Run:
    """One training run's evaluations."""

    path: str
    env_id: str
    variant: str
    seed: int
    timesteps: np.ndarray
    success_rate: np.ndarray
    final_xy: np.ndarray  # (n_evals, episodes, 2)
    subgoals_xy: np.ndarray  # (n_evals, episodes, decisions, 2)


def find_runs(dirs: Sequence[str]) -> list[Run]:
    """Every folder under ``dirs`` holding both ``config.json`` and ``evaluations.npz``."""
    runs = []
    for top in dirs:
        if not os.path.isdir(top):
            raise FileNotFoundError(f"{top!r} is not a folder")
        for root, _, files in os.walk(top):
            if "config.json" in files and "evaluations.npz" in files:
                with open(os.path.join(root, "config.json")) as f:
                    cfg = json.load(f)
                data = np.load(os.path.join(root, "evaluations.npz"))
                runs.append(Run(root, cfg["env"], cfg["variant"], int(cfg.get("seed") or 0), data["timesteps"],
                                data["successes"].mean(axis=1), data["final_xy"], data["subgoals_xy"]))
    if not runs:
        raise FileNotFoundError(f"no runs (config.json + evaluations.npz) found under {list(dirs)}")
    return sorted(runs, key=lambda r: (r.env_id, r.variant, r.seed))


def draw_walls(ax, env_id: str) -> None:
    """The maze's fixed walls as grey rectangles (from the env's own geometry)."""
    import gymnasium as gym

    import sb3_shiro  # noqa: F401  (registers the ids)

    env = gym.make(env_id)
    try:
        for x0, y0, x1, y1 in env.unwrapped.wall_rects():
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.6", zorder=0))
        goal = np.asarray(env.unwrapped.eval_goal)
        ax.plot(goal[0], goal[1], marker="*", color="gold", markersize=16, markeredgecolor="k", zorder=5)
    finally:
        env.close()
    ax.set_aspect("equal")
    ax.autoscale()


def plot_success(runs: list[Run], out: str) -> str:
    """Success rate against env steps: mean over seeds, min-max shading, one line per variant and env."""
    groups: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in runs:
        groups[(r.env_id, r.variant)].append(r)
    envs = sorted({r.env_id for r in runs})
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.6), squeeze=False)
    for ax, env_id in zip(axes[0], envs):
        for (e, variant), members in sorted(groups.items()):
            if e != env_id:
                continue
            n = min(len(m.timesteps) for m in members)
            steps = members[0].timesteps[:n]
            rates = np.stack([m.success_rate[:n] for m in members])
            line, = ax.plot(steps, rates.mean(0), label=f"{variant} (n={len(members)})")
            ax.fill_between(steps, rates.min(0), rates.max(0), color=line.get_color(), alpha=0.2)
        ax.set_title(env_id)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("success rate")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(out, "success_rate.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_positions(runs: list[Run], out: str, which: str = "final") -> list[str]:
    """Final positions (``which="final"``) or high-level subgoals (``"subgoals"``) of the last
    evaluation of each run, over the maze walls; one figure per env, one panel per variant."""
    paths = []
    for env_id in sorted({r.env_id for r in runs}):
        variants = sorted({r.variant for r in runs if r.env_id == env_id})
        fig, axes = plt.subplots(1, len(variants), figsize=(4.2 * len(variants), 4.2), squeeze=False)
        for ax, variant in zip(axes[0], variants):
            draw_walls(ax, env_id)
            for r in runs:
                if r.env_id != env_id or r.variant != variant:
                    continue
                pts = r.final_xy[-1] if which == "final" else r.subgoals_xy[-1].reshape(-1, 2)
                pts = pts[np.all(np.isfinite(pts), axis=1)]
                ax.scatter(pts[:, 0], pts[:, 1], s=12, alpha=0.6, label=f"seed {r.seed}", zorder=3)
            ax.set_title(f"{variant}: {'final positions' if which == 'final' else 'subgoals (x, y)'}", fontsize=9)
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = os.path.join(out, f"{which}_xy_{env_id}.png")
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_all(dirs: Sequence[str], out: str | None = None) -> list[str]:
    """Every figure for the runs under ``dirs``; written to ``out`` (default: the first dir)."""
    runs = find_runs(dirs)
    out = out or dirs[0]
    os.makedirs(out, exist_ok=True)
    return [plot_success(runs, out), *plot_positions(runs, out, "final"), *plot_positions(runs, out, "subgoals")]
