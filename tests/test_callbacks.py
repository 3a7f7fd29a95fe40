"""Callbacks: the keys each one records (read back from progress.csv), the eval callback's
evaluations.npz and its last-step success criterion on scripted trajectories."""

from __future__ import annotations

import csv
import math
import os
import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.callbacks import (
    HierarchyEvalCallback,
    KLDivergenceCallback,
    StatusLineCallback,
    TemperatureCallback,
    episode_outcome,
)
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)

POINT = "ShiroPointMaze-v0"
POINT_EVAL = "ShiroPointMazeEval-v0"
EVAL_GOAL = np.array([0.0, 16.0])
TINY = dict(net_arch=[16, 16])


# ------------------------------------------------------------------------------------------------
# helpers
def read_csv(path: str) -> dict[str, list[str]]:
    """progress.csv as columns of raw strings ('' where a row has no value)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows, f"{path} has no rows"
    return {k: [r[k] if r[k] is not None else "" for r in rows] for k in rows[0]}


def values(cols: dict[str, list[str]], key: str) -> np.ndarray:
    assert key in cols, f"{key!r} missing from progress.csv (columns: {sorted(cols)})"
    out = np.array([float(v) for v in cols[key] if v != ""])
    assert len(out), f"{key!r} is in progress.csv but never has a value"
    return out


def make_model(tmp_path, variant="shiro-hl-learned", **kwargs) -> HierarchicalSAC:
    model = HierarchicalSAC("GoalMlp", POINT, variant=variant, learning_starts=50, seed=0, policy_kwargs=dict(TINY), **kwargs)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    return model


class ReplayGoalEnv(gym.Env):
    """Replays scripted episodes: ``episodes[k] = (start_xy, [(xy, info), ...])``; the episode is
    truncated after its last scripted step. Observation like the point maze: [x, y, 0.001 t].

    A reset only moves on to the next episode once the current one has been stepped: the callback
    resets explicitly before each episode while DummyVecEnv has already auto-reset after the last."""

    def __init__(self, episodes):
        self.episodes = episodes
        self.k, self.t = -1, 0
        box = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(-np.inf, np.inf, (3,), np.float64), "achieved_goal": box, "desired_goal": box}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self, xy):
        return {
            "observation": np.array([xy[0], xy[1], 0.001 * self.t]),
            "achieved_goal": np.array(xy, dtype=np.float64),
            "desired_goal": EVAL_GOAL.copy(),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.k < 0 or self.t > 0:
            self.k, self.t = self.k + 1, 0
        return self._obs(self.episodes[self.k % len(self.episodes)][0]), {}

    def step(self, action):
        steps = self.episodes[self.k % len(self.episodes)][1]
        xy, info = steps[self.t]
        self.t += 1
        return self._obs(xy), -float(info.get("distance", 0.0)), False, self.t >= len(steps), dict(info)


def _steps(xys, success_at=(), distances=None):
    out = []
    for i, xy in enumerate(xys):
        d = float(np.linalg.norm(np.asarray(xy) - EVAL_GOAL)) if distances is None else distances[i]
        out.append((xy, {"is_success": i in success_at, "distance": d}))
    return out


# ------------------------------------------------------------------------------------------------
# construction without a model, argument checks
def test_bad_callback_arguments_are_refused_by_name():
    """Built before the model, as SB3's callbacks are, and bad arguments refused there, naming the argument."""
    for kwargs, match in (
        (dict(eval_freq=0), "eval_freq must be >= 1, got 0"),
        (dict(eval_freq=2.5), "eval_freq must be an integer, got 2.5"),
        (dict(eval_freq=float("nan")), "eval_freq must be an integer, got nan"),
        (dict(n_eval_episodes=0), "n_eval_episodes must be >= 1, got 0"),
        (dict(max_episode_steps=2.7), "max_episode_steps must be an integer, got 2.7"),
        (dict(resume=True), "resume=True continues the evaluations.npz in log_path: give log_path"),
    ):
        with pytest.raises(ValueError, match=re.escape(match)):
            HierarchyEvalCallback(POINT_EVAL, **kwargs)
    with pytest.raises(TypeError, match="deterministic must be True or False, got 'no'"):
        HierarchyEvalCallback(POINT_EVAL, deterministic="no")
    with pytest.raises(ValueError, match="interval must be >= 1, got 0"):
        KLDivergenceCallback(interval=0)
    with pytest.raises(ValueError, match="interval must be an integer, got 2.5"):
        KLDivergenceCallback(interval=2.5)
    with pytest.raises(ValueError, match="probe_size must be >= 1, got 0"):
        KLDivergenceCallback(probe_size=0)
    with pytest.raises(ValueError, match="every must be an integer, got 2.5"):
        StatusLineCallback(every=2.5)
    with pytest.raises(ValueError, match="every_seconds must be a finite number > 0, got nan"):
        StatusLineCallback(every_seconds=float("nan"))


