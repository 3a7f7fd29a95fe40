"""Draw the environment pages' pictures (docs/envs/img/*.png): each env's map from its own geometry, beside
what the env renders (MuJoCo's top-down camera for the Ant mazes, the raster of the point maze).

    MUJOCO_GL=egl python scripts/env_pictures.py [--out docs/envs/img]

The map: fixed walls grey, AntFall's chasm hatched, the movable block in red at its start, the start (the
origin) as a dot, the evaluation goals as stars with the success circle of radius 5, and the box training goals
are drawn from (AntMaze, point maze) dashed. The render is taken after one zero-action step from ``reset(seed=0)``, with the (first) evaluation goal.
"""

from __future__ import annotations

import argparse
import os

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

import sb3_shiro  # noqa: E402, F401  (registers the ids)
from sb3_shiro.plotting import draw_goal  # noqa: E402

PICTURES = {
    "antmaze": "ShiroAntMaze-v0",
    "antpush": "ShiroAntPush-v0",
    "antfall": "ShiroAntFall-v0",
    "pointmaze": "ShiroPointMaze-v0",
}


def draw_map(ax, env) -> None:
    u = env.unwrapped
    for x0, y0, x1, y1 in u.wall_rects():
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.6", zorder=0))
    for x0, y0, x1, y1 in getattr(u, "chasm_rects", list)():
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, hatch="///", edgecolor="tab:blue", zorder=1))
    for x0, y0, x1, y1 in getattr(u, "movable_block_rects", list)():
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="tab:red", alpha=0.6, zorder=2, label="movable block"))
    if u.train_goal_low is not None:
        (gx0, gy0), (gx1, gy1) = u.train_goal_low, u.train_goal_high
        ax.add_patch(
            Rectangle(
                (gx0, gy0), gx1 - gx0, gy1 - gy0, fill=False, ls="--", edgecolor="tab:green", zorder=3, label="training goals"
            )
        )
    for goal in u.eval_goals:
        draw_goal(ax, goal, "gold", u.success_radius)
    ax.plot([], [], "*", color="gold", markeredgecolor="k", markersize=12, ls="", label="evaluation goal, radius 5")
    ax.plot(0, 0, "o", color="k", zorder=7, label="start")
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=8, frameon=False)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=os.path.join("docs", "envs", "img"))
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    for name, env_id in PICTURES.items():
        env = gym.make(env_id, render_mode="rgb_array", eval_mode=True)
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        image = env.render()
        fig, (left, right) = plt.subplots(1, 2, figsize=(8.5, 4.4))
        draw_map(left, env)
        left.set_title(f"{env_id}: map", fontsize=10)
        right.imshow(image)
        right.set_title("render (x to the right, y up)", fontsize=10)
        right.axis("off")
        path = os.path.join(args.out, f"{name}.png")
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        env.close()
        print(path)


if __name__ == "__main__":
    main()
