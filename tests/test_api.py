"""The SB3 API corners a user hits: set_env refusals that change nothing, predict's shape errors, SB3's
net_arch dict, integer subgoal indices, where the subgoal limits came from, the public level policies, the
status line, the callbacks' import paths and the CLI on a gymnasium-robotics maze."""

from __future__ import annotations

import json
import os
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import small_models
import torch as th
from small_models import POINT, TOY_KW
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from toy_env import OpenPlaneGoalEnv

import sb3_shiro
from sb3_shiro.callbacks import StatusLineCallback
from sb3_shiro.cli import main
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)


def toy_model(**kw) -> HierarchicalSAC:
    """``small_models.toy_model`` on the open plane in a DummyVecEnv of its own (no Monitor)."""
    return small_models.toy_model(DummyVecEnv([lambda: OpenPlaneGoalEnv(max_steps=20)]), **kw)


# ------------------------------------------------------------------------------------------------
# set_env
def test_version_is_the_installed_distributions():
    """``sb3_shiro.__version__`` and the package metadata (pyproject.toml's) are written in two places: they agree."""
    from importlib.metadata import version

    assert sb3_shiro.__version__ == version("sb3-shiro")
    assert re.fullmatch(r"\d+\.\d+\.\d+", sb3_shiro.__version__)


