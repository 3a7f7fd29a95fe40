"""Runs that cannot be corrupted: one writer per run folder, finished runs left alone,
checkpoints verified against their manifest with fallback past corrupt ones, no leftovers, logs that
never repeat a step, guards naming the bad field, resume options that are refused, not ignored."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env
from test_cli import TINY as CLI_TINY

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.callbacks import HierarchyEvalCallback
from sb3_shiro.checkpoints import (
    COMPLETE,
    CorruptCheckpointError,
    HierarchyCheckpointCallback,
    LegacyCheckpointError,
    checkpoint_seed,
    complete_checkpoints,
    corrupt_folders,
    load_checkpoint,
    load_latest_checkpoint,
    remove_stale_temporaries,
    save_checkpoint,
    set_aside,
)
from sb3_shiro.cli import main
from sb3_shiro.common.env_checks import ObservationShapeCheck, check_vec_observation
from sb3_shiro.envs import ShiroPointMazeEnv
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.buffer_file import MAGIC
from sb3_shiro.hsac.buffers import HighLevelBuffer
from sb3_shiro.log_formats import resumed_rows
from sb3_shiro.runs import LOCK_FILE, RunLock

th.set_num_threads(1)
POINT = "ShiroPointMaze-v0"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["--env", POINT, "--variant", "hiro", *CLI_TINY]  # test_cli's tiny run, on the point maze with hiro
CLI = [sys.executable, "-m", "sb3_shiro"]


def point_env(seed=0):
    return make_vec_env(POINT, n_envs=1, seed=seed)


def small_model(env=None, **kw):
    opts = dict(
        variant="hiro",
        learning_starts=50,
        batch_size=16,
        buffer_size=2000,
        kl_interval=3,
        kl_probe_size=8,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    opts.update(kw)
    return HierarchicalSAC("GoalMlp", point_env() if env is None else env, **opts)


def snapshot(folder, skip=()) -> dict[str, tuple[bytes, int]]:
    """Every file under ``folder`` (but those named in ``skip``): its bytes and modification time."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in set(files) - set(skip):
            path = os.path.join(root, name)
            with open(path, "rb") as f:
                out[os.path.relpath(path, folder)] = (f.read(), os.stat(path).st_mtime_ns)
    return out


