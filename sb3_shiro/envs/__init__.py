"""HIRO's Ant mazes and a point-mass maze, registered with Gymnasium.

Importing this module registers the ids (idempotently), so both
``gym.make("sb3_shiro.envs:ShiroPointMaze-v0")`` and, once ``sb3_shiro`` imports this package,
``gym.make("sb3_shiro:ShiroAntMaze-v0")`` / ``gym.make("ShiroAntMaze-v0")`` work, also in
SubprocVecEnv workers.
"""

from __future__ import annotations

import gymnasium

from sb3_shiro.envs.ant_maze import (
    ShiroAntFallEnv,
    ShiroAntMazeBaseEnv,
    ShiroAntMazeEnv,
    ShiroAntPushEnv,
    build_maze_xml,
)
from sb3_shiro.envs.goal_utils import SUCCESS_RADIUS
from sb3_shiro.envs.point_maze import ShiroPointMazeEnv

#: HIRO's episode length for the Ant mazes, and the point maze's (enough to go around the U twice).
ANT_EPISODE_STEPS = 500
POINT_EPISODE_STEPS = 100

_SPECS: tuple[tuple[str, str, int, dict], ...] = (
    ("ShiroAntMaze-v0", "sb3_shiro.envs.ant_maze:ShiroAntMazeEnv", ANT_EPISODE_STEPS, {}),
    ("ShiroAntMazeEval-v0", "sb3_shiro.envs.ant_maze:ShiroAntMazeEnv", ANT_EPISODE_STEPS, {"eval_mode": True}),
    ("ShiroAntPush-v0", "sb3_shiro.envs.ant_maze:ShiroAntPushEnv", ANT_EPISODE_STEPS, {}),
    ("ShiroAntFall-v0", "sb3_shiro.envs.ant_maze:ShiroAntFallEnv", ANT_EPISODE_STEPS, {}),
    ("ShiroPointMaze-v0", "sb3_shiro.envs.point_maze:ShiroPointMazeEnv", POINT_EPISODE_STEPS, {}),
    ("ShiroPointMazeEval-v0", "sb3_shiro.envs.point_maze:ShiroPointMazeEnv", POINT_EPISODE_STEPS, {"eval_mode": True}),
)

#: Every id this package registers.
ENV_IDS: tuple[str, ...] = tuple(spec[0] for spec in _SPECS)


def register_envs() -> None:
    """Register the ids with Gymnasium; calling it again is a no-op."""
    for env_id, entry_point, steps, kwargs in _SPECS:
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=steps, kwargs=dict(kwargs))


register_envs()

__all__ = [
    "ANT_EPISODE_STEPS",
    "ENV_IDS",
    "POINT_EPISODE_STEPS",
    "SUCCESS_RADIUS",
    "ShiroAntFallEnv",
    "ShiroAntMazeBaseEnv",
    "ShiroAntMazeEnv",
    "ShiroAntPushEnv",
    "ShiroPointMazeEnv",
    "build_maze_xml",
    "register_envs",
]