def test_set_env_refusals_leave_the_model_as_it_was():
    model = toy_model()
    env = model.get_env()
    with pytest.raises(ValueError, match="VecNormalize"):
        model.set_env(VecNormalize(DummyVecEnv([OpenPlaneGoalEnv])))
    assert model.get_env() is env and model._vec_normalize_env is None
    with pytest.raises(ValueError, match="Dict observation"):
        model.set_env(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    assert model.get_env() is env
    model.learn(30)  # trains on the env it had
    assert model.get_env() is env and model.num_timesteps == 30


# ------------------------------------------------------------------------------------------------
# predict
def test_predict_names_the_expected_shape():
    model = toy_model()
    obs, _ = OpenPlaneGoalEnv().reset(seed=0)
    with pytest.raises(ValueError, match=r"observation\['observation'\] has shape \(1, 7\), expected \(3,\) or \(n_envs, 3\)"):
        model.predict(dict(obs, observation=np.zeros((1, 7))))
    with pytest.raises(ValueError, match=r"observation\['desired_goal'\] has shape \(5,\), expected \(2,\)"):
        model.predict(dict(obs, desired_goal=np.zeros(5)))
    with pytest.raises(ValueError, match="different numbers of rows"):
        model.predict(dict(obs, observation=np.zeros((2, 3))))
    with pytest.raises(ValueError, match=r"observation has shape \(4,\), expected \(3,\)"):
        model.low_policy.predict(np.zeros(4), np.zeros(2))


@pytest.mark.parametrize("key", ["observation", "desired_goal"])
def test_predict_refuses_nan_naming_the_field(key):
    model = toy_model()
    obs, _ = OpenPlaneGoalEnv().reset(seed=0)
    bad = obs[key].copy()
    bad[1] = np.nan
    with pytest.raises(ValueError, match=rf"observation\['{key}'\] holds NaN or inf .*predict needs finite inputs"):
        model.predict(dict(obs, **{key: bad}))
    with pytest.raises(ValueError, match=r"^subgoal holds NaN or inf"):
        model.low_policy.predict(obs["observation"], [0.0, np.inf])
    with pytest.raises(ValueError, match=r"^goal holds NaN or inf"):
        model.high_policy.predict(obs["observation"], [np.nan, 0.0])


def test_multi_input_policy_is_goal_mlp_with_a_warning():
    """SB3 users name the Dict-observation policy "MultiInputPolicy": accepted, saying what it is here."""
    env = DummyVecEnv([lambda: OpenPlaneGoalEnv(max_steps=20)])
    with pytest.warns(UserWarning, match="'MultiInputPolicy' is taken as GoalMlpPolicy.*pass 'GoalMlp'"):
        model = HierarchicalSAC("MultiInputPolicy", env, buffer_size=50, **TOY_KW)
    assert model.policy_class is sb3_shiro.GoalMlpPolicy
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        HierarchicalSAC("GoalMlp", env, buffer_size=50, **TOY_KW)


# ------------------------------------------------------------------------------------------------
# net_arch
def _widths(module) -> list[int]:
    return [m.out_features for m in module.modules() if isinstance(m, th.nn.Linear)][:-1]


def test_sb3_net_arch_dict_gives_actors_pi_and_critics_qf():
    model = toy_model(
        variant="shiro-bl", policy_kwargs=dict(net_arch=dict(pi=[8], qf=[16, 4]), high_net_arch=dict(pi=[6, 6], qf=[12]))
    )
    high, low = model.policy.high, model.policy.low
    assert _widths(low.actor) == [8] and [layer.out_features for layer in low.critic.layers] == [16, 4, 1]
    assert _widths(high.actor) == [6, 6] and [layer.out_features for layer in high.critic.layers] == [12, 1]
    model.learn(40)  # trains (both levels update after the warm-up)
    assert low.n_updates > 0 and high.n_updates > 0
    td3 = toy_model(variant="hiro", policy_kwargs=dict(net_arch=dict(pi=[5], qf=[7])))
    assert _widths(td3.policy.low.actor) == [5] and _widths(td3.policy.low.actor_target) == [5]
    assert [layer.out_features for layer in td3.policy.high.critic.layers] == [7, 1]


@pytest.mark.parametrize(
    "net_arch, match",
    [
        (dict(pi=[8]), "exactly the keys 'pi'"),
        (dict(pi=[8], vf=[8], qf=[8]), "exactly the keys 'pi'"),
        (dict(pi=[8], qf=[0]), r"net_arch\['qf'\] must be a list of positive"),
        ([8.5], "net_arch must be a list of positive"),
    ],
)
def test_bad_net_arch_is_named(net_arch, match):
    with pytest.raises(ValueError, match=match):
        toy_model(policy_kwargs=dict(net_arch=net_arch))


# ------------------------------------------------------------------------------------------------
# subgoal indices and limits
@pytest.mark.parametrize("indices", [[0.7, 1.9], "01", [True, False], np.array([0.0, 1.0]), 1])
def test_non_integer_subgoal_indices_are_refused(indices):
    with pytest.raises(ValueError, match="subgoal_indices must be"):
        toy_model(subgoal_indices=indices)


def test_numpy_integer_indices_are_accepted():
    assert toy_model(subgoal_indices=np.array([1, 0])).subgoal_indices == [1, 0]


def test_limits_come_from_the_declared_box_for_a_subset_of_its_dims():
    """Only ``subgoal_indices`` on a Shiro env: the env's subgoal_space entries of those dims."""
    model = HierarchicalSAC("GoalMlp", POINT, subgoal_indices=[1], buffer_size=50, policy_kwargs=dict(net_arch=[8]))
    assert model.subgoal_indices == [1] and model.subgoal_low == [-10.0] and model.subgoal_high == [10.0]
    ant = HierarchicalSAC(
        "GoalMlp", "ShiroAntMaze-v0", subgoal_indices=[2, 0], buffer_size=50, policy_kwargs=dict(net_arch=[8])
    )
    assert ant.subgoal_high == [0.5, 10.0], "the declared limits of dims 2 (height) and 0 (x)"


@pytest.mark.parametrize(
    "kw, match",
    [
        (
            dict(subgoal_indices=[0, 2]),
            r"subgoal_limits is missing: the env's subgoal_space covers observation dims \[0, 1\], "
            r"not \[2\]",
        ),
        (dict(subgoal_indices=[0, 1], subgoal_limits=[3]), "subgoal limits from subgoal_limits have 1 entries"),
        (
            dict(subgoal_limits=[3]),
            r"subgoal limits from subgoal_limits have 1 entries but subgoal_indices has 2 "
            r"\(the env's subgoal_indices",
        ),
        (dict(subgoal_indices=[0, 1], subgoal_limits=[3, -1]), "subgoal limits from subgoal_limits must be finite"),
    ],
)
def test_limit_errors_say_where_the_limits_came_from(kw, match):
    with pytest.raises(ValueError, match=match):
        HierarchicalSAC("GoalMlp", POINT, buffer_size=50, **kw)


def test_user_env_without_declaration_defaults_to_every_observation_dim():
    with pytest.raises(
        ValueError, match=r"subgoal_limits is missing for subgoal_indices \[0, 1, 2\] \(all dims of 'observation'\)"
    ):
        HierarchicalSAC("GoalMlp", OpenPlaneGoalEnv(), buffer_size=50)
    model = HierarchicalSAC("GoalMlp", OpenPlaneGoalEnv(), subgoal_limits=[5, 5, 1], buffer_size=50)
    assert model.subgoal_indices == [0, 1, 2]


# ------------------------------------------------------------------------------------------------
# the level policies
def test_level_policies_match_predict_numpy_in_numpy_out():
    model = toy_model(variant="shiro-bl")
    model.learn(60)
    env = OpenPlaneGoalEnv()
    obs, _ = env.reset(seed=3)
    action, state = model.predict(obs, deterministic=True)
    subgoal = model.high_policy.predict(obs["observation"], obs["desired_goal"])
    assert isinstance(subgoal, np.ndarray) and subgoal.shape == (2,)
    np.testing.assert_array_equal(subgoal, state[0][0], err_msg="predict's first subgoal is the high level's")
    low_action = model.low_policy.predict(obs["observation"], subgoal)
    np.testing.assert_array_equal(low_action, action)
    assert low_action.shape == (2,) and np.all(np.abs(low_action) <= 1.0)
    batch = model.low_policy.predict(np.stack([obs["observation"]] * 3), np.stack([subgoal] * 3))
    assert batch.shape == (3, 2) and np.allclose(batch, low_action, atol=1e-6)
    # the subgoal is relative to the subgoal dims' current values
    np.testing.assert_array_equal(model.subgoal_values(obs), obs["observation"][[0, 1]])


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_low_level_alone_walks_to_a_target():
    """The guide's example: drive the low level toward a fixed target, recomputing the relative subgoal."""
    env = OpenPlaneGoalEnv(max_steps=30)
    model = HierarchicalSAC(
        "GoalMlp",
        env,
        variant="shiro-hl",
        learning_starts=200,
        batch_size=64,
        buffer_size=3000,
        subgoal_freq=5,
        seed=0,
        policy_kwargs=dict(net_arch=[32, 32]),
        **TOY_KW,
    )
    model.learn(2500)
    obs, _ = env.reset(seed=0)
    target = np.array([3.0, -2.0])
    start = np.linalg.norm(target - model.subgoal_values(obs))
    for _ in range(10):
        obs, *_ = env.step(model.low_policy.predict(obs["observation"], target - model.subgoal_values(obs)))
    assert np.linalg.norm(target - model.subgoal_values(obs)) < 0.5 * start


def test_level_policy_block_runs_as_written():
    """The guide's block on the level policies (docs/guide/hierarchy.md), run with a model made here (untrained)."""
    page = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "docs", "guide", "hierarchy.md")).read()
    blocks = re.findall(r"```python\n(.*?)```", page, re.S)
    block = next(b for b in blocks if "model.low_policy.predict" in b)
    model = HierarchicalSAC("GoalMlp", POINT, buffer_size=50, policy_kwargs=dict(net_arch=[8]), seed=0)
    namespace = {"model": model}
    exec(block, namespace)
    assert namespace["action"].shape == (2,) and namespace["subgoal"].shape == (2,)