def test_kl_callback_on_flat_sac_is_a_type_error():
    sac = SAC("MultiInputPolicy", POINT, learning_starts=10, buffer_size=100, policy_kwargs=dict(TINY), seed=0)
    for cb in (KLDivergenceCallback(), TemperatureCallback()):
        with pytest.raises(TypeError, match="HierarchicalSAC"):
            cb.init_callback(sac)


def test_eval_callback_needs_a_single_env(tmp_path):
    model = make_model(tmp_path, variant="hiro")
    vec = DummyVecEnv([lambda: gym.make(POINT_EVAL)] * 2)
    with pytest.raises(ValueError, match="single"):
        HierarchyEvalCallback(vec).init_callback(model)
    # an env id (as rl-zoo passes it) is made when the callback is initialised
    cb = HierarchyEvalCallback(POINT_EVAL, eval_freq=1, n_eval_episodes=1, verbose=0)
    cb.init_callback(model)
    assert cb.eval_env.num_envs == 1
    rate = cb.evaluate()
    assert cb.results["successes"][0].shape == (1,) and cb.results["subgoals_xy"][0].shape == (1, 10, 2)
    # the rate returned is the mean of the successes recorded for that evaluation ...
    assert rate == float(np.mean(cb.results["successes"][-1])) == cb.last_success_rate
    # ... which are the point maze's criterion on the recorded final distance: < 5 at the last step
    assert cb.results["successes"][-1].tolist() == (cb.results["final_distance"][-1] < 5).tolist()


# ------------------------------------------------------------------------------------------------
# KL
def test_kl_callback_records_and_configures(tmp_path):
    model = make_model(tmp_path)  # TD3 low level: the actor changes every policy_delay updates
    cb = KLDivergenceCallback(interval=3, probe_size=17)
    model.learn(300, callback=cb, log_interval=1)
    assert model.kl_interval == 3 and model.kl_probe_size == 17
    assert model.kl_probe is not None and model.kl_probe.shape[0] == 17
    actor_updates = model.policy.low.actor_updates
    assert actor_updates > 0
    assert model.n_kl_measurements == math.ceil(actor_updates / 3), (model.n_kl_measurements, actor_updates)
    cols = read_csv(os.path.join(tmp_path, "progress.csv"))
    assert "kl/low" not in cols, "the KL itself is logged once, by the model (train/low_kl)"
    kl, kl_mean, kl_max = values(cols, "train/low_kl"), values(cols, "kl/low_mean"), values(cols, "kl/low_max")
    assert np.all(kl >= 0) and np.all(np.isfinite(kl))
    assert np.all(np.diff(kl_max) >= 0), "kl/low_max is a running maximum"
    assert np.all(kl_max >= kl) and np.all(kl_max + 1e-12 >= kl_mean)
    assert cb.max_kl >= kl_max[-1]


