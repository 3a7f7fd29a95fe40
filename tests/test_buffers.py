"""HIRO's replay buffers: ring behaviour, sampling, validation, and save/load through the algorithm."""

from __future__ import annotations

import io
import os
import re

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv
from toy_env import OpenPlaneGoalEnv

from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.buffer_file import MAGIC
from sb3_shiro.hsac.buffers import HighLevelBuffer, LowLevelBuffer

th.set_num_threads(1)

IN_DIM, ACT_DIM = 4, 2
OBS, GOAL, SUB, SEG = 3, 2, 2, 3


def _low_rows(start: int, n: int):
    """n rows whose every entry encodes the row number (so rows can be identified after sampling)."""
    ids = np.arange(start, start + n, dtype=np.float32)
    return (
        np.repeat(ids[:, None], IN_DIM, 1),
        np.repeat(ids[:, None], ACT_DIM, 1) / 100,
        ids,
        np.repeat(ids[:, None], IN_DIM, 1) + 0.5,
        (ids % 2).astype(np.float32),
    )


def _high_rows(start: int, n: int, seg_len=None):
    ids = np.arange(start, start + n, dtype=np.float32)
    col = ids[:, None]
    return dict(
        obs=np.repeat(col, OBS, 1),
        goals=np.repeat(col, GOAL, 1),
        subgoals=np.repeat(col, SUB, 1),
        rewards=ids,
        next_obs=np.repeat(col, OBS, 1) + 0.5,
        next_goals=np.repeat(col, GOAL, 1),
        dones=np.zeros(n, np.float32),
        seg_len=np.full(n, SEG) if seg_len is None else np.asarray(seg_len),
        seg_obs=np.repeat(col[:, :, None], SEG, 1).repeat(OBS, 2),
        seg_actions=np.zeros((n, SEG, ACT_DIM), np.float32),
    )


def test_low_buffer_add_and_contents():
    buf = LowLevelBuffer(10, IN_DIM, ACT_DIM)
    assert buf.size() == 0
    obs, act, rew, nxt, done = _low_rows(0, 3)
    buf.add(obs, act, rew, nxt, done)
    assert buf.size() == 3 and buf.pos == 3 and not buf.full
    assert th.equal(buf.obs[:3], th.as_tensor(obs))
    assert th.equal(buf.actions[:3], th.as_tensor(act))
    assert th.equal(buf.rewards[:3], th.as_tensor(rew))
    assert th.equal(buf.next_obs[:3], th.as_tensor(nxt))
    assert th.equal(buf.dones[:3], th.as_tensor(done))
    assert buf.obs.dtype == th.float32


def test_low_buffer_wraps_around():
    buf = LowLevelBuffer(5, IN_DIM, ACT_DIM)
    for start in range(0, 12, 3):  # rows 0..11 in chunks of 3 (the last chunk straddles the end)
        buf.add(*_low_rows(start, 3))
        assert buf.size() == min(start + 3, 5)
    assert buf.full and buf.size() == 5
    # 12 rows written: positions hold rows 10, 11, 7, 8, 9 (the oldest, 0..6, overwritten)
    assert buf.pos == 12 % 5
    assert buf.rewards.tolist() == [10.0, 11.0, 7.0, 8.0, 9.0]
    assert buf.obs[:, 0].tolist() == [10.0, 11.0, 7.0, 8.0, 9.0]
    assert buf.next_obs[:, 0].tolist() == [10.5, 11.5, 7.5, 8.5, 9.5]
    # exactly filling the buffer from pos 0
    buf2 = LowLevelBuffer(4, IN_DIM, ACT_DIM)
    buf2.add(*_low_rows(0, 4))
    assert buf2.full and buf2.pos == 0 and buf2.size() == 4


def test_low_buffer_samples_only_filled_rows():
    th.manual_seed(0)
    buf = LowLevelBuffer(100, IN_DIM, ACT_DIM)
    buf.add(*_low_rows(1, 3))  # rows 1, 2, 3; the other 97 are zeros
    batch = buf.sample(2000)
    assert batch.obs.shape == (2000, IN_DIM) and batch.actions.shape == (2000, ACT_DIM)
    assert batch.rewards.shape == (2000,) and batch.dones.shape == (2000,)
    assert set(batch.rewards.tolist()) == {1.0, 2.0, 3.0}
    # fields of one sample come from the same row
    assert th.equal(batch.obs[:, 0], batch.rewards)
    assert th.equal(batch.next_obs[:, 0], batch.rewards + 0.5)
    assert th.allclose(batch.actions[:, 0] * 100, batch.rewards)


