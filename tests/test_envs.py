"""Tests of the HIRO Ant mazes, the point maze and their registrations (sb3_shiro.envs)."""

import os

# Headless rendering: EGL (Mesa llvmpipe) works on CPU-only machines; set before mujoco is imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import ctypes.util
import logging
import tempfile
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator

import sb3_shiro.envs as shiro_envs
from sb3_shiro.envs import maze_layouts as ml
from sb3_shiro.envs.ant_maze import ANT_SUBGOAL_HIGH

ANT_IDS = ("ShiroAntMaze-v0", "ShiroAntMazeEval-v0", "ShiroAntPush-v0", "ShiroAntFall-v0")
POINT_IDS = ("ShiroPointMaze-v0", "ShiroPointMazeEval-v0")
ANT_MAZES = {"ShiroAntMaze-v0": ml.MAZE, "ShiroAntPush-v0": ml.PUSH, "ShiroAntFall-v0": ml.FALL}


def make(env_id, **kwargs):
    return gym.make(env_id, **kwargs)


def geom_id(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def joint_id(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)


def geom_names(model, prefix):
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]
    return [n for n in names if n.startswith(prefix)]


def set_torso(env, xyz):
    """Put the torso at ``xyz`` (x, y[, z]) at rest and recompute the observation."""
    u = env.unwrapped
    u.data.qpos[: len(xyz)] = xyz
    u.data.qvel[:] = 0.0
    mujoco.mj_forward(u.model, u.data)
    return u._get_obs()


# ---------------------------------------------------------------------------------------------- registration


def test_all_ids_registered_with_time_limits():
    assert set(shiro_envs.ENV_IDS) == set(ANT_IDS + POINT_IDS)
    for env_id in ANT_IDS:
        assert gym.spec(env_id).max_episode_steps == 500
    for env_id in POINT_IDS:
        assert gym.spec(env_id).max_episode_steps == shiro_envs.POINT_EPISODE_STEPS
    ant, point = "sb3_shiro.envs.ant_maze:", "sb3_shiro.envs.point_maze:"
    registered = {
        "ShiroAntMaze-v0": (ant + "ShiroAntMazeEnv", shiro_envs.ShiroAntMazeEnv, {}),
        "ShiroAntMazeEval-v0": (ant + "ShiroAntMazeEnv", shiro_envs.ShiroAntMazeEnv, {"eval_mode": True}),
        "ShiroAntPush-v0": (ant + "ShiroAntPushEnv", shiro_envs.ShiroAntPushEnv, {}),
        "ShiroAntFall-v0": (ant + "ShiroAntFallEnv", shiro_envs.ShiroAntFallEnv, {}),
        "ShiroPointMaze-v0": (point + "ShiroPointMazeEnv", shiro_envs.ShiroPointMazeEnv, {}),
        "ShiroPointMazeEval-v0": (point + "ShiroPointMazeEnv", shiro_envs.ShiroPointMazeEnv, {"eval_mode": True}),
    }
    assert set(registered) == set(shiro_envs.ENV_IDS)
    for env_id, (entry_point, cls, kwargs) in registered.items():
        spec = gym.spec(env_id)
        # a string (not the class), so that SubprocVecEnv workers import the module themselves
        assert (spec.entry_point, spec.kwargs) == (entry_point, kwargs), env_id
        assert load_env_creator(spec.entry_point) is cls, env_id


def test_register_envs_is_idempotent(caplog):
    with caplog.at_level(logging.WARNING), warnings.catch_warnings():
        warnings.simplefilter("error")
        shiro_envs.register_envs()
        shiro_envs.register_envs()
    assert "Overriding" not in caplog.text


def test_module_prefixed_make():
    env = gym.make("sb3_shiro.envs:ShiroPointMaze-v0")
    assert isinstance(env.unwrapped, shiro_envs.ShiroPointMazeEnv)
    env.close()