# ------------------------------------------------------------------------------------------------
# temperatures
@pytest.mark.parametrize("variant", ["hiro", "shiro-hl-learned", "shiro-bl"])
def test_temperature_callback_keys(tmp_path, variant):
    # a 3-d subgoal (x, y, time feature) so that -dim(subgoal) differs from -dim(action) = -2
    model = make_model(tmp_path, variant=variant, subgoal_indices=[0, 1, 2], subgoal_limits=[10, 10, 1])
    cb = TemperatureCallback()
    model.learn(250, callback=cb, log_interval=1)
    cols = read_csv(os.path.join(tmp_path, "progress.csv"))
    temp_keys = sorted(k for k in cols if k.startswith("temperature/"))
    if variant == "hiro":
        assert temp_keys == [], f"TD3 levels have no temperature, got {temp_keys}"
        return
    assert temp_keys == sorted(
        f"temperature/{lv}_target_entropy" for lv in ("high", "low") if lv == "high" or variant == "shiro-bl"
    )
    assert values(cols, "temperature/high_target_entropy")[-1] == -3.0
    high = values(cols, "train/high_ent_coef")  # the temperature itself: the model's, logged once
    assert np.all(high > 0)
    assert np.all(np.isfinite(values(cols, "train/high_entropy")))
    if variant == "shiro-bl":  # constant temperatures 1.0 (high) and 0.1 (low)
        assert np.allclose(high, 1.0)
        assert np.allclose(values(cols, "train/low_ent_coef"), 0.1)
        assert values(cols, "temperature/low_target_entropy")[-1] == -2.0
        assert np.all(np.isfinite(values(cols, "train/low_entropy")))
    else:  # low level TD3
        assert not [k for k in temp_keys if k.startswith("temperature/low")], temp_keys


# ------------------------------------------------------------------------------------------------
# evaluation
def test_eval_callback_logs_and_writes_npz(tmp_path):
    model = make_model(tmp_path, variant="hiro", subgoal_freq=7)
    cb = HierarchyEvalCallback(
        gym.make(POINT_EVAL), eval_freq=100, n_eval_episodes=2, log_path=str(tmp_path / "ev"), verbose=0
    )
    model.learn(300, callback=cb, log_interval=1)
    data = np.load(tmp_path / "ev" / "evaluations.npz")
    E, M, D = 3, 2, math.ceil(100 / 7)
    assert data["timesteps"].tolist() == [100, 200, 300]
    assert data["successes"].shape == (E, M) and data["successes"].dtype == bool
    assert data["final_distance"].shape == (E, M)
    assert data["final_xy"].shape == (E, M, 2)
    assert data["subgoals_xy"].shape == (E, M, D, 2)
    assert data["results"].shape == (E, M) and data["ep_lengths"].tolist() == [[100, 100]] * E  # SB3's keys
    assert np.all(np.isfinite(data["subgoals_xy"])), "every 100-step episode has all its decisions"
    # the eval env's goal is (0, 16): the final distance is the final position's distance to it
    assert np.allclose(data["final_distance"], np.linalg.norm(data["final_xy"] - EVAL_GOAL, axis=-1))
    assert np.array_equal(data["successes"], data["final_distance"] < 5)
    cols = read_csv(os.path.join(tmp_path, "progress.csv"))
    assert np.allclose(values(cols, "eval/success_rate"), data["successes"].mean(1))
    assert np.allclose(values(cols, "eval/mean_final_distance"), data["final_distance"].mean(1))
    assert len(values(cols, "eval/mean_reward")) == E


# ------------------------------------------------------------------------------------------------
# the success criterion
def test_episode_outcome_uses_the_last_step_only():
    middle_success = [
        {"is_success": False, "distance": 9.0},
        {"is_success": True, "distance": 2.0},
        {"is_success": False, "distance": 7.5},
    ]
    late_success = [
        {"is_success": False, "distance": 9.0},
        {"is_success": False, "distance": 6.0},
        {"is_success": True, "distance": 4.0},
    ]
    assert episode_outcome(middle_success[-1]) == (False, 7.5)
    assert episode_outcome(late_success[-1]) == (True, 4.0)
    assert episode_outcome({"is_success": np.bool_(True)})[0] is True
    assert math.isnan(episode_outcome({"is_success": 1.0})[1])
    with pytest.raises(KeyError, match="is_success.*success"):
        episode_outcome({"distance": 1.0})
    # gymnasium-robotics' mazes report ``success`` and no distance: it comes from the terminal observation
    final = {"achieved_goal": np.array([1.0, 1.0]), "desired_goal": np.array([4.0, 5.0])}
    assert episode_outcome({"success": True, "terminal_observation": final}) == (True, 5.0)
    assert episode_outcome({"success": 0.0, "is_success": 1.0, "distance": 2.0}) == (True, 2.0), "is_success first"


