"""Checkpoints, exact resume, numerical guards and bad files."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from small_models import POINT, point_env, small_point_model
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.checkpoints import (
    COMPLETE,
    HierarchyCheckpointCallback,
    complete_checkpoints,
    load_checkpoint,
    save_checkpoint,
)
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: ``sb3-shiro`` that SIGKILLs itself at a given checkpoint (``kill_switch.py STEP after|during ARGS...``)
KILL_SWITCH = [sys.executable, os.path.join(ROOT, "tests", "kill_switch.py")]


class StopAt(BaseCallback):
    """Ends training at a step (a stand-in for a kill: whatever follows is lost)."""

    def __init__(self, step: int):
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        return self.num_timesteps < self.step


def params(model) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items() if isinstance(v, th.Tensor)}


def assert_same_run(resumed, whole, total: int) -> None:
    """The resumed run ends where the uninterrupted one does: steps, buffers, every parameter and optimiser state,
    and each level's update count and temperature."""
    assert resumed.num_timesteps == whole.num_timesteps == total
    assert resumed.replay_buffer.size() == whole.replay_buffer.size() == total
    assert resumed.high_replay_buffer.size() == whole.high_replay_buffer.size()
    pa, pr = params(whole), params(resumed)
    for key in pa:
        assert th.equal(pa[key], pr[key]), f"{key} differs between the resumed and the uninterrupted run"
    for level in ("high", "low"):
        la, lr = getattr(whole.policy, level), getattr(resumed.policy, level)
        assert la.n_updates == lr.n_updates
        assert la.temperature == lr.temperature


@pytest.mark.parametrize(
    "variant, kw",
    [
        ("shiro-bl-learned", {}),
        ("hiro", {}),
        ("shiro-bl-learned", dict(high_learner="tqc", low_learner="crossq")),
        ("hiro", dict(high_learner="crossq", low_learner="tqc")),
        ("shiro-bl-learned", dict(reference="shiro-code")),
        ("hiro", dict(low_next_subgoal="new")),
    ],
)
@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_resumed_run_equals_uninterrupted(tmp_path, variant, kw):
    """Parameters, optimiser states, counters and (CrossQ) BatchRenorm running statistics included."""
    total = 900
    a = small_point_model(variant, **kw)
    a.learn(total, callback=HierarchyCheckpointCallback(300, str(tmp_path / "a")))

    b = small_point_model(variant, **kw)
    b.learn(total, callback=[HierarchyCheckpointCallback(300, str(tmp_path / "b")), StopAt(450)])
    assert b.num_timesteps == 450
    ckpt = complete_checkpoints(str(tmp_path / "b"))[-1][1]
    assert ckpt.endswith("step_300")
    resumed = load_checkpoint(ckpt, point_env(seed=123), variant=variant)  # the env's own seed no longer matters
    assert resumed.num_timesteps == 300 and resumed.replay_buffer.size() == 300
    assert resumed.reference == a.reference and resumed.policy.low.spec == a.policy.low.spec
    resumed.learn(total - 300, reset_num_timesteps=False, callback=HierarchyCheckpointCallback(300, str(tmp_path / "b")))

    assert_same_run(resumed, a, total)


def two_envs_out_of_step(seed=0):
    """Two point mazes whose episodes end at different steps (100 and 73), so that a checkpoint taken at one
    env's episode end finds the other mid-segment."""
    env = DummyVecEnv(
        [lambda: Monitor(gym.make(POINT, max_episode_steps=100)), lambda: Monitor(gym.make(POINT, max_episode_steps=73))]
    )
    env.seed(seed)
    return env


