"""HierarchicalSAC: goal transitions and rewards, variants on the point maze, vec envs, save/load,
stateful predict, presets and overrides, input validation."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from small_models import POINT, TOY_KW, toy_model
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
from toy_env import OpenPlaneGoalEnv

import sb3_shiro  # noqa: F401  (registers ShiroPointMaze-v0)
from sb3_shiro.hsac import DEFAULT_VARIANT, VARIANTS, HierarchicalSAC

th.set_num_threads(1)  # tiny nets on a 2-core machine: extra threads only cost time

TINY = dict(net_arch=[16, 16])


# ------------------------------------------------------------------------------------------------
# helpers
class ScriptEnv(gym.Env):
    """Deterministic goal env: obs [x, y, t], goal fixed; action moves (x, y); reward = t (1, 2, ...).

    ``term_at``: a true termination at that step; ``max_steps``: a time-limit end (truncated)."""

    def __init__(self, max_steps: int = 7, term_at: int | None = None) -> None:
        self.max_steps, self.term_at = max_steps, term_at
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, (3,), np.float64),
                "desired_goal": spaces.Box(-np.inf, np.inf, (2,), np.float64),
            }
        )
        self.action_space = spaces.Box(-2.0, 2.0, (2,), np.float32)

    def _obs(self):
        return {"observation": np.array([*self.pos, float(self.t)]), "desired_goal": np.array([3.0, -1.0])}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = np.zeros(2), 0
        return self._obs(), {}

    def step(self, action):
        self.pos = self.pos + np.asarray(action, dtype=np.float64)
        self.t += 1
        terminated = self.term_at is not None and self.t >= self.term_at
        return self._obs(), float(self.t), terminated, self.t >= self.max_steps, {}


class NaNAfter(gym.Wrapper):
    """Returns a NaN in the observation from step ``n`` on."""

    def __init__(self, env, n: int = 5) -> None:
        super().__init__(env)
        self.n, self.count = n, 0

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.count += 1
        if self.count >= self.n:
            obs = dict(obs)
            obs["observation"] = obs["observation"].copy()
            obs["observation"][1] = np.nan
        return obs, r, term, trunc, info


class NoGoalEnv(OpenPlaneGoalEnv):
    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Dict({"observation": self.observation_space["observation"]})


class FlatEnv(gym.Env):
    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)


def point_vec(n_envs: int = 2, seed: int = 0, vec_env_cls=DummyVecEnv, env_id: str = POINT):
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, vec_env_cls=vec_env_cls)


def point_model(variant: str = DEFAULT_VARIANT, env=None, **kw) -> HierarchicalSAC:
    opts = dict(
        variant=variant,
        learning_starts=100,
        batch_size=32,
        buffer_size=2000,
        subgoal_freq=5,
        kl_interval=1,
        kl_probe_size=32,
        policy_kwargs=TINY,
        seed=0,
    )
    opts.update(kw)
    return HierarchicalSAC("GoalMlp", env if env is not None else point_vec(), **opts)


def _np(t: th.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()


# ------------------------------------------------------------------------------------------------
# goal transition, intrinsic reward, segments: hand-computed
def _obs(x, y, t, goal=(3.0, -1.0)):
    return {"observation": np.array([[x, y, t]], dtype=np.float64), "desired_goal": np.array([goal], dtype=np.float64)}


@pytest.mark.parametrize("warm_up", [True, False])
def test_goal_transition_and_rewards_hand_computed(warm_up):
    """Drive _sample_action/_store_transition by hand: c=3, low scale 2, high scale 0.5."""
    model = HierarchicalSAC(
        "GoalMlp",
        DummyVecEnv([ScriptEnv]),
        variant="shiro-bl",
        subgoal_freq=3,
        low_reward_scale=2.0,
        high_reward_scale=0.5,
        learning_starts=10**6 if warm_up else 0,
        buffer_size=50,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **TOY_KW,
    )
    decisions = [np.array([[1.0, -2.0]]), np.array([[2.0, 2.0]]), np.array([[-1.0, 1.0]])]
    queue = list(decisions)
    if warm_up:
        model.np_random_subgoals = lambda n: queue.pop(0).astype(np.float32)
    else:
        model.policy.choose_subgoal = lambda o, g, deterministic: th.as_tensor(queue.pop(0), dtype=th.float32)
    low, high = model.replay_buffer, model.high_replay_buffer
    actions = []

    def step(new_obs, reward, done=False, info=None):
        unscaled, scaled = model._sample_action(model.learning_starts, None, 1)
        assert np.allclose(unscaled, 2.0 * scaled), "action box [-2, 2]: env action = 2 x scaled action"
        assert np.all(np.abs(scaled) <= 1.0)
        actions.append(scaled[0].copy())
        model._store_transition(low, scaled, new_obs, np.array([reward], np.float32), np.array([done]), [info or {}])

    model._last_obs = _obs(0.0, 0.0, 0.0)
    step(_obs(0.5, 0.25, 1.0), 1.0)
    step(_obs(1.5, -1.0, 2.0), 2.0)
    assert high.size() == 0, "a segment closes only after subgoal_freq steps"
    step(_obs(1.0, -1.0, 3.0), 4.0)
    assert high.size() == 1
    # a time-limit end after one step of the second segment: reset obs comes back, the terminal one in info
    term = {k: v[0] for k, v in _obs(2.0, -1.5, 4.0).items()}
    step(_obs(0.0, 0.0, 0.0, goal=(-3.0, 3.0)), 8.0, True, {"terminal_observation": term, "TimeLimit.truncated": True})
    # a true termination one step into the next episode
    term = {k: v[0] for k, v in _obs(0.5, 0.5, 1.0, goal=(-3.0, 3.0)).items()}
    step(_obs(0.0, 0.0, 0.0), -1.0, True, {"terminal_observation": term, "TimeLimit.truncated": False})
    assert queue == [], "a new subgoal at t=0, after c=3 steps, and after each episode end"

    # low level: input [s, g], next input [s', s + g - s'], reward -2 ||s + g - s'||
    exp_obs = [[0, 0, 0, 1, -2], [0.5, 0.25, 1, 0.5, -2.25], [1.5, -1, 2, -0.5, -1], [1, -1, 3, 2, 2], [0, 0, 0, -1, 1]]
    exp_next = [
        [0.5, 0.25, 1, 0.5, -2.25],
        [1.5, -1, 2, -0.5, -1],
        [1, -1, 3, 0, -1],
        [2, -1.5, 4, 1, 2.5],
        [0.5, 0.5, 1, -1.5, 0.5],
    ]
    exp_reward = [-2 * math.hypot(*row[3:]) for row in exp_next]
    assert low.size() == 5
    np.testing.assert_allclose(_np(low.obs[:5]), exp_obs, atol=1e-6)
    np.testing.assert_allclose(_np(low.next_obs[:5]), exp_next, atol=1e-6)
    np.testing.assert_allclose(_np(low.rewards[:5]), exp_reward, rtol=1e-6)
    np.testing.assert_allclose(_np(low.actions[:5]), np.array(actions), atol=1e-7)
    assert _np(low.dones[:5]).tolist() == [0, 0, 0, 0, 1], "time-limit end bootstraps (0), termination does not (1)"

    # high level: one full segment, one cut by the time limit, one cut by a termination
    assert high.size() == 3
    assert high.seg_len[:3].tolist() == [3, 1, 1]
    np.testing.assert_allclose(_np(high.rewards[:3]), [0.5 * (1 + 2 + 4), 0.5 * 8, 0.5 * -1], rtol=1e-6)
    np.testing.assert_allclose(_np(high.subgoals[:3]), [[1, -2], [2, 2], [-1, 1]])
    np.testing.assert_allclose(_np(high.obs[:3]), [[0, 0, 0], [1, -1, 3], [0, 0, 0]])
    np.testing.assert_allclose(_np(high.goals[:3]), [[3, -1], [3, -1], [-3, 3]])
    np.testing.assert_allclose(_np(high.next_obs[:3]), [[1, -1, 3], [2, -1.5, 4], [0.5, 0.5, 1]])
    np.testing.assert_allclose(_np(high.next_goals[:3]), [[3, -1], [3, -1], [-3, 3]])
    assert _np(high.dones[:3]).tolist() == [0, 0, 1]
    np.testing.assert_allclose(_np(high.seg_obs[0]), [[0, 0, 0], [0.5, 0.25, 1], [1.5, -1, 2]])
    np.testing.assert_allclose(_np(high.seg_actions[0]), np.array(actions[:3]), atol=1e-7)
    np.testing.assert_allclose(_np(high.seg_obs[1]), [[1, -1, 3], [0, 0, 0], [0, 0, 0]], err_msg="padding is zero")
    np.testing.assert_allclose(_np(high.seg_actions[1, 0]), actions[3], atol=1e-7)
    assert (_np(high.seg_actions[1, 1:]) == 0).all() and (_np(high.seg_actions[2, 1:]) == 0).all()


def _check_low_rows(low_obs, low_next, low_rew, scale, idx=(0, 1), obs_dim=3):
    idx = list(idx)
    g = low_obs[:, obs_dim:]
    expected_next = low_obs[:, idx] + g - low_next[:, idx]
    np.testing.assert_allclose(low_next[:, obs_dim:], expected_next, atol=1e-5, err_msg="next subgoal = s + g - s'")
    np.testing.assert_allclose(low_rew, -scale * np.linalg.norm(expected_next, axis=1), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    "max_steps, term_at, seg_lens, seg_rewards, seg_dones, low_dones_at",
    [
        (7, None, [3, 3, 1] * 2, [6, 15, 7] * 2, [0, 0, 0] * 2, []),
        (7, 5, [3, 2] * 2, [6, 9] * 2, [0, 1] * 2, [4, 9]),
        (6, None, [3, 3] * 2, [6, 15] * 2, [0, 0] * 2, []),
    ],
    ids=["time-limit-short-segment", "termination", "aligned"],
)
def test_segments_through_learn(max_steps, term_at, seg_lens, seg_rewards, seg_dones, low_dones_at):
    """Two episodes with a real rollout loop (warm-up only): segments close every c=3 steps and at the
    episode end, keep their true length, sum the env rewards (t = 1, 2, ...) and mark terminations."""
    ep_len = term_at or max_steps
    model = HierarchicalSAC(
        "GoalMlp",
        DummyVecEnv([lambda: ScriptEnv(max_steps, term_at)]),
        subgoal_freq=3,
        high_reward_scale=0.5,
        low_reward_scale=1.5,
        learning_starts=10**6,
        buffer_size=100,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **TOY_KW,
    )
    model.learn(2 * ep_len)
    low, high = model.replay_buffer, model.high_replay_buffer
    n = 2 * ep_len
    assert low.size() == n and high.size() == len(seg_lens)
    assert high.seg_len[: len(seg_lens)].tolist() == seg_lens
    np.testing.assert_allclose(_np(high.rewards[: len(seg_lens)]), 0.5 * np.array(seg_rewards, float), rtol=1e-6)
    assert _np(high.dones[: len(seg_lens)]).tolist() == seg_dones
    dones = np.zeros(n)
    dones[low_dones_at] = 1
    assert _np(low.dones[:n]).tolist() == dones.tolist()
    lo, ln, lr, la = _np(low.obs[:n]), _np(low.next_obs[:n]), _np(low.rewards[:n]), _np(low.actions[:n])
    _check_low_rows(lo, ln, lr, 1.5)
    # segment contents match the low-level rows; the subgoal is carried between rows inside a segment
    row = 0
    for j, length in enumerate(seg_lens):
        np.testing.assert_allclose(_np(high.seg_obs[j, :length]), lo[row : row + length, :3])
        np.testing.assert_allclose(_np(high.seg_actions[j, :length]), la[row : row + length])
        assert (_np(high.seg_obs[j, length:]) == 0).all() and (_np(high.seg_actions[j, length:]) == 0).all()
        np.testing.assert_allclose(_np(high.subgoals[j]), lo[row, 3:], err_msg="segment subgoal = low-level input")
        np.testing.assert_allclose(_np(high.obs[j]), lo[row, :3])
        np.testing.assert_allclose(_np(high.next_obs[j]), ln[row + length - 1, :3])
        for i in range(row, row + length - 1):
            np.testing.assert_allclose(lo[i + 1, 3:], ln[i, 3:], atol=1e-6)
        row += length
    assert (np.abs(_np(high.subgoals[: len(seg_lens)])) <= 5).all(), "warm-up subgoals are drawn in the box"


def test_segments_two_envs_are_independent():
    env = DummyVecEnv([lambda: ScriptEnv(7), lambda: ScriptEnv(5, term_at=4)])
    model = HierarchicalSAC(
        "GoalMlp",
        env,
        subgoal_freq=3,
        learning_starts=10**6,
        buffer_size=100,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **TOY_KW,
    )
    model.learn(28)  # 14 steps per env: env 0 = 7 + 7, env 1 = 4 + 4 + 4 + 2 (open)
    high = model.high_replay_buffer
    lens = high.seg_len[: high.size()].tolist()
    assert sorted(lens) == sorted([3, 3, 1] * 2 + [3, 1] * 3)
    assert high.size() == 12
    np.testing.assert_allclose(
        np.sort(_np(high.rewards[:12])), np.sort(0.1 * np.array([6, 15, 7] * 2 + [6, 4] * 3)), rtol=1e-6
    )
    assert int(_np(high.dones[:12]).sum()) == 3
    _check_low_rows(
        _np(model.replay_buffer.obs[:28]), _np(model.replay_buffer.next_obs[:28]), _np(model.replay_buffer.rewards[:28]), 1.0
    )


def test_new_learn_with_env_reset_starts_fresh_segments():
    """``learn`` (reset_num_timesteps=True) resets the env; no high-level segment may span that reset and the
    first step after it must get a new subgoal chosen at the reset observation."""
    model = HierarchicalSAC(
        "GoalMlp",
        DummyVecEnv([lambda: ScriptEnv(7)]),
        subgoal_freq=3,
        learning_starts=10**6,
        buffer_size=100,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **TOY_KW,
    )
    model.learn(5)  # stops in the middle of the second segment (t = 5 of 7)
    model.learn(7)  # resets the env: a fresh episode of 7 steps
    high = model.high_replay_buffer
    n = high.size()
    t_start, t_next = _np(high.obs[:n, 2]), _np(high.next_obs[:n, 2])
    lens = high.seg_len[:n].numpy()
    for j in range(n):
        t_seg = _np(high.seg_obs[j, : lens[j], 2])
        assert np.array_equal(t_seg, t_start[j] + np.arange(lens[j])) and t_next[j] == t_start[j] + lens[j], (
            f"segment {j} spans an env reset: times {t_seg.tolist()} -> {t_next[j]}; the open segments (and the "
            "current subgoals) must be reset when learn() resets the env"
        )
    # the second run's 7 steps form segments 3, 3, 1 starting at t = 0, 3, 6, after the first run's closed one
    # (t = 0) and, if the open segment is stored as cut short rather than dropped, the one at t = 3
    assert sorted(t_start.tolist()) in ([0, 0, 3, 6], [0, 0, 3, 3, 6])
    low = model.replay_buffer
    first = _np(low.obs[5])  # first low-level row of the second run (at the reset observation)
    starts = [j for j in range(n) if t_start[j] == 0 and np.allclose(_np(high.seg_obs[j, 0]), first[:3])]
    assert any(np.allclose(_np(high.subgoals[j]), first[3:]) for j in starts), (
        "the low level's first subgoal after the reset must be a new high-level decision"
    )


def test_same_seed_same_run():
    def run():
        model = toy_model(variant="shiro-bl-learned", learning_starts=20)
        model.learn(60)
        return model

    a, b = run(), run()
    assert th.equal(a.replay_buffer.obs, b.replay_buffer.obs)
    assert th.equal(a.high_replay_buffer.subgoals, b.high_replay_buffer.subgoals)
    for (k, v), (_, w) in zip(a.policy.state_dict().items(), b.policy.state_dict().items()):
        same = th.equal(v, w) if isinstance(v, th.Tensor) else v == w  # extra state: update counters
        assert same, f"{k} differs between two runs with the same seed"


# ------------------------------------------------------------------------------------------------
# every variant on the point maze
LEARNED = {"shiro-hl-learned": ("high",), "shiro-ll-learned": ("low",), "shiro-bl-learned": ("high", "low")}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_variant_learns_on_point_maze(variant):
    model = point_model(variant)
    init = {lvl: getattr(model.policy, lvl).temperature for lvl in ("high", "low")}
    model.learn(500)
    assert model.num_timesteps == 500
    assert model.replay_buffer.size() == 500
    assert model.high_replay_buffer.size() == 100  # 2 envs x 250 steps / c=5 (episodes of 100 end on a boundary)
    low, high = model.policy.low, model.policy.high
    assert low.n_updates == (500 - 100) // 2, "one low-level update per (2-env) rollout step after warm-up"
    assert high.n_updates == low.n_updates // 5, "one high-level update per high_train_freq (= c) low updates"
    # the last of the 200 updates moves the actor for both kinds (TD3: an even update with policy_delay=2)
    assert model.last_low_kl is not None and math.isfinite(model.last_low_kl) and model.last_low_kl > 0
    # time-limit ends (100-step episodes) are not terminal at either level
    assert float(model.replay_buffer.dones.sum()) == 0 and float(model.high_replay_buffer.dones.sum()) == 0
    for buf in (model.replay_buffer, model.high_replay_buffer):
        for name, value in vars(buf).items():
            if isinstance(value, th.Tensor) and value.is_floating_point():
                assert th.isfinite(value).all(), f"{type(buf).__name__}.{name} has non-finite values"
    _check_low_rows(_np(model.replay_buffer.obs), _np(model.replay_buffer.next_obs), _np(model.replay_buffer.rewards), 1.0)
    for lvl in ("high", "low"):
        t = getattr(model.policy, lvl).temperature
        if lvl in LEARNED.get(variant, ()):
            assert t != init[lvl] and math.isfinite(t), f"{lvl} temperature is learned and must move"
        else:
            assert t == init[lvl], f"{lvl} temperature must stay constant"
    obs = model.env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (2, 2) and np.all(np.abs(actions) <= 1)


@pytest.mark.parametrize("variant", ["hiro", "shiro-ll"])
@pytest.mark.parametrize("interval", [2, 10])
def test_kl_is_measured_across_actor_updates(variant, interval):
    """A TD3 actor changes every policy_delay updates: an even interval must not land on the
    critic-only updates (which would always report KL = 0)."""
    model = point_model(variant, kl_interval=interval).learn(400)
    assert model.n_kl_measurements > 0
    assert model.last_low_kl is not None and model.last_low_kl > 0.0, (
        f"{variant} with kl_interval={interval}: the KL must be taken across an update that moves the actor"
    )


def test_kl_interval_zero_never_measures():
    model = point_model(kl_interval=0).learn(200)
    assert model.last_low_kl is None
    assert model.kl_probe is None


def test_subproc_vec_env_point_maze():
    env = point_vec(n_envs=2, vec_env_cls=SubprocVecEnv, env_id="sb3_shiro:ShiroPointMaze-v0")
    try:
        model = point_model(env=env)
        assert model.subgoal_indices == [0, 1]
        assert model.subgoal_low == [-10.0, -10.0] and model.subgoal_high == [10.0, 10.0]
        model.learn(300)
        assert model.num_timesteps == 300 and model.replay_buffer.size() == 300
        assert model.policy.low.n_updates == 100 and model.high_replay_buffer.size() == 60
        _check_low_rows(
            _np(model.replay_buffer.obs[:300]),
            _np(model.replay_buffer.next_obs[:300]),
            _np(model.replay_buffer.rewards[:300]),
            1.0,
        )
    finally:
        env.close()


# ------------------------------------------------------------------------------------------------
# save / load
def _rollout_actions(model, n_steps=25, seed=3):
    """Deterministic actions along a fixed state sequence, feeding back the model's own hierarchy state."""
    env = gym.make(POINT)
    obs, _ = env.reset(seed=seed)
    state, out, start = None, [], True
    rng = np.random.default_rng(seed)
    for _ in range(n_steps):
        action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        out.append((action.copy(), state[0].copy()))
        start = False
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))  # same states for every model
    return out


