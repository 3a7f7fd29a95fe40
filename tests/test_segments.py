"""SegmentTracker: segments open with a subgoal, gather c steps (or end with the episode) and close into one
high-level transition with the summed reward, zeroed padding and the stored length; SubgoalStats: the subgoal
distance and progress (all dims, x and y) summed over periods, recorded, and carried by a checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_shiro.hsac.buffers import HighLevelBuffer
from sb3_shiro.hsac.segments import SegmentTracker, SubgoalStats


class RecordingBuffer:
    """Keeps the arguments of every ``add`` (copies: the tracker zeroes its rows after closing)."""

    def __init__(self) -> None:
        self.added: list[tuple[np.ndarray, ...]] = []

    def add(self, *args) -> None:
        self.added.append(tuple(np.array(a, copy=True) for a in args))


def test_segments_close_after_c_steps_or_at_an_episode_end():
    tracker = SegmentTracker(n_envs=2, state_dim=2, goal_dim=1, subgoal_dim=2, action_dim=1, subgoal_freq=3)
    buffer = RecordingBuffer()
    assert tracker.due.tolist() == [True, True] and not tracker.open.any()
    tracker.start(tracker.due, np.array([[1.0, 2.0], [3.0, 4.0]], np.float32), np.array([[10.0], [20.0]], np.float32))
    assert tracker.due.all(), "due until the segment's first step is recorded"
    closes = []
    for step in range(3):
        states = np.array([[step, 0.0], [step, 1.0]], np.float32)
        dones = np.array([False, step == 1])  # env 1's episode ends on its second step
        close = tracker.record(states, np.array([[step], [-step]], np.float32), np.array([1.0, 2.0]), dones)
        closes.append(close.tolist())
        assert not tracker.due[~close].any()
        if close.any():
            tracker.close(
                close,
                np.full((int(close.sum()), 2), 9.0, np.float32),
                np.zeros((int(close.sum()), 1)),
                np.zeros(int(close.sum())),
                buffer,
                reward_scale=0.1,
            )
            if step == 1:  # env 1 starts its next segment at once
                tracker.start(close, np.array([[5.0, 6.0]], np.float32), np.array([[30.0]], np.float32))
    assert closes == [[False, False], [False, True], [True, False]]
    (s0, g, sub, r, nxt, ng, term, length, states, actions), (s0b, gb, subb, rb, *_rest, lenb, statesb, actb) = buffer.added
    # env 1: two steps, reward 0.1 * (2 + 2), padding row zeroed
    assert length.tolist() == [2] and g.tolist() == [[20.0]] and sub.tolist() == [[3.0, 4.0]]
    assert r.tolist() == [0.1 * 4.0] and s0.tolist() == [[0.0, 1.0]]
    assert states[0].tolist() == [[0.0, 1.0], [1.0, 1.0], [0.0, 0.0]] and actions[0, :, 0].tolist() == [0.0, -1.0, 0.0]
    # env 0: a full segment of three steps
    assert lenb.tolist() == [3] and gb.tolist() == [[10.0]] and subb.tolist() == [[1.0, 2.0]]
    assert rb.tolist() == [0.1 * 3.0] and statesb[0, :, 0].tolist() == [0.0, 1.0, 2.0]
    # env 1's second segment is open with one step; env 0's is due
    assert tracker.due.tolist() == [True, False] and tracker.length.tolist() == [0, 1]
    assert tracker.reward[1] == 2.0 and tracker.start_subgoal[1].tolist() == [5.0, 6.0]  # (reset by ``start``)
    assert not tracker.states[0].any() and not tracker.actions[0].any()


def test_predict_state_is_a_named_hierarchy_state():
    """``predict``'s state names its fields, and ``decided`` marks the calls that chose a new subgoal: the first,
    then every ``subgoal_freq``-th, and again after an episode start."""
    from test_hsac import point_model

    from sb3_shiro.hsac.policies import HierarchyState

    model = point_model(subgoal_freq=3)
    obs = model.get_env().reset()
    state, decided = None, []
    for step in range(8):
        start = np.full(len(obs["observation"]), step in (0, 5))
        _, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        assert isinstance(state, HierarchyState) and state.subgoal is state[0] and state.previous is state[2]
        decided.append(bool(state.decided(3)[0]))
    assert decided == [True, False, False, True, False, True, False, False]


# ------------------------------------------------------------------------------------------------
# SegmentTracker: what each call stores and what reaches the buffer
def test_a_fresh_tracker_has_every_env_due_and_nothing_chosen():
    tracker = SegmentTracker(n_envs=3, state_dim=4, goal_dim=2, subgoal_dim=2, action_dim=1, subgoal_freq=5)
    assert tracker.due.tolist() == [True] * 3 and tracker.open.tolist() == [False] * 3
    assert tracker.length.dtype == np.int64 and tracker.reward.dtype == np.float64
    assert tracker.chosen.dtype == bool and not tracker.chosen.any(), "no next subgoal chosen before the first step"
    for name, shape in (
        ("subgoal", (3, 2)),
        ("goal", (3, 2)),
        ("start_subgoal", (3, 2)),
        ("states", (3, 5, 4)),
        ("actions", (3, 5, 1)),
        ("last_state", (3, 4)),
        ("last_values", (3, 2)),
        ("last_low_input", (3, 0)),
        ("next_subgoal", (3, 2)),
    ):
        value = getattr(tracker, name)
        assert value.shape == shape and value.dtype == np.float32 and not value.any(), name


def test_start_sets_the_subgoal_of_the_masked_envs_only():
    tracker = SegmentTracker(n_envs=3, state_dim=1, goal_dim=1, subgoal_dim=2, action_dim=1, subgoal_freq=4)
    tracker.reward[:] = [5.0, 6.0, 7.0]
    tracker.subgoal[:] = -1.0
    envs = np.array([True, False, True])
    tracker.start(envs, np.array([[1.0, 2.0], [3.0, 4.0]], np.float32), np.array([[10.0], [30.0]], np.float32))
    assert tracker.subgoal.tolist() == [[1.0, 2.0], [-1.0, -1.0], [3.0, 4.0]], "the subgoal the low level pursues"
    assert tracker.start_subgoal.tolist() == [[1.0, 2.0], [0.0, 0.0], [3.0, 4.0]]
    assert tracker.goal.tolist() == [[10.0], [0.0], [30.0]]
    assert tracker.reward.tolist() == [0.0, 6.0, 0.0], "the summed reward restarts with the segment"


def test_record_appends_at_each_envs_own_length():
    tracker = SegmentTracker(n_envs=2, state_dim=1, goal_dim=1, subgoal_dim=1, action_dim=1, subgoal_freq=3)
    tracker.length[:] = [0, 2]
    close = tracker.record(np.array([[1.0], [2.0]]), np.array([[0.5], [-0.5]]), np.array([1.5, 2.5]), np.array([0, 0]))
    assert close.dtype == bool and close.tolist() == [False, True], "env 1 has its c-th step"
    assert tracker.length.tolist() == [1, 3]
    assert tracker.states[:, :, 0].tolist() == [[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]
    assert tracker.actions[:, :, 0].tolist() == [[0.5, 0.0, 0.0], [0.0, 0.0, -0.5]]
    assert tracker.reward.tolist() == [1.5, 2.5]
    # the episode's end closes a segment of any length; the rewards keep adding up (env 1 closed meanwhile)
    tracker.length[1] = 0
    close = tracker.record(np.array([[3.0], [4.0]]), np.array([[0.0], [0.0]]), np.array([0.25, 0.0]), np.array([1, 0]))
    assert close.tolist() == [True, False] and tracker.reward.tolist() == [1.75, 2.5]


def test_close_hands_the_buffer_the_segments_and_their_ends():
    """Every field ``close`` hands ``HighLevelBuffer.add``, for the closing envs only, in the buffer's order."""
    tracker = SegmentTracker(n_envs=3, state_dim=2, goal_dim=1, subgoal_dim=2, action_dim=1, subgoal_freq=2)
    tracker.start(np.ones(3, bool), np.array([[1, 2], [3, 4], [5, 6]], np.float32), np.array([[7], [8], [9]], np.float32))
    tracker.subgoal[:] = 0.5  # h(s, g, s') moved it on: the stored subgoal is the one the segment started with
    tracker.record(np.array([[0, 1], [2, 3], [4, 5]], np.float32), np.array([[1], [2], [3]]), np.array([1, 2, 3]), np.zeros(3))
    buffer = RecordingBuffer()
    envs = np.array([True, False, True])
    next_states, next_goals, terminated = np.array([[-1, -2], [-3, -4]]), np.array([[70], [90]]), np.array([1.0, 0.0])
    tracker.close(envs, next_states, next_goals, terminated, buffer, reward_scale=0.5)
    (added,) = buffer.added
    s0, goals, subgoals, rewards, nxt, ngoals, term, length, states, actions = added
    assert s0.tolist() == [[0, 1], [4, 5]] and goals.tolist() == [[7], [9]] and subgoals.tolist() == [[1, 2], [5, 6]]
    assert rewards.tolist() == [0.5, 1.5]
    assert nxt.tolist() == [[-1, -2], [-3, -4]] and ngoals.tolist() == [[70], [90]] and term.tolist() == [1.0, 0.0]
    assert length.tolist() == [1, 1] and states.shape == (2, 2, 2) and actions[:, :, 0].tolist() == [[1, 0], [3, 0]]
    # closed envs start afresh (zeroed rows, due); the open one keeps its step
    assert tracker.length.tolist() == [0, 1, 0] and tracker.due.tolist() == [True, False, True]
    assert not tracker.states[[0, 2]].any() and not tracker.actions[[0, 2]].any()
    assert tracker.states[1, 0].tolist() == [2, 3] and tracker.actions[1, 0].tolist() == [2]