def test_buffer_sampling_after_wrap_uses_all_rows():
    th.manual_seed(0)
    buf = LowLevelBuffer(4, IN_DIM, ACT_DIM)
    buf.add(*_low_rows(0, 3))
    buf.add(*_low_rows(3, 3))
    assert set(buf.sample(1000).rewards.tolist()) == {2.0, 3.0, 4.0, 5.0}


def test_buffer_errors():
    buf = LowLevelBuffer(4, IN_DIM, ACT_DIM)
    with pytest.raises(RuntimeError, match="empty"):
        buf.sample(1)
    with pytest.raises(ValueError, match="cannot add 5 rows"):
        buf.add(*_low_rows(0, 5))
    assert buf.size() == 0 and buf.pos == 0, "a rejected add must not move the write position"
    with pytest.raises(ValueError, match="buffer_size"):
        LowLevelBuffer(0, IN_DIM, ACT_DIM)
    with pytest.raises(ValueError, match="buffer_size"):
        HighLevelBuffer(0, OBS, GOAL, SUB, ACT_DIM, SEG)


@pytest.mark.parametrize("field", [0, 1, 2, 3])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_low_buffer_rejects_non_finite(field, bad):
    buf = LowLevelBuffer(4, IN_DIM, ACT_DIM)
    rows = list(_low_rows(0, 2))
    rows[field] = rows[field].copy()
    rows[field].reshape(-1)[1] = bad
    with pytest.raises(ValueError, match="non-finite"):
        buf.add(*rows)
    assert buf.size() == 0


def test_high_buffer_add_wrap_sample():
    th.manual_seed(0)
    buf = HighLevelBuffer(4, OBS, GOAL, SUB, ACT_DIM, SEG)
    buf.add(**_high_rows(0, 3, seg_len=[3, 1, 2]))
    assert buf.size() == 3
    assert buf.seg_len[:3].tolist() == [3, 1, 2] and buf.seg_len.dtype == th.long
    s = buf.sample(500)
    assert set(s.rewards.tolist()) == {0.0, 1.0, 2.0}
    assert th.equal(s.obs[:, 0], s.rewards) and th.equal(s.subgoals[:, 0], s.rewards)
    assert th.equal(s.seg_obs[:, 1, 2], s.rewards) and th.equal(s.next_obs[:, 0], s.rewards + 0.5)
    assert s.seg_obs.shape == (500, SEG, OBS) and s.seg_actions.shape == (500, SEG, ACT_DIM)
    buf.add(**_high_rows(3, 3))
    assert buf.full and buf.size() == 4
    assert buf.rewards.tolist() == [4.0, 5.0, 2.0, 3.0]
    assert set(buf.sample(500).rewards.tolist()) == {2.0, 3.0, 4.0, 5.0}
    with pytest.raises(ValueError, match="cannot add 5 rows"):
        buf.add(**_high_rows(0, 5))


@pytest.mark.parametrize("seg_len", [[0, 1], [1, SEG + 1]])
def test_high_buffer_rejects_bad_seg_len(seg_len):
    buf = HighLevelBuffer(4, OBS, GOAL, SUB, ACT_DIM, SEG)
    with pytest.raises(ValueError, match="segment lengths"):
        buf.add(**_high_rows(0, 2, seg_len=seg_len))