def progress_rows(path) -> tuple[list[float], list[float]]:
    """Steps of the training rows and of the evaluation rows of a progress.csv."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    is_eval = [any(v for k, v in r.items() if k.startswith("eval/")) for r in rows]
    steps = [float(r["time/total_timesteps"]) for r in rows]
    return [s for s, e in zip(steps, is_eval) if not e], [s for s, e in zip(steps, is_eval) if e]


def params(path) -> dict[str, th.Tensor]:
    model = HierarchicalSAC.load(path, device="cpu")
    return {k: v for k, v in model.policy.state_dict().items() if isinstance(v, th.Tensor)}


# ------------------------------------------------------------------------------------------------
# checkpoints written once per module, copied per test
@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    root = tmp_path_factory.mktemp("ckpts")
    small_model().learn(500, callback=HierarchyCheckpointCallback(200, str(root), keep_last=3))
    # taken between rollouts: none at step 500, where learn() returns without another rollout
    assert [s for s, _ in complete_checkpoints(str(root))] == [200, 400], os.listdir(root)
    return root


@pytest.fixture
def folder(ckpts, tmp_path):
    dst = tmp_path / "ckpts"
    shutil.copytree(ckpts, dst)
    return dst


def newest(folder):
    return complete_checkpoints(str(folder))[-1]


def flip(path, offset, mask=0xFF):
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    path.write_bytes(bytes(data))


def make_legacy(ckpt):
    """What the code before manifests wrote: COMPLETE holds the step, state.pkl no buffer positions."""
    step = int(os.path.basename(ckpt)[len("step_") :])
    (ckpt / COMPLETE).write_text(str(step))
    state = pickle.loads((ckpt / "state.pkl").read_bytes())
    del state["buffer_positions"]
    (ckpt / "state.pkl").write_bytes(pickle.dumps(state))


def reseal(ckpt):
    """A manifest of the files as they are now: a checkpoint whose damage the manifest cannot see."""
    manifest = json.loads((ckpt / COMPLETE).read_text())
    for name, entry in manifest["files"].items():
        data = (ckpt / name).read_bytes()
        entry.update(size=len(data), sha256=hashlib.sha256(data).hexdigest())
    (ckpt / COMPLETE).write_text(json.dumps(manifest))


def rewrite_manifest(ckpt, change) -> None:
    """COMPLETE with ``change`` applied to its manifest (a dict changed in place)."""
    manifest = json.loads((ckpt / COMPLETE).read_text())
    change(manifest)
    (ckpt / COMPLETE).write_text(json.dumps(manifest))


def rewrite_state(ckpt, change) -> None:
    """state.pkl replaced by ``change(state)`` (reseal the checkpoint for its manifest to match)."""
    (ckpt / "state.pkl").write_bytes(pickle.dumps(change(pickle.loads((ckpt / "state.pkl").read_bytes()))))


def without(state: dict, *keys: str) -> dict:
    return {k: v for k, v in state.items() if k not in keys}


def damage(ckpt, kind: str, older: str) -> None:
    """Damage a checkpoint folder as a full disk, a bad sector, a careless copy or a killed pruning would."""
    buffers, state = ckpt / "buffers.bin", ckpt / "state.pkl"
    if kind == "truncate":
        buffers.write_bytes(buffers.read_bytes()[: buffers.stat().st_size // 2])
    elif kind == "header":
        flip(buffers, len(MAGIC) + 8 + 2)  # in the JSON header
    elif kind == "data":
        flip(buffers, buffers.stat().st_size // 2, 0x01)
    elif kind == "state_frame":
        data = bytearray(state.read_bytes())
        data[4:12] = (2**62).to_bytes(8, "little")  # the first frame's length
        state.write_bytes(bytes(data))
    elif kind == "swap_older":
        shutil.copy(os.path.join(older, "buffers.bin"), buffers)
    elif kind == "missing":
        buffers.unlink()
    elif kind == "only_complete":  # a kill while the code before this one pruned it
        for name in ("model.zip", "buffers.bin", "state.pkl"):
            (ckpt / name).unlink()
    elif kind == "nan_data":
        model = small_model()
        model.load_replay_buffer(buffers)
        model.replay_buffer.obs[3, 0] = float("nan")
        model.save_replay_buffer(buffers)
    elif kind == "other_step":  # the older checkpoint copied over this one: its manifest is of the older step
        for name in ("model.zip", "buffers.bin", "state.pkl", COMPLETE):
            shutil.copy(os.path.join(older, name), ckpt / name)
    elif kind == "manifest_garbage":
        (ckpt / COMPLETE).write_text("{not json")
    elif kind == "manifest_bytes":
        (ckpt / COMPLETE).write_bytes(b"\xff\xfe")
    elif kind == "manifest_no_files":
        rewrite_manifest(ckpt, lambda m: m.pop("files"))
    elif kind == "manifest_step":
        rewrite_manifest(ckpt, lambda m: m.update(step="x"))
    elif kind == "manifest_version":
        rewrite_manifest(ckpt, lambda m: m.update(version=3))
    elif kind == "manifest_version_list":  # valid JSON, but no version number (a list does not even hash)
        rewrite_manifest(ckpt, lambda m: m.update(version=[2]))
    elif kind == "manifest_version_1":  # version 1's files: buffers.pkl, not buffers.bin
        rewrite_manifest(ckpt, lambda m: m.update(version=1))
    elif kind == "manifest_no_entry":
        rewrite_manifest(ckpt, lambda m: m["files"].pop("state.pkl"))
    elif kind == "manifest_no_sha256":
        rewrite_manifest(ckpt, lambda m: m["files"]["model.zip"].pop("sha256"))
    elif kind == "manifest_files_list":
        rewrite_manifest(ckpt, lambda m: m.update(files=list(m["files"])))
    elif kind == "state_older":  # the older checkpoint's state.pkl: of another step than model.zip
        shutil.copy(os.path.join(older, "state.pkl"), state)
    elif kind == "state_not_dict":
        rewrite_state(ckpt, lambda s: list(s.items()))
    elif kind == "state_version":
        rewrite_state(ckpt, lambda s: {**s, "version": 3})
    elif kind == "state_no_log":  # version 2 states hold the logs' pending state
        rewrite_state(ckpt, lambda s: without(s, "log"))
    elif kind == "state_no_rng":
        rewrite_state(ckpt, lambda s: without(s, "rng", "kl_probe"))
    elif kind == "state_positions":  # the buffer positions' keys lost
        rewrite_state(ckpt, lambda s: {**s, "buffer_positions": {}})
    elif kind == "state_position_values":  # the keys kept, a value no (pos, full) pair
        rewrite_state(ckpt, lambda s: {**s, "buffer_positions": {"low": 7, "high": [0, 0]}})
    else:
        raise AssertionError(f"no damage {kind!r}")


def test_manifest_describes_every_file(folder):
    step, path = newest(folder)
    manifest = json.loads(open(os.path.join(path, COMPLETE)).read())
    assert set(manifest) == {"version", "step", "files"} and manifest["version"] == 2 and manifest["step"] == step
    assert set(manifest["files"]) == {"model.zip", "buffers.bin", "state.pkl"}
    for name, entry in manifest["files"].items():
        file = os.path.join(path, name)
        with open(file, "rb") as f:
            assert entry == {"size": os.path.getsize(file), "sha256": hashlib.sha256(f.read()).hexdigest()}, name
    assert load_checkpoint(path, point_env()).num_timesteps == manifest["step"]


@pytest.mark.parametrize(
    "kind, match",
    [
        ("truncate", r"buffers.bin' has \d+ bytes, but \d+ were written"),
        ("header", r"buffers.bin' changed since it was written"),
        ("data", r"buffers.bin' changed since it was written"),
        ("state_frame", r"state.pkl' changed since it was written"),
        ("swap_older", r"buffers.bin' has \d+ bytes|buffers.bin' changed"),
        ("missing", r"buffers.bin' is missing"),
        ("only_complete", r"model.zip' is missing"),
        ("other_step", r"step_400/COMPLETE' is the manifest of step 200, not of this folder's step$"),
        (
            "manifest_garbage",
            r"COMPLETE': unreadable manifest \(JSONDecodeError: .*line 1 column 2 \(char 1\)\)$",  # json's wording varies
        ),
        (
            "manifest_bytes",
            r"COMPLETE': unreadable manifest \(UnicodeDecodeError: 'utf-8' codec can't decode byte 0xff in position 0: "
            r"invalid start byte\)$",
        ),
        ("manifest_no_files", r"COMPLETE': unreadable manifest \(KeyError: 'files'\)$"),
        ("manifest_step", r"COMPLETE': unreadable manifest \(ValueError: invalid literal for int\(\) with base 10: 'x'\)$"),
        ("manifest_version", r"COMPLETE': a manifest of version 3, not one of \[1, 2\]$"),
        ("manifest_version_list", r"COMPLETE': a manifest of version \[2\], not one of \[1, 2\]$"),
        ("manifest_version_1", r"COMPLETE': the manifest does not describe buffers.pkl$"),
        ("manifest_no_entry", r"COMPLETE': the manifest does not describe state.pkl$"),
        ("manifest_no_sha256", r"COMPLETE': the manifest does not describe model.zip$"),
        ("manifest_files_list", r"COMPLETE': the manifest does not describe model.zip$"),
    ],
)
def test_corrupt_checkpoint_is_named_and_skipped(folder, kind, match):
    (_, path), (older_step, older) = newest(folder), complete_checkpoints(str(folder))[-2]
    damage(folder / os.path.basename(path), kind, older)
    with pytest.raises(CorruptCheckpointError, match=match) as err:
        load_checkpoint(path, point_env())
    assert ".pkl.pkl" not in str(err.value) and ".bin.pkl" not in str(err.value)
    point = load_latest_checkpoint(str(folder), point_env())
    assert point.path == older and point.model.num_timesteps == older_step
    assert [p for p, _ in point.corrupt] == [path]


def test_a_checkpoint_without_a_manifest_is_refused_naming_the_way_out(folder):
    """A checkpoint of the code before manifests cannot be verified: refused (no fallback past it, which would
    start the run afresh), naming how to go on."""
    _, path = newest(folder)
    make_legacy(folder / os.path.basename(path))
    with pytest.raises(LegacyCheckpointError, match=r"before checkpoint manifests.*sb3_shiro_commit.*HierarchicalSAC\.load"):
        load_checkpoint(path, point_env())
    with pytest.raises(LegacyCheckpointError):
        load_latest_checkpoint(str(folder), point_env())
    assert not issubclass(LegacyCheckpointError, CorruptCheckpointError) and issubclass(LegacyCheckpointError, ValueError)


@pytest.mark.parametrize(
    "kind, error, match",
    [
        ("truncate", ValueError, r"buffers.bin' is not a readable replay buffer file: truncated or corrupt"),
        ("state_frame", ValueError, r"state.pkl': unreadable checkpoint state"),
        (
            "swap_older",
            CorruptCheckpointError,
            r"buffers.bin' does not belong to this checkpoint of step \d+: its buffers hold",
        ),
        ("nan_data", CorruptCheckpointError, r"non-finite values .* in 'obs'"),
        ("state_older", CorruptCheckpointError, r"step_400': model.zip is at step 400 but state.pkl at step 200$"),
        ("state_not_dict", ValueError, r"state.pkl': not a checkpoint state of this sb3_shiro version$"),
        ("state_version", ValueError, r"state.pkl': not a checkpoint state of this sb3_shiro version$"),
        ("state_no_log", ValueError, r"state.pkl': checkpoint state without \['log'\]$"),
        ("state_no_rng", ValueError, r"state.pkl': checkpoint state without \['kl_probe', 'rng'\]$"),
        ("state_positions", ValueError, r"state.pkl': checkpoint state whose buffer_positions are not the low and high"),
        ("state_position_values", ValueError, r"state.pkl': checkpoint state whose buffer_positions are not the low"),
    ],
)
def test_damage_the_manifest_cannot_see_is_caught_on_load(folder, kind, error, match):
    """Behind a manifest that matches (files changed and resealed), loading still checks what it reads: damage
    is skipped for the older checkpoint, an intact file that cannot be read (a plain ValueError) stops the run."""
    (_, path), (older_step, older) = newest(folder), complete_checkpoints(str(folder))[-2]
    ckpt = folder / os.path.basename(path)
    damage(ckpt, kind, older)
    reseal(ckpt)
    with pytest.raises(ValueError, match=match) as err:
        load_checkpoint(path, point_env())
    assert type(err.value) is error
    if error is CorruptCheckpointError:
        point = load_latest_checkpoint(str(folder), point_env())
        assert point.path == older and point.model.num_timesteps == older_step
        assert [p for p, _ in point.corrupt] == [path]
    else:
        with pytest.raises(ValueError, match=match) as err:
            load_latest_checkpoint(str(folder), point_env())
        assert type(err.value) is error


class WiderObservation(gym.ObservationWrapper):
    """The point maze with a 5-dimensional observation (the model's is 3-dimensional)."""

    def __init__(self, env):
        super().__init__(env)
        spaces = dict(env.observation_space.spaces)
        spaces["observation"] = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)

    def observation(self, obs):
        return {**obs, "observation": np.zeros(5, np.float32)}