# ------------------------------------------------------------------------------------------------
# callbacks
def test_checkpoint_callback_import_paths():
    from sb3_shiro.callbacks import HierarchyCheckpointCallback
    from sb3_shiro.checkpoints import HierarchyCheckpointCallback as original

    assert HierarchyCheckpointCallback is original and sb3_shiro.HierarchyCheckpointCallback is original


def test_status_line_every_n_steps(capsys):
    model = toy_model()
    model.learn(45, callback=StatusLineCallback(every=20))
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split(" | ")[0] for line in lines] == ["steps 20/45", "steps 40/45"]
    assert all(line.endswith("last success -") and "steps/s" in line for line in lines)
    with pytest.raises(ValueError, match="every must be >= 1"):
        StatusLineCallback(every=0)


def test_status_line_at_least_once_a_minute(capsys, monkeypatch):
    """A slow run prints between its every-N-steps lines: here each clock reading is 61 s after the last."""
    model = toy_model()
    readings = iter(range(0, 10**9, 61))
    monkeypatch.setattr(sb3_shiro.callbacks.time, "perf_counter", lambda: float(next(readings)))
    model.learn(5, callback=StatusLineCallback(every=10_000))
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split(" | ")[0] for line in lines] == [f"steps {n}/5" for n in range(1, 6)]


def test_cli_trains_a_gymnasium_robotics_maze_with_status_lines(tmp_path, capsys):
    out = str(tmp_path / "run")
    main(
        [
            "train",
            "--env",
            "PointMaze_UMaze-v3",
            "--subgoal-key",
            "achieved_goal",
            "--subgoal-limits",
            "1",
            "1",
            "--timesteps",
            "200",
            "--learning-starts",
            "50",
            "--net-arch",
            "8",
            "--eval-freq",
            "100",
            "--eval-episodes",
            "2",
            "--status-every",
            "100",
            "--log-dir",
            out,
        ]
    )
    lines = capsys.readouterr().out.splitlines()
    data = np.load(os.path.join(out, "evaluations.npz"))
    assert data["timesteps"].tolist() == [100, 200] and data["successes"].shape == (2, 2)
    status = [line for line in lines if line.startswith("steps ")]
    assert [line.split(" | ")[0] for line in status] == ["steps 100/200", "steps 200/200"]
    evals = [line for line in lines if line.startswith("eval at ")]
    assert [line.split(":")[0] for line in evals] == ["eval at 100 steps", "eval at 200 steps"], "a line per evaluation"
    final = data["final_distance"][-1].mean()
    assert evals[-1] == f"eval at 200 steps: success {data['successes'][-1].mean():.2f}, final distance {final:.2f}"
    # the status after an evaluation reports that evaluation's success rate (the mazes' info["success"])
    assert status[-1].endswith(f"last success {data['successes'][-1].mean():.2f}")
    with open(os.path.join(out, "config.json")) as f:
        cfg = json.load(f)
    assert cfg["subgoal_key"] == "achieved_goal" and cfg["subgoal_limits"] == [1.0, 1.0]
    model = HierarchicalSAC.load(os.path.join(out, "model.zip"), device="cpu")
    assert model.subgoal_key == "achieved_goal" and model.subgoal_high == [1.0, 1.0]
    with pytest.raises(SystemExit, match="--subgoal-key is for HierarchicalSAC"):
        main(["flat-sac", "--env", "PointMaze_UMaze-v3", "--subgoal-key", "achieved_goal", "--log-dir", str(tmp_path / "x")])
