"""HIRO's Ant mazes (AntMaze, AntPush, AntFall) as Gymnasium goal environments.

The maze model is built the way the official HIRO code does it (tensorflow/models
research/efficient-hrl ``environments/maze_env.py``):
``assets/ant.xml`` is parsed with ElementTree, fixed blocks, movable blocks (slide joints) and, for
AntFall, the raised platforms are appended to ``<worldbody>``, and the result is compiled with
``mujoco.MjModel.from_xml_string`` -- in memory, no temporary file (the official code writes one).

Observation ``observation`` (30, float64) = ``[qpos[:15], qvel[:14], 0.001 * t]`` (block joints are
not observed), ``achieved_goal`` = torso (x, y) (AntFall: (x, y, z)), ``desired_goal`` = the goal.
Reward ``-||achieved_goal - desired_goal||`` on the observation after the step; ``info["is_success"]``
= distance < 5, reported on every step (HIRO reads it on the last one); episodes are never
terminated, the registration's TimeLimit truncates them at 500 steps.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium import spaces

import sb3_shiro.envs.maze_layouts as ml
from sb3_shiro.envs.blocks import BLOCK_INFO_KEY, MOVED, BlockRule
from sb3_shiro.envs.goal_utils import (
    U_MAZE_EVAL_GOALS,
    DistanceGoalEnv,
    check_action,
    check_env_options,
    goal_distance,
    goal_observation_space,
)

ANT_XML = os.path.join(os.path.dirname(__file__), "assets", "ant.xml")

#: Number of ant qpos / qvel entries (free joint 7 + 8 hinges / 6 + 8); block joints follow them.
ANT_NQ = 15
ANT_NV = 14

#: HIRO's subgoal limits for observation[:15] (its ``hiro_orig.gin`` ``CONTEXT_RANGE_MIN/MAX``; SHIRO's code alike).
ANT_SUBGOAL_HIGH = np.array([10, 10, 0.5, 1, 1, 1, 1, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3], dtype=np.float32)

#: Reset noise of HIRO's ``AntEnv.reset_model``: qpos + U(-0.1, 0.1), qvel + 0.1 N(0, 1).
RESET_NOISE_SCALE = 0.1


def _fmt(*values: float) -> str:
    return " ".join(f"{v:f}" for v in values)


def build_maze_xml(
    structure: ml.Structure,
    cell_size: float = ml.CELL_SIZE,
    maze_height: float = ml.MAZE_HEIGHT,
    ant_xml_path: str = ANT_XML,
    goal_marker: bool = True,
) -> str:
    """The MJCF of the ant in ``structure``, as a string (TF ``MazeEnv.__init__``; one function, as there, because
    it is one XML document built top to bottom).

    - fixed block (code 1): box, half-size (S/2, S/2, h S/2), centre z = height_offset + h S/2;
    - chasm (code -1) anywhere -> elevated maze: height_offset = h S, a platform box under every
      non-chasm cell (centre z = h S/2), torso starts at z = 0.75 + height_offset;
    - movable block: a body at the cell centre with one box geom (shrunk by 0.99 and mass 0.001 if
      it can fall, else mass 0.0002) and slide joints x / y (range +-S, limited only when falling)
      and z (range [-height_offset, 0], limited); any movable block raises the default geom
      ``solimp`` to ".995 .995 .01".

    ``goal_marker`` adds a visual-only site (no collision, no mass) that the env moves to the goal.
    """
    tree = ET.parse(ant_xml_path)
    root = tree.getroot()
    worldbody = root.find(".//worldbody")
    size = cell_size
    height = maze_height
    elevated = ml.is_elevated(structure)
    height_offset = height * size if elevated else 0.0
    half_h = height / 2 * size

    torso = root.find(".//body[@name='torso']")
    if elevated:
        torso.set("pos", f"0 0 {0.75 + height_offset:.2f}")
    for geom in torso.iter("geom"):
        if not geom.get("name"):
            raise ValueError("every geom of the ant torso needs a name")

    any_movable = False
    for i, row in enumerate(structure):
        for j, code in enumerate(row):
            x, y = ml.cell_center(i, j, structure, size)
            if elevated and code != ml.CHASM:
                ET.SubElement(
                    worldbody,
                    "geom",
                    name=f"elevated_{i}_{j}",
                    pos=_fmt(x, y, half_h),
                    size=_fmt(0.5 * size, 0.5 * size, half_h),
                    type="box",
                    contype="1",
                    conaffinity="1",
                    rgba="0.9 0.9 0.9 1",
                )
            if code == ml.WALL:
                ET.SubElement(
                    worldbody,
                    "geom",
                    name=f"block_{i}_{j}",
                    pos=_fmt(x, y, height_offset + half_h),
                    size=_fmt(0.5 * size, 0.5 * size, half_h),
                    type="box",
                    contype="1",
                    conaffinity="1",
                    rgba="0.4 0.4 0.4 1",
                )
            elif ml.is_movable(code):
                any_movable = True
                falling = ml.can_move_z(code)
                spinning = ml.can_spin(code)
                x_offset = 0.25 * size if spinning else 0.0
                shrink = 0.1 if spinning else 0.99 if falling else 1.0
                height_shrink = 0.1 if spinning else 1.0
                body = ET.SubElement(
                    worldbody,
                    "body",
                    name=f"movable_{i}_{j}",
                    pos=_fmt(x + x_offset, y, height_offset + half_h * height_shrink),
                )
                ET.SubElement(
                    body,
                    "geom",
                    name=f"block_{i}_{j}",
                    pos="0 0 0",
                    size=_fmt(0.5 * size * shrink, 0.5 * size * shrink, half_h * height_shrink),
                    type="box",
                    mass="0.001" if falling else "0.0002",
                    contype="1",
                    conaffinity="1",
                    rgba="0.9 0.1 0.1 1",
                )
                for axis_name, axis, movable in (("x", "1 0 0", ml.can_move_x(code)), ("y", "0 1 0", ml.can_move_y(code))):
                    if movable:
                        ET.SubElement(
                            body,
                            "joint",
                            name=f"movable_{axis_name}_{i}_{j}",
                            type="slide",
                            axis=axis,
                            pos="0 0 0",
                            armature="0",
                            damping="0.0",
                            limited="true" if falling else "false",
                            range=_fmt(-size, size),
                            margin="0.01",
                        )
                if falling:
                    ET.SubElement(
                        body,
                        "joint",
                        name=f"movable_z_{i}_{j}",
                        type="slide",
                        axis="0 0 1",
                        pos="0 0 0",
                        armature="0",
                        damping="0.0",
                        limited="true",
                        range=f"{-height_offset:f} 0",
                        margin="0.01",
                    )
                if spinning:
                    ET.SubElement(
                        body,
                        "joint",
                        name=f"spinable_{i}_{j}",
                        type="ball",
                        pos="0 0 0",
                        armature="0",
                        damping="0.0",
                        limited="false",
                    )

    if any_movable:
        root.find(".//default").find(".//geom").set("solimp", ".995 .995 .01")

    if goal_marker:
        ET.SubElement(
            worldbody,
            "site",
            name="goal",
            pos="0 0 0",
            size="1.0",
            type="sphere",
            rgba="1 0.1 0.1 0.7",
        )
    return ET.tostring(root, encoding="unicode")


class ShiroAntMazeBaseEnv(DistanceGoalEnv):
    """Common code of the three Ant mazes; subclasses set the class attributes below."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 10}

    maze_name: str = "Maze"
    train_goal_low: tuple[float, ...] | None = (-4.0, -4.0)
    train_goal_high: tuple[float, ...] | None = (20.0, 20.0)

    frame_skip = 5
    subgoal_indices: tuple[int, ...] = tuple(range(ANT_NQ))
    #: When the movable block counts as moved out of the way (the first rule) and the other outcomes worth
    #: counting; empty for a maze without a movable block.
    block_rules: ClassVar[tuple[BlockRule, ...]] = ()

    def __init__(
        self,
        *,
        eval_mode: bool = False,
        goal: Sequence[float] | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        reset_noise_scale: float = RESET_NOISE_SCALE,
    ) -> None:
        check_env_options(non_negative={"reset_noise_scale": reset_noise_scale}, pixels={"width": width, "height": height})
        self._init_goal_task(eval_mode, goal, render_mode)
        self.width = int(width)
        self.height = int(height)
        self.reset_noise_scale = float(reset_noise_scale)

        self.maze_structure = ml.STRUCTURES[self.maze_name]
        self.cell_size = ml.CELL_SIZE
        self.maze_height = ml.MAZE_HEIGHT
        self.elevated = ml.is_elevated(self.maze_structure)

        self.xml = build_maze_xml(self.maze_structure, self.cell_size, self.maze_height)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.height)
        self.data = mujoco.MjData(self.model)
        self.init_qpos = self.data.qpos.copy()
        self.init_qvel = self.data.qvel.copy()
        self._goal_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "goal")
        if self._goal_site >= 0:
            # compiled at the origin, the marker is flagged as sharing its body's frame, and MuJoCo's kinematics
            # then never read site_pos (google-deepmind/mujoco#3029): without this, it never leaves (0, 0, 0)
            self.model.site_sameframe[self._goal_site] = 0  # mjSAMEFRAME_NONE (mujoco 3.1's bindings lack the enum)
        names = (mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(self.model.nbody))
        self._block_bodies = [b for b, name in enumerate(names) if name.startswith("movable_")]
        mujoco.mj_forward(self.model, self.data)
        #: Start (x, y, z) of each movable block, (n_blocks, 3): the reset never moves a block.
        self.block_starts = self.movable_block_positions()

        act_low, act_high = self.model.actuator_ctrlrange.T.astype(np.float32)
        self.action_space = spaces.Box(low=act_low, high=act_high, dtype=np.float32)
        self._action_shape = self.action_space.shape
        self.observation_space = goal_observation_space(ANT_NQ + ANT_NV + 1, len(self.goal_indices))
        self.subgoal_space = spaces.Box(-ANT_SUBGOAL_HIGH, ANT_SUBGOAL_HIGH, dtype=np.float32)

        self._t = 0
        self._renderer = None

    # ------------------------------------------------------------------ geometry for plotting
    def wall_rects(self) -> list[tuple[float, float, float, float]]:
        """Fixed walls as (x_min, y_min, x_max, y_max) in world coordinates."""
        return ml.wall_rects(self.maze_structure, self.cell_size)

    def chasm_rects(self) -> list[tuple[float, float, float, float]]:
        """Chasm cells (AntFall) as (x_min, y_min, x_max, y_max)."""
        return ml.cell_rects(self.maze_structure, lambda c: c == ml.CHASM, self.cell_size)

    def movable_block_rects(self) -> list[tuple[float, float, float, float]]:
        """Current footprint of every movable block (x_min, y_min, x_max, y_max)."""
        out = []
        for b in range(self.model.nbody):
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
            if name.startswith("movable_"):
                g = self.model.body_geomadr[b]
                hx, hy = self.model.geom_size[g][:2]
                x, y = self.data.geom_xpos[g][:2]
                out.append((x - hx, y - hy, x + hx, y + hy))
        return out

    def movable_block_positions(self) -> np.ndarray:
        """World (x, y, z) of every movable block's centre now, (n_blocks, 3) (no rows without a block)."""
        return self.data.xpos[self._block_bodies].copy()

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep * self.frame_skip)

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        episode_goal = self._goal_option(options)

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        qpos = self.init_qpos.copy()
        qvel = self.init_qvel.copy()
        c = self.reset_noise_scale
        qpos[:ANT_NQ] += self.np_random.uniform(-c, c, ANT_NQ)
        qvel[:ANT_NV] += c * self.np_random.standard_normal(ANT_NV)
        # block joints (qpos[15:], qvel[14:]) keep their initial values
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        self._t = 0

        self.goal = self._episode_goal(episode_goal)
        if self._goal_site >= 0:  # before mj_forward, so that a render before the first step shows it there
            site = m.site_pos[self._goal_site]
            site[:] = 0.0
            site[: len(self.goal)] = self.goal
            if len(self.goal) == 2:
                site[2] = (self.maze_height * self.cell_size if self.elevated else 0.0) + 0.5
        mujoco.mj_forward(m, d)

        obs = self._get_obs()
        info = self._get_info(obs)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        a = check_action(action, self._action_shape)
        self.data.ctrl[:] = a  # MuJoCo clamps to ctrlrange (ctrllimited)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._t += 1
        obs = self._get_obs()
        info = self._get_info(obs)
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, info

    def _get_obs(self) -> dict[str, np.ndarray]:
        d = self.data
        ob = np.empty(ANT_NQ + ANT_NV + 1, dtype=np.float64)
        ob[:ANT_NQ] = d.qpos[:ANT_NQ]
        ob[ANT_NQ : ANT_NQ + ANT_NV] = d.qvel[:ANT_NV]
        ob[-1] = 0.001 * self._t
        return {
            "observation": ob,
            "achieved_goal": ob[list(self.goal_indices)],
            "desired_goal": self.goal.copy(),
        }

    def _get_info(self, obs) -> dict[str, Any]:
        dist = float(goal_distance(obs["achieved_goal"], obs["desired_goal"]))
        info = {"is_success": bool(dist < self.success_radius), "distance": dist}
        if self._block_bodies:  # where the block is when an episode ends: the evaluation records it
            info[BLOCK_INFO_KEY] = self.data.xpos[self._block_bodies].reshape(-1)
        return info

    # ------------------------------------------------------------------ rendering
    def _camera_config(self) -> dict[str, Any]:
        rects = ml.cell_rects(self.maze_structure, lambda c: True, self.cell_size)
        xs = [r[0] for r in rects] + [r[2] for r in rects]
        ys = [r[1] for r in rects] + [r[3] for r in rects]
        extent = max(max(xs) - min(xs), max(ys) - min(ys))
        return {
            "lookat": np.array([(max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2, 0.0]),
            "distance": 1.25 * extent,
            "elevation": -90.0,
            "azimuth": 90.0,
        }

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self._renderer = MujocoRenderer(
                self.model, self.data, self._camera_config(), self.width, self.height, camera_id=-1
            )
        return self._renderer.render(self.render_mode)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


class ShiroAntMazeEnv(ShiroAntMazeBaseEnv):
    """AntMaze: U-maze; training goals U([-4, 20]^2), evaluation goal (0, 16) (``eval_mode=True``)."""

    maze_name = "Maze"
    default_eval_goal = (0.0, 16.0)
    eval_goals = U_MAZE_EVAL_GOALS
    train_goal_low = (-4.0, -4.0)
    train_goal_high = (20.0, 20.0)
    goal_indices = (0, 1)


class ShiroAntPushEnv(ShiroAntMazeBaseEnv):
    """AntPush: push the XY block at (0, 8) to the right, reach (0, 19) (fixed goal)."""

    maze_name = "Push"
    # The block (8 x 8) starts in the cell below the goal corridor's 8-wide opening (x in [-4, 4], y = 12).
    block_rules = (
        BlockRule("aside", 0, 0, 4.0, "moved at least 4 sideways (half its width): half the goal corridor's opening is free"),
        BlockRule("forward", 1, 1, 4.0, "pushed at least 4 forward (+y), half into the goal corridor: the greedy failure"),
        MOVED,
    )
    default_eval_goal = (0.0, 19.0)
    eval_goals = ((0.0, 19.0),)
    train_goal_low = None
    train_goal_high = None
    goal_indices = (0, 1)


class ShiroAntFallEnv(ShiroAntMazeBaseEnv):
    """AntFall: raised maze; push the YZ block into the chasm, reach (0, 27, 4.5) (3-D distance)."""

    maze_name = "Fall"
    # The block starts at (8, 8, 6); it slides in y by at most 8 and drops 4 (top flush with the platforms)
    # only once it is entirely over the chasm (y in [12, 20]), at y = 16.
    block_rules = (
        BlockRule("fallen", 2, -1, 2.0, "sunk at least 2 (half the drop of 4) into the chasm: the bridge forms"),
        BlockRule("toward_chasm", 1, 1, 4.0, "pushed at least 4 toward the chasm (+y, half the way to falling)"),
        MOVED,
    )
    default_eval_goal = (0.0, 27.0, 4.5)
    eval_goals = ((0.0, 27.0, 4.5),)
    train_goal_low = None
    train_goal_high = None
    goal_indices = (0, 1, 2)