def test_a_checkpoint_of_other_spaces_cannot_be_loaded_and_is_no_corruption(folder):
    """An intact checkpoint loaded with an env that does not fit is refused naming model.zip and SB3's reason,
    with no fallback to an older checkpoint (which would not fit either)."""
    _, path = newest(folder)
    env = make_vec_env(POINT, n_envs=1, seed=0, wrapper_class=WiderObservation)
    match = (
        r"step_400/model.zip' cannot be loaded \(ValueError: Observation spaces do not match: "
        r"Dict\(.*'observation': Box\(-inf, inf, \(3,\), float64\)\) != Dict\(.*'observation': Box\(-inf, inf, \(5,\), float32\)\)\)$"
    )
    with pytest.raises(ValueError, match=match) as err:
        load_checkpoint(path, env)
    assert type(err.value) is ValueError and type(err.value.__cause__) is ValueError
    with pytest.raises(ValueError, match=match) as err:
        load_latest_checkpoint(str(folder), env)
    assert type(err.value) is ValueError


def as_version_1(ckpt):
    """What sb3-shiro wrote before buffer files held only their rows (manifest and state version 1): the buffer
    objects pickled whole as buffers.pkl, no logs' state."""
    model = small_model()
    model.load_replay_buffer(ckpt / "buffers.bin")
    (ckpt / "buffers.bin").unlink()
    with open(ckpt / "buffers.pkl", "wb") as f:
        pickle.dump({"low": model.replay_buffer, "high": model.high_replay_buffer}, f)
    state = pickle.loads((ckpt / "state.pkl").read_bytes())
    del state["log"]
    (ckpt / "state.pkl").write_bytes(pickle.dumps({**state, "version": 1}))
    manifest = json.loads((ckpt / COMPLETE).read_text())
    manifest["files"]["buffers.pkl"] = manifest["files"].pop("buffers.bin")
    (ckpt / COMPLETE).write_text(json.dumps({**manifest, "version": 1}))
    reseal(ckpt)


def test_a_version_1_checkpoint_loads_and_resumes_exactly(folder, tmp_path):
    _, path = newest(folder)
    old = tmp_path / "old"
    shutil.copytree(path, old)
    as_version_1(old)
    assert (old / "buffers.pkl").stat().st_size > 10 * (folder / os.path.basename(path) / "buffers.bin").stat().st_size
    resumed = []
    for ckpt in (path, str(old)):  # one after the other: loading sets the global random generators
        model = load_checkpoint(ckpt, point_env())
        resumed.append((model.replay_buffer.obs.clone(), model.high_replay_buffer.size()))
        model.learn(100, reset_num_timesteps=False)
        resumed[-1] += (model.policy.state_dict(),)
    (obs_a, high_a, pa), (obs_b, high_b, pb) = resumed
    assert th.equal(obs_a, obs_b) and high_a == high_b > 0
    assert all(th.equal(pa[k], pb[k]) for k in pa if isinstance(pa[k], th.Tensor))