def test_subproc_vec_env_workers():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("sb3_shiro.envs:ShiroPointMaze-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        obs = venv.reset()
        assert obs["observation"].shape == (2, 3)
        obs, rew, _, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
        assert rew.shape == (2,) and "is_success" in infos[0]
    finally:
        venv.close()


# ---------------------------------------------------------------------------------------------- ant.xml facts


def test_ant_xml_facts():
    u = make("ShiroAntMaze-v0").unwrapped
    m = u.model
    assert m.opt.timestep == pytest.approx(0.02)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert u.frame_skip == 5 and u.dt == pytest.approx(0.1)
    assert m.nu == 8
    np.testing.assert_array_equal(m.actuator_gear[:, 0], np.ones(8))
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([-30.0, 30.0], (8, 1)))
    assert all(m.actuator_ctrllimited)
    floor = geom_id(m, "floor")
    np.testing.assert_allclose(m.geom_size[floor][:2], [40.0, 40.0])
    # actuator order hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in m.actuator_trnid[:, 0]]
    assert names == ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"]
    # every torso geom is named
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
    for g in range(m.ngeom):
        b = m.geom_bodyid[g]
        in_torso = False
        while b > 0:
            if b == torso:
                in_torso = True
                break
            b = m.body_parentid[b]
        if in_torso:
            assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)


# ---------------------------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("env_id", list(ANT_MAZES))
def test_walls_where_the_grid_puts_them(env_id):
    u = make(env_id).unwrapped
    m = u.model
    structure = ANT_MAZES[env_id]
    z_offset = 4.0 if env_id == "ShiroAntFall-v0" else 0.0
    wall_cells = ml.cells(structure, lambda c: c == ml.WALL)
    walls = [n for n in geom_names(m, "block_") if m.geom_bodyid[geom_id(m, n)] == 0]
    assert len(walls) == len(wall_cells)
    for i, j in wall_cells:
        g = geom_id(m, f"block_{i}_{j}")
        assert g >= 0 and m.geom_bodyid[g] == 0
        # cell centre (j*8 - torso_x, i*8 - torso_y) with the robot cell at the origin
        i_r, j_r = ml.find_robot(structure)
        np.testing.assert_allclose(m.geom_pos[g], [(j - j_r) * 8.0, (i - i_r) * 8.0, 2.0 + z_offset])
        np.testing.assert_allclose(m.geom_size[g], [4.0, 4.0, 2.0])
        assert m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 1
    assert len(u.wall_rects()) == len(wall_cells)
    assert u.cell_size == 8.0 and u.maze_structure == structure


def test_maze_grid_matches_hiro():
    """Spot checks of the U-maze in world coordinates (reference 1.2)."""
    m = make("ShiroAntMaze-v0").unwrapped.model
    centres = {tuple(np.round(m.geom_pos[geom_id(m, n)][:2], 6)) for n in geom_names(m, "block_")}
    assert (0.0, 8.0) in centres and (8.0, 8.0) in centres  # the inner wall
    for free in [(0.0, 0.0), (8.0, 0.0), (16.0, 0.0), (16.0, 8.0), (0.0, 16.0), (8.0, 16.0), (16.0, 16.0)]:
        assert free not in centres
    assert len(centres) == 18


@pytest.mark.parametrize("env_id", ANT_IDS)
def test_ant_starts_at_origin(env_id):
    env = make(env_id)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        xy = obs["observation"][:2]
        assert np.all(np.abs(xy) <= 0.1 + 1e-12)
    z0 = 4.75 if env_id == "ShiroAntFall-v0" else 0.75
    assert env.unwrapped.init_qpos[2] == pytest.approx(z0)
    assert abs(obs["observation"][2] - z0) <= 0.1 + 1e-12


@pytest.mark.parametrize("env_id", list(ANT_MAZES))
def test_goal_cells_are_free(env_id):
    u = make(env_id).unwrapped
    structure = ANT_MAZES[env_id]
    i, j = ml.xy_to_cell(u.eval_goal[0], u.eval_goal[1], structure)
    assert structure[i][j] in (ml.FREE, ml.ROBOT)


def test_push_block_slides_in_x_and_y():
    u = make("ShiroAntPush-v0").unwrapped
    m = u.model
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "movable_2_2")
    assert body > 0
    np.testing.assert_allclose(m.body_pos[body], [0.0, 8.0, 2.0])
    g = geom_id(m, "block_2_2")
    assert m.geom_bodyid[g] == body
    np.testing.assert_allclose(m.geom_size[g], [4.0, 4.0, 2.0])
    assert m.body_mass[body] == pytest.approx(0.0002)
    for axis, vec in (("x", [1, 0, 0]), ("y", [0, 1, 0])):
        j = joint_id(m, f"movable_{axis}_2_2")
        assert j >= 0 and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
        np.testing.assert_allclose(m.jnt_axis[j], vec)
        assert not m.jnt_limited[j]
    assert joint_id(m, "movable_z_2_2") < 0
    assert m.nq == 15 + 2 and m.nv == 14 + 2


