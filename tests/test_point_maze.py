"""Point-maze specifics: wall collisions, the greedy trap, subgoal declaration."""

import gymnasium as gym
import numpy as np
import pytest

import sb3_shiro.envs  # noqa: F401  (registers the ids)
from sb3_shiro.envs import maze_layouts as ml
from sb3_shiro.envs.point_maze import ShiroPointMazeEnv


def inside_a_wall(x, y, rects):
    return any(x0 < x < x1 and y0 < y < y1 for x0, y0, x1, y1 in rects)


def in_wall_union(x, y, structure=ml.MAZE, eps=1e-7):
    """Interior of the union of the wall cells: all four points (x +- eps, y +- eps) lie in wall cells."""

    def wall(px, py):
        i, j = ml.xy_to_cell(px, py, structure)
        return not (0 <= i < len(structure) and 0 <= j < len(structure[i])) or structure[i][j] == ml.WALL

    return all(wall(x + sx, y + sy) for sx in (-eps, eps) for sy in (-eps, eps))


def test_declarations():
    u = gym.make("ShiroPointMaze-v0").unwrapped
    assert u.subgoal_indices == (0, 1) and u.goal_indices == (0, 1)
    assert u.subgoal_space.dtype == np.float32
    np.testing.assert_array_equal(u.subgoal_space.high, [10.0, 10.0])
    np.testing.assert_array_equal(u.subgoal_space.low, [-10.0, -10.0])
    np.testing.assert_array_equal(u.eval_goal, [0.0, 16.0])
    assert u.maze_structure == ml.MAZE and u.cell_size == 8.0
    assert sorted(u.wall_rects()) == sorted(ml.wall_rects(ml.MAZE))
    assert ([-4.0, 4.0, 4.0, 12.0] in [list(r) for r in u.wall_rects()]) and len(u.wall_rects()) == 18
    a = u.action_space
    assert a.shape == (2,) and a.dtype == np.float32 and a.low.min() == -1 and a.high.max() == 1
    assert u.observation_space["observation"].shape == (3,)


@pytest.mark.parametrize("along", ["rows", "cols"])
def test_merged_rects_have_the_same_union(along):
    per_cell = ml.wall_rects(ml.MAZE)
    merged = ml.merged_wall_rects(ml.MAZE, along=along)
    assert len(merged) < len(per_cell)
    pts = np.random.default_rng(0).uniform(-12, 28, (5000, 2))
    for x, y in pts:
        assert inside_a_wall(x, y, per_cell) == inside_a_wall(x, y, merged) == in_wall_union(x, y)
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in merged)
    assert area == 18 * 64.0  # disjoint runs covering the 18 wall cells


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_never_inside_or_through_a_wall(noise):
    env = gym.make("ShiroPointMaze-v0", action_noise_std=noise, max_episode_steps=-1)
    u = env.unwrapped
    rects = u.wall_rects()
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    prev = obs["achieved_goal"]
    for t in range(20_000):
        if t % 2000 == 0:
            prev = u.reset()[0]["achieved_goal"]
        # biased random walks so the point hits walls and corners often
        a = np.clip(rng.normal(0.0, 1.0, 2) + (np.sign(np.sin(t / 37.0)), np.sign(np.cos(t / 53.0))), -1, 1)
        obs, *_ = env.step(a.astype(np.float32))
        x, y = obs["achieved_goal"]
        assert not inside_a_wall(x, y, rects), (t, x, y)
        assert not in_wall_union(x, y) and not u.in_wall(x, y), (t, x, y)
        assert -4.0 <= x <= 20.0 and -4.0 <= y <= 20.0
        # no tunnelling: the point moves at most one step per axis, and never jumps across the inner wall
        assert np.all(np.abs(obs["achieved_goal"] - prev) <= 1.0 + 6 * noise + 1e-9)
        if prev[1] <= 4.0 and -4.0 <= prev[0] < 12.0:
            assert y <= 4.0 or x >= 12.0
        prev = obs["achieved_goal"]