@pytest.mark.parametrize("field", ["obs", "subgoals", "rewards", "next_obs", "seg_obs", "seg_actions"])
def test_high_buffer_rejects_non_finite(field):
    buf = HighLevelBuffer(4, OBS, GOAL, SUB, ACT_DIM, SEG)
    rows = _high_rows(0, 2)
    rows[field] = np.array(rows[field], dtype=np.float32)
    rows[field].reshape(-1)[-1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        buf.add(**rows)


_LOW_FIELDS = ("obs", "next_obs", "actions", "rewards", "dones")
_HIGH_FIELDS = ("obs", "goals", "subgoals", "rewards", "next_obs", "next_goals", "dones", "seg_len", "seg_obs", "seg_actions")


# ------------------------------------------------------------------------------------------------
# boundaries and refusals of the buffers themselves
@pytest.mark.parametrize(
    "make", [lambda n: LowLevelBuffer(n, IN_DIM, ACT_DIM), lambda n: HighLevelBuffer(n, OBS, GOAL, SUB, ACT_DIM, SEG)]
)
def test_a_buffer_of_one_row_keeps_the_latest(make):
    buf = make(1)
    assert buf.size() == 0 and not buf.full
    for row in range(3):
        buf.add(*_low_rows(row, 1)) if isinstance(buf, LowLevelBuffer) else buf.add(**_high_rows(row, 1))
        assert buf.full and buf.size() == 1 and buf.pos == 0
        assert buf.rewards.tolist() == [float(row)] and buf.obs[0, 0].item() == row
    assert buf.sample(4).rewards.tolist() == [2.0] * 4
    with pytest.raises(ValueError, match="^cannot add 2 rows at once to a buffer of size 1$"):
        buf.add(*_low_rows(0, 2)) if isinstance(buf, LowLevelBuffer) else buf.add(**_high_rows(0, 2))


def test_an_empty_buffer_refuses_to_sample_naming_itself():
    with pytest.raises(RuntimeError, match=r"^LowLevelBuffer is empty: nothing to sample$"):
        LowLevelBuffer(2, IN_DIM, ACT_DIM).sample(1)
    with pytest.raises(RuntimeError, match=r"^HighLevelBuffer is empty: nothing to sample$"):
        HighLevelBuffer(2, OBS, GOAL, SUB, ACT_DIM, SEG).sample(1)


def test_buffer_size_refusal_names_the_value():
    with pytest.raises(ValueError, match=r"^buffer_size must be >= 1, got -3$"):
        LowLevelBuffer(-3, IN_DIM, ACT_DIM)
    with pytest.raises(ValueError, match=r"^buffer_size must be >= 1, got '0'$"):
        HighLevelBuffer("0", OBS, GOAL, SUB, ACT_DIM, SEG)
    assert LowLevelBuffer("2", IN_DIM, ACT_DIM).buffer_size == 2


def test_a_write_ending_at_the_last_row_fills_the_ring_and_wraps_its_position():
    buf = LowLevelBuffer(5, IN_DIM, ACT_DIM)
    buf.add(*_low_rows(0, 4))
    assert not buf.full and buf.pos == 4 and buf.size() == 4
    buf.add(*_low_rows(4, 1))
    assert buf.full and buf.pos == 0 and buf.size() == 5
    buf.add(*_low_rows(5, 2))  # rows 5, 6 overwrite rows 0, 1
    assert buf.full and buf.pos == 2 and buf.rewards.tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]
    buf.add(*_low_rows(7, 4))  # a wrapping write: positions 2, 3, 4, 0
    assert buf.pos == 1 and buf.rewards.tolist() == [10.0, 6.0, 7.0, 8.0, 9.0]
    assert buf.dones.tolist() == [0.0, 0.0, 1.0, 0.0, 1.0] and buf.actions[:, 1].tolist() == pytest.approx(
        [0.1, 0.06, 0.07, 0.08, 0.09]
    )