def test_eval_callback_scripted_trajectories(tmp_path):
    model = make_model(tmp_path, variant="hiro", subgoal_freq=3)
    starts = [(0.0, 0.0), (1.0, 2.0), (-2.0, 3.0)]
    episodes = [
        # success in the middle, not at the end -> failure
        (starts[0], _steps([(0, 4), (0, 12), (0, 15), (0, 14), (0, 10), (1, 8), (2, 7)], success_at=(2, 3))),
        # failure until the last step -> success
        (starts[1], _steps([(4, 4), (8, 8), (4, 12), (1, 14)], success_at=(3,))),
        # success throughout -> success
        (starts[2], _steps([(0, 15)] * 10, success_at=tuple(range(10)))),
    ]
    cb = HierarchyEvalCallback(ReplayGoalEnv(episodes), eval_freq=1, n_eval_episodes=3, log_path=str(tmp_path), verbose=0)
    cb.init_callback(model)
    assert cb.evaluate() == pytest.approx(2 / 3)
    data = np.load(tmp_path / "evaluations.npz")
    assert data["successes"].tolist() == [[False, True, True]], "success is the last step's is_success"
    last = [ep[1][-1] for ep in episodes]
    assert np.allclose(data["final_xy"][0], [xy for xy, _ in last])
    assert np.allclose(data["final_distance"][0], [info["distance"] for _, info in last])
    assert np.allclose(data["results"][0], [-sum(i["distance"] for _, i in ep[1]) for ep in episodes])
    assert data["ep_lengths"].tolist() == [[7, 4, 10]]
    # decisions every 3 steps: ceil(7/3)=3, ceil(4/3)=2, ceil(10/3)=4 subgoals, NaN-padded to 4
    sub = data["subgoals_xy"]
    assert sub.shape == (1, 3, 4, 2)
    assert [int(np.isfinite(sub[0, i, :, 0]).sum()) for i in range(3)] == [3, 2, 4]
    assert np.all(np.isnan(sub[0, 1, 2:]))
    # the first subgoal is absolute: start position + the high level's (relative) subgoal
    for i, start in enumerate(starts):
        obs = {"observation": np.array([[start[0], start[1], 0.0]]), "desired_goal": EVAL_GOAL[None]}
        _, state = model.predict(obs, state=None, episode_start=np.ones(1, bool), deterministic=True)
        assert np.allclose(sub[0, i, 0], np.asarray(start) + state[0][0, :2], atol=1e-5)

    # an env whose last info has no is_success cannot be scored
    bad = [((0.0, 0.0), [((1, 1), {"is_success": True, "distance": 1.0}), ((2, 2), {"distance": 1.0})])]
    cb_bad = HierarchyEvalCallback(ReplayGoalEnv(bad), eval_freq=1, n_eval_episodes=1, verbose=0)
    cb_bad.init_callback(model)
    with pytest.raises(KeyError, match="is_success"):
        cb_bad.evaluate()


def test_eval_callback_seed_makes_evaluations_repeatable(tmp_path):
    """Seeded eval envs replay the same episodes (start noise, goals); another seed gives others."""
    model = make_model(tmp_path)

    def final_xy(seed):
        cb = HierarchyEvalCallback(POINT, eval_freq=1, n_eval_episodes=3, seed=seed, verbose=0)
        cb.init_callback(model)
        cb.evaluate()
        return cb.results["final_xy"][-1]

    np.testing.assert_array_equal(final_xy(7), final_xy(7))
    assert not np.allclose(final_xy(7), final_xy(8))