def test_fall_block_slides_in_y_and_falls_in_z():
    u = make("ShiroAntFall-v0").unwrapped
    m = u.model
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "movable_2_2")
    np.testing.assert_allclose(m.body_pos[body], [8.0, 8.0, 6.0])
    g = geom_id(m, "block_2_2")
    np.testing.assert_allclose(m.geom_size[g], [3.96, 3.96, 2.0])
    assert m.body_mass[body] == pytest.approx(0.001)
    assert joint_id(m, "movable_x_2_2") < 0
    jy, jz = joint_id(m, "movable_y_2_2"), joint_id(m, "movable_z_2_2")
    assert m.jnt_type[jy] == m.jnt_type[jz] == mujoco.mjtJoint.mjJNT_SLIDE
    assert m.jnt_limited[jy] and m.jnt_limited[jz]
    np.testing.assert_allclose(m.jnt_range[jy], [-8.0, 8.0])
    np.testing.assert_allclose(m.jnt_range[jz], [-4.0, 0.0])
    np.testing.assert_allclose(m.jnt_axis[jz], [0, 0, 1])


def test_fall_platforms_and_chasm():
    u = make("ShiroAntFall-v0").unwrapped
    m = u.model
    platforms = geom_names(m, "elevated_")
    non_chasm = ml.cells(ml.FALL, lambda c: c != ml.CHASM)
    assert len(platforms) == len(non_chasm) == 24 - 2
    for i, j in non_chasm:
        g = geom_id(m, f"elevated_{i}_{j}")
        x, y = ml.cell_center(i, j, ml.FALL)
        np.testing.assert_allclose(m.geom_pos[g], [x, y, 2.0])
        np.testing.assert_allclose(m.geom_size[g], [4.0, 4.0, 2.0])
    for i, j in ml.cells(ml.FALL, lambda c: c == ml.CHASM):
        assert geom_id(m, f"elevated_{i}_{j}") < 0
    assert sorted(ml.cell_center(i, j, ml.FALL) for i, j in ml.cells(ml.FALL, lambda c: c == ml.CHASM)) == [
        (0.0, 16.0),
        (8.0, 16.0),
    ]
    assert len(u.chasm_rects()) == 2
    # the other mazes are not raised
    assert not geom_names(make("ShiroAntMaze-v0").unwrapped.model, "elevated_")


def test_solimp_changed_only_with_movable_blocks():
    for env_id, expected in (
        ("ShiroAntMaze-v0", [0.8, 0.8, 0.01]),
        ("ShiroAntPush-v0", [0.995, 0.995, 0.01]),
        ("ShiroAntFall-v0", [0.995, 0.995, 0.01]),
    ):
        m = make(env_id).unwrapped.model
        np.testing.assert_allclose(m.geom_solimp[geom_id(m, "torso_geom")][:3], expected)
        np.testing.assert_allclose(m.geom_solimp[geom_id(m, "floor")][:3], expected)


# ---------------------------------------------------------------------------------------------- spaces


@pytest.mark.parametrize("env_id", ANT_IDS)
def test_ant_spaces(env_id):
    env = make(env_id)
    u = env.unwrapped
    gdim = 3 if env_id == "ShiroAntFall-v0" else 2
    a = env.action_space
    assert isinstance(a, gym.spaces.Box) and a.shape == (8,) and a.dtype == np.float32
    np.testing.assert_array_equal(a.low, -30.0)
    np.testing.assert_array_equal(a.high, 30.0)
    o = env.observation_space
    assert isinstance(o, gym.spaces.Dict)
    assert o["observation"].shape == (30,) and o["observation"].dtype == np.float64
    assert o["achieved_goal"].shape == o["desired_goal"].shape == (gdim,)
    assert o["achieved_goal"].dtype == o["desired_goal"].dtype == np.float64
    obs, _ = env.reset(seed=0)
    assert obs in o
    assert u.goal_indices == tuple(range(gdim))
    assert u.subgoal_indices == tuple(range(15))
    sg = u.subgoal_space
    assert isinstance(sg, gym.spaces.Box) and sg.dtype == np.float32 and sg.shape == (15,)
    np.testing.assert_array_equal(sg.high, np.float32([10, 10, 0.5, 1, 1, 1, 1, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3]))
    np.testing.assert_array_equal(sg.low, -sg.high)
    np.testing.assert_array_equal(ANT_SUBGOAL_HIGH, sg.high)
    assert isinstance(u.eval_goal, np.ndarray) and u.eval_goal.shape == (gdim,)


