"""SegmentTracker: segments open with a subgoal, gather c steps (or end with the episode) and close into one
high-level transition with the summed reward, zeroed padding and the stored length."""

from __future__ import annotations

import numpy as np

from sb3_shiro.hsac.segments import SegmentTracker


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