class GoalRecorder(gym.Wrapper):
    """Records the desired goal of every episode the eval env starts."""

    def __init__(self, env):
        super().__init__(env)
        self.goals: list[tuple[float, ...]] = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.goals.append(tuple(float(v) for v in obs["desired_goal"]))
        return obs, info


def test_eval_on_several_goals(tmp_path):
    """Each goal gets n_eval_episodes episodes, one goal after the other, and its own logged rate."""
    goals = [(16.0, 0.0), (16.0, 16.0), (0.0, 16.0)]
    model = make_model(tmp_path, variant="hiro")
    env = GoalRecorder(gym.make(POINT_EVAL))
    cb = HierarchyEvalCallback(
        env, eval_freq=100, n_eval_episodes=2, log_path=str(tmp_path / "ev"), eval_goals=goals, verbose=0
    )
    model.learn(200, callback=cb, log_interval=1)
    data = np.load(tmp_path / "ev" / "evaluations.npz")
    assert data["goals"].tolist() == [list(g) for g in goals]
    assert data["successes"].shape == (2, 6) and data["final_xy"].shape == (2, 6, 2)
    # explicit resets carry the goal option; the VecEnv's own reset after each episode does not
    # every explicit reset (the episode's) is followed by the VecEnv's auto-reset to the env's own goal
    assert env.goals[::2] == [g for g in goals for _ in range(2)] * 2
    assert set(env.goals[1::2]) == {(0.0, 16.0)}
    per_episode_goal = np.repeat(np.array(goals), 2, axis=0)
    assert np.allclose(data["final_distance"], np.linalg.norm(data["final_xy"] - per_episode_goal, axis=-1))
    cols = read_csv(os.path.join(tmp_path, "progress.csv"))
    for j, name in enumerate(("16_0", "16_16", "0_16")):
        np.testing.assert_allclose(values(cols, f"eval/success_rate_{name}"), data["successes"][:, 2 * j : 2 * j + 2].mean(1))
        np.testing.assert_allclose(
            values(cols, f"eval/mean_final_distance_{name}"), data["final_distance"][:, 2 * j : 2 * j + 2].mean(1)
        )
    np.testing.assert_allclose(values(cols, "eval/success_rate"), data["successes"].mean(1))


@pytest.mark.parametrize(
    "goals, match",
    [
        ([], "non-empty list of goals"),
        ([[1.0, float("nan")]], "NaN or inf"),
        ([1.0, 2.0], "non-empty list of goals"),
    ],
)
def test_eval_goals_bad_input(goals, match):
    with pytest.raises(ValueError, match=match):
        HierarchyEvalCallback(POINT_EVAL, eval_goals=goals)


def test_eval_goals_of_the_wrong_dimension(tmp_path):
    model = make_model(tmp_path, variant="hiro")
    cb = HierarchyEvalCallback(POINT_EVAL, eval_freq=10, eval_goals=[[0.0, 27.0, 4.5]])
    with pytest.raises(ValueError, match="eval_goals have 3 dims, but the eval env's desired_goal has 2"):
        model.learn(20, callback=cb)


class GoalIgnorer(gym.Wrapper):
    """Drops reset's options, as envs that pick their own goals do (gymnasium-robotics' mazes and Fetch envs)."""

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed)


def test_eval_goals_an_env_does_not_take_are_refused(tmp_path):
    """Episodes are not recorded under a goal the env never set: the first evaluation says which env ignores it."""
    model = make_model(tmp_path, variant="hiro")
    cb = HierarchyEvalCallback(GoalIgnorer(gym.make(POINT_EVAL)), eval_freq=10, n_eval_episodes=1, eval_goals=[[16.0, 0.0]])
    with pytest.raises(
        ValueError, match=r"eval_goals: .* does not take a goal .*asked for \[16.0, 0.0\], its desired_goal is \[0.0, 16.0\]"
    ):
        model.learn(20, callback=cb)