def test_intact_but_unusable_checkpoint_is_no_corruption(folder):
    """Another variant, or a verified file that cannot be read, stops the fallback (no fresh start)."""
    _, path = newest(folder)
    with pytest.raises(ValueError, match="checkpoint of variant 'hiro', not 'shiro-hl'") as err:
        load_latest_checkpoint(str(folder), point_env(), variant="shiro-hl")
    assert not isinstance(err.value, CorruptCheckpointError)


def test_missing_folder_and_garbage_model_data(folder, tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint folder at"):
        load_checkpoint(str(tmp_path / "nowhere"), point_env())
    _, path = newest(folder)
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(os.path.join(path, "model.zip")) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, b"{not json\xff" if item.filename == "data" else src.read(item.filename))
    with pytest.raises(ValueError, match=r"bad.zip' is corrupt: its 'data' entry is not valid JSON"):
        HierarchicalSAC.load(bad)
    with zipfile.ZipFile(os.path.join(path, "model.zip")) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, b"[1, 2]" if item.filename == "data" else src.read(item.filename))
    with pytest.raises(ValueError, match=r"its 'data' entry holds a list"):
        HierarchicalSAC.load(bad)
    model = small_model()
    with pytest.raises(FileNotFoundError, match=r"no replay buffer file at '.*/nothing'$"):
        model.load_replay_buffer(str(tmp_path / "nothing"))


# ------------------------------------------------------------------------------------------------
# no leftovers
def test_folders_without_a_marker_are_reported_as_corrupt(folder):
    """A ``step_N`` without ``COMPLETE`` (newer or older than the one loaded) is named among the corrupt ones."""
    steps = [s for s, _ in complete_checkpoints(str(folder))]
    for step in (steps[0] - 1, steps[-1] + 100):
        (folder / f"step_{step}").mkdir()
        (folder / f"step_{step}" / "model.zip").write_bytes(b"partial")
    model, path, corrupt = load_latest_checkpoint(str(folder), point_env())
    assert path.endswith(f"step_{steps[-1]}") and model.num_timesteps == steps[-1]
    assert [os.path.basename(p) for p, _ in corrupt] == [f"step_{steps[-1] + 100}", f"step_{steps[0] - 1}"]
    assert all("no COMPLETE marker" in why for _, why in corrupt)


def test_set_aside_checkpoints_are_pruned_but_the_newest(tmp_path):
    for name in ("corrupt_step_100", "corrupt_step_300", "corrupt_step_300.2", "corrupt_step_200", "corrupt_notes"):
        (tmp_path / name).mkdir()
    save_checkpoint(small_model().learn(60), str(tmp_path))
    assert sorted(os.listdir(tmp_path)) == ["corrupt_notes", "corrupt_step_300.2", "step_60"]


def test_set_aside_twice_for_one_step_numbers_the_later_ones(tmp_path):
    """A step set aside again (a rerun reaching it, damaged again) keeps the earlier one: ``corrupt_step_N``,
    then ``corrupt_step_N.2``, ``.3``, ...; ``corrupt_folders`` orders them by number (``.10`` after ``.9``)."""
    paths = []
    for n in range(10):
        (tmp_path / "step_400").mkdir()
        (tmp_path / "step_400" / COMPLETE).write_text(str(n))
        paths.append(set_aside(str(tmp_path / "step_400") + os.sep))  # a trailing separator names the same folder
    assert paths == [str(tmp_path / "corrupt_step_400")] + [str(tmp_path / f"corrupt_step_400.{n}") for n in range(2, 11)]
    assert [open(os.path.join(p, COMPLETE)).read() for p in paths] == [str(n) for n in range(10)], "each kept whole"
    assert corrupt_folders(str(tmp_path)) == paths and not (tmp_path / "step_400").exists()


def test_checkpoint_callback_refuses_a_flat_model(tmp_path):
    callback = HierarchyCheckpointCallback(100, str(tmp_path / "ckpts"))
    with pytest.raises(TypeError, match=r"^HierarchyCheckpointCallback needs a HierarchicalSAC model, got SAC$"):
        SAC("MultiInputPolicy", point_env(), learning_starts=1000, seed=0).learn(10, callback=callback)
    assert not (tmp_path / "ckpts").exists(), "refused before it made its folder"


@pytest.mark.parametrize(
    "option, value, error, match",
    [
        ("save_freq", 0, ValueError, r"^save_freq must be >= 1, got 0$"),
        ("keep_last", 0, ValueError, r"^keep_last must be >= 1, got 0$"),
        ("save_freq", 1.5, ValueError, r"^save_freq must be an integer, got 1\.5$"),
        ("keep_last", True, TypeError, r"^keep_last must be an integer, got True \(bool\)$"),
    ],
)
def test_checkpoint_callback_refuses_bad_counts(tmp_path, option, value, error, match):
    with pytest.raises(error, match=match):
        HierarchyCheckpointCallback(save_path=str(tmp_path), **{"save_freq": 100, option: value})
    whole = HierarchyCheckpointCallback(save_path=str(tmp_path), **{"save_freq": 100, option: 200.0})
    assert getattr(whole, option) == 200 and type(getattr(whole, option)) is int, "a whole float is taken as an int"


def test_verbose_checkpoint_callback_prints_each_checkpoint(tmp_path, capsys):
    callback = HierarchyCheckpointCallback(100, str(tmp_path), verbose=1)
    small_model(learning_starts=1000).learn(250, callback=callback)  # episodes of 100 steps; no training: fast
    expected = [str(tmp_path / f"step_{step}") for step in (100, 200)]
    assert callback.saved == expected
    assert capsys.readouterr().out.splitlines() == [f"checkpoint at {s} steps: {p}" for s, p in zip((100, 200), expected)]