def _opt_tensor(learner, name):
    state = getattr(learner, name).state_dict()["state"]
    return state[0]["exp_avg"].clone()


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_save_load_round_trip(tmp_path, variant):
    model = point_model(variant).learn(200)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = HierarchicalSAC.load(path, env=point_vec(seed=1))
    assert loaded.variant == variant and loaded.num_timesteps == 200
    assert loaded.subgoal_indices == model.subgoal_indices and loaded.subgoal_freq == 5
    for (a1, g1), (a2, g2) in zip(_rollout_actions(model), _rollout_actions(loaded)):
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(g1, g2)
    for lvl in ("high", "low"):
        src, dst = getattr(model.policy, lvl), getattr(loaded.policy, lvl)
        assert dst.kind == src.kind
        assert set(dst.optimizers()) == set(src.optimizers())
        for name in src.optimizers():
            assert th.equal(_opt_tensor(src, name), _opt_tensor(dst, name)), f"{lvl}.{name} state lost in save/load"
        if src.kind == "sac":
            assert th.equal(src.log_ent_coef.detach(), dst.log_ent_coef.detach())
            assert dst.learn_ent_coef == src.learn_ent_coef and dst.target_entropy == src.target_entropy
            if dst.learn_ent_coef:  # the optimiser still drives the loaded parameter
                assert dst.ent_coef_optimizer.param_groups[0]["params"][0] is dst.log_ent_coef
        for key, value in src.state_dict().items():
            other = dst.state_dict()[key]
            same = th.equal(value, other) if isinstance(value, th.Tensor) else value == other  # extra state: counters
            assert same, f"{lvl} {key} differs after load"
    # training continues after load
    before = loaded.policy.low.actor.state_dict()
    before = {k: v.clone() for k, v in before.items()}
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps == 300
    assert loaded.replay_buffer.size() == 100
    changed = any(not th.equal(v, loaded.policy.low.actor.state_dict()[k]) for k, v in before.items())
    assert changed, "the low-level actor must keep training after load"