def test_slides_along_walls_and_stops_at_faces():
    u = ShiroPointMazeEnv(reset_noise_scale=0.0)
    u.reset(seed=0)
    u.set_position(0.0, 3.5)
    obs, *_ = u.step(np.array([0.5, 1.0], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [0.5, 4.0])  # slid along y = 4
    obs, *_ = u.step(np.array([-1.0, 1.0], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [-0.5, 4.0])
    u.set_position(19.5, 0.0)
    obs, *_ = u.step(np.array([1.0, -0.2], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [20.0, -0.2])  # outer wall x = 20
    u.set_position(12.5, 8.0)  # the corridor right of the inner wall [-4, 12] x [4, 12]
    obs, *_ = u.step(np.array([-1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [12.0, 8.0])  # inner wall face x = 12
    obs, *_ = u.step(np.array([-1.0, 0.3], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [12.0, 8.3])  # slides along it
    obs, *_ = u.step(np.array([5.0, 0.0], dtype=np.float32))  # clipped to a unit step
    np.testing.assert_allclose(obs["achieved_goal"], [13.0, 8.3])
    # along the seam y = 4 between two wall cells of the right outer wall: blocked at its face x = 20
    u.set_position(19.5, 4.0)
    obs, *_ = u.step(np.array([1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [20.0, 4.0])
    u.set_position(11.0, 4.0)  # under the inner wall, on its face: slides right past its corner
    obs, *_ = u.step(np.array([1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [12.0, 4.0])
    obs, *_ = u.step(np.array([-1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs["achieved_goal"], [11.0, 4.0])
    with pytest.raises(ValueError, match="inside a wall"):
        u.set_position(0.0, 8.0)
    with pytest.raises(ValueError, match="inside a wall"):
        u.set_position(24.0, 4.0)  # on a seam inside the outer wall
    u.set_position(12.0, 4.0)  # a corner of the inner wall is not inside it


def run(env, policy):
    obs, _ = env.reset(seed=0)
    done = False
    info = {}
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        assert not terminated
        done = truncated
    return obs, info


def greedy(obs):
    d = obs["desired_goal"] - obs["achieved_goal"]
    return (d / max(np.linalg.norm(d), 1e-9)).astype(np.float32)


def around_the_u(obs):
    x, y = obs["achieved_goal"]
    if y < 14.0:
        target = (16.0, 0.0) if x < 15.5 and y < 2.0 else (16.0, 16.0)
    else:
        target = obs["desired_goal"]
    d = np.asarray(target) - np.asarray([x, y])
    return (d / max(np.linalg.norm(d), 1e-9)).astype(np.float32)


@pytest.mark.parametrize("noise", [0.0, 0.1])
def test_greedy_fails_going_around_succeeds(noise):
    env = gym.make("ShiroPointMazeEval-v0", action_noise_std=noise)
    obs, info = run(env, greedy)
    assert info["is_success"] is False
    assert obs["achieved_goal"][1] <= 4.0 and info["distance"] > 11.0  # stuck under the inner wall

    obs, info = run(env, around_the_u)
    assert info["is_success"] is True
    assert obs["achieved_goal"][1] > 12.0 and info["distance"] < 5.0


def test_reset_noise_and_seed():
    env = gym.make("ShiroPointMaze-v0")
    o1, _ = env.reset(seed=7)
    o2, _ = env.reset(seed=7)
    np.testing.assert_array_equal(o1["observation"], o2["observation"])
    np.testing.assert_array_equal(o1["desired_goal"], o2["desired_goal"])
    assert np.all(np.abs(o1["observation"][:2]) <= 0.1)
    assert o1["observation"][2] == 0.0
    for k in range(1, 4):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        assert obs["observation"][2] == pytest.approx(0.001 * k)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(max_step=0.0), "max_step must be finite and > 0, got 0.0"),
        (dict(max_step=float("inf")), "max_step must be finite and > 0, got inf"),
        (dict(max_step=float("nan")), "max_step must be finite and > 0, got nan"),
        (dict(action_noise_std=-0.1), "action_noise_std must be a finite number >= 0, got -0.1"),
        (dict(action_noise_std=float("inf")), "action_noise_std must be a finite number >= 0, got inf"),
        (dict(reset_noise_scale=-1.0), "reset_noise_scale must be a finite number >= 0, got -1.0"),
        (dict(reset_noise_scale=float("nan")), "reset_noise_scale must be a finite number >= 0, got nan"),
        (dict(reset_noise_scale=float("inf")), "reset_noise_scale must be a finite number >= 0, got inf"),
        (dict(reset_noise_scale=8.0), r"reset_noise_scale must be <= 4 \(half the cell size 8\).*got 8.0"),
        (dict(reset_noise_scale=4.01), "reset_noise_scale must be <= 4 .*got 4.01"),
        (dict(pixels_per_unit=2.5), "pixels_per_unit must be an integer, got 2.5"),
        (dict(pixels_per_unit=0), "pixels_per_unit must be >= 1, got 0"),
    ],
)
def test_bad_constructor_values_are_refused_by_name(kwargs, match):
    """A NaN or negative noise scale would silently mean none, a fractional pixel count would be truncated."""
    with pytest.raises(ValueError, match=match):
        ShiroPointMazeEnv(**kwargs)


def test_the_largest_reset_noise_never_starts_inside_a_wall():
    """At half a cell (the most allowed) starts spread over the whole start cell, and none lies inside a wall."""
    c = ml.CELL_SIZE / 2
    env = ShiroPointMazeEnv(reset_noise_scale=c)
    starts = np.array([env.reset(seed=k)[0]["achieved_goal"] for k in range(300)])
    assert np.abs(starts).max() <= c and np.abs(starts).max() > 0.9 * c
    assert not any(env.in_wall(x, y) for x, y in starts)


def test_a_goal_option_that_is_no_sequence_of_numbers_is_refused_by_name():
    env = ShiroPointMazeEnv()
    with pytest.raises(ValueError, match=r"goal \{'x': 1\} is not a sequence of 2 numbers"):
        env.reset(options={"goal": {"x": 1}})
    with pytest.raises(ValueError, match="goal 'ab' is not a sequence of 2 numbers"):
        ShiroPointMazeEnv(goal="ab")
    assert env.reset(options={"goal": (16, 16)})[0]["desired_goal"].tolist() == [16.0, 16.0]  # still usable