@pytest.mark.parametrize("low_next_subgoal", ["transition", "new"])
@pytest.mark.slow  # about 10 s on a loaded 2-core machine
def test_resume_with_two_envs_equals_uninterrupted(tmp_path, monkeypatch, low_next_subgoal):
    """With several envs a checkpoint stores the other envs' open segments as truncated ones, in the run and in
    its resumption alike, so a resumed two-env run ends with the uninterrupted one's parameters."""
    flushed = []
    flush = HierarchicalSAC.flush_open_segments

    def recording_flush(self):
        flushed.append((self.num_timesteps, flush(self)))
        return flushed[-1][1]

    monkeypatch.setattr(HierarchicalSAC, "flush_open_segments", recording_flush)
    total = 900
    a = small_point_model(env=two_envs_out_of_step(), low_next_subgoal=low_next_subgoal)
    a.learn(total, callback=HierarchyCheckpointCallback(300, str(tmp_path / "a")))
    # at each checkpoint (400, 600: the 100-step env's episode ends) the 73-step env is mid-segment
    assert flushed == [(400, 1), (600, 1)]
    b = small_point_model(env=two_envs_out_of_step(), low_next_subgoal=low_next_subgoal)
    b.learn(total, callback=[HierarchyCheckpointCallback(300, str(tmp_path / "b")), StopAt(500)])
    step, ckpt = complete_checkpoints(str(tmp_path / "b"))[-1]
    assert step == 400
    resumed = load_checkpoint(ckpt, two_envs_out_of_step(seed=123))
    assert resumed.replay_buffer.size() == 400
    resumed.learn(total - 400, reset_num_timesteps=False, callback=HierarchyCheckpointCallback(300, str(tmp_path / "b")))
    assert_same_run(resumed, a, total)


def test_checkpoints_are_atomic_and_pruned(tmp_path):
    model = small_point_model()
    cb = HierarchyCheckpointCallback(200, str(tmp_path), keep_last=2)
    model.learn(1000, callback=cb)
    steps = [s for s, _ in complete_checkpoints(str(tmp_path))]
    # the last two: taken between rollouts, so none at step 1000, where learn() returns without another rollout
    assert steps == [600, 800], steps
    assert all(s % 100 == 0 for s in steps), "checkpoints are taken at episode boundaries (100-step episodes)"
    for _, path in complete_checkpoints(str(tmp_path)):
        assert sorted(os.listdir(path)) == sorted([COMPLETE, "model.zip", "buffers.bin", "state.pkl"])
    # half-written folders are never picked
    os.makedirs(tmp_path / ".tmp_step_5000_1")
    os.makedirs(tmp_path / "step_4000")  # no COMPLETE marker: cut off mid-write
    (tmp_path / "step_4000" / "model.zip").write_bytes(b"PK\x03\x04 partial")
    assert complete_checkpoints(str(tmp_path))[-1][1].endswith(f"step_{steps[-1]}")
    with pytest.raises(ValueError, match="cut off while being written"):
        load_checkpoint(str(tmp_path / "step_4000"), point_env())


