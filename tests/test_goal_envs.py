"""Goal envs whose position lives in ``achieved_goal`` (gymnasium-robotics' mazes): ``subgoal_key``, hand-computed
rollouts, training / save-load / evaluation on PointMaze and AntMaze, the warm-up warning, FetchReach under the
pinned mujoco, and the quiet gymnasium-robotics import."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_shiro  # noqa: F401  (registers our ids and gymnasium-robotics')
from sb3_shiro.callbacks import HierarchyEvalCallback
from sb3_shiro.envs.goal_utils import drop_adroit_notice
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)

ACHIEVED = dict(subgoal_key="achieved_goal", subgoal_limits=[5.0, 5.0])
POSITION_WARNING = "may not be a position"


class HiddenXYEnv(gym.Env):
    """Like gymnasium-robotics' AntMaze: the position is only in ``achieved_goal``; ``observation`` is
    ``[t, 0.5]`` (a clock and a constant). Actions move the position; reward = t; episodes of ``max_steps``."""

    def __init__(self, max_steps: int = 7) -> None:
        self.max_steps = max_steps
        box = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.trace: list[np.ndarray] = []  # every achieved goal, resets included

    def _obs(self):
        return {
            "observation": np.array([float(self.t), 0.5]),
            "achieved_goal": self.pos.copy(),
            "desired_goal": np.array([3.0, -1.0]),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = np.array([1.0, 2.0]), 0
        self.trace.append(self.pos.copy())
        return self._obs(), {}

    def step(self, action):
        self.pos = self.pos + np.asarray(action, dtype=np.float64)
        self.t += 1
        self.trace.append(self.pos.copy())
        return self._obs(), float(self.t), False, self.t >= self.max_steps, {"success": False}


def _np(t: th.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()


def test_subgoals_from_achieved_goal_hand_checked():
    """Low-level rows ``[observation, g] -> [observation', ag + g - ag']`` with reward ``-||ag + g - ag'||``; the
    high level's states (start, segment steps, end) are ``[observation, achieved_goal]``."""
    env = HiddenXYEnv(7)
    model = HierarchicalSAC(
        "GoalMlp",
        DummyVecEnv([lambda: env]),
        subgoal_freq=3,
        learning_starts=10**6,
        buffer_size=50,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **ACHIEVED,
    )
    assert model.subgoal_indices == [0, 1], "default: every dim of achieved_goal"
    assert model.policy.high.obs_dim == 2 + 2 + 2, "the high level reads observation, achieved_goal and desired_goal"
    assert model.policy.low.obs_dim == 2 + 2, "the low level reads observation and subgoal"
    model.learn(7)
    ag = np.array(env.trace[:8])  # the episode's 8 achieved goals (the auto-reset's comes after)
    low, high = model.replay_buffer, model.high_replay_buffer
    obs, nxt, rew = _np(low.obs[:7]), _np(low.next_obs[:7]), _np(low.rewards[:7])
    np.testing.assert_allclose(obs[:, :2], [[t, 0.5] for t in range(7)])
    np.testing.assert_allclose(nxt[:, :2], [[t + 1, 0.5] for t in range(7)])
    expected = ag[:-1] + obs[:, 2:] - ag[1:]
    np.testing.assert_allclose(nxt[:, 2:], expected, atol=1e-5)
    np.testing.assert_allclose(rew, -np.linalg.norm(expected, axis=1), rtol=1e-5)
    for i in (0, 1, 3, 4):  # inside a segment the subgoal is carried: next input's subgoal = the following input's
        np.testing.assert_allclose(obs[i + 1, 2:], nxt[i, 2:], atol=1e-6)
    assert high.size() == 3 and high.seg_len[:3].tolist() == [3, 3, 1]
    states = np.array([[t, 0.5, *ag[t]] for t in range(8)], dtype=np.float32)
    np.testing.assert_allclose(_np(high.obs[:3]), states[[0, 3, 6]], atol=1e-6)
    np.testing.assert_allclose(_np(high.next_obs[:3]), states[[3, 6, 7]], atol=1e-6)
    np.testing.assert_allclose(_np(high.seg_obs[0]), states[0:3], atol=1e-6)
    assert model.policy.state_subgoal_indices.tolist() == [2, 3], "the correction reads the states' achieved-goal dims"