def test_save_load_keeps_update_counters(tmp_path):
    """Resuming must continue the schedules that depend on the learners' update counts: TD3's policy-delay
    phase, the KL measurement interval and the high-level update period (SB3's TD3 keeps its counter)."""
    model = point_model("hiro", kl_interval=4).learn(201)  # 51 low updates: an odd count, mid-period for the rest
    path = tmp_path / "m.zip"
    model.save(path)
    loaded = HierarchicalSAC.load(path, env=point_vec())
    for lvl in ("high", "low"):
        src, dst = getattr(model.policy, lvl).n_updates, getattr(loaded.policy, lvl).n_updates
        assert dst == src, f"policy.{lvl}.n_updates is {dst} after load, {src} when saved"
    assert loaded._low_updates_since_high == model._low_updates_since_high, "high-level update phase lost in load"


def test_load_user_env_with_explicit_subgoal_keywords(tmp_path):
    """An env that declares no subgoal space works with keywords; the saved model must load with it."""
    model = toy_model().learn(30)
    path = tmp_path / "toy.zip"
    model.save(path)
    try:
        loaded = HierarchicalSAC.load(path, env=OpenPlaneGoalEnv(max_steps=20))
    except ValueError as err:
        pytest.fail(
            "HierarchicalSAC.load(path, env=...) must restore subgoal_indices/subgoal_limits from the saved model "
            f"instead of re-reading them from an env that declares none; got ValueError: {err}"
        )
    assert loaded.subgoal_indices == [0, 1] and loaded.subgoal_high == [5.0, 5.0]
    obs, _ = OpenPlaneGoalEnv().reset(seed=0)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_load_without_env_for_predict(tmp_path):
    """SB3 models load without an env (for predict only)."""
    model = point_model().learn(150)
    path = tmp_path / "m.zip"
    model.save(path)
    try:
        loaded = HierarchicalSAC.load(path)
    except (ValueError, AttributeError) as err:
        pytest.fail(f"HierarchicalSAC.load(path) without env must work for predict (as in SB3); got {err!r}")
    for (a1, g1), (a2, g2) in zip(_rollout_actions(model, 8), _rollout_actions(loaded, 8)):
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(g1, g2)


