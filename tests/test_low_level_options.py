"""The low level's progress metric (rollout/subgoal_progress), TF HIRO's x, y zeroing (low_zero_xy) and
the subnormal flushing of learn()."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from toy_env import OpenPlaneGoalEnv

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro.common.denormals import flush_denormal_enabled
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)

POINT = "ShiroPointMaze-v0"
TINY = dict(net_arch=[16, 16])


def point_model(**kw) -> HierarchicalSAC:
    opts = dict(variant="hiro", learning_starts=100, batch_size=32, buffer_size=2000, policy_kwargs=TINY, seed=0)
    opts.update(kw)
    return HierarchicalSAC("GoalMlp", make_vec_env(POINT, n_envs=1, seed=0), **opts)


def progress_rows(folder) -> list[dict[str, str]]:
    with open(os.path.join(folder, "progress.csv"), newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------------------------
# rollout/subgoal_progress
def _scripted_low_level(model: HierarchicalSAC, rule) -> None:
    """Replace the low level's action choice by ``rule(subgoal)`` (scaled actions)."""
    obs_dim = model.observation_space["observation"].shape[0]
    model.policy.low.act = lambda x, deterministic: rule(x[:, obs_dim:])


@pytest.mark.parametrize(
    "rule, expected",
    [
        (lambda g: th.zeros_like(g), 0.0),  # a still point closes nothing
        (lambda g: th.clamp(g, -1.0, 1.0), 1.0),  # 1 unit per axis and step toward the subgoal: all of it
    ],
)
def test_subgoal_progress_of_scripted_low_levels(tmp_path, rule, expected):
    # open plane, subgoals within +-5 and 10 steps a period: the greedy point reaches every subgoal;
    # 20-step episodes (two periods) keep it off the plane's +-10 border
    model = HierarchicalSAC(
        "GoalMlp",
        OpenPlaneGoalEnv(max_steps=20),
        variant="hiro",
        seed=0,
        policy_kwargs=TINY,
        subgoal_indices=[0, 1],
        subgoal_limits=[5, 5],
        learning_starts=0,
        batch_size=16,
    )
    _scripted_low_level(model, rule)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(200, log_interval=1)  # a dump per episode
    rows = progress_rows(tmp_path)
    values = np.array([float(r["rollout/subgoal_progress"]) for r in rows if r.get("rollout/subgoal_progress")])
    xy = np.array([float(r["rollout/subgoal_progress_xy"]) for r in rows if r.get("rollout/subgoal_progress_xy")])
    assert len(values) == 10
    np.testing.assert_array_equal(values, xy)  # the subgoal is x, y itself
    np.testing.assert_allclose(values, expected, atol=1e-6)


def test_subgoal_progress_in_the_point_maze_is_between_zero_and_one(tmp_path):
    """Random warm-up actions close little; walls stop a greedy point short of some subgoals."""
    model = point_model(learning_starts=300)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(600, log_interval=1)
    values = [float(r["rollout/subgoal_progress"]) for r in progress_rows(tmp_path) if r.get("rollout/subgoal_progress")]
    assert len(values) == 6 and all(-1.0 < v < 1.0 for v in values) and abs(np.mean(values[:3])) < 0.3, values


def test_subgoal_progress_hand_computed():
    """Start distances ||g|| = 5 and 10; what is left: 1 and 10 (one moved away on a third dim):
    all dims (4 + 0) / 15, x, y alone: ((5 - 1) + (10 - 8)) / 15."""
    model = HierarchicalSAC(
        "GoalMlp",
        OpenPlaneGoalEnv(),
        variant="hiro",
        seed=0,
        policy_kwargs=TINY,
        subgoal_indices=[0, 1, 2],
        subgoal_limits=[5, 5, 1],
    )
    start = np.array([[3.0, 4.0, 0.0], [6.0, 8.0, 0.0]])
    end = np.array([[0.6, 0.8, 0.0], [4.8, 6.4, 6.0]])
    stats = model._subgoal_stats
    stats.add_progress(start, end)
    assert np.isclose(stats.progress_share("all"), 4.0 / 15.0)
    assert np.isclose(stats.progress_share("xy"), 6.0 / 15.0)