def test_checkpoint_seed_is_derived_from_seed_and_step(ckpts):
    """``((seed or 0) * 1_000_003 + step) % (2**31 - 1)``: no seed counts as seed 0, the step adds to it, and the
    result, taken modulo 2**31 - 1 (Python's % is never negative), is always a valid env seed."""
    assert checkpoint_seed(None, 400) == checkpoint_seed(0, 400) == 400
    assert checkpoint_seed(1, 200) == 1_000_203 and checkpoint_seed(5, 0) == 5_000_015
    assert checkpoint_seed(3000, 7) == 3_000_009_007 - (2**31 - 1) == 852_525_360
    assert checkpoint_seed(-1, 0) == 2**31 - 1 - 1_000_003 == 2_146_483_644
    assert checkpoint_seed(0, 2**31 - 1) == 0 and type(checkpoint_seed(1, 2)) is int
    # what a checkpoint records and its resumption reseeds with: the module fixture's model has seed 0
    for step in (200, 400):
        assert pickle.loads((ckpts / f"step_{step}" / "state.pkl").read_bytes())["env_seed"] == step


def test_a_folder_with_later_checkpoints_is_refused(folder):
    """Pruning keeps the highest steps: a run checkpointing into a folder that holds later ones (another run's) would
    delete its own checkpoints as it writes them, or those of the other run."""
    before = sorted(p.name for p in folder.iterdir())
    with pytest.raises(ValueError, match=r"holds checkpoints beyond this model's step 0 \(step_200, step_400\)"):
        small_model().learn(10, callback=HierarchyCheckpointCallback(200, str(folder)))
    assert sorted(p.name for p in folder.iterdir()) == before


def test_stale_temporaries_are_removed(tmp_path):
    folder = tmp_path / "ckpts"
    folder.mkdir()
    dead, live = folder / ".tmp_step_900_999999999", folder / f".tmp_step_800_{os.getppid()}"
    for d in (dead, live):
        d.mkdir()
        (d / "model.zip").write_bytes(b"partial")
    model = small_model()
    model.learn(10, callback=HierarchyCheckpointCallback(200, str(folder)))
    assert not dead.exists(), "a killed writer's leftover is removed when checkpointing starts"
    assert live.exists(), "a live process's folder is kept (it may be writing)"
    assert remove_stale_temporaries(str(folder), all_stale=True) == [live.name]  # under the run's lock


def test_a_killed_writers_temporaries_are_removed_when_the_run_goes_on(tmp_path):
    """A kill mid-write leaves a temporary (a 0-byte ``evaluations.npz.tmp.npz``, ``config.json.tmp``); the
    resume removes them before it writes anything, not at the next evaluation."""
    run = tmp_path / "run"
    main(["train", *TINY, "--checkpoint-every", "50", "--log-dir", str(run)])
    leftovers = ["evaluations.npz.tmp.npz", "config.json.tmp", "done.json.tmp", "progress.csv.tmp"]
    for name in leftovers:
        (run / name).write_bytes(b"")
    assert main(["train", "--resume", str(run), "--timesteps", "160"]) == 0  # no evaluation in the 10 steps
    assert [name for name in leftovers if (run / name).exists()] == []
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [75, 150]


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    model = small_model().learn(60)

    def full_disk(path):
        open(path, "wb").write(b"x" * 10)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(HierarchicalSAC, "save_replay_buffer", lambda self, path: full_disk(path))
    with pytest.raises(OSError, match="No space left"):
        save_checkpoint(model, str(tmp_path))
    assert os.listdir(tmp_path) == []