# ------------------------------------------------------------------------------------------------
# predict
def test_evaluate_policy_with_state():
    model = point_model().learn(150)
    env = make_vec_env("ShiroPointMazeEval-v0", n_envs=1, seed=0)
    episode_rewards, _ = evaluate_policy(model, env, n_eval_episodes=2, deterministic=True, return_episode_rewards=True)
    # the same episodes by hand, predict carrying the subgoal in its state: evaluate_policy used that state
    env = make_vec_env("ShiroPointMazeEval-v0", n_envs=1, seed=0)
    by_hand, obs, state, start = [], env.reset(), None, np.ones(1, bool)
    for _ in range(2):  # the second episode starts from the VecEnv's own reset, as in evaluate_policy
        total, done = 0.0, False
        while not done:
            action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
            obs, reward, dones, _ = env.step(action)
            total, done, start = total + float(reward[0]), bool(dones[0]), dones
        by_hand.append(total)
    assert episode_rewards == pytest.approx(by_hand, rel=1e-6)
    # two envs at once: one episode in each (evaluate_policy's split of 2 episodes over 2 envs), by hand again,
    # the subgoal state carried per env and restarted where that env's episode starts
    mean2, std2 = evaluate_policy(model, make_vec_env("ShiroPointMazeEval-v0", n_envs=2, seed=0), n_eval_episodes=2)
    env = make_vec_env("ShiroPointMazeEval-v0", n_envs=2, seed=0)
    obs, state, start = env.reset(), None, np.ones(2, bool)
    totals, finished = np.zeros(2), np.zeros(2, bool)
    while not finished.all():
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, reward, dones, _ = env.step(action)
        totals += np.where(finished, 0.0, reward)
        finished |= dones
        start = dones
    assert (mean2, std2) == pytest.approx((totals.mean(), totals.std()), rel=1e-6)