def test_predict_carries_the_subgoal_on_achieved_goal():
    model = HierarchicalSAC(
        "GoalMlp",
        HiddenXYEnv(),
        subgoal_freq=3,
        learning_starts=5,
        buffer_size=50,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **ACHIEVED,
    )
    model.learn(20)
    obs = {"observation": np.array([0.0, 0.5]), "achieved_goal": np.array([1.0, 2.0]), "desired_goal": np.array([3.0, -1.0])}
    _, state = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(state[2][0], [1.0, 2.0], err_msg="the subgoal dims' values come from achieved_goal")
    moved = dict(obs, observation=np.array([1.0, 0.5]), achieved_goal=np.array([1.5, 1.0]))
    _, state2 = model.predict(moved, state=state, deterministic=True)
    np.testing.assert_allclose(state2[0][0], state[0][0] + [1.0, 2.0] - [1.5, 1.0], atol=1e-6, err_msg="h(s, g, s')")
    with pytest.raises(ValueError, match="'achieved_goal'"):
        model.predict({"observation": obs["observation"], "desired_goal": obs["desired_goal"]})


def test_low_zero_xy_refused_with_achieved_goal():
    with pytest.raises(ValueError, match="low_zero_xy.*achieved_goal"):
        HierarchicalSAC("GoalMlp", HiddenXYEnv(), low_zero_xy=True, buffer_size=50, **ACHIEVED)


def test_achieved_goal_limits_must_be_given_and_the_key_must_exist():
    with pytest.raises(ValueError, match="subgoal_limits is missing.*'achieved_goal'"):
        HierarchicalSAC("GoalMlp", "ShiroPointMaze-v0", subgoal_key="achieved_goal", buffer_size=50)
    with pytest.raises(ValueError, match="subgoal_key 'goal' unknown"):
        HierarchicalSAC("GoalMlp", HiddenXYEnv(), subgoal_key="goal", buffer_size=50)
    no_ag = DummyVecEnv([lambda: gym.make("ShiroPointMaze-v0")])
    no_ag.observation_space = spaces.Dict({k: v for k, v in no_ag.observation_space.spaces.items() if k != "achieved_goal"})
    with pytest.raises(ValueError, match="no 'achieved_goal' key"):
        HierarchicalSAC("GoalMlp", no_ag, buffer_size=50, **ACHIEVED)


# ------------------------------------------------------------------------------------------------
# the warm-up warning about subgoal dims of observation that look like no position
def _position_warnings(model, steps) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(steps)
    return [str(w.message) for w in caught if POSITION_WARNING in str(w.message)]