def test_observation_layout():
    env = make("ShiroAntPush-v0")  # has block joints after the ant's: they must not leak in
    u = env.unwrapped
    obs, _ = env.reset(seed=3)
    assert obs["observation"][29] == 0.0
    rng = np.random.default_rng(0)
    k = 7
    for _ in range(k):
        obs, *_ = env.step(rng.uniform(-30, 30, 8).astype(np.float32))
    o = obs["observation"]
    q, v = u.data.qpos, u.data.qvel
    np.testing.assert_array_equal(o[0:3], q[0:3])  # torso position
    np.testing.assert_array_equal(o[3:7], q[3:7])  # torso quaternion
    # joints hip_1, ankle_1, ..., hip_4, ankle_4 in qpos order
    for n, name in enumerate(["hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3", "hip_4", "ankle_4"]):
        assert o[7 + n] == q[u.model.jnt_qposadr[joint_id(u.model, name)]]
    np.testing.assert_array_equal(o[15:29], v[:14])
    assert o[29] == pytest.approx(0.001 * k)
    np.testing.assert_array_equal(obs["achieved_goal"], q[:2])
    assert u.model.nq == 17  # the block's two joints exist but are not observed


@pytest.mark.parametrize("env_id", shiro_envs.ENV_IDS)
def test_sb3_check_env(env_id, capsys):
    from stable_baselines3.common.env_checker import check_env

    env = make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # SB3's checker calls env.compute_reward, which Gymnasium 1.x wrappers no longer forward:
        # check the unwrapped env (the wrappers are Gymnasium's own).
        check_env(env.unwrapped)
    messages = [str(w.message) for w in caught]
    if env_id in POINT_IDS:
        assert messages == []
    else:
        # Box(-30, 30) is HIRO's action space (reference 1.3): the only warning left
        assert all("symmetric and normalized Box action space" in m for m in messages), messages


@pytest.mark.parametrize("env_id", ANT_IDS)
def test_goal_marker_is_at_each_episode_goal(env_id):
    # a site compiled at the origin is flagged by MuJoCo as sharing the world's frame and never moved: the marker
    # must follow site_pos from the reset on (a render before the first step reads site_xpos too)
    u = make(env_id).unwrapped
    site = u.model.site("goal").id
    dim = len(u.goal_indices)
    for goal in ([8.0, 8.0, 4.0], [16.0, 0.0, 2.0]):
        u.reset(seed=0, options={"goal": goal[:dim]})
        z = goal[2] if dim == 3 else 0.5
        np.testing.assert_allclose(u.data.site_xpos[site], [goal[0], goal[1], z])
        u.step(np.zeros(8, dtype=np.float32))
        np.testing.assert_allclose(u.data.site_xpos[site], [goal[0], goal[1], z])


# ---------------------------------------------------------------------------------------------- dynamics


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroAntPush-v0", "ShiroAntFall-v0"])
def test_zero_action_stays_near_start(env_id):
    env = make(env_id)
    obs, _ = env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(np.zeros(8, dtype=np.float32))
    assert np.linalg.norm(obs["observation"][:2]) < 1.0
    z0 = 4.75 if env_id == "ShiroAntFall-v0" else 0.75
    assert abs(obs["observation"][2] - z0) < 0.5


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroAntFall-v0", "ShiroPointMaze-v0"])
def test_episode_is_truncated_never_terminated(env_id):
    env = make(env_id)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        n += 1
        assert terminated is False
        assert isinstance(info["is_success"], bool) and "distance" in info
        if truncated:
            break
        assert n < 10_000
    assert n == gym.spec(env_id).max_episode_steps
    u = env.unwrapped
    assert u.compute_terminated(obs["achieved_goal"], obs["desired_goal"], info) is False
    assert not u.compute_terminated(np.zeros((4, 2)), np.ones((4, 2)), {}).any()