def test_predict_subgoal_schedule_and_episode_start():
    model = point_model(subgoal_freq=4).learn(150)
    calls = []
    orig = model.policy.choose_subgoal

    def spy(o, g, deterministic):
        out = orig(o, g, deterministic)
        calls.append(out.clone())
        return out

    model.policy.choose_subgoal = spy
    env = gym.make(POINT)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    state, prev_obs = None, None
    decided_at = []
    for t in range(14):
        start = t == 6  # an episode start in the middle of a period resets the counter
        n_before = len(calls)
        _, new_state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        decided = len(calls) > n_before
        if decided:
            decided_at.append(t)
            np.testing.assert_allclose(new_state[0], _np(calls[-1]), atol=1e-6)
        else:
            expected = state[0] + prev_obs[:2] - obs["observation"][:2]  # h(s, g, s') on the subgoal dims
            np.testing.assert_allclose(new_state[0][0], expected[0], atol=1e-5)
        np.testing.assert_allclose(new_state[2][0], obs["observation"][:2], atol=1e-6)
        state, prev_obs = new_state, obs["observation"].copy()
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    assert decided_at == [0, 4, 6, 10], f"new subgoals at calls {decided_at}"


def test_predict_deterministic_repeatable_and_shapes():
    model = point_model().learn(150)
    obs, _ = gym.make(POINT).reset(seed=0)
    a1, s1 = model.predict(obs, deterministic=True)
    a2, s2 = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(s1[0], s2[0])
    assert a1.shape == (2,)
    a3, _ = model.predict(obs, state=s1, deterministic=True)
    a4, _ = model.predict(obs, state=s1, deterministic=True)
    np.testing.assert_array_equal(a3, a4)
    vec = {k: np.stack([v, v]) for k, v in obs.items()}
    av, sv = model.predict(vec, deterministic=True)
    assert av.shape == (2, 2) and sv[0].shape == (2, 2)
    np.testing.assert_allclose(av[0], a1, atol=1e-6)
    with pytest.raises(ValueError, match="dict observation"):
        model.predict(obs["observation"])
    with pytest.raises(ValueError, match="state subgoal has shape"):
        model.predict(vec, state=s1, deterministic=True)