def test_warns_once_when_observation_dims_are_no_position():
    """AntMaze's mistake: subgoal_indices [0, 1] of an observation holding no x, y (here a clock and a constant)."""
    model = HierarchicalSAC(
        "GoalMlp",
        HiddenXYEnv(),
        subgoal_indices=[0, 1],
        subgoal_limits=[5, 5],
        learning_starts=20,
        buffer_size=100,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    found = _position_warnings(model, 40)
    assert len(found) == 1, found
    assert "dims [1] stayed nearly constant" in found[0] and "achieved_goal" in found[0] and "subgoal_key" in found[0]
    assert _position_warnings(model, 40) == [], "once per model"


def test_warns_on_antmaze_with_observation_indices():
    """The reported case: AntMaze_UMaze-v5 with subgoal_indices [0, 1] of observation (torso height, a quaternion entry)."""
    model = HierarchicalSAC(
        "GoalMlp",
        "AntMaze_UMaze-v5",
        subgoal_key="observation",  # the default is achieved_goal (env_subgoals)
        subgoal_indices=[0, 1],
        subgoal_limits=[5, 5],
        learning_starts=200,
        buffer_size=300,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    (found,) = _position_warnings(model, 201)
    assert "no subgoal dim ever equalled a dim of 'achieved_goal'" in found and "subgoal_key='achieved_goal'" in found


@pytest.mark.parametrize("env_id", ["ShiroPointMaze-v0", "ShiroAntMaze-v0"])
def test_no_warning_when_subgoal_dims_hold_the_position(env_id):
    model = HierarchicalSAC("GoalMlp", env_id, learning_starts=300, buffer_size=500, policy_kwargs=dict(net_arch=[8]), seed=0)
    assert _position_warnings(model, 301) == []


# ------------------------------------------------------------------------------------------------
# gymnasium-robotics' own mazes, no wrapper
MAZES = [("PointMaze_UMaze-v3", [1.0, 1.0], 60), ("AntMaze_UMaze-v5", [5.0, 5.0], 40)]


@pytest.mark.parametrize("env_id, limits, episode", MAZES)
def test_gymnasium_robotics_maze_trains_saves_and_evaluates(env_id, limits, episode, tmp_path):
    make = dict(max_episode_steps=episode)
    env = make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=make)
    model = HierarchicalSAC(
        "GoalMlp",
        env,
        variant="shiro-bl-learned",
        subgoal_key="achieved_goal",
        subgoal_limits=limits,
        learning_starts=100,
        batch_size=16,
        buffer_size=1000,
        subgoal_freq=5,
        kl_probe_size=16,
        policy_kwargs=dict(net_arch=[16]),
        seed=0,
    )
    model.learn(300)
    assert model.policy.low.n_updates == 200 and model.high_replay_buffer.size() >= 300 // 5
    low = model.replay_buffer
    assert th.isfinite(low.obs[:300]).all() and th.isfinite(low.rewards[:300]).all()
    # the low level's intrinsic reward is minus the remaining distance to the subgoal in x, y
    np.testing.assert_allclose(_np(low.rewards[:300]), -np.linalg.norm(_np(low.next_obs[:300, -2:]), axis=1), rtol=1e-5)
    # save / load: the same deterministic actions and subgoals along a fixed sequence of observations
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = HierarchicalSAC.load(path, env=make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=make))
    assert loaded.subgoal_key == "achieved_goal" and loaded.subgoal_high == limits
    probe = gym.make(env_id, **make)
    obs, _ = probe.reset(seed=1)
    probe.action_space.seed(1)
    states = [None, None]
    for t in range(12):
        outs = []
        for i, m in enumerate((model, loaded)):
            action, states[i] = m.predict(obs, state=states[i], episode_start=np.array([t == 0]), deterministic=True)
            outs.append((action, states[i][0]))
        np.testing.assert_array_equal(outs[0][0], outs[1][0])
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        obs, *_ = probe.step(probe.action_space.sample())
    # SB3's evaluator and ours (the mazes report ``success``; the final distance comes from the goals)
    mean, _ = evaluate_policy(loaded, loaded.get_env(), n_eval_episodes=1, deterministic=True)
    assert math.isfinite(mean)
    cb = HierarchyEvalCallback(gym.make(env_id, **make), eval_freq=1, n_eval_episodes=2, log_path=str(tmp_path), verbose=0)
    loaded.set_logger(configure(str(tmp_path), ["csv"]))
    cb.init_callback(loaded)
    rate = cb.evaluate()
    data = np.load(tmp_path / "evaluations.npz")
    assert data["successes"].shape == (1, 2) and rate == data["successes"].mean()
    assert data["ep_lengths"].tolist() == [[episode, episode]]
    assert np.all(np.isfinite(data["final_distance"])) and np.all(data["final_distance"] > 0)
    assert np.all(np.isfinite(data["subgoals_xy"])) and data["subgoals_xy"].shape == (1, 2, math.ceil(episode / 5), 2)


# ------------------------------------------------------------------------------------------------
# gymnasium-robotics envs with no subgoal option: the space derived from the env
DERIVED = [
    # env id, subgoal key, dims, half-range: +-1.25 cells x c / 10 for the mazes, the longest side of Fetch's workspace
    ("PointMaze_UMaze-v3", "observation", [0, 1], 1.25),
    ("PointMaze_Medium-v3", "observation", [0, 1], 1.25),
    ("AntMaze_UMaze-v5", "achieved_goal", [0, 1], 5.0),
    ("AntMaze_Medium-v5", "achieved_goal", [0, 1], 5.0),
    ("FetchReach-v4", "observation", [0, 1, 2], 0.3),
    ("FetchPush-v4", "observation", [3, 4, 5], 0.3),
    ("FetchPickAndPlace-v4", "observation", [3, 4, 5], 0.45),
    ("FetchSlide-v4", "observation", [3, 4, 5], 0.8),
]