# ------------------------------------------------------------------------------------------------
# low_zero_xy
def test_low_zero_xy_hides_x_y_from_the_low_level_only():
    # warm-up (one seeding of the global generators each): the same random actions and subgoals, the same path
    plain = point_model(learning_starts=500).learn(300)
    zeroed = point_model(learning_starts=500, low_zero_xy=True).learn(300)
    assert zeroed.policy.low_zero_dims == [0, 1] and plain.policy.low_obs_mask is None
    a, b = plain.replay_buffer, zeroed.replay_buffer
    n = a.size()
    assert n == b.size() == 300
    obs_a, obs_b = a.obs[:n].numpy(), b.obs[:n].numpy()
    np.testing.assert_array_equal(obs_b[:, :2], 0.0)  # x, y of the observation part
    np.testing.assert_array_equal(obs_b[:, 2:], obs_a[:, 2:])  # time feature and subgoal untouched
    np.testing.assert_array_equal(b.next_obs[:n, :2].numpy(), 0.0)
    np.testing.assert_array_equal(b.next_obs[:n, 2:].numpy(), a.next_obs[:n, 2:].numpy())
    assert np.abs(obs_a[:, :2]).max() > 1.0, "the plain low level sees a moving point"
    # rewards and the high level's segments come from the real x, y
    np.testing.assert_array_equal(b.rewards[:n].numpy(), a.rewards[:n].numpy())
    hb_a, hb_b = plain.high_replay_buffer, zeroed.high_replay_buffer
    m = hb_a.size()
    np.testing.assert_array_equal(hb_b.seg_obs[:m].numpy(), hb_a.seg_obs[:m].numpy())


def test_low_zero_xy_actor_ignores_x_y(tmp_path):
    model = point_model(low_zero_xy=True, learning_starts=50)
    model.learn(200)  # trained a little: weights on x, y columns are not special
    policy = model.policy
    obs = th.tensor([[1.0, 2.0, 0.05], [9.0, -3.0, 0.05]])
    subgoal = th.tensor([[2.0, -1.0], [2.0, -1.0]])
    with th.no_grad():
        act = policy.low.act(policy.low_input(obs, subgoal), deterministic=True)
        q = policy.low.critic(policy.low_input(obs, subgoal), act)
    th.testing.assert_close(act[0], act[1], rtol=0, atol=0)
    th.testing.assert_close(q[:, 0], q[:, 1], rtol=0, atol=0)
    model.save(tmp_path / "m.zip")
    loaded = HierarchicalSAC.load(tmp_path / "m.zip", env=make_vec_env(POINT, n_envs=1, seed=1))
    assert loaded.low_zero_xy and loaded.policy.low_zero_dims == [0, 1]
    th.testing.assert_close(loaded.policy.low_obs_mask, th.tensor([0.0, 0.0, 1.0]))
    with th.no_grad():
        th.testing.assert_close(loaded.policy.low.act(loaded.policy.low_input(obs, subgoal), True), act)


def test_low_zero_xy_needs_two_subgoal_dims():
    with pytest.raises(ValueError, match="low_zero_xy needs at least two subgoal dimensions"):
        HierarchicalSAC(
            "GoalMlp",
            OpenPlaneGoalEnv(),
            seed=0,
            policy_kwargs=TINY,
            subgoal_indices=[0],
            subgoal_limits=[5],
            low_zero_xy=True,
        )