# ------------------------------------------------------------------------------------------------
# presets and overrides
EXPECTED = {  # level: (kind, initial temperature, learned)
    "hiro": (("td3", None, None), ("td3", None, None)),
    "shiro-hl": (("sac", 1.0, False), ("td3", None, None)),
    "shiro-hl-learned": (("sac", 1.0, True), ("td3", None, None)),
    "shiro-ll": (("td3", None, None), ("sac", 0.1, False)),
    "shiro-ll-learned": (("td3", None, None), ("sac", 0.1, True)),
    "shiro-bl": (("sac", 1.0, False), ("sac", 0.1, False)),
    "shiro-bl-learned": (("sac", 1.0, True), ("sac", 0.1, True)),
}


def _check_level(learner, kind, temp, learned):
    assert learner.kind == kind
    if kind == "sac":
        assert learner.temperature == pytest.approx(temp)
        assert learner.learn_ent_coef is learned
    else:
        assert learner.temperature is None


def test_variant_table_is_covered():
    assert set(VARIANTS) == set(EXPECTED)
    assert DEFAULT_VARIANT == "shiro-hl-learned"


@pytest.mark.parametrize("variant", sorted(EXPECTED))
def test_variant_presets(variant):
    model = toy_model(variant=variant, subgoal_indices=[0], subgoal_limits=[4.0])
    high, low = EXPECTED[variant]
    _check_level(model.policy.high, *high)
    _check_level(model.policy.low, *low)
    # "auto" target entropy = -dim of that level's action: subgoal (1) for the high level, env action (2) low
    if high[0] == "sac":
        assert model.policy.high.target_entropy == -1.0
    else:
        assert th.allclose(model.policy.high.noise_scaled, th.tensor([1.0 / 4.0])), "TD3 noise 1.0 in subgoal units"
    if low[0] == "sac":
        assert model.policy.low.target_entropy == -2.0
    else:
        assert th.allclose(model.policy.low.noise_scaled, th.ones(2))


def test_default_variant_is_used():
    model = toy_model()
    assert model.variant == DEFAULT_VARIANT
    _check_level(model.policy.high, *EXPECTED[DEFAULT_VARIANT][0])
    _check_level(model.policy.low, *EXPECTED[DEFAULT_VARIANT][1])