@pytest.mark.parametrize("env_id", ANT_IDS + POINT_IDS)
def test_reward_is_minus_distance(env_id):
    env = make(env_id)
    u = env.unwrapped
    env.action_space.seed(1)
    env.reset(seed=1)
    for _ in range(20):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        dist = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
        assert isinstance(reward, float)
        assert reward == pytest.approx(-dist, abs=1e-12)
        assert reward == u.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert info["distance"] == pytest.approx(dist, abs=1e-12)
        assert info["is_success"] == (dist < 5.0)
    # reward on the next observation: it follows the achieved goal after the step
    np.testing.assert_array_equal(obs["achieved_goal"], obs["observation"][list(u.goal_indices)])


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroAntFall-v0", "ShiroPointMaze-v0"])
def test_compute_reward_is_vectorised(env_id):
    u = make(env_id).unwrapped
    d = len(u.goal_indices)
    rng = np.random.default_rng(0)
    ag, dg = rng.normal(size=(16, d)), rng.normal(size=(16, d))
    r = u.compute_reward(ag, dg, [{}] * 16)
    assert r.shape == (16,)
    np.testing.assert_allclose(r, -np.linalg.norm(ag - dg, axis=1))
    assert u.compute_reward(ag[:, None], dg[:, None], None).shape == (16, 1)
    for n in range(3):
        assert u.compute_reward(ag[n], dg[n], {}) == pytest.approx(r[n])


def test_success_flips_at_five():
    env = make("ShiroAntMazeEval-v0")
    u = env.unwrapped
    env.reset(seed=0)
    goal = u.eval_goal
    for offset, expected in ((4.99, True), (5.01, False), (0.0, True), (12.0, False)):
        obs = set_torso(env, goal + np.array([offset, 0.0]))
        info = u._get_info(obs)
        assert info["is_success"] is expected, offset
        assert info["distance"] == pytest.approx(offset)
    # and through a real step: one step moves the ant far less than 1 unit
    set_torso(env, goal + np.array([4.0, 0.0]))
    _, reward, _, _, info = env.step(np.zeros(8, dtype=np.float32))
    assert info["is_success"] is True and -5.0 < reward < -3.0
    set_torso(env, goal + np.array([0.0, 6.0]))
    _, reward, _, _, info = env.step(np.zeros(8, dtype=np.float32))
    assert info["is_success"] is False and reward < -5.0


def test_fall_uses_3d_distance():
    env = make("ShiroAntFall-v0")
    u = env.unwrapped
    env.reset(seed=0)
    np.testing.assert_array_equal(u.eval_goal, [0.0, 27.0, 4.5])
    # xy on the goal but 6 below it: 3-D distance 6 -> not a success
    obs = set_torso(env, [0.0, 27.0, -1.5])
    info = u._get_info(obs)
    assert info["distance"] == pytest.approx(6.0) and info["is_success"] is False
    obs = set_torso(env, [0.0, 27.0, 4.75])
    assert u._get_info(obs)["is_success"] is True
    np.testing.assert_array_equal(obs["achieved_goal"], [0.0, 27.0, 4.75])


# ---------------------------------------------------------------------------------------------- goals, seeding


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroAntFall-v0", "ShiroPointMaze-v0"])
def test_same_seed_same_trajectory(env_id):
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 8 if "Ant" in env_id else 2))
    if "Ant" in env_id:
        actions *= 30
    trajectories = []
    for _ in range(2):
        env = make(env_id, **({} if "Ant" in env_id else {"action_noise_std": 0.1}))
        obs, _ = env.reset(seed=123)
        traj = [np.concatenate([obs["observation"], obs["desired_goal"]])]
        for a in actions:
            obs, r, *_ = env.step(a.astype(np.float32))
            traj.append(np.concatenate([obs["observation"], obs["desired_goal"], [r]]))
        trajectories.append(np.concatenate(traj))
    np.testing.assert_array_equal(trajectories[0], trajectories[1])
    env = make(env_id)
    obs2, _ = env.reset(seed=124)
    assert not np.array_equal(obs2["observation"][:2], trajectories[0][:2])


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroPointMaze-v0"])
def test_training_goals_uniform_and_seeded(env_id):
    env = make(env_id)
    goals = np.array([env.reset(seed=s)[0]["desired_goal"] for s in range(40)])
    assert len({tuple(g) for g in goals}) == 40
    assert goals.min() >= -4.0 and goals.max() <= 20.0
    assert goals.std(axis=0).min() > 4.0  # spread over the box, not a fixed goal
    # unseeded resets keep drawing new goals
    g1 = env.reset()[0]["desired_goal"]
    g2 = env.reset()[0]["desired_goal"]
    assert not np.array_equal(g1, g2)