def test_close_stores_into_a_real_high_level_buffer():
    tracker = SegmentTracker(n_envs=1, state_dim=2, goal_dim=1, subgoal_dim=2, action_dim=1, subgoal_freq=3)
    buffer = HighLevelBuffer(4, obs_dim=2, goal_dim=1, subgoal_dim=2, action_dim=1, segment_len=3)
    tracker.start(np.ones(1, bool), np.array([[1.0, -1.0]], np.float32), np.array([[2.0]], np.float32))
    for step in range(2):
        tracker.record(np.array([[step, step + 1.0]]), np.array([[0.1 * step]]), np.array([-1.0]), np.zeros(1))
    tracker.close(np.ones(1, bool), np.array([[5.0, 6.0]]), np.array([[3.0]]), np.array([1.0]), buffer, reward_scale=2.0)
    assert buffer.size() == 1
    assert buffer.seg_len[0].item() == 2 and buffer.rewards[0].item() == -4.0 and buffer.dones[0].item() == 1.0
    assert buffer.next_obs[0].tolist() == [5.0, 6.0] and buffer.next_goals[0].tolist() == [3.0]
    assert buffer.seg_obs[0].tolist() == [[0.0, 1.0], [1.0, 2.0], [0.0, 0.0]]


# ------------------------------------------------------------------------------------------------
# SubgoalStats: the rollout's subgoal distance and progress
class RecordingLogger:
    def __init__(self) -> None:
        self.values: dict[str, float] = {}

    def record(self, key: str, value: float) -> None:
        assert key not in self.values, f"{key} recorded twice"
        self.values[key] = value