@pytest.mark.parametrize(
    "kw, high, low",
    [
        (dict(variant="hiro", high_learner="sac"), ("sac", 1.0, True), ("td3", None, None)),
        (dict(variant="hiro", low_learner="sac", low_ent_coef=0.3), ("td3", None, None), ("sac", 0.3, False)),
        (dict(variant="shiro-bl", low_ent_coef="auto_0.05"), ("sac", 1.0, False), ("sac", 0.05, True)),
        (dict(variant="shiro-hl-learned", high_ent_coef=2.0), ("sac", 2.0, False), ("td3", None, None)),
        (dict(variant="shiro-hl", high_learner="td3"), ("td3", None, None), ("td3", None, None)),
        (dict(variant="shiro-bl-learned", low_learner="td3", high_ent_coef="auto"), ("sac", 1.0, True), ("td3", None, None)),
    ],
)
def test_explicit_keywords_override_presets(kw, high, low):
    model = toy_model(**kw)
    _check_level(model.policy.high, *high)
    _check_level(model.policy.low, *low)


def test_explicit_target_entropy_and_noise():
    model = toy_model(variant="shiro-bl-learned", high_target_entropy=-7.0, low_target_entropy=0.5)
    assert model.policy.high.target_entropy == -7.0 and model.policy.low.target_entropy == 0.5
    model = toy_model(variant="hiro", high_noise_std=2.0, low_noise_std=0.25)
    assert th.allclose(model.policy.high.noise_scaled, th.tensor([0.4, 0.4]))  # 2 / half-range 5
    assert th.allclose(model.policy.low.noise_scaled, th.tensor([0.25, 0.25]))
    model = toy_model(variant="hiro", policy_delay=3, high_learner="td3")
    assert model.policy.high.policy_delay == 3 and model.policy.low.policy_delay == 3


def test_subgoal_space_from_env_declaration():
    model = point_model()
    assert model.subgoal_indices == [0, 1]
    assert model.subgoal_low == [-10.0, -10.0] and model.subgoal_high == [10.0, 10.0]
    # explicit keywords override the declaration
    model = point_model(subgoal_indices=[1], subgoal_limits=[3.0])
    assert model.subgoal_indices == [1] and model.subgoal_high == [3.0] and model.subgoal_low == [-3.0]
    assert model.replay_buffer.input_dim == 3 + 1