# ------------------------------------------------------------------------------------------------
# flush_denormal
class FlushProbe(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.seen: set[bool] = set()

    def _on_step(self) -> bool:
        self.seen.add(flush_denormal_enabled())
        return True


@pytest.mark.skipif(
    not th.backends.cpu.get_cpu_capability() or not th.set_flush_denormal(False), reason="this CPU cannot flush subnormals"
)
@pytest.mark.parametrize("flush", [True, False])
def test_learn_flushes_subnormals_and_restores(flush):
    model = point_model(flush_denormal=flush, learning_starts=10)
    assert not flush_denormal_enabled()
    probe = FlushProbe()
    model.learn(30, callback=probe)
    assert probe.seen == {flush}
    assert not flush_denormal_enabled(), "learn() restores the previous setting"
    th.set_flush_denormal(True)  # a caller's own setting survives too
    try:
        model.learn(10, callback=FlushProbe(), reset_num_timesteps=False)
        assert flush_denormal_enabled()
    finally:
        th.set_flush_denormal(False)


# ------------------------------------------------------------------------------------------------
# low_next_subgoal
def _input_chain_breaks(model: HierarchicalSAC, episode: int) -> list[int]:
    """Steps t (within episodes) where the stored next input of row t is not row t+1's input: with one env,
    row t+1 is the step after t, and only an episode's end cuts the chain by itself."""
    buffer, n = model.replay_buffer, model.replay_buffer.size()
    rows = [t for t in range(n - 1) if (t + 1) % episode]
    return [t for t in rows if not th.equal(buffer.next_obs[t], buffer.obs[t + 1])]


@pytest.mark.parametrize("warm_up", [True, False], ids=["random subgoals", "the high level's"])
def test_low_next_subgoal_new_stores_the_next_segments_subgoal(warm_up):
    """``"new"``: where a segment ends inside an episode, the stored next input holds the subgoal the next
    segment then starts with, so every row's next input is the next row's input; ``"transition"`` (default):
    h(s, g, s'), which breaks that chain at exactly the segment ends (c = 10: t = 9, 19, ...)."""
    starts = 1000 if warm_up else 50
    carried = point_model(learning_starts=starts).learn(300)
    new = point_model(learning_starts=starts, low_next_subgoal="new").learn(300)
    assert _input_chain_breaks(carried, 100) == [t for t in range(299) if (t + 1) % 10 == 0 and (t + 1) % 100]
    assert _input_chain_breaks(new, 100) == []
    if warm_up:  # no update yet and the same random draws in the same order: the same steps, rewards and inputs
        a, b = carried.replay_buffer, new.replay_buffer
        assert th.equal(a.obs[:300], b.obs[:300]) and th.equal(a.actions[:300], b.actions[:300])
        assert th.equal(a.rewards[:300], b.rewards[:300]), "the reward is -||s + g - s'|| of the subgoal pursued"
        differ = [t for t in range(300) if not th.equal(a.next_obs[t], b.next_obs[t])]
        assert differ == [t for t in range(300) if (t + 1) % 10 == 0 and (t + 1) % 100]


def test_low_next_subgoal_is_checked_saved_and_reaches_the_cli(tmp_path):
    with pytest.raises(ValueError, match=r"^low_next_subgoal 'next' unknown; choose one of \('transition', 'new'\)$"):
        point_model(low_next_subgoal="next")
    model = point_model(low_next_subgoal="new", learning_starts=20).learn(40)
    model.save(tmp_path / "m")
    assert HierarchicalSAC.load(tmp_path / "m", device="cpu").low_next_subgoal == "new"
    from sb3_shiro.cli import main

    run = tmp_path / "run"
    flags = ["--timesteps", "60", "--learning-starts", "20", "--net-arch", "8", "--eval-freq", "60", "--eval-episodes", "1"]
    assert (
        main(["train", "--env", POINT, "--variant", "hiro", *flags, "--low-next-subgoal", "new", "--log-dir", str(run)]) == 0
    )
    assert HierarchicalSAC.load(run / "model.zip", device="cpu").low_next_subgoal == "new"
