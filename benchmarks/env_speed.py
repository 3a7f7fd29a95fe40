"""Raw environment stepping speed of every sb3_shiro env id.

Steps ``gym.make(id)`` (so through Gymnasium's TimeLimit / OrderEnforcing / PassiveEnvChecker
wrappers) with pre-drawn random actions, resetting at the end of each episode; the reset time is
included, action sampling is not. Also prints the unwrapped env's speed.

    python benchmarks/env_speed.py [--steps N] [--ids ID ...]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import sb3_shiro.envs as shiro_envs
from sb3_shiro.common.arguments import at_least, env_id


def steps_per_second(env, n_steps: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    space = env.action_space
    actions = rng.uniform(space.low, space.high, (n_steps,) + space.shape).astype(space.dtype)
    env.reset(seed=seed)
    env.step(actions[0])  # the passive env checker's first-step checks are not part of the figure
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=at_least(1), default=None, help="steps per id (default: 5000 Ant, 100000 point)")
    parser.add_argument(
        "--ids",
        type=env_id,
        nargs="+",
        default=list(shiro_envs.ENV_IDS),
        help="Gymnasium env ids (default: every sb3_shiro one)",
    )
    args = parser.parse_args(argv)

    print(f"{'env id':<24} {'gym.make steps/s':>17} {'unwrapped steps/s':>18}")
    for name in args.ids:
        n = args.steps if args.steps is not None else (100_000 if "Point" in name else 5_000)
        env = gym.make(name)
        wrapped = steps_per_second(env, n)
        raw_env = env.unwrapped
        raw = steps_per_second(raw_env, n)  # never truncates by itself; fine for a speed figure
        print(f"{name:<24} {wrapped:>17,.0f} {raw:>18,.0f}")
        env.close()


if __name__ == "__main__":
    main()