@pytest.mark.parametrize(
    "env_id,kwargs",
    [
        ("ShiroAntMazeEval-v0", {}),
        ("ShiroAntMaze-v0", {"eval_mode": True}),
        ("ShiroAntMaze-v0", {"goal": (0, 16)}),
        ("ShiroPointMazeEval-v0", {}),
        ("ShiroPointMaze-v0", {"eval_mode": True}),
    ],
)
def test_eval_goal_exactly_0_16(env_id, kwargs):
    env = make(env_id, **kwargs)
    env.action_space.seed(0)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs["desired_goal"], [0.0, 16.0])
    obs, *_ = env.step(env.action_space.sample())
    np.testing.assert_array_equal(obs["desired_goal"], [0.0, 16.0])
    np.testing.assert_array_equal(env.unwrapped.eval_goal, [0.0, 16.0])


def test_fixed_task_goals_and_goal_options():
    assert np.array_equal(make("ShiroAntPush-v0").reset(seed=0)[0]["desired_goal"], [0.0, 19.0])
    assert np.array_equal(make("ShiroAntPush-v0").reset(seed=5)[0]["desired_goal"], [0.0, 19.0])
    assert np.array_equal(make("ShiroAntFall-v0").reset(seed=0)[0]["desired_goal"], [0.0, 27.0, 4.5])
    env = make("ShiroAntMaze-v0", goal=[16.0, 0.0])
    assert np.array_equal(env.reset(seed=0)[0]["desired_goal"], [16.0, 0.0])
    assert np.array_equal(env.reset(options={"goal": [16.0, 16.0]})[0]["desired_goal"], [16.0, 16.0])
    # Push and Fall take a goal too (as the README says): fixed, or one episode's
    push = make("ShiroAntPush-v0", goal=[8.0, 8.0])
    assert np.array_equal(push.reset(seed=0)[0]["desired_goal"], [8.0, 8.0])
    fall = make("ShiroAntFall-v0")
    assert np.array_equal(fall.reset(options={"goal": [8.0, 8.0, 4.0]})[0]["desired_goal"], [8.0, 8.0, 4.0])
    assert np.array_equal(fall.reset()[0]["desired_goal"], [0.0, 27.0, 4.5])


# ---------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroPointMaze-v0"])
def test_bad_actions_raise_value_error(env_id):
    env = make(env_id)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    with pytest.raises(ValueError, match=rf"action has shape \({n - 1},\), expected \({n},\)"):
        env.step(np.zeros(n - 1, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((1, n), dtype=np.float32))
    for bad in (np.nan, np.inf, -np.inf):
        a = np.zeros(n, dtype=np.float32)
        a[1] = bad
        with pytest.raises(ValueError, match="NaN or inf"):
            env.step(a)
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step([0.0] * (n - 1) + [float("nan")])  # a list takes the other path
    env.step(np.zeros(n, dtype=np.float32))  # still usable


@pytest.mark.parametrize("env_id", shiro_envs.ENV_IDS)
def test_unknown_constructor_option_raises_type_error(env_id):
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'no_such_option'"):
        make(env_id, no_such_option=1)


def test_bad_goal_and_reset_options():
    with pytest.raises(ValueError, match="shape"):
        shiro_envs.ShiroAntMazeEnv(goal=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="NaN"):
        shiro_envs.ShiroPointMazeEnv(goal=(np.nan, 2.0))
    env = make("ShiroPointMaze-v0")
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"gaol": [0, 0]})


# ---------------------------------------------------------------------------------------------- rendering, files