def test_progress_of_two_d_subgoals_on_x_y():
    """A 2-D subgoal (the usual case) has its x, y progress measured: the same as on all dims. Start distances
    ||(3, 1)|| = sqrt(10) and ||(0, 2)|| = 2; what is left: ||(1, 0)|| = 1 and ||(0, 2.5)|| = 2.5."""
    stats = SubgoalStats()
    stats.add_progress(np.array([[3.0, 1.0], [0.0, 2.0]]), np.array([[1.0, 0.0], [0.0, 2.5]]))
    expected = (np.sqrt(10) - 1 + 2 - 2.5) / (np.sqrt(10) + 2)
    assert stats.progress_share("all") == pytest.approx(expected)
    assert stats.progress_share("xy") == pytest.approx(expected)
    assert stats.progress["xy"].tolist() == pytest.approx([np.sqrt(10) - 1.5, np.sqrt(10) + 2])


def test_progress_on_x_y_reads_the_first_two_dims_only():
    """x and y in no fixed ratio, a third dim that only "all" reads: x alone, y alone or all three give other
    values. Start (4, 1, 2) and (0, 3, 0), left (1, 1, 4) and (0, 0, 0)."""
    stats = SubgoalStats()
    stats.add_progress(np.array([[4.0, 1.0, 2.0], [0.0, 3.0, 0.0]]), np.array([[1.0, 1.0, 4.0], [0.0, 0.0, 0.0]]))
    xy0, xy1 = np.sqrt(17), 3.0
    assert stats.progress["xy"].tolist() == pytest.approx([xy0 - np.sqrt(2) + xy1, xy0 + xy1])
    all0 = np.sqrt(21)
    assert stats.progress["all"].tolist() == pytest.approx([all0 - np.sqrt(18) + 3.0, all0 + 3.0])
    assert stats.progress_share("xy") == pytest.approx((xy0 - np.sqrt(2) + 3.0) / (xy0 + 3.0))