def _progress_steps(path):
    """Steps of the training rows and of the evaluation rows (those with eval/ values) of progress.csv."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    is_eval = [any(v for k, v in r.items() if k.startswith("eval/")) for r in rows]
    assert all(r["time/total_timesteps"] for r in rows), "every row carries its step"
    steps = [float(r["time/total_timesteps"]) for r in rows]
    return [s for s, e in zip(steps, is_eval) if not e], [s for s, e in zip(steps, is_eval) if e]


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_sigkill_then_resume_loses_no_transition(tmp_path):
    run = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "sb3_shiro",
        "train",
        "--env",
        POINT,
        "--variant",
        "hiro",
        "--timesteps",
        "3000",
        "--net-arch",
        "16",
        "16",
        "--learning-starts",
        "100",
        "--eval-freq",
        "500",
        "--eval-episodes",
        "1",
        "--checkpoint-every",
        "200",
        "--keep-checkpoints",
        "2",
        "--log-dir",
        str(run),
        "--log-interval",
        "1",
    ]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    # killed while the checkpoint at 1200 is half written (the one at 1000 complete)
    killed = subprocess.run([*KILL_SWITCH, "1200", "during", *cmd[3:]], cwd=ROOT, env=env, capture_output=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    half = list((run / "checkpoints").glob(".tmp_*"))
    assert len(half) == 1 and (half[0] / "model.zip").exists() and not (half[0] / COMPLETE).exists()
    assert not (run / "done.json").exists(), "the run must have been killed before finishing"
    assert [step for step, _ in complete_checkpoints(str(run / "checkpoints"))] == [800, 1000]  # keep 2
    killed_at = complete_checkpoints(str(run / "checkpoints"))[-1][1]
    before = HierarchicalSAC.load(os.path.join(killed_at, "model.zip")).training_seconds

    out = subprocess.run(
        [sys.executable, "-m", "sb3_shiro", "train", "--resume", str(run)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "resuming" in out.stdout and "checkpoints/step_1000 (1000 steps)" in out.stdout, out.stdout
    assert not list((run / "checkpoints").glob(".tmp_*")), "the killed run's half-written checkpoint is removed"
    done = json.loads((run / "done.json").read_text())
    assert done["timesteps"] == 3000
    assert done["seconds"] > before > 0, "the killed attempt's seconds up to its checkpoint count too"
    assert done["low_transitions"] == 3000, "every env step is in the low-level buffer exactly once"
    # 100-step episodes, c = 10: every segment is complete; the checkpoints cut none
    assert done["high_segments"] == 300
    steps, eval_steps = _progress_steps(run / "progress.csv")
    assert steps == sorted(steps) and len(steps) == len(set(steps)), (
        "appended logs, without the rows after the checkpoint twice"
    )
    evals = np.load(run / "evaluations.npz")["timesteps"]
    assert evals.tolist() == list(range(500, 3001, 500))
    assert eval_steps == evals.tolist(), "one evaluation row per evaluation, with its step"


#: The progress.csv columns a resumed run cannot repeat: they measure the process's own speed and age.
TIME_COLUMNS = {"time/fps", "time/time_elapsed"}


def _columns(path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames), list(reader)


@pytest.mark.slow  # two training runs and a resume in subprocesses
def test_killed_and_resumed_logs_equal_the_uninterrupted_ones(tmp_path):
    """Every progress.csv column but the time ones, and every array of evaluations.npz: the KL summary, the
    first training row after the resume (the logger's pending means and the subgoal statistics come from the
    checkpoint) and the evaluations (seeded from the run's seed and step) included."""
    options = [
        *("--env", POINT, "--variant", "shiro-bl-learned", "--timesteps", "1200", "--net-arch", "16", "16"),
        *("--learning-starts", "100", "--eval-freq", "300", "--eval-episodes", "2", "--checkpoint-every", "200"),
        *("--log-interval", "3"),
    ]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    cli = [sys.executable, "-m", "sb3_shiro", "train"]
    # killed once the checkpoint at 400 is complete: between two log dumps (every 300 steps) and two evaluations
    out = subprocess.run(
        [*KILL_SWITCH, "400", "after", "train", *options, "--log-dir", str(killed)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
    )
    assert out.returncode == -signal.SIGKILL
    assert not (killed / "done.json").exists(), "killed before the end"
    out = subprocess.run([*cli, *options, "--log-dir", str(whole)], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    out = subprocess.run([*cli, "--resume", str(killed)], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0 and "resuming" in out.stdout, out.stderr[-2000:]
    assert "checkpoints/step_400 (400 steps)" in out.stdout, out.stdout  # with logs pending since the dump at 300

    (keys_a, rows_a), (keys_b, rows_b) = _columns(whole / "progress.csv"), _columns(killed / "progress.csv")
    assert sorted(keys_a) == sorted(keys_b)
    assert len(rows_a) == len(rows_b) == 8, "4 training rows, 4 evaluation rows"
    assert {"kl/low_mean", "kl/low_max", "rollout/subgoal_progress", "train/low_critic_loss"} <= set(keys_a)
    for key in sorted(set(keys_a) - TIME_COLUMNS):
        column_a, column_b = [r[key] for r in rows_a], [r[key] for r in rows_b]
        assert column_a == column_b, f"{key} differs after the resume: {column_a} vs {column_b}"
    eval_a, eval_b = np.load(whole / "evaluations.npz"), np.load(killed / "evaluations.npz")
    assert sorted(eval_a) == sorted(eval_b)
    for key in eval_a:
        np.testing.assert_array_equal(eval_a[key], eval_b[key], err_msg=f"evaluations.npz[{key!r}]")


class NaNRewardAt(gym.Wrapper):
    def __init__(self, env, step):
        super().__init__(env)
        self.at, self.t = step, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, (float("nan") if self.t == self.at else reward), terminated, truncated, info


def test_nan_reward_stops_training_and_keeps_the_last_checkpoint(tmp_path):
    env = make_vec_env(POINT, n_envs=1, seed=0, wrapper_class=NaNRewardAt, wrapper_kwargs=dict(step=655))
    model = small_point_model(env=env)
    with pytest.raises(ValueError, match=r"non-finite reward \(NaN or inf\) at step 655"):
        model.learn(1000, callback=HierarchyCheckpointCallback(200, str(tmp_path)))
    last = complete_checkpoints(str(tmp_path))[-1][1]
    assert last.endswith("step_600")
    restored = load_checkpoint(last, point_env())
    assert restored.num_timesteps == 600


def test_nan_in_an_update_names_level_and_quantity():
    model = small_point_model("hiro").learn(200)
    with th.no_grad():
        model.policy.low.critic.layers[0].weight.fill_(float("nan"))
    with pytest.raises(FloatingPointError, match=r"non-finite critic_loss \(nan\) in the low level's update"):
        model.learn(50, reset_num_timesteps=False)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    root = tmp_path_factory.mktemp("saved")
    model = small_point_model("shiro-hl-learned").learn(150)
    model.save(root / "model.zip")
    return root


def test_truncated_zip(saved, tmp_path):
    data = (saved / "model.zip").read_bytes()
    (tmp_path / "cut.zip").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        HierarchicalSAC.load(tmp_path / "cut.zip")


def test_foreign_zips(saved, tmp_path):
    sac = SAC("MultiInputPolicy", POINT, learning_starts=10, policy_kwargs=dict(net_arch=[8]))
    sac.save(tmp_path / "sac.zip")
    with pytest.raises(ValueError, match="not a HierarchicalSAC model"):
        HierarchicalSAC.load(tmp_path / "sac.zip")
    import zipfile

    with zipfile.ZipFile(tmp_path / "other.zip", "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(ValueError, match="not a model"):
        HierarchicalSAC.load(tmp_path / "other.zip")
    with pytest.raises(FileNotFoundError, match="no model file"):
        HierarchicalSAC.load(tmp_path / "missing.zip")


def test_other_variant_is_refused(saved, tmp_path):
    with pytest.raises(ValueError, match="holds variant 'shiro-hl-learned', not the requested 'hiro'"):
        HierarchicalSAC.load(saved / "model.zip", variant="hiro")
    model = small_point_model("shiro-hl-learned")
    model.learn(300, callback=HierarchyCheckpointCallback(100, str(tmp_path)))
    with pytest.raises(ValueError, match="checkpoint of variant 'shiro-hl-learned', not 'hiro'"):
        load_checkpoint(complete_checkpoints(str(tmp_path))[-1][1], point_env(), variant="hiro")


def test_resume_without_run_folder_is_refused(tmp_path):
    from sb3_shiro.cli import main

    with pytest.raises(SystemExit, match="no config.json"):
        main(["train", "--resume", str(tmp_path)])


def test_kl_callback_keeps_a_restored_probe(tmp_path):
    """Resuming with KLDivergenceCallback(probe_size=...) must not redraw the probe (an extra draw from
    torch's generator would change every later minibatch)."""
    from sb3_shiro.callbacks import KLDivergenceCallback

    model = small_point_model(kl_probe_size=16)
    model.learn(300, callback=HierarchyCheckpointCallback(200, str(tmp_path)))
    resumed = load_checkpoint(complete_checkpoints(str(tmp_path))[-1][1], point_env())
    probe = resumed.kl_probe.clone()
    cb = KLDivergenceCallback(probe_size=16)
    cb.init_callback(resumed)
    assert resumed.kl_probe is not None and th.equal(resumed.kl_probe, probe)
    cb = KLDivergenceCallback(probe_size=8)  # another size: a new probe is drawn later
    cb.init_callback(resumed)
    assert resumed.kl_probe is None and resumed.kl_probe_size == 8


def test_save_checkpoint_refuses_a_keep_last_below_one(tmp_path):
    """keep_last=0 kept every checkpoint (``[:-0]`` selects none to prune), a negative one pruned the oldest."""
    model = small_point_model()
    for keep in (0, -1, 1.5):
        with pytest.raises(ValueError, match="keep_last must be"):
            save_checkpoint(model, str(tmp_path / "c"), keep_last=keep)
    assert not (tmp_path / "c").exists()