def test_pruning_renames_before_deleting_and_everything_is_fsynced(tmp_path, monkeypatch):
    model = small_model().learn(60)
    save_checkpoint(model, str(tmp_path), keep_last=1)
    synced = []
    real_fsync = os.fsync

    def record(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", record)

    def killed_halfway(path, ignore_errors=False):  # deletes one file, then the process dies
        if not os.path.isdir(path):
            return
        os.remove(os.path.join(path, COMPLETE if os.path.exists(os.path.join(path, COMPLETE)) else os.listdir(path)[0]))
        raise KeyboardInterrupt

    model.learn(40, reset_num_timesteps=False)
    monkeypatch.setattr(shutil, "rmtree", killed_halfway)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(model, str(tmp_path), keep_last=1)
    pid = os.getpid()
    names = sorted(os.listdir(tmp_path))
    assert names == [f".tmp_del_step_60_{pid}", "step_100"], names
    new = str(tmp_path / "step_100")
    assert {os.path.join(new, n) for n in ("model.zip", "buffers.bin", "state.pkl", COMPLETE)} <= {
        p.replace(f".tmp_step_100_{pid}", "step_100") for p in synced
    }
    assert str(tmp_path) in synced and any(p.endswith(f".tmp_step_100_{pid}") for p in synced), synced


# ------------------------------------------------------------------------------------------------
# the command line: finished runs, resume options, corrupt checkpoints, one writer
def test_resume_of_a_finished_run_touches_nothing(tmp_path, capsys):
    for name, extra in (("plain", []), ("ckpt", ["--checkpoint-every", "50"])):
        run = tmp_path / name
        main(["train", *TINY, *extra, "--log-dir", str(run)])
        before = snapshot(run)
        assert main(["train", "--resume", str(run)]) == 0
        assert "is finished (done.json: 150 steps): nothing to do" in capsys.readouterr().out
        assert snapshot(run) == before, "a finished run's folder is left alone"
        assert main(["train", "--resume", str(run), "--timesteps", "100"]) == 0
        assert snapshot(run) == before


def test_more_steps_continue_a_finished_run_exactly(tmp_path, capsys):
    opts = [*TINY, "--checkpoint-every", "100", "--eval-freq", "100"]
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    main(["train", *opts, "--timesteps", "200", "--log-dir", str(whole)])
    main(["train", *opts, "--timesteps", "100", "--log-dir", str(parts)])
    assert [s for s, _ in complete_checkpoints(str(parts / "checkpoints"))] == [100], "a final checkpoint"
    first = json.loads((parts / "done.json").read_text())["seconds"]
    checkpointed = HierarchicalSAC.load(parts / "checkpoints" / "step_100" / "model.zip").training_seconds
    assert main(["train", "--resume", str(parts), "--timesteps", "200"]) == 0
    assert f"from {parts / 'checkpoints' / 'step_100'}" in capsys.readouterr().out
    done = json.loads((parts / "done.json").read_text())
    assert 0 < checkpointed <= first < done["seconds"], "done.json's seconds count both attempts"
    assert done["timesteps"] == 200 and done["low_transitions"] == 200 and done["high_segments"] == 20
    assert json.loads((parts / "config.json").read_text())["timesteps"] == 200
    a, b = params(whole / "model.zip"), params(parts / "model.zip")
    assert all(th.equal(a[k], b[k]) for k in a), "100 + 100 steps end where 200 do"
    train, evals = progress_rows(parts / "progress.csv")
    assert evals == [100, 200] and train == sorted(set(train)) and train[-1] == 200
    assert np.load(parts / "evaluations.npz")["timesteps"].tolist() == [100, 200]


def test_more_steps_without_a_final_state_are_refused(tmp_path):
    run = tmp_path / "run"
    main(["train", *TINY, "--log-dir", str(run)])
    before = snapshot(run)
    with pytest.raises(SystemExit, match="finished at 150 steps without checkpoints"):
        main(["train", "--resume", str(run), "--timesteps", "300"])
    assert snapshot(run) == before, "a refused command leaves the folder, its lock file's pid included, as it was"
    old = tmp_path / "old"  # as written before the final checkpoint existed
    main(["train", *TINY, "--checkpoint-every", "50", "--log-dir", str(old)])
    shutil.rmtree(old / "checkpoints" / "step_150")
    before = snapshot(old)
    with pytest.raises(SystemExit, match=r"latest checkpoint is at step 100 .* remove .*done.json"):
        main(["train", "--resume", str(old), "--timesteps", "300"])
    assert snapshot(old) == before, "a refused command leaves the folder, its lock file's pid included, as it was"


@pytest.mark.parametrize(
    "flags, refused",
    [
        (["--timesteps", "2600", "--seed", "5"], "--seed \\(the run's: 0\\)"),
        (["--net-arch", "8"], "--net-arch \\(the run's: \\[16, 16\\]\\)"),
        (["--checkpoint-every", "0"], "--checkpoint-every"),
        (["--seed", "0"], "--seed"),  # given, even if equal to the default
    ],
)
def test_resume_refuses_options_it_cannot_honour(tmp_path, flags, refused):
    run = tmp_path / "run"
    main(["train", *TINY, "--checkpoint-every", "50", "--log-dir", str(run)])
    (run / "done.json").unlink()
    before = snapshot(run)
    with pytest.raises(SystemExit, match=f"refused: .*{refused}"):
        main(["train", "--resume", str(run), *flags])
    assert snapshot(run) == before


def test_fresh_train_over_an_existing_run_is_refused(tmp_path):
    run = tmp_path / "run"
    main(["train", *TINY, "--log-dir", str(run)])
    before = snapshot(run)
    with pytest.raises(SystemExit, match="was started with other options; refused: --seed 5 .* --resume"):
        main(["train", *TINY, "--seed", "5", "--log-dir", str(run)])
    assert snapshot(run) == before, "a refused command leaves the folder, its lock file's pid included, as it was"


def test_resume_falls_back_past_a_corrupt_checkpoint(tmp_path, capsys):
    run = tmp_path / "run"
    main(["train", *TINY, "--checkpoint-every", "50", "--log-dir", str(run)])
    (run / "done.json").unlink()  # as if killed during the final save
    buffers = run / "checkpoints" / "step_150" / "buffers.bin"
    buffers.write_bytes(buffers.read_bytes()[:500])
    (run / "checkpoints" / ".tmp_step_200_1").mkdir()
    (run / "checkpoints" / "step_120").mkdir()  # no COMPLETE marker
    assert main(["train", "--resume", str(run)]) == 0
    out = capsys.readouterr().out
    assert "skipping checkpoint" in out and "buffers.bin' has 500 bytes" in out and "step_100 (100 steps)" in out
    assert f"skipping checkpoint {run / 'checkpoints' / 'step_120'}: " in out and "no COMPLETE marker" in out
    assert f"renamed to {run / 'checkpoints' / 'corrupt_step_120'}" in out
    # the resumed run's next checkpoint pruned the set-aside ones but the newest
    assert sorted(os.listdir(run / "checkpoints")) == ["corrupt_step_150", "step_100", "step_150"]
    assert json.loads((run / "done.json").read_text())["low_transitions"] == 150
    train, evals = progress_rows(run / "progress.csv")
    assert evals == [75, 150] and train == sorted(set(train))


def test_no_intact_checkpoint_starts_afresh_keeping_the_old_logs(tmp_path, capsys):
    run = tmp_path / "run"
    main(["train", *TINY, "--checkpoint-every", "50", "--log-dir", str(run)])
    (run / "done.json").unlink()
    old_progress = (run / "progress.csv").read_bytes()
    for step in (100, 150):
        flip(run / "checkpoints" / f"step_{step}" / "state.pkl", 10)
    assert main(["train", "--resume", str(run)]) == 0
    assert "starting" in capsys.readouterr().out
    assert (run / "restarted_1" / "progress.csv").read_bytes() == old_progress
    assert (run / "restarted_1" / "evaluations.npz").exists()
    # the resumed run's checkpoints pruned the set-aside ones but the newest
    assert sorted(os.listdir(run / "checkpoints")) == ["corrupt_step_150", "step_100", "step_150"]
    assert progress_rows(run / "progress.csv")[1] == [75, 150]


def test_a_run_stopped_before_its_first_checkpoint_resumes_from_scratch(tmp_path, capsys):
    run = tmp_path / "run"
    main(["train", *TINY, "--checkpoint-every", "50", "--log-dir", str(run)])
    (run / "done.json").unlink()
    shutil.rmtree(run / "checkpoints")  # as if killed before the first checkpoint was written
    assert main(["train", "--resume", str(run)]) == 0
    assert "no intact checkpoint under" in capsys.readouterr().out
    assert json.loads((run / "done.json").read_text())["low_transitions"] == 150


def test_load_latest_checkpoint_names_a_folder_that_is_not_there(tmp_path):
    """A mistyped folder is an error, not "no checkpoint yet"; an existing empty folder is the latter."""
    with pytest.raises(FileNotFoundError, match=r"checkpoint folder '.*nowhere' does not exist"):
        load_latest_checkpoint(str(tmp_path / "nowhere"), point_env())
    (tmp_path / "a_file").write_text("")
    with pytest.raises(FileNotFoundError, match=r"'.*a_file' is not a folder"):
        load_latest_checkpoint(str(tmp_path / "a_file"), point_env())
    assert load_latest_checkpoint(str(tmp_path), point_env()) == (None, None, [])


def test_a_second_writer_is_refused(tmp_path):
    run = tmp_path / "run"
    os.makedirs(run)
    with RunLock(str(run)) as lock:
        lock.claim()
        with pytest.raises(SystemExit, match=r"in use by another sb3-shiro process \(pid \d+ on "):
            main(["train", *TINY, "--log-dir", str(run)])
        assert os.listdir(run) == [LOCK_FILE], "nothing written by the refused writer"
        grid = tmp_path / "grid"
        folder = grid / POINT / "hiro" / "seed_1"
        os.makedirs(folder)
        with RunLock(str(folder)) as lock:
            lock.claim()
            with pytest.raises(SystemExit, match=r"(?s)1 of the grid's runs were not run.*seed_1"):
                main(
                    [
                        "ablate",
                        "--envs",
                        POINT,
                        "--variants",
                        "hiro",
                        "--seeds",
                        "0",
                        "1",
                        "--workers",
                        "1",
                        "--log-dir",
                        str(grid),
                        *TINY[4:],
                    ]
                )
        assert (grid / POINT / "hiro" / "seed_0" / "done.json").exists(), "the other runs ran"
    main(["train", *TINY, "--log-dir", str(run)])  # the lock is released
    assert (run / "done.json").exists()


def test_a_grid_option_added_later_is_compared_with_what_older_runs_ran():
    """A run recorded before ``low_next_subgoal`` existed ran with h(s, g, s'): a grid asking for ``new`` is
    refused, one asking for the default is not (the key's absence is no licence to ignore the option)."""
    from sb3_shiro.runs import config_differences

    recorded = {"env": POINT, "variant": "hiro", "seed": 0, "net_arch": [16, 16]}
    asked = {**recorded, "log_dir": "x", "timesteps": 10}
    assert config_differences(recorded, {**asked, "low_next_subgoal": "transition"}) == []
    assert config_differences(recorded, {**asked, "low_next_subgoal": "new"}) == [
        "--low-next-subgoal 'new' (the run's: 'transition')"
    ]
    assert config_differences(recorded, {**asked, "some_future_key": 1}) == [], "other absent keys: not compared"


def test_ablate_resumes_with_the_run_config_and_refuses_other_options(tmp_path, capsys):
    grid = tmp_path / "grid"
    argv = [
        "ablate",
        "--envs",
        POINT,
        "--variants",
        "hiro",
        "--seeds",
        "0",
        "--workers",
        "1",
        "--log-dir",
        str(grid),
        *TINY[4:],
        "--checkpoint-every",
        "50",
    ]
    main(argv)
    run = grid / POINT / "hiro" / "seed_0"
    (run / "done.json").unlink()  # as if killed during the final save
    before = snapshot(run)
    with pytest.raises(SystemExit, match=r"refused: --net-arch \[8\] \(the run's: \[16, 16\]\), --eval-goals"):
        main([*argv, "--net-arch", "8", "--eval-goals", "1", "2"])
    assert snapshot(run) == before
    main(argv)  # the same options: resumed, evaluated on the run's recorded goals
    assert "resuming" in capsys.readouterr().out
    data = np.load(run / "evaluations.npz")
    assert data["timesteps"].tolist() == [75, 150] and data["goals"].tolist() == [[16, 0], [16, 16], [0, 16]]


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_a_killed_writer_never_blocks_and_a_live_one_always_does(tmp_path):
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    first = subprocess.Popen(
        [*CLI, "train", *TINY, "--timesteps", "100000", "--log-dir", str(run)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.time() + 60
        while not (run / "config.json").exists() and time.time() < deadline:
            time.sleep(0.05)
        second = subprocess.run(
            [*CLI, "train", *TINY, "--seed", "5", "--log-dir", str(run)],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert second.returncode != 0 and f"in use by another sb3-shiro process (pid {first.pid}" in second.stderr, (
            second.stderr[-1000:]
        )
        first.send_signal(signal.SIGKILL)
    finally:
        first.wait(timeout=30)
    config = (run / "config.json").read_text()
    assert json.loads(config)["seed"] == 0, "the refused writer changed nothing"
    with RunLock(str(run)):  # the kernel released the killed process's lock
        pass


# ------------------------------------------------------------------------------------------------
# logs
def test_resumed_logs_never_repeat_a_step(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    main(["train", *TINY, "--timesteps", "300", "--checkpoint-every", "100", "--keep-checkpoints", "5", "--log-dir", str(run)])
    # as if killed at step 300 before the final save, with a checkpoint at 100 only
    for name in ("done.json", "model.zip"):
        (run / name).unlink()
    for step in (200, 300):
        shutil.rmtree(run / "checkpoints" / f"step_{step}")
    time.sleep(1.1)  # a new events file name (its timestamp)
    assert main(["train", "--resume", str(run)]) == 0
    raw = (run / "progress.csv").read_bytes()
    assert b"\r\n" not in raw, "one line-ending style"
    train, evals = progress_rows(run / "progress.csv")
    assert evals == [75, 150, 225, 300], "each evaluation once, with its step"
    assert train == sorted(set(train)) and train[-1] == 300
    events = EventAccumulator(str(run))
    events.Reload()
    steps = [e.step for e in events.Scalars("rollout/ep_rew_mean")]
    assert len([f for f in os.listdir(run) if f.startswith("events.out")]) == 2
    assert steps == sorted(set(steps)) == [100, 200, 300], "TensorBoard shows every step once"


def test_resumed_rows_keep_each_evaluation_once():
    """progress.csv of a run killed at 450 after its checkpoint at 300, then resumed: the killed run's rows past
    the checkpoint go, and an evaluation logged twice (by the killed run and by the resumed one) stays once."""
    header = ["eval/success_rate", "time/total_timesteps", "train/x"]
    body = [
        ["", "100", "a"],
        ["0.5", "200", "b"],  # an evaluation at 200, before the dump of 200
        ["", "200", "c"],
        ["", "300", "d"],  # the checkpoint at 300
        ["0.1", "400", "e"],  # the evaluation at 400 of the run killed at 450
        ["", "", "f"],  # a row without a step: at the step of the row before
        ["0.2", "400", "g"],  # the resumed run's evaluation at 400
    ]
    assert resumed_rows(header, body, resume_step=450) == [
        ["", "100", "a"],
        ["0.5", "200", "b"],
        ["", "200", "c"],
        ["", "300", "d"],
        ["", "", "f"],
        ["0.2", "400", "g"],
    ]
    assert resumed_rows(header, body, resume_step=300)[-1] == ["", "300", "d"]
    assert resumed_rows(header, [["", "100", "a"], ["1", "100", "b"]], resume_step=50) == []


# ------------------------------------------------------------------------------------------------
# guards
class SetAt(gym.Wrapper):
    """Put ``value`` into ``key`` of the observation returned by step ``at``."""

    def __init__(self, env, key, value, at):
        super().__init__(env)
        self.key, self.value, self.at, self.t = key, value, at, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        if self.t == self.at:
            obs = {**obs, self.key: np.full_like(obs[self.key], self.value)}
        return obs, reward, terminated, truncated, info


@pytest.mark.filterwarnings("ignore:overflow encountered")
@pytest.mark.parametrize(
    "key, value, match",
    [
        ("desired_goal", np.nan, r"non-finite desired goal \(NaN or inf\) at step 10"),  # a segment boundary (c = 10)
        ("achieved_goal", np.inf, r"non-finite achieved goal .* at step 10"),
        ("observation", np.nan, r"non-finite observation .* at step 10"),
        ("observation", np.inf, r"non-finite observation .* at step 10"),
        ("observation", 1e30, r"observation at step 10 with values up to 1e\+30 .* overflows float32"),
    ],
)
def test_bad_env_values_are_named(key, value, match):
    env = make_vec_env(POINT, n_envs=1, seed=0, wrapper_class=SetAt, wrapper_kwargs=dict(key=key, value=value, at=10))
    model = small_model(env)
    with pytest.raises(ValueError, match=match):
        model.learn(30)
    assert model.replay_buffer.size() == 9 and model.high_replay_buffer.size() == 0, "nothing of step 10 stored"


class SetAtReset(gym.Wrapper):
    """Put ``value`` into ``key`` of the observation that ``reset`` returns."""

    def __init__(self, env, key, value):
        super().__init__(env)
        self.key, self.value = key, value

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return {**obs, self.key: np.full_like(obs[self.key], self.value)}, info


@pytest.mark.parametrize("key", ["observation", "desired_goal", "achieved_goal"])
def test_a_bad_first_observation_is_named_before_any_step(key):
    """The first ``reset()``'s observation and goals get the guard every step gets, before anything is stored."""
    env = make_vec_env(POINT, n_envs=1, seed=0, wrapper_class=SetAtReset, wrapper_kwargs=dict(key=key, value=np.nan))
    model = small_model(env)
    field = key.replace("_", " ")
    with pytest.raises(ValueError, match=rf"non-finite {field} \(NaN or inf\) from reset\(\) at step 0"):
        model.learn(30)
    assert model.num_timesteps == 0 and model.replay_buffer.size() == 0


def test_high_level_buffer_checks_the_end_goal():
    buf = HighLevelBuffer(4, 3, 2, 2, 2, 3)
    row = dict(
        obs=np.zeros((1, 3)),
        goals=np.zeros((1, 2)),
        subgoals=np.zeros((1, 2)),
        rewards=np.zeros(1),
        next_obs=np.zeros((1, 3)),
        next_goals=np.array([[np.nan, 0.0]]),
        dones=np.zeros(1),
        seg_len=np.ones(1),
        seg_obs=np.zeros((1, 3, 3)),
        seg_actions=np.zeros((1, 3, 2)),
    )
    with pytest.raises(ValueError, match=r"'next_goals' \(desired goal at the segment's end\)"):
        buf.add(**row)


class WrongShape(gym.ObservationWrapper):
    def observation(self, obs):
        return {**obs, "observation": np.zeros(5)}


def test_wrong_observation_shape_names_env_and_expected_shape():
    with pytest.raises(
        ValueError,
        match=r"ShiroPointMaze-v0 returned observation\['observation'\] of shape \(5,\) "
        r"from (reset|step)\(\), but its observation space expects shape \(3,\)",
    ):
        small_model(WrongShape(gym.make(POINT))).learn(20)
    venv = point_env()
    obs = {"observation": np.zeros((1, 4)), "achieved_goal": np.zeros((1, 2)), "desired_goal": np.zeros((1, 2))}
    with pytest.raises(ValueError, match=r"ShiroPointMaze-v0 returned observation\['observation'\] of shape \(4,\)"):
        check_vec_observation(obs, venv.observation_space, venv)
    obs, _ = ObservationShapeCheck(gym.make(POINT)).reset(seed=0)  # a fitting observation passes unchanged
    assert obs["observation"].shape == (3,)


def test_never_ending_episodes_warn_and_evaluation_is_capped(tmp_path):
    model = small_model(make_vec_env(ShiroPointMazeEnv, n_envs=1, seed=0))  # no time limit: episodes never end
    ckpt = HierarchyCheckpointCallback(20, str(tmp_path))
    with pytest.warns(UserWarning, match=r"checkpoint due at step 20 is still not taken .* none came"):
        model.learn(100, callback=ckpt)
    assert ckpt.saved == [] and os.listdir(tmp_path) == []
    cb = HierarchyEvalCallback(ShiroPointMazeEnv(), eval_freq=1, n_eval_episodes=2, max_episode_steps=15, verbose=0)
    cb.init_callback(model)
    with pytest.warns(UserWarning, match="reached the cap of 15 steps"):
        rate = cb.evaluate()
    assert 0.0 <= rate <= 1.0 and cb.results["subgoals_xy"][0].shape == (2, 2, 2)  # decisions at steps 0 and 10