def test_one_d_subgoals_have_no_x_y_progress():
    stats = SubgoalStats()
    stats.add_progress(np.array([[2.0], [-4.0]]), np.array([[1.0], [-1.0]]))
    assert stats.progress_share("all") == pytest.approx(4.0 / 6.0)
    assert stats.progress_share("xy") is None and not stats.progress["xy"].any()


def test_progress_adds_up_over_periods_and_dumps():
    """Closed and start distances are summed over every period that ended before the dump (one share of the
    sums, not a mean of shares); ``record`` writes them and starts afresh."""
    stats = SubgoalStats()
    stats.add_progress(np.array([[3.0, 4.0]]), np.array([[0.0, 0.0]]))  # closed 5 of 5
    stats.add_progress(np.array([[0.0, 15.0]]), np.array([[0.0, 15.0]]))  # closed 0 of 15
    assert stats.progress["all"].tolist() == [5.0, 20.0] and stats.progress_share("xy") == 0.25
    stats.add_distances(np.array([1.0, 2.0]))
    stats.add_distances(np.array([6.0]))
    assert (stats.dist_sum, stats.dist_n) == (9.0, 3)
    logger = RecordingLogger()
    stats.record(logger)
    assert logger.values == {
        "rollout/subgoal_dist": 3.0,
        "rollout/subgoal_progress": 0.25,
        "rollout/subgoal_progress_xy": 0.25,
    }
    assert (stats.dist_sum, stats.dist_n) == (0.0, 0) and not stats.progress["all"].any() and not stats.progress["xy"].any()
    logger = RecordingLogger()
    stats.record(logger)
    assert logger.values == {}, "nothing gathered since the last dump: nothing recorded"


def test_progress_share_needs_a_start_distance():
    """Periods whose subgoal was 0 have no distance to close: no share (not a division by zero)."""
    stats = SubgoalStats()
    stats.add_progress(np.zeros((2, 2)), np.array([[1.0, 0.0], [0.0, 0.0]]))
    assert stats.progress["all"].tolist() == [-1.0, 0.0]
    assert stats.progress_share("all") is None and stats.progress_share("xy") is None
    logger = RecordingLogger()
    stats.add_distances(np.array([0.0]))
    stats.record(logger)
    assert logger.values == {"rollout/subgoal_dist": 0.0}
    stats.progress["all"] = np.array([-0.5, 1e-12])  # a start distance that is small but not 0 still counts
    assert stats.progress_share("all") == pytest.approx(-0.5e12)


def test_subgoal_stats_state_round_trips_as_a_copy():
    stats = SubgoalStats()
    stats.add_distances(np.array([1.0, 2.0]))
    stats.add_progress(np.array([[3.0, 4.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]))
    state = stats.state()
    assert (state["dist_sum"], state["dist_n"]) == (3.0, 2) and set(state["progress"]) == {"all", "xy"}
    assert state["progress"]["all"].tolist() == [4.0, 5.0]
    assert state["progress"]["xy"].tolist() == [5.0, 5.0]
    stats.add_progress(np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0]]))
    assert state["progress"]["xy"].tolist() == [5.0, 5.0], "the state is a copy, not the live sums"
    # a checkpoint's state (plain lists and numbers, as read back from a file) taken up by a fresh one
    other = SubgoalStats()
    other.load_state({"dist_sum": np.float32(3.0), "dist_n": np.int64(2), "progress": {"all": [4, 5], "xy": [5, 5]}})
    assert type(other.dist_sum) is float and type(other.dist_n) is int
    assert other.progress["all"].dtype == np.float64 and other.progress["all"].tolist() == [4.0, 5.0]
    other.add_progress(np.array([[0.0, 1.0]]), np.array([[0.0, 0.5]]))
    assert other.progress["xy"].tolist() == [5.5, 6.0], "the loaded sums go on adding up"
    logger = RecordingLogger()
    other.record(logger)
    assert logger.values["rollout/subgoal_dist"] == 1.5 and logger.values["rollout/subgoal_progress_xy"] == pytest.approx(
        5.5 / 6
    )