def test_high_buffer_stores_every_field_of_its_segments():
    buf = HighLevelBuffer(3, OBS, GOAL, SUB, ACT_DIM, SEG)
    rows = _high_rows(0, 2, seg_len=[2, 3])
    rows["goals"] = rows["goals"] + 10
    rows["next_goals"] = rows["next_goals"] - 10
    rows["subgoals"] = rows["subgoals"] * 3
    rows["dones"] = np.array([1.0, 0.0])
    rows["seg_actions"] = np.arange(2 * SEG * ACT_DIM, dtype=np.float64).reshape(2, SEG, ACT_DIM) / 10
    rows["seg_obs"] = rows["seg_obs"] + np.arange(SEG)[None, :, None]
    buf.add(**rows)
    assert buf.dones[:2].tolist() == [1.0, 0.0] and buf.seg_len[:2].tolist() == [2, 3]
    buf.add(**_high_rows(5, 2))  # wraps: positions 2, 0
    stored = {f: getattr(buf, f) for f in _HIGH_FIELDS}
    assert all(v.device.type == "cpu" for v in stored.values())
    assert stored["goals"][1].tolist() == [11.0, 11.0] and stored["next_goals"][1].tolist() == [-9.0, -9.0]
    assert stored["subgoals"][1].tolist() == [3.0, 3.0] and stored["dones"].tolist() == [0.0, 0.0, 0.0]
    assert stored["seg_len"].tolist() == [3, 3, 3] and stored["rewards"].tolist() == [6.0, 1.0, 5.0]
    assert np.allclose(stored["seg_actions"][1].numpy(), rows["seg_actions"][1])
    assert stored["seg_obs"][1, :, 0].tolist() == [1.0, 2.0, 3.0] and stored["obs"][1].tolist() == [1.0] * OBS
    assert stored["next_obs"][1].tolist() == [1.5] * OBS
    assert {f: getattr(buf, f).dtype for f in _HIGH_FIELDS} == {
        f: th.long if f == "seg_len" else th.float32 for f in _HIGH_FIELDS
    }
    sample = buf.sample(64)
    assert sample._fields == _HIGH_FIELDS
    assert th.equal(sample.goals[:, 0] - sample.next_goals[:, 0], 20.0 * (sample.rewards == 1))  # one row's fields


@pytest.mark.parametrize("field", list(_HIGH_FIELDS[:6]) + ["seg_obs", "seg_actions"])
def test_high_buffer_refusal_names_each_float_field(field):
    """Every float field is checked, ``goals`` and ``next_goals`` included, and the message names it with what
    it holds; nothing of the refused segments is stored."""
    from sb3_shiro.hsac.buffers import FIELD_NAMES

    buf = HighLevelBuffer(4, OBS, GOAL, SUB, ACT_DIM, SEG)
    rows = _high_rows(0, 2)
    rows[field] = np.array(rows[field], dtype=np.float64)
    rows[field].reshape(-1)[0] = -np.inf
    meaning = FIELD_NAMES["high-level segment"][field]
    message = f"high-level segment: non-finite values (NaN or inf) in '{field}' ({meaning}) reached the replay buffer"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        buf.add(**rows)
    assert buf.size() == 0 and buf.pos == 0


@pytest.mark.parametrize("field, index", [("obs", 0), ("actions", 1), ("rewards", 2), ("next_obs", 3)])
def test_low_buffer_refusal_names_the_field(field, index):
    from sb3_shiro.hsac.buffers import FIELD_NAMES

    rows = list(_low_rows(0, 2))
    rows[index] = rows[index].astype(np.float64)
    rows[index].reshape(-1)[-1] = np.nan
    meaning = FIELD_NAMES["low-level transition"][field]
    message = f"low-level transition: non-finite values (NaN or inf) in '{field}' ({meaning}) reached the replay buffer"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        LowLevelBuffer(4, IN_DIM, ACT_DIM).add(*rows)


def test_high_buffer_seg_len_bounds_are_inclusive():
    buf = HighLevelBuffer(4, OBS, GOAL, SUB, ACT_DIM, SEG)
    buf.add(**_high_rows(0, 2, seg_len=[[1], [SEG]]))  # the first and the last legal length, any shape
    assert buf.seg_len[:2].tolist() == [1, SEG]
    with pytest.raises(ValueError, match=rf"^segment lengths must lie in \[1, {SEG}\], got \[{SEG}, 0\]$"):
        buf.add(**_high_rows(0, 2, seg_len=[SEG, 0]))
    assert buf.size() == 2


@pytest.mark.parametrize("label, make", [("low-level transition", "low"), ("high-level segment", "high")])
def test_check_finite_reads_the_filled_rows_of_every_field(label, make):
    """A loaded buffer's rows are checked field by field; rows past the fill level are not rows yet."""
    from sb3_shiro.hsac.buffers import FIELD_NAMES

    for field in FIELD_NAMES[label]:
        if make == "low":
            buf = LowLevelBuffer(4, IN_DIM, ACT_DIM)
            buf.add(*_low_rows(0, 2))
        else:
            buf = HighLevelBuffer(4, OBS, GOAL, SUB, ACT_DIM, SEG)
            buf.add(**_high_rows(0, 2))
        buf.check_finite()
        getattr(buf, field)[2:] = float("nan")  # not filled: not checked
        buf.check_finite()
        getattr(buf, field)[1].view(-1)[-1] = float("inf")
        message = f"{label} buffer: non-finite values (NaN or inf) in '{field}' ({FIELD_NAMES[label][field]})"
        with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
            buf.check_finite()