# ------------------------------------------------------------------------------------------------
# bad input
@pytest.mark.parametrize(
    "make_env, kw, message",
    [
        (
            FlatEnv,
            dict(TOY_KW),
            "HierarchicalSAC needs a Dict observation space with 'observation' and 'desired_goal' keys, "
            "got Box(-1.0, 1.0, (3,), float32)",
        ),
        (NoGoalEnv, dict(TOY_KW), "the observation space has no 'desired_goal' key (keys: ['observation'])"),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[0, 3], subgoal_limits=[5, 5]),
            "subgoal_indices [3] out of range for observation['observation'] of 3 dims",
        ),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[-1], subgoal_limits=[5]),
            "subgoal_indices [-1] out of range for observation['observation'] of 3 dims",
        ),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[0, 1], subgoal_limits=[5]),
            "subgoal limits from subgoal_limits have 1 entries but subgoal_indices has 2 (subgoal_indices: [0, 1])",
        ),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[0], subgoal_limits=[5, 5]),
            "subgoal limits from subgoal_limits have 2 entries but subgoal_indices has 1 (subgoal_indices: [0])",
        ),
        (
            OpenPlaneGoalEnv,
            dict(),
            "subgoal_limits is missing for subgoal_indices [0, 1, 2] (all dims of 'observation'): the env declares no "
            "subgoal space (no subgoal_indices / subgoal_space) and none is derived for it; pass subgoal_limits (the "
            "half-range of each subgoal dim; on the command line --subgoal-limits), e.g. subgoal_limits=[1.0, 1.0, 1.0] "
            "(about the distance the agent covers in one high-level period of c steps), --subgoal-limits 1 1 1",
        ),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[0, 1]),
            "subgoal_limits is missing for subgoal_indices [0, 1]: the env declares no subgoal space "
            "(no subgoal_indices / subgoal_space) and none is derived for it; pass subgoal_limits (the half-range of "
            "each subgoal dim; on the command line --subgoal-limits), e.g. subgoal_limits=[1.0, 1.0] (about the "
            "distance the agent covers in one high-level period of c steps), --subgoal-limits 1 1",
        ),
        (OpenPlaneGoalEnv, dict(subgoal_indices=[], subgoal_limits=[]), "subgoal_indices is empty"),
        (OpenPlaneGoalEnv, dict(subgoal_indices=[1, 1], subgoal_limits=[5, 5]), "subgoal_indices has duplicates: [1, 1]"),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[0], subgoal_limits=[-1]),
            "subgoal limits from subgoal_limits must be finite with high > low, got low=[1.0] high=[-1.0]",
        ),
        (
            OpenPlaneGoalEnv,
            dict(subgoal_indices=[0], subgoal_limits=[np.inf]),
            "subgoal limits from subgoal_limits must be finite with high > low, got low=[-inf] high=[inf]",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, variant="shiro"),
            "unknown variant 'shiro'; a hierarchy is one of the presets ['hiro', 'shiro-bl', 'shiro-bl-learned', "
            "'shiro-hl', 'shiro-hl-learned', 'shiro-ll', 'shiro-ll-learned'], optionally followed by +high=KIND and/or "
            "+low=KIND (KIND: sac, td3, crossq, tqc) and/or +code (SHIRO's code); the command line and ablate also "
            "train the flat baselines ['sac', 'tqc', 'crossq'], with no modifier",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, high_learner="ppo"),
            "high_learner 'ppo' unknown; choose one of ('sac', 'td3', 'crossq', 'tqc')",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, low_learner="ddpg"),
            "low_learner 'ddpg' unknown; choose one of ('sac', 'td3', 'crossq', 'tqc')",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, variant="hiro", high_ent_coef=0.5),
            "high_ent_coef applies to a SAC level (SAC, CrossQ or TQC), but the high level is TD3",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, variant="hiro", low_target_entropy=-1.0),
            "low_target_entropy applies to a SAC level (SAC, CrossQ or TQC), but the low level is TD3",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, variant="shiro-ll", low_noise_std=0.5),
            "low_noise_std applies to a TD3 level, but the low level is SAC",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, variant="hiro", high_learner="sac", high_noise_std=1.0),
            "high_noise_std applies to a TD3 level, but the high level is SAC",
        ),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, high_ent_coef="auto_x"),
            "high_ent_coef 'auto_x': expected 'auto', 'auto_<float>' or a float",
        ),
        (OpenPlaneGoalEnv, dict(TOY_KW, subgoal_freq=0), "subgoal_freq must be >= 1, got 0"),
        (
            OpenPlaneGoalEnv,
            dict(TOY_KW, n_candidates=1),
            "n_candidates must be >= 2 (the stored subgoal and s_(t+c) - s_t), got 1",
        ),
        (OpenPlaneGoalEnv, dict(TOY_KW, kl_interval=-1), "kl_interval must be >= 0, got -1"),
        (OpenPlaneGoalEnv, dict(TOY_KW, critic_loss="l1"), "critic_loss 'l1' unknown; choose one of ('huber', 'mse')"),
    ],
)
def test_bad_input_raises(make_env, kw, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        HierarchicalSAC("GoalMlp", make_env(), buffer_size=100, policy_kwargs=dict(net_arch=[8]), **kw)


def test_vec_normalize_rejected():
    env = VecNormalize(DummyVecEnv([OpenPlaneGoalEnv]))
    with pytest.raises(ValueError, match="VecNormalize"):
        HierarchicalSAC("GoalMlp", env, buffer_size=100, **TOY_KW)


def test_vec_normalize_rejected_by_set_env():
    model = HierarchicalSAC("GoalMlp", DummyVecEnv([OpenPlaneGoalEnv]), buffer_size=100, **TOY_KW)
    with pytest.raises(ValueError, match="VecNormalize"):
        model.set_env(VecNormalize(DummyVecEnv([OpenPlaneGoalEnv])))


def test_nan_observation_reaching_buffer_raises():
    model = toy_model(env=NaNAfter(OpenPlaneGoalEnv(max_steps=20), n=5), learning_starts=100)
    with pytest.raises(ValueError, match="non-finite"):
        model.learn(20)
    assert model.replay_buffer.size() == 4, "the four finite transitions before the NaN were stored"


def test_nan_action_reaching_buffer_raises():
    model = toy_model(variant="hiro", learning_starts=5)
    with th.no_grad():
        for p in model.policy.low.actor.parameters():
            p.fill_(float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        model.learn(20)
    assert model.replay_buffer.size() == 5


def test_set_training_mode_reaches_every_submodule():
    """The fast mode switch gives the result of ``nn.Module.train``, overridden ``train`` included."""

    class Recorder(th.nn.Identity):
        calls: list[bool]

        def train(self, mode: bool = True):
            self.calls.append(mode)
            return super().train(mode)

    model = HierarchicalSAC("GoalMlp", OpenPlaneGoalEnv(), variant="shiro-hl-learned", seed=0, policy_kwargs=TINY, **TOY_KW)
    policy = model.policy
    recorder = Recorder()
    recorder.calls = []
    policy.low.actor.trunk.append(recorder)
    for mode in (False, True, False):
        policy.set_training_mode(mode)
        assert policy.training is mode
        assert all(m.training is mode for m in policy.modules())
    assert recorder.calls == [False, True, False]


def test_set_kl_measurement_keeps_a_probe_of_the_asked_size_only():
    model = point_model().learn(150)
    probe = model.kl_probe
    assert probe is not None and len(probe) == 32
    model.set_kl_measurement(interval=4, probe_size=32)
    assert model.kl_interval == 4 and model.kl_probe is probe
    model.set_kl_measurement(probe_size=16)
    assert model.kl_probe is None and model.kl_probe_size == 16 and model.kl_interval == 4
    with pytest.raises(ValueError, match="kl_interval must be >= 0, got -1"):
        model.set_kl_measurement(interval=-1)
    with pytest.raises(ValueError, match="kl_probe_size must be >= 1, got 0"):
        model.set_kl_measurement(probe_size=0)
    model.learn(150, reset_num_timesteps=False)
    assert len(model.kl_probe) == 16