def _gl_available():
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    lib = {"egl": "EGL", "osmesa": "OSMesa", "glfw": "glfw"}.get(backend)
    return lib is None or ctypes.util.find_library(lib) is not None


@pytest.mark.skipif(not _gl_available(), reason=f"GL library for MUJOCO_GL={os.environ.get('MUJOCO_GL')} is not installed")
def test_ant_rgb_array_rendering():
    env = make("ShiroAntMaze-v0", render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    env.step(np.zeros(8, dtype=np.float32))
    img = env.render()
    env.close()
    assert isinstance(img, np.ndarray) and img.shape == (64, 96, 3) and img.dtype == np.uint8
    assert img.std() > 0  # not a blank frame


@pytest.mark.skipif(not _gl_available(), reason=f"GL library for MUJOCO_GL={os.environ.get('MUJOCO_GL')} is not installed")
def test_ant_render_draws_the_goal_marker_at_the_goal():
    env = make("ShiroAntMaze-v0", render_mode="rgb_array", width=100, height=100)
    centres = []
    for goal in ([0.0, 16.0], [16.0, 0.0]):
        env.reset(seed=0, options={"goal": goal})
        img = env.render().astype(int)  # before any step
        red = (img[..., 0] > 150) & (img[..., 1] < 100) & (img[..., 2] < 100)
        assert red.sum() > 0
        centres.append(np.argwhere(red).mean(axis=0))
    env.close()
    # the maze spans about 80 of the 100 pixels; the two goals are 16 units apart on each axis
    assert np.all(np.abs(centres[0] - centres[1]) > 20)


def test_point_maze_rgb_array_rendering():
    env = make("ShiroPointMaze-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert isinstance(img, np.ndarray) and img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    # walls grey, free white, the point blue, the goal red
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert {(100, 100, 100), (255, 255, 255), (30, 60, 220), (220, 30, 30)} <= colours
    env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert not np.array_equal(env.render(), img)


@pytest.mark.parametrize("env_id", shiro_envs.ENV_IDS)
def test_render_mode_none_default(env_id):
    env = make(env_id)
    assert env.unwrapped.render_mode is None
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium warns when render() is called without a mode
        assert env.unwrapped.render() is None


def test_no_temp_files_left_behind(tmp_path, monkeypatch):
    """The maze XML is built in memory: nothing lands in the temp folder (a private one, so that other
    processes writing to /tmp cannot fail the test)."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    tmp = tempfile.gettempdir()
    assert tmp == str(tmp_path)
    before = set(os.listdir(tmp))
    envs = [make(env_id) for env_id in shiro_envs.ENV_IDS for _ in range(2)]
    for env in envs:
        env.reset(seed=0)
        env.action_space.seed(0)
        env.step(env.action_space.sample())
        env.close()
    after = set(os.listdir(tmp))
    assert after - before == set()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(width=0.5), "width must be an integer, got 0.5"),
        (dict(height=0), "height must be >= 1, got 0"),
        (dict(reset_noise_scale=float("nan")), "reset_noise_scale must be a finite number >= 0, got nan"),
        (dict(reset_noise_scale=float("inf")), "reset_noise_scale must be a finite number >= 0, got inf"),
        (dict(reset_noise_scale=-0.1), "reset_noise_scale must be a finite number >= 0, got -0.1"),
    ],
)
def test_ant_bad_constructor_values_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ShiroAntMaze-v0", **kwargs)


@pytest.mark.parametrize("env_id", ["ShiroAntMaze-v0", "ShiroPointMaze-v0"])
@pytest.mark.parametrize("value", ["no", 0, None])
def test_eval_mode_must_be_a_bool(env_id, value):
    """``bool("no")`` is True: a config's string would switch the training goals off without a word."""
    with pytest.raises(TypeError, match=f"eval_mode must be True or False, got {value!r}"):
        gym.make(env_id, eval_mode=value)
    env = gym.make(env_id, eval_mode=np.bool_(True))
    assert env.unwrapped.eval_mode is True
    env.close()


def test_ant_takes_a_whole_float_image_size():
    """YAML and JSON configs write 480.0: a whole number is taken, as int() took it before the checks."""
    env = gym.make("ShiroAntMaze-v0", width=96.0, height=64.0)
    assert (env.unwrapped.width, env.unwrapped.height) == (96, 64)
    env.close()