def test_one_dim_subgoals_are_recorded_as_x_with_no_y(tmp_path):
    """A subgoal of one dim (x) is stored as (x, NaN) per decision, not paired with the next decision's x."""
    model = make_model(tmp_path, variant="hiro", subgoal_indices=[0], subgoal_limits=[10.0])
    cb = HierarchyEvalCallback(POINT_EVAL, eval_freq=10, n_eval_episodes=2, log_path=str(tmp_path / "ev"), verbose=0)
    model.learn(20, callback=cb)
    data = np.load(tmp_path / "ev" / "evaluations.npz")
    subgoals, lengths = data["subgoals_xy"][0], data["ep_lengths"][0]  # (episodes, decisions, 2)
    assert np.isnan(subgoals[..., 1]).all()
    decisions = np.isfinite(subgoals[..., 0]).sum(axis=1)
    assert decisions.tolist() == [math.ceil(n / model.subgoal_freq) for n in lengths]


def test_final_xy_of_observations_with_and_without_an_achieved_goal():
    from sb3_shiro.callbacks import final_xy

    assert np.isnan(final_xy({"observation": np.zeros(3), "desired_goal": np.zeros(2)})).all()
    np.testing.assert_array_equal(final_xy({"achieved_goal": np.array([1.0, 2.0, 3.0])}), [1.0, 2.0])
    np.testing.assert_array_equal(final_xy({"achieved_goal": np.array([4.0])}), [4.0, np.nan])


def test_resume_refuses_evaluations_it_would_file_under_other_goals(tmp_path):
    """A resumed evaluation log continues with the same goals and episodes, or is refused before any evaluation."""
    log = str(tmp_path / "ev")
    make_model(tmp_path, variant="hiro").learn(
        20, callback=HierarchyEvalCallback(POINT_EVAL, 10, 2, log_path=log, eval_goals=[(16, 0), (0, 16)], verbose=0)
    )
    saved = (tmp_path / "ev" / "evaluations.npz").read_bytes()
    for kwargs, match in (
        (dict(eval_goals=[(16, 16)]), r"holds evaluations on goals \[\[16.0, 0.0\], \[0.0, 16.0\]\], this callback "),
        (dict(eval_goals=None), "this callback evaluates on the env's own: cannot resume it"),
        (dict(eval_goals=[(16, 0), (0, 16)], n_eval_episodes=3), "holds 4 episodes per evaluation, this callback runs 6"),
    ):
        cb = HierarchyEvalCallback(POINT_EVAL, 10, kwargs.pop("n_eval_episodes", 2), log_path=log, resume=True, **kwargs)
        with pytest.raises(ValueError, match=match):
            make_model(tmp_path, variant="hiro").learn(20, callback=cb)
    with pytest.raises(ValueError, match="exists: resume=True continues it, or give another log_path"):
        make_model(tmp_path, variant="hiro").learn(20, callback=HierarchyEvalCallback(POINT_EVAL, 10, log_path=log))
    assert (tmp_path / "ev" / "evaluations.npz").read_bytes() == saved
    np.savez(tmp_path / "ev" / "evaluations.npz", timesteps=np.array([10]), results=np.zeros((1, 2)))  # SB3's keys
    with pytest.raises(ValueError, match=r"lacks \['ep_lengths', 'successes'"):
        make_model(tmp_path, variant="hiro").learn(
            20, callback=HierarchyEvalCallback(POINT_EVAL, 10, log_path=log, resume=True)
        )


def test_an_eval_env_that_does_not_fit_the_model_is_refused_before_training(tmp_path):
    model = make_model(tmp_path, variant="hiro")
    for env, match in (
        ("ShiroAntMazeEval-v0", r"the eval env ShiroAntMazeEval-v0 does not fit the model: observations"),
        (
            gym.wrappers.RescaleAction(gym.make(POINT_EVAL), np.full(2, -5.0, np.float32), np.full(2, 5.0, np.float32)),
            r"does not fit the model: actions Box\(-5.0, 5.0",
        ),
    ):
        cb = HierarchyEvalCallback(env, eval_freq=10, n_eval_episodes=1, verbose=0)
        with pytest.raises(ValueError, match=match):
            model.learn(5, callback=cb)
    assert model.num_timesteps == 0
