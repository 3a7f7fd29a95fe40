"""sb3_shiro.evaluation: episodes run and scored apart from the callback, and the arrays one evaluation files."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.callbacks import HierarchyEvalCallback
from sb3_shiro.checkpoints import checkpoint_seed
from sb3_shiro.envs.point_maze import ShiroPointMazeEnv
from sb3_shiro.evaluation import EpisodeOutcome, outcome_arrays, run_episodes
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)

POINT_EVAL = "ShiroPointMazeEval-v0"


def outcome(success: bool, distance: float, n_subgoals: int, ret: float, length: int) -> EpisodeOutcome:
    subgoals = np.arange(2 * n_subgoals, dtype=np.float64).reshape(n_subgoals, 2)
    return EpisodeOutcome(success, distance, np.array([distance, -distance]), subgoals, ret, length, None)


def test_outcome_arrays_a_row_per_episode_with_subgoals_nan_padded():
    arrays = outcome_arrays([outcome(True, 1.5, 3, -4.0, 30), outcome(False, 7.0, 1, -9.5, 10)])
    assert sorted(arrays) == ["ep_lengths", "final_distance", "final_xy", "results", "subgoals_xy", "successes"]
    assert arrays["successes"].dtype == bool and arrays["successes"].tolist() == [True, False]
    assert arrays["final_distance"].tolist() == [1.5, 7.0]
    assert arrays["final_xy"].tolist() == [[1.5, -1.5], [7.0, -7.0]]
    assert arrays["results"].tolist() == [-4.0, -9.5] and arrays["ep_lengths"].tolist() == [30, 10]
    sub = arrays["subgoals_xy"]
    assert sub.shape == (2, 3, 2), "padded to the longest episode's subgoals"
    np.testing.assert_array_equal(sub[0], [[0, 1], [2, 3], [4, 5]])
    np.testing.assert_array_equal(sub[1, 0], [0, 1])
    assert np.isnan(sub[1, 1:]).all()


def single_env() -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make(POINT_EVAL)])


def test_run_episodes_is_what_the_callback_files(tmp_path):
    """The callback's evaluation is run_episodes on its seeded env: the same seed gives the same arrays."""
    model = HierarchicalSAC(
        "GoalMlp", POINT_EVAL, variant="hiro", learning_starts=50, policy_kwargs=dict(net_arch=[16, 16]), seed=1
    )
    model.learn(120)
    goals = np.array([[16.0, 0.0], [0.0, 16.0]])
    cb = HierarchyEvalCallback(single_env(), eval_freq=1, n_eval_episodes=2, seed=5, eval_goals=goals, verbose=0)
    cb.init_callback(model)
    cb.evaluate()
    env = single_env()
    env.seed(checkpoint_seed(5, cb.num_timesteps))  # as the callback seeds its env before each evaluation
    runs = run_episodes(model, env, 2, cap=100, goals=goals)
    assert len(runs) == 4
    arrays = outcome_arrays(runs)
    for key, value in arrays.items():
        np.testing.assert_array_equal(cb.results[key][-1], value, err_msg=key)
    # goal-major: episodes 0-1 ran on (16, 0), 2-3 on (0, 16); each final distance is to its own goal
    np.testing.assert_allclose(arrays["final_distance"], np.linalg.norm(arrays["final_xy"] - np.repeat(goals, 2, 0), axis=1))


def test_run_episodes_of_a_flat_model_has_no_subgoals():
    env = single_env()
    model = SAC("MultiInputPolicy", env, learning_starts=10, policy_kwargs=dict(net_arch=[8]), seed=0)
    runs = run_episodes(model, env, 2, cap=100)
    assert [r.length for r in runs] == [100, 100]
    assert outcome_arrays(runs)["subgoals_xy"].shape == (2, 0, 2)


def test_run_episodes_caps_an_episode_that_never_ends():
    env = DummyVecEnv([lambda: ShiroPointMazeEnv(eval_mode=True)])  # no time limit: its episodes never end
    model = SAC("MultiInputPolicy", env, learning_starts=10, policy_kwargs=dict(net_arch=[8]), seed=0)
    with pytest.warns(UserWarning, match="reached the cap of 7 steps"):
        runs = run_episodes(model, env, 1, cap=7)
    assert runs[0].length == 7
