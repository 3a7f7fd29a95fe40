"""The movable block's story: its position in the step info, the rules for "out of the way", and the evaluation's
``final_block_xyz`` (recorded for envs with a block and for none other)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.callbacks import BLOCK_KEY, HierarchyEvalCallback, final_block
from sb3_shiro.envs.blocks import BLOCK_INFO_KEY, MOVED, BlockRule, block_outcomes
from sb3_shiro.hsac import HierarchicalSAC
from tests.test_callbacks import POINT, POINT_EVAL, TINY, ReplayGoalEnv, _steps, make_model

th.set_num_threads(1)


def _set_block_joint(env, axis: str, value: float) -> None:
    u = env.unwrapped
    j = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, f"movable_{axis}_2_2")
    u.data.qpos[u.model.jnt_qposadr[j]] = value
    mujoco.mj_forward(u.model, u.data)


# ------------------------------------------------------------------------------------------------
# the rules
def test_block_rules_on_known_displacements():
    aside = BlockRule("aside", 0, 0, 4.0, "")
    forward = BlockRule("forward", 1, 1, 4.0, "")
    fallen = BlockRule("fallen", 2, -1, 2.0, "")
    d = np.array(
        [[4.0, 0, 0], [-4.0, 0, 0], [3.99, 0, 0], [0, 4.0, 0], [0, -5.0, 0], [0, 0, -2.0], [0, 0, 3.0], [0.6, 0.8, 0]]
    )
    assert aside.holds(d).tolist() == [1, 1, 0, 0, 0, 0, 0, 0], "aside is |dx| >= 4, either way"
    assert forward.holds(d).tolist() == [0, 0, 0, 1, 0, 0, 0, 0], "forward is dy >= 4, not backwards"
    assert fallen.holds(d).tolist() == [0, 0, 0, 0, 0, 1, 0, 0], "fallen is dz <= -2, not up"
    assert MOVED.holds(d).tolist() == [1, 1, 1, 1, 1, 1, 1, 1], "moved is a norm >= 1 (0.6, 0.8 has norm 1)"
    assert MOVED.holds([[0.5, 0.5, 0.5]]).tolist() == [0]
    unrecorded = aside.holds(np.full((2, 3), np.nan))
    assert np.isnan(unrecorded).all(), "an unrecorded position is neither moved nor not"


def test_block_outcomes_pick_the_block_and_shape():
    start = np.array([0.0, 8.0, 2.0])
    final = np.zeros((2, 3, 6))  # two evaluations, three episodes, two blocks
    final[..., :3] = start
    final[..., 3:] = [100.0, 0.0, 0.0]
    final[1, 2, 0] = 5.0  # the first block moved aside in one episode
    out = block_outcomes((BlockRule("aside", 0, 0, 4.0, ""),), start, final)
    assert out["aside"].shape == (2, 3) and out["aside"].tolist() == [[0, 0, 0], [0, 0, 1]]
    second = block_outcomes((BlockRule("aside", 0, 0, 4.0, ""),), start, final, block=1)
    assert second["aside"].tolist() == [[1, 1, 1], [1, 1, 1]]
    with pytest.raises(ValueError, match="has 6 values per episode: no block 2"):
        block_outcomes((MOVED,), start, final, block=2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(axis=3, sign=1), "axis must be None, 0, 1 or 2"),
        (dict(axis=0, sign=2), "sign -1, 0 or 1"),
        (dict(axis=None, sign=1), r"\(0 for the norm\)"),
        (dict(axis=0, sign=1, threshold=0.0), "threshold must be > 0, got 0.0"),
    ],
)
def test_bad_block_rules_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BlockRule("bad", **{"threshold": 1.0, "meaning": "", **kwargs})


# ------------------------------------------------------------------------------------------------
# the envs
def test_block_position_is_in_the_info_of_block_envs_only():
    for env_id, start in (("ShiroAntPush-v0", [0.0, 8.0, 2.0]), ("ShiroAntFall-v0", [8.0, 8.0, 6.0])):
        env = gym.make(env_id)
        _, info = env.reset(seed=0)
        np.testing.assert_allclose(env.unwrapped.block_starts, [start])
        np.testing.assert_allclose(info[BLOCK_INFO_KEY], start)
        _, _, _, _, info = env.step(np.zeros(8))
        np.testing.assert_allclose(info[BLOCK_INFO_KEY], start, atol=0.05)  # contacts settle by ~0.02
        assert env.unwrapped.block_rules[0].name in ("aside", "fallen")
    for env_id in ("ShiroAntMaze-v0", POINT):
        env = gym.make(env_id)
        _, info = env.reset(seed=0)
        _, _, _, _, step_info = env.step(env.action_space.sample())
        assert BLOCK_INFO_KEY not in info and BLOCK_INFO_KEY not in step_info
        assert not getattr(env.unwrapped, "block_rules", ())


def test_push_block_pushed_aside_counts_as_out_of_the_way():
    env = gym.make("ShiroAntPush-v0")
    env.reset(seed=0)
    _set_block_joint(env, "x", 5.0)  # slid right, as the solution does
    _, _, _, _, info = env.step(np.zeros(8))
    u = env.unwrapped
    out = block_outcomes(u.block_rules, u.block_starts[0], info[BLOCK_INFO_KEY])
    assert (out["aside"], out["forward"], out["moved"]) == (1.0, 0.0, 1.0)


def test_fall_block_over_the_chasm_drops_and_counts_as_fallen():
    env = gym.make("ShiroAntFall-v0")
    env.reset(seed=0)
    u = env.unwrapped
    _set_block_joint(env, "y", 8.0)  # entirely over the chasm cell (8, 16)
    for _ in range(50):
        _, _, _, _, info = env.step(np.zeros(8))
    assert info[BLOCK_INFO_KEY][2] == pytest.approx(2.0, abs=0.05), "dropped 4, top flush with the platforms"
    out = block_outcomes(u.block_rules, u.block_starts[0], info[BLOCK_INFO_KEY])
    assert (out["fallen"], out["toward_chasm"], out["moved"]) == (1.0, 1.0, 1.0)
    # half over the chasm it stays up (it drops only once wholly over it)
    env.reset(seed=0)
    _set_block_joint(env, "y", 4.0)
    for _ in range(50):
        _, _, _, _, info = env.step(np.zeros(8))
    out = block_outcomes(u.block_rules, u.block_starts[0], info[BLOCK_INFO_KEY])
    assert (out["fallen"], out["toward_chasm"]) == (0.0, 1.0)


# ------------------------------------------------------------------------------------------------
# the evaluation
def _block_episodes(blocks):
    """ReplayGoalEnv episodes whose steps report a block at ``blocks[k][t]`` (None: no block key)."""
    episodes = []
    for k, positions in enumerate(blocks):
        steps = _steps([(float(k), float(t)) for t in range(len(positions))])
        for (_, info), xyz in zip(steps, positions):
            if xyz is not None:
                info[BLOCK_INFO_KEY] = np.asarray(xyz, dtype=np.float64)
        episodes.append(((0.0, 0.0), steps))
    return episodes


def test_final_block_of_an_info():
    assert final_block({"is_success": True}) is None
    np.testing.assert_array_equal(final_block({BLOCK_INFO_KEY: np.array([[1, 2, 3], [4, 5, 6]])}), [1, 2, 3, 4, 5, 6])


def test_evaluation_records_the_block_of_each_episode_last_step(tmp_path):
    model = make_model(tmp_path, variant="hiro", subgoal_freq=3)
    blocks = [
        [(0, 8, 2), (1, 8, 2), (5, 8, 2)],  # the last step's position counts, not the earlier ones
        [(0, 8, 2), (0, 13, 2)],
        [(0, 8, 2)] * 4,
    ]
    cb = HierarchyEvalCallback(ReplayGoalEnv(_block_episodes(blocks)), 1, 3, log_path=str(tmp_path), verbose=0)
    cb.init_callback(model)
    cb.evaluate()
    cb.evaluate()
    data = np.load(tmp_path / "evaluations.npz")
    assert data[BLOCK_KEY].shape == (2, 3, 3), "(evals, episodes, 3 per block)"
    np.testing.assert_array_equal(data[BLOCK_KEY][0], [[5, 8, 2], [0, 13, 2], [0, 8, 2]])
    np.testing.assert_array_equal(data[BLOCK_KEY][1], data[BLOCK_KEY][0])
    # an env that reports a block on some episodes only cannot be filed per episode
    mixed = [[(0, 8, 2)], [None]]
    cb = HierarchyEvalCallback(ReplayGoalEnv(_block_episodes(mixed)), 1, 2, log_path=str(tmp_path / "m"), verbose=0)
    cb.init_callback(model)
    with pytest.raises(ValueError, match="on some evaluation episodes and not on others"):
        cb.evaluate()
    assert not (tmp_path / "m" / "evaluations.npz").exists(), "nothing of the refused evaluation is written"


def test_evaluations_of_envs_without_a_block_have_no_block_key(tmp_path):
    cb = HierarchyEvalCallback(POINT_EVAL, 10, 1, log_path=str(tmp_path / "ev"), verbose=0)
    make_model(tmp_path, variant="hiro").learn(20, callback=cb)
    data = np.load(tmp_path / "ev" / "evaluations.npz")
    assert len(data["timesteps"]) == 2
    assert not [k for k in data.files if "block" in k]


def test_resumed_evaluations_keep_their_block_positions(tmp_path):
    log = str(tmp_path / "ev")
    model = make_model(tmp_path, variant="hiro")
    episodes = _block_episodes([[(0, 8, 2), (3, 8, 2)]])
    model.learn(20, callback=HierarchyEvalCallback(ReplayGoalEnv(episodes), 10, 1, log_path=log, verbose=0))
    first = np.load(tmp_path / "ev" / "evaluations.npz")[BLOCK_KEY]
    assert first.shape == (2, 1, 3)
    cb = HierarchyEvalCallback(ReplayGoalEnv(episodes), 10, 1, log_path=log, resume=True, verbose=0)
    model.learn(20, callback=cb, reset_num_timesteps=False)
    data = np.load(tmp_path / "ev" / "evaluations.npz")
    assert data["timesteps"].tolist() == [10, 20, 30, 40]
    assert data[BLOCK_KEY].shape == (4, 1, 3)
    np.testing.assert_array_equal(data[BLOCK_KEY][:2], first)
    # a file of evaluations without block positions is not continued with them (they could not be filed beside)
    plain = str(tmp_path / "plain")
    make_model(tmp_path, variant="hiro").learn(
        20, callback=HierarchyEvalCallback(POINT_EVAL, 10, 1, log_path=plain, verbose=0)
    )
    cb = HierarchyEvalCallback(ReplayGoalEnv(episodes), 10, 1, log_path=plain, resume=True, verbose=0)
    resumed = make_model(tmp_path, variant="hiro")
    resumed.num_timesteps = 20
    with pytest.raises(ValueError, match="holds 2 evaluations without final_block_xyz"):
        resumed.learn(20, callback=cb, reset_num_timesteps=False)


def test_ant_push_evaluation_records_the_block(tmp_path):
    env = gym.make("ShiroAntPush-v0", max_episode_steps=20)
    model = HierarchicalSAC("GoalMlp", env, variant="hiro", learning_starts=1000, seed=0, policy_kwargs=dict(TINY))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    eval_env = gym.make("ShiroAntPush-v0", eval_mode=True, max_episode_steps=20)
    model.learn(20, callback=HierarchyEvalCallback(eval_env, 20, 2, log_path=str(tmp_path), verbose=0))
    data = np.load(tmp_path / "evaluations.npz")
    assert data[BLOCK_KEY].shape == (1, 2, 3)
    np.testing.assert_allclose(data[BLOCK_KEY][0], [[0.0, 8.0, 2.0]] * 2, atol=0.05), "20 steps from the origin: untouched"