@pytest.mark.parametrize("env_id, key, dims, half", DERIVED)
def test_gymnasium_robotics_subgoal_space_is_derived(env_id, key, dims, half):
    model = HierarchicalSAC("GoalMlp", env_id, buffer_size=10, policy_kwargs=dict(net_arch=[8]))
    assert (model.subgoal_key, model.subgoal_indices) == (key, dims)
    np.testing.assert_allclose(model.subgoal_high, [half] * len(dims))
    np.testing.assert_allclose(model.subgoal_low, [-half] * len(dims))
    # the derivation's claim: those dims hold the achieved goal's values (the position, the object, the gripper)
    env = gym.make(env_id)
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(model.subgoal_values(obs), obs["achieved_goal"][: len(dims)])
    env.close()


def test_the_maze_limits_follow_the_period():
    model = HierarchicalSAC("GoalMlp", "AntMaze_UMaze-v5", subgoal_freq=20, buffer_size=10, policy_kwargs=dict(net_arch=[8]))
    assert model.subgoal_high == [10.0, 10.0], "1.25 x cells of 4 x 20 / 10"
    model = HierarchicalSAC(
        "GoalMlp", "PointMaze_UMaze-v3", subgoal_key="achieved_goal", buffer_size=10, policy_kwargs=dict(net_arch=[8])
    )
    assert (model.subgoal_key, model.subgoal_high) == ("achieved_goal", [1.25, 1.25]), "either key holds x, y there"


def test_no_derivable_limits_name_the_keyword_and_the_flag():
    """AntMaze's observation holds no position: with subgoal_key='observation' nothing is derived for it."""
    with pytest.raises(ValueError) as err:
        HierarchicalSAC("GoalMlp", "AntMaze_UMaze-v5", subgoal_key="observation", buffer_size=10)
    text = str(err.value)
    assert "subgoal_limits is missing for subgoal_indices [0, 1, 2, 3, 4, 5, 6, 7, ...] (105 dims)" in text
    assert "is for 'achieved_goal' dims, not 'observation' ones" in text and "--subgoal-key achieved_goal" in text
    assert "e.g. subgoal_limits=[1.0] * 105" in text and "--subgoal-limits 1 1 1" in text
    with pytest.raises(ValueError, match=r"e\.g\. subgoal_limits=\[1\.0, 1\.0\] .*--subgoal-limits 1 1$"):
        HierarchicalSAC("GoalMlp", HiddenXYEnv(), subgoal_key="achieved_goal", buffer_size=10)


@pytest.mark.slow  # 2,600 Fetch steps and 100 updates of the paper's 300x300 nets
def test_fetch_push_learns_as_written():
    model = HierarchicalSAC("GoalMlp", "FetchPush-v4", seed=0).learn(2600)
    assert model.num_timesteps == 2600 and model.policy.low.n_updates == 100
    assert (model.subgoal_key, model.subgoal_indices) == ("observation", [3, 4, 5])


# ------------------------------------------------------------------------------------------------
# dependencies and the import
def test_fetch_reach_builds_and_steps():
    """gymnasium-robotics' Fetch envs assert on joint types under mujoco >= 3.12: pyproject pins mujoco below it."""
    env = gym.make("FetchReach-v4")
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"} and "is_success" in info
    env.close()


def test_importing_the_package_prints_no_adroit_notice():
    proc = subprocess.run(
        [sys.executable, "-c", "import sb3_shiro, gymnasium_robotics"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert "Adroit" not in proc.stderr and "Adroit" not in proc.stdout, proc.stderr


def test_only_the_adroit_notice_is_dropped():
    notice = (
        "AdroitHandRelocateDense-v1, AdroitHandHammerDense-v1, AdroitHandDoorDense-v1 environment's reward functions "
        "were updated in v1.2.1 without an environment version update.\n"
    )
    other = "gymnasium_robotics: some other warning\n"
    assert drop_adroit_notice(other + notice + other) == other + other
    assert drop_adroit_notice("a line mentioning AdroitHand only\n") == "a line mentioning AdroitHand only\n"