def test_init_args_rebuild_an_equal_empty_buffer():
    low = LowLevelBuffer(7, IN_DIM, ACT_DIM)
    assert low.init_args() == dict(buffer_size=7, input_dim=IN_DIM, action_dim=ACT_DIM)
    high = HighLevelBuffer(6, OBS, GOAL, SUB, ACT_DIM, SEG)
    args = dict(buffer_size=6, obs_dim=OBS, goal_dim=GOAL, subgoal_dim=SUB, action_dim=ACT_DIM, segment_len=SEG)
    assert high.init_args() == args
    again = HighLevelBuffer(**high.init_args())
    assert {f: tuple(getattr(again, f).shape) for f in _HIGH_FIELDS} == {
        "obs": (6, OBS),
        "goals": (6, GOAL),
        "subgoals": (6, SUB),
        "rewards": (6,),
        "next_obs": (6, OBS),
        "next_goals": (6, GOAL),
        "dones": (6,),
        "seg_len": (6,),
        "seg_obs": (6, SEG, OBS),
        "seg_actions": (6, SEG, ACT_DIM),
    }
    assert {f: tuple(getattr(low, f).shape) for f in _LOW_FIELDS} == {
        "obs": (7, IN_DIM),
        "next_obs": (7, IN_DIM),
        "actions": (7, ACT_DIM),
        "rewards": (7,),
        "dones": (7,),
    }
    assert all(not getattr(again, f).any() for f in _HIGH_FIELDS) and all(not getattr(low, f).any() for f in _LOW_FIELDS)
    assert low.FIELDS == _LOW_FIELDS and high.FIELDS == _HIGH_FIELDS


def test_to_moves_every_stored_tensor():
    for buf, fields in (
        (LowLevelBuffer(3, IN_DIM, ACT_DIM), _LOW_FIELDS),
        (HighLevelBuffer(3, OBS, GOAL, SUB, ACT_DIM, SEG), _HIGH_FIELDS),
    ):
        buf.add(*_low_rows(0, 2)) if isinstance(buf, LowLevelBuffer) else buf.add(**_high_rows(0, 2))
        buf.to("meta")  # a device without data: where each tensor went, without a GPU
        assert buf.device == th.device("meta") and all(getattr(buf, f).device.type == "meta" for f in fields)
        assert (buf.pos, buf.size()) == (2, 2)


