"""The subgoal space an env implies where the keywords leave it open: the env's own declaration, or one derived
from gymnasium-robotics' mazes and Fetch envs, so that they train with no subgoal option.

* An env that declares ``subgoal_indices`` and ``subgoal_space`` (ours do) gives them, on ``observation``.
* gymnasium-robotics' mazes (PointMaze, AntMaze): the subgoal is the position, x, y. PointMaze's observation
  starts with it (``observation[:2]`` equals ``achieved_goal``), so the subgoal is those two dims of
  ``observation``; AntMaze's observation starts with the torso's height and orientation and holds no x, y, so the
  subgoal is ``achieved_goal``. Limits: HIRO's +-10 for its cells of 8 at c = 10 steps is 1.25 cells per 10
  steps, so each dim gets +-1.25 x the maze's cell size (``maze_size_scaling``) x c / 10: +-5 on AntMaze's cells
  of 4, +-1.25 on PointMaze's cells of 1.
* gymnasium-robotics' Fetch envs: the subgoal is the achieved goal, the object's position (Push, Slide,
  PickAndPlace) or the gripper's (Reach), which the observation holds at dims 3-5 or 0-2. Limits: the
  workspace, the box the env draws goals and object starts from (around the gripper's start:
  ``target_range``, ``obj_range``, ``target_offset``, 0.45 up for goals in the air); each dim gets +-its
  longest side, so one subgoal can ask for any move within it: +-0.3 on Reach and Push, +-0.45 on
  PickAndPlace, +-0.8 on Slide.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

#: HIRO's subgoal half-range per cell of its maze and per step of its period: +-10 for cells of 8 at c = 10.
HIRO_RANGE_PER_CELL_STEP = 10.0 / 8.0 / 10.0
#: How far above the table gymnasium-robotics' Fetch envs put a goal in the air (``_sample_goal``).
FETCH_AIR_HEIGHT = 0.45
_MAZES, _FETCH = "gymnasium_robotics.envs.maze.", "gymnasium_robotics.envs.fetch."


class SubgoalDeclaration(NamedTuple):
    """The subgoal space an env implies: per observation key, the subgoal dims and their box (None where the
    env gives none); ``key``, the key that holds its position by default; ``source``, where it comes from."""

    key: str
    spaces: dict[str, tuple[list[int] | None, spaces.Box | None]]
    source: str


def env_subgoal_declaration(env: VecEnv | None, subgoal_freq: int) -> SubgoalDeclaration | None:
    """The subgoal space ``env`` declares, or one derived from a gymnasium-robotics maze or Fetch env (see the
    module); None where it implies none."""
    if env is None:
        return None
    indices, box = _attr(env, "subgoal_indices"), _attr(env, "subgoal_space")
    if indices is not None or box is not None:
        declared = None if indices is None else [int(i) for i in indices]
        return SubgoalDeclaration("observation", {"observation": (declared, box)}, "the env's subgoal_space")
    spec = _attr(env, "spec")
    entry = getattr(spec, "entry_point", None)
    module = entry.partition(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
    if module.startswith(_MAZES):
        return _maze(env, module, subgoal_freq)
    if module.startswith(_FETCH):
        return _fetch(env)
    return None


def _attr(env: VecEnv, name: str) -> Any:
    """The first env's attribute ``name`` (through its wrappers), or None where it has none."""
    try:
        return env.get_attr(name, [0])[0]
    except AttributeError:
        return None


def _box(half_range: float, dims: int) -> spaces.Box:
    return spaces.Box(-half_range, half_range, (dims,), np.float64)


def _maze(env: VecEnv, module: str, subgoal_freq: int) -> SubgoalDeclaration:
    cell = float(_attr(env, "maze").maze_size_scaling)
    half = HIRO_RANGE_PER_CELL_STEP * cell * subgoal_freq
    source = f"the subgoal space derived from the maze (+-1.25 x its cell size {cell:g} x c {subgoal_freq} / 10 = +-{half:g})"
    found = {"achieved_goal": ([0, 1], _box(half, 2))}
    if module.endswith(".point_maze"):  # its observation starts with x, y (AntMaze's with the torso's height)
        return SubgoalDeclaration("observation", {"observation": ([0, 1], _box(half, 2)), **found}, source)
    return SubgoalDeclaration("achieved_goal", found, source)


def _fetch(env: VecEnv) -> SubgoalDeclaration:
    has_object = bool(_attr(env, "has_object"))
    target, offset = float(_attr(env, "target_range")), np.broadcast_to(_attr(env, "target_offset"), 3)
    if has_object:  # goals around the gripper's start (+ offset), on the table or in the air; objects on the table
        objects = np.array([_attr(env, "obj_range")] * 2 + [0.0])
        goal_low, goal_high = offset - [target, target, 0.0], offset + [target, target, 0.0]
        goal_high = goal_high + [0.0, 0.0, FETCH_AIR_HEIGHT if _attr(env, "target_in_the_air") else 0.0]
        sides = np.maximum(goal_high, objects) - np.minimum(goal_low, -objects)
    else:  # the gripper starts at the centre of its goals' cube
        sides = np.full(3, 2 * target)
    half = float(np.max(sides))
    source = f"the subgoal space derived from the Fetch workspace (+-its longest side, {half:g})"
    first = 3 if has_object else 0  # the observation: gripper position (0-2), object position (3-5), ...
    dims = [first, first + 1, first + 2]
    return SubgoalDeclaration(
        "observation", {"observation": (dims, _box(half, 3)), "achieved_goal": ([0, 1, 2], _box(half, 3))}, source
    )
