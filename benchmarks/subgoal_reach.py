"""How well does a trained low level reach its subgoals? Replays a saved HierarchicalSAC model.

    python benchmarks/subgoal_reach.py runs/antmaze_s0/model.zip --env ShiroAntMaze-v0 --episodes 3

For every high-level period of deterministic episodes it compares the distance to the subgoal at the
decision, ||g||, with the distance left at the end of the period, ||s_t + g - s_(t+c)|| (on all subgoal
dimensions and on x, y alone), and the same for a low level that outputs zero torque from the same states
and subgoals (the do-nothing baseline). A learning low level leaves less distance than doing nothing.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.cli_options import model_file
from sb3_shiro.common.arguments import at_least, env_id
from sb3_shiro.common.env_checks import space_misfit


def run(model: HierarchicalSAC, env_id: str, episodes: int, zero_low: bool, seed: int) -> dict[str, np.ndarray]:
    env = gym.make(env_id)
    idx = np.asarray(model.subgoal_indices)
    out: dict[str, list[float]] = {"start": [], "end": [], "start_xy": [], "end_xy": []}
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        state, start = None, np.ones(1, dtype=bool)
        done, t = False, 0
        while not done:
            action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
            start = np.zeros(1, dtype=bool)
            if t % model.subgoal_freq == 0:
                g0, s0 = state[0][0].copy(), obs["observation"][idx].copy()
                out["start"].append(float(np.linalg.norm(g0)))
                out["start_xy"].append(float(np.linalg.norm(g0[:2])))
            if zero_low:
                action = np.zeros_like(action)
            obs, _, terminated, truncated, _ = env.step(action)
            t += 1
            done = terminated or truncated
            if t % model.subgoal_freq == 0 or done:
                left = s0 + g0 - obs["observation"][idx]
                out["end"].append(float(np.linalg.norm(left)))
                out["end_xy"].append(float(np.linalg.norm(left[:2])))
    env.close()
    return {k: np.asarray(v) for k, v in out.items()}


def misfit(model: HierarchicalSAC, env: gym.Env) -> str | None:
    """How the env's observation or action space differs from the one the model was trained on, or None."""
    for name in ("observation_space", "action_space"):
        trained, given = getattr(model, name), getattr(env, name)
        if space_misfit(trained, given):
            return f"its {name.replace('_', ' ')} is {trained}, the env's {given}"
    return None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=model_file, help="a saved HierarchicalSAC (model.zip)")
    parser.add_argument(
        "--env", type=env_id, default="ShiroAntMaze-v0", help="the env to replay it on: the one it was trained on"
    )
    parser.add_argument("--episodes", type=at_least(1), default=3)
    parser.add_argument("--seed", type=at_least(0), default=0)
    args = parser.parse_args(argv)
    model = HierarchicalSAC.load(args.model)
    env = gym.make(args.env)
    problem = misfit(model, env)
    env.close()
    if problem:
        parser.error(f"the model {args.model} does not fit --env {args.env}: {problem} (give the env it was trained on)")
    print(f"{args.episodes} deterministic episodes of {args.env}, subgoal every {model.subgoal_freq} steps")
    print(f"{'low level':<12} {'|g| at decision':>16} {'left after c':>13} {'xy at decision':>15} {'xy left':>8}")
    for name, zero in (("trained", False), ("zero torque", True)):
        r = run(model, args.env, args.episodes, zero, args.seed)
        print(
            f"{name:<12} {r['start'].mean():>16.2f} {r['end'].mean():>13.2f} {r['start_xy'].mean():>15.2f} {r['end_xy'].mean():>8.2f}"
        )


if __name__ == "__main__":
    main()