# ------------------------------------------------------------------------------------------------
# the env's values, refused before they reach either buffer
@pytest.mark.parametrize(
    "key, name", [("observation", "observation"), ("achieved_goal", "achieved goal"), ("desired_goal", "desired goal")]
)
@pytest.mark.parametrize("bad", [np.nan, -np.inf])
def test_check_env_step_names_the_field_the_step_and_the_call(key, name, bad):
    from sb3_shiro.hsac.buffers import check_env_step

    obs = {k: np.zeros((2, 3)) for k in ("observation", "achieved_goal", "desired_goal")}
    check_env_step(obs, np.zeros(2), 7)
    obs[key] = np.arange(12.0).reshape(2, 6)
    obs[key][1, 4] = bad  # the 11th value: past the 8 shown
    obs[key][0, 2] = bad
    shown = f"[0.0, 1.0, {bad}, 3.0, 4.0, 5.0, 6.0, 7.0]"
    message = (
        f"the env returned a non-finite {name} (NaN or inf) at step 7: {shown}; refused before it reached the replay buffers"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        check_env_step(obs, np.zeros(2), 7)
    with pytest.raises(ValueError, match=re.escape(f"non-finite {name} (NaN or inf) from reset() at step 0: ")):
        check_env_step(obs, None, 0, "from reset() ")


def test_check_env_step_checks_the_reward_and_the_keys_there_are():
    from sb3_shiro.hsac.buffers import check_env_step

    check_env_step({"observation": np.ones((1, 2))}, None, 3)  # no goals, no reward: nothing to check
    obs = {"observation": np.ones((1, 2)), "desired_goal": np.ones((1, 2))}
    message = "the env returned a non-finite reward (NaN or inf) at step 12: [1.0, inf]; refused before it reached the replay buffers"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        check_env_step(obs, np.array([1.0, np.inf], np.float32), 12)
    with pytest.raises(ValueError, match=re.escape("non-finite reward (NaN or inf) after a restore at step 12: [1.0, inf]")):
        check_env_step(obs, np.array([1.0, np.inf]), 12, "after a restore ")
    obs["desired_goal"] = np.array([[np.nan, 0.0]])
    with pytest.raises(ValueError, match=re.escape("non-finite desired goal (NaN or inf) at step 12: [nan, 0.0]")):
        check_env_step(obs, np.array([np.nan]), 12)  # the observation's fields first, then the reward


def test_check_intrinsic_reward_refuses_an_overflow_naming_the_magnitude():
    from sb3_shiro.hsac.buffers import check_intrinsic_reward

    check_intrinsic_reward(np.array([0.0, 3.4e38], np.float32), np.array([[1.0, -2.0]]), 5)  # finite: passes
    message = (
        "the env returned an observation at step 5 with values up to 2.5e+38 in magnitude: the intrinsic reward "
        "-||s + g - s'|| overflows float32 (inf); refused before it reached the replay buffers"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        check_intrinsic_reward(np.array([1.0, np.inf], np.float32), np.array([[1.0, -2.5e38], [0.0, 0.0]]), 5)


def test_rows_of_any_dtype_are_stored_as_float32_also_where_a_write_wraps():
    """The env's float64 observations and rewards (and int32 lengths) are converted before they are stored: an
    indexed write (one that wraps) needs the buffer's own dtype."""
    low = LowLevelBuffer(3, IN_DIM, ACT_DIM)
    for start in (0, 2, 4):  # the second and third writes wrap
        low.add(*(np.asarray(a, np.float64) for a in _low_rows(start, 2)))
    assert low.rewards.tolist() == [3.0, 4.0, 5.0] and low.obs.dtype == th.float32
    high = HighLevelBuffer(3, OBS, GOAL, SUB, ACT_DIM, SEG)
    for start in (0, 2):
        rows = {k: np.asarray(v, np.float64) for k, v in _high_rows(start, 2).items()}
        rows["seg_len"] = np.array([1, 2], np.int32)
        high.add(**rows)
    assert high.rewards.tolist() == [3.0, 1.0, 2.0] and high.seg_len.tolist() == [2, 2, 1]
    assert high.seg_len.dtype == th.long and all(getattr(high, f).dtype == th.float32 for f in _HIGH_FIELDS if f != "seg_len")


def test_buffers_built_on_a_device_keep_their_tensors_and_draws_there():
    """Every stored tensor, each converted row and the sampled indices are on the buffer's device (``meta``: a
    device without data, to see where each tensor goes without a GPU)."""
    for buf, fields in (
        (LowLevelBuffer(3, IN_DIM, ACT_DIM, device="meta"), _LOW_FIELDS),
        (HighLevelBuffer(3, OBS, GOAL, SUB, ACT_DIM, SEG, device="meta"), _HIGH_FIELDS),
    ):
        assert buf.device == th.device("meta") and all(getattr(buf, f).device.type == "meta" for f in fields)
        assert buf._tensor(np.ones(2)).device.type == "meta" and buf._tensor(np.ones(2)).dtype == th.float32
        buf.pos = 2
        assert buf._sample_indices(5).device.type == "meta"


# ------------------------------------------------------------------------------------------------
# save_replay_buffer / load_replay_buffer through the algorithm
def _model(seed=0, **kw):
    env = DummyVecEnv([lambda: OpenPlaneGoalEnv(max_steps=20)])
    env.seed(seed)
    opts = dict(
        subgoal_indices=[0, 1],
        subgoal_limits=[5, 5],
        learning_starts=30,
        batch_size=16,
        buffer_size=200,
        subgoal_freq=4,
        kl_probe_size=16,
        policy_kwargs=dict(net_arch=[16]),
        seed=seed,
    )
    opts.update(kw)
    return HierarchicalSAC("GoalMlp", env, **opts)


def test_replay_buffer_round_trip(tmp_path):
    model = _model().learn(60)
    path = tmp_path / "buffers.pkl"
    model.save_replay_buffer(path)
    other = _model(seed=1)
    assert other.replay_buffer.size() == 0
    other.load_replay_buffer(path)
    for name, fields in (("replay_buffer", _LOW_FIELDS), ("high_replay_buffer", _HIGH_FIELDS)):
        src, dst = getattr(model, name), getattr(other, name)
        assert dst.size() == src.size() > 0
        assert (dst.pos, dst.full) == (src.pos, src.full)
        for f in fields:
            assert th.equal(getattr(dst, f), getattr(src, f)), f"{name}.{f} differs after load"
    assert other.replay_buffer.size() == 60 and other.high_replay_buffer.size() == 15
    # the loaded buffers are usable: training continues on them
    other.learn(10, reset_num_timesteps=False)
    assert other.replay_buffer.size() == 70


def test_replay_buffer_and_model_round_trip_through_a_stream_left_open():
    """Streams (``io.BytesIO``) work as paths do, and stay the caller's: open after saving and loading."""
    model = _model().learn(60)
    buffers, weights = io.BytesIO(), io.BytesIO()
    model.save_replay_buffer(buffers)
    model.save(weights)
    assert not buffers.closed and not weights.closed
    buffers.seek(0)
    weights.seek(0)
    other = HierarchicalSAC.load(weights, env=model.get_env())
    other.load_replay_buffer(buffers)
    assert not buffers.closed and buffers.tell() == len(buffers.getvalue()), "read to its end, not closed"
    loaded = other.policy.state_dict()
    tensors = {k: v for k, v in model.policy.state_dict().items() if isinstance(v, th.Tensor)}
    assert tensors and all(th.equal(v, loaded[k]) for k, v in tensors.items())
    for name, fields in (("replay_buffer", _LOW_FIELDS), ("high_replay_buffer", _HIGH_FIELDS)):
        src, dst = getattr(model, name), getattr(other, name)
        assert dst.size() == src.size() > 0
        for f in fields:
            assert th.equal(getattr(dst, f)[: src.size()], getattr(src, f)[: src.size()]), f"{name}.{f} differs"


def test_a_buffer_path_without_suffix_gets_pkl_as_in_sb3(tmp_path):
    model = _model().learn(40)
    model.save_replay_buffer(tmp_path / "buffers")
    assert os.listdir(tmp_path) == ["buffers.pkl"]
    other = _model(seed=1)
    other.load_replay_buffer(tmp_path / "buffers")  # found as buffers.pkl, as SB3 finds it
    assert other.replay_buffer.size() == 40


@pytest.mark.parametrize(
    "kw",
    [dict(subgoal_indices=[0], subgoal_limits=[5]), dict(subgoal_freq=5)],
    ids=["subgoal_dim", "subgoal_freq"],
)
def test_replay_buffer_from_other_spaces_raises(tmp_path, kw):
    source = _model(**kw).learn(10)
    path = tmp_path / "other.pkl"
    source.save_replay_buffer(path)
    target = _model()
    with pytest.raises(ValueError, match="do not match"):
        target.load_replay_buffer(path)
    assert target.replay_buffer.size() == 0


def test_load_replay_buffer_rejects_foreign_file(tmp_path):
    from stable_baselines3.common.save_util import save_to_pkl

    path = tmp_path / "junk.pkl"
    save_to_pkl(path, {"low": 1})
    with pytest.raises(ValueError, match="not a HierarchicalSAC replay buffer"):
        _model().load_replay_buffer(path)
    save_to_pkl(path, {"low": 1, "high": 2})
    with pytest.raises(ValueError, match="not HIRO buffers"):
        _model().load_replay_buffer(path)


# ------------------------------------------------------------------------------------------------
# the buffer file: filled rows only, ring position kept, older pickled files still read
def _row_bytes(buffer) -> int:
    return sum(getattr(buffer, f)[0].numel() * getattr(buffer, f).element_size() for f in buffer.FIELDS)


def _data_bytes(model) -> int:
    return sum(b.size() * _row_bytes(b) for b in (model.replay_buffer, model.high_replay_buffer))


def test_buffer_file_holds_the_filled_rows_only(tmp_path):
    """A file grows with what the buffers hold, not with their capacity (known sizes: header + rows)."""
    sizes = {}
    for steps in (40, 80):
        model = _model(buffer_size=10_000).learn(steps)
        path = tmp_path / f"b{steps}.bin"
        model.save_replay_buffer(path)
        sizes[steps] = path.stat().st_size - _data_bytes(model)  # what is not rows: the header
        assert model.replay_buffer.size() == steps and model.high_replay_buffer.size() == steps // 4
    assert 0 < sizes[40] < 2000 and abs(sizes[80] - sizes[40]) <= 4, sizes  # the same header (its numbers grow)


def test_a_wrapped_ring_round_trips_with_its_position(tmp_path):
    model = _model(buffer_size=50).learn(130)  # the low ring wrapped twice, its next write at 30
    low = model.replay_buffer
    assert low.full and low.pos == 30
    path = tmp_path / "b.bin"
    model.save_replay_buffer(path)
    assert path.stat().st_size - _data_bytes(model) < 2000, "a full ring writes its capacity, once"
    other = _model(buffer_size=50, seed=1)
    before = {f: getattr(other.replay_buffer, f).data_ptr() for f in _LOW_FIELDS}
    other.load_replay_buffer(path)
    assert {f: getattr(other.replay_buffer, f).data_ptr() for f in _LOW_FIELDS} == before, (
        "read into the model's own (empty) buffers: no second full-capacity allocation"
    )
    for name, fields in (("replay_buffer", _LOW_FIELDS), ("high_replay_buffer", _HIGH_FIELDS)):
        src, dst = getattr(model, name), getattr(other, name)
        assert (dst.pos, dst.full, dst.buffer_size) == (src.pos, src.full, src.buffer_size)
        for f in fields:
            assert th.equal(getattr(dst, f), getattr(src, f)), f"{name}.{f} differs after load"
    other.learn(5, reset_num_timesteps=False)
    assert other.replay_buffer.pos == 35


def test_a_buffer_file_of_another_capacity_gets_buffers_of_its_own(tmp_path):
    model = _model(buffer_size=300).learn(60)
    model.save_replay_buffer(tmp_path / "b.bin")
    other = _model(buffer_size=100)
    other.load_replay_buffer(tmp_path / "b.bin")
    assert other.replay_buffer.buffer_size == 300 and other.replay_buffer.size() == 60


def test_pickled_buffers_of_older_versions_still_load(tmp_path):
    """Before buffer files held only their rows, the buffer objects were pickled whole (SB3's save_to_pkl)."""
    from stable_baselines3.common.save_util import save_to_pkl

    model = _model().learn(60)
    save_to_pkl(tmp_path / "old.pkl", {"low": model.replay_buffer, "high": model.high_replay_buffer})
    other = _model(seed=1)
    other.load_replay_buffer(tmp_path / "old.pkl")
    assert other.replay_buffer.size() == 60 and th.equal(other.replay_buffer.obs, model.replay_buffer.obs)
    # from a stream that holds something before them, read from where the stream stands (not from its start)
    stream = io.BytesIO(b"a header of the caller's own" + (tmp_path / "old.pkl").read_bytes())
    stream.seek(len(b"a header of the caller's own"))
    third = _model(seed=2)
    third.load_replay_buffer(stream)
    assert third.replay_buffer.size() == 60 and th.equal(third.replay_buffer.obs, model.replay_buffer.obs)


@pytest.mark.parametrize(
    "cut, match",
    [
        (len(MAGIC) + 4, "cut off in the header's length"),
        (len(MAGIC) + 20, "cut off in the header: 12 of"),
        (-7, r"cut off in 'seg_actions' of the high buffer: \d+ of \d+ bytes"),
    ],
)
def test_a_cut_off_buffer_file_is_named_and_leaves_the_buffers_empty(tmp_path, cut, match):
    model = _model().learn(60)
    path = tmp_path / "b.bin"
    model.save_replay_buffer(path)
    path.write_bytes(path.read_bytes()[:cut])
    other = _model(seed=1)
    with pytest.raises(ValueError, match=rf"b.bin' is not a readable replay buffer file: truncated or corrupt .*{match}"):
        other.load_replay_buffer(path)
    assert other.replay_buffer.size() == 0 and other.high_replay_buffer.size() == 0


def test_a_buffer_file_with_bytes_past_its_end_is_refused(tmp_path):
    model = _model().learn(60)
    path = tmp_path / "b.bin"
    model.save_replay_buffer(path)
    path.write_bytes(path.read_bytes() + b"\0")
    with pytest.raises(ValueError, match="more bytes than its header describes"):
        _model(seed=1).load_replay_buffer(path)
