"""Options that cannot work are refused on the command line (exit status 2, naming the flag) before any run folder
is written, rather than failing after config.json exists, or being ignored."""

from __future__ import annotations

import os

import pytest
import torch as th

from sb3_shiro.cli import main

ENV = "ShiroPointMaze-v0"
TINY = ["--timesteps", "150", "--learning-starts", "50", "--net-arch", "16", "--eval-freq", "75", "--eval-episodes", "1"]


def refused(capsys, argv: list[str]) -> str:
    """The stderr of a command line that must exit with status 2."""
    with pytest.raises(SystemExit) as err:
        main(argv)
    assert err.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "option, message",
    [
        (["--eval-freq", "0"], "argument --eval-freq: must be >= 1, got 0"),
        (["--eval-freq", "-5"], "argument --eval-freq: must be >= 1, got -5"),
        (["--eval-episodes", "0"], "argument --eval-episodes: must be >= 1, got 0"),
        (["--log-interval", "0"], "argument --log-interval: must be >= 1, got 0"),
        (["--n-envs", "0"], "argument --n-envs: must be >= 1, got 0"),
        (["--threads", "0"], "argument --threads: must be >= 1, got 0"),
        (["--threads", "-1"], "argument --threads: must be >= 1, got -1"),
        (["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
        (["--timesteps", "0"], "argument --timesteps: must be >= 1, got 0"),
        (["--learning-starts", "-10"], "argument --learning-starts: must be >= 0, got -10"),
        (["--net-arch", "16", "0"], "argument --net-arch: must be >= 1, got 0"),
        (["--checkpoint-every", "-100"], "argument --checkpoint-every: must be >= 0, got -100"),
        (["--checkpoint-every", "100", "--keep-checkpoints", "0"], "argument --keep-checkpoints: must be >= 1, got 0"),
        (["--status-every", "-1"], "argument --status-every: must be >= 0, got -1"),
        (["--eval-goals", "nan", "nan"], "argument --eval-goals: must be a finite number, got 'nan'"),
        (["--low-kl-target", "inf"], "argument --low-kl-target: must be a finite number, got 'inf'"),
        (["--eval-freq", "1.5"], "argument --eval-freq: expected an integer, got '1.5'"),
        (["--device", "bogus"], "argument --device: 'bogus' is no torch device"),
        (["--seed", "4294967296"], "argument --seed: must be <= 2**32 - 1 = 4294967295 (numpy's seeds are 32-bit)"),
    ],
)
def test_train_refuses_impossible_values_before_writing(tmp_path, capsys, option, message):
    folder = tmp_path / "run"
    err = refused(capsys, ["train", "--env", ENV, "--log-dir", str(folder), *TINY, *option])
    assert message in err
    assert not folder.exists()


@pytest.mark.skipif(th.cuda.is_available(), reason="this machine has a CUDA device")
def test_an_unavailable_device_is_refused_not_replaced_by_the_cpu(tmp_path, capsys):
    err = refused(capsys, ["train", "--env", ENV, "--log-dir", str(tmp_path / "run"), *TINY, "--device", "cuda"])
    assert "argument --device: 'cuda': no such device on this machine" in err


@pytest.mark.parametrize("command", [["train", "--env", ENV], ["ablate", "--envs", ENV, "--seeds", "0", "--workers", "1"]])
def test_keep_checkpoints_needs_checkpoint_every(tmp_path, capsys, command):
    err = refused(capsys, [*command, "--log-dir", str(tmp_path / "x"), *TINY, "--keep-checkpoints", "2"])
    assert "--keep-checkpoints applies to checkpoints: give --checkpoint-every N too" in err
    assert not (tmp_path / "x").exists()


def test_ablate_runs_as_many_workers_as_cores_unless_told(tmp_path, monkeypatch):
    """``--workers`` left out: one per core (an int, as the process pool and a local Ray take it); with a Ray
    cluster's ``--address`` the cluster decides, and the run is not refused."""
    from sb3_shiro import runs

    seen = []
    monkeypatch.setattr(runs, "run_grid", lambda configs, backend, workers, address: seen.append((workers, address)) or [])
    grid = ["ablate", "--envs", ENV, "--variants", "hiro", "--seeds", "0", *TINY]
    assert main([*grid, "--log-dir", str(tmp_path / "a")]) == 0
    assert main([*grid, "--log-dir", str(tmp_path / "b"), "--workers", "3"]) == 0
    assert main([*grid, "--log-dir", str(tmp_path / "c"), "--backend", "ray", "--address", "ray://head:10001"]) == 0
    assert seen == [(os.cpu_count() or 1, None), (3, None), (os.cpu_count() or 1, "ray://head:10001")]


def test_ablate_refuses_what_it_would_ignore(tmp_path, capsys):
    grid = ["ablate", "--envs", ENV, "--workers", "1", "--log-dir", str(tmp_path / "g"), *TINY]
    err = refused(capsys, [*grid, "--variants", "hiro", "--seeds", "0", "0"])
    assert "--seeds repeats 0: give each once" in err
    err = refused(capsys, [*grid, "--variants", "hiro", "hiro", "--seeds", "0"])
    assert "--variants repeats hiro: give each once" in err
    err = refused(capsys, [*grid, "--variants", "hiro", "--seeds", "0", "--address", "ray://nowhere:10001"])
    assert "--address is a Ray cluster's: give --backend ray too" in err
    err = refused(capsys, [*grid, "--variants", "hiro", "--seeds", "0", "--backend", "ray", "--address", "ray://nowhere:1"])
    assert "--workers 1 would be ignored: on the Ray cluster at --address the cluster's CPUs decide" in err
    err = refused(capsys, [*grid, "--variants", "sac", "tqc", "--seeds", "0", "--checkpoint-every", "100"])
    assert "--checkpoint-every is for HierarchicalSAC variants, not the flat baselines sac, tqc" in err
    assert not (tmp_path / "g").exists()


def test_eval_goals_an_env_ignores_are_refused_before_writing(tmp_path, capsys):
    """gymnasium-robotics' mazes pick their own goals from reset's goal_cell, not a goal option: evaluating "on"
    given goals would record goals the episodes never had."""
    folder = tmp_path / "run"
    argv = ["train", "--env", "PointMaze_UMaze-v3", "--variant", "hiro", "--log-dir", str(folder), *TINY]
    err = refused(capsys, [*argv, "--eval-goals", "1", "1"])
    assert "--eval-goals: the eval env of --env PointMaze_UMaze-v3 does not take a goal from reset" in err
    assert not os.path.exists(folder)


NO_SUCCESS_ENV = """
import gymnasium as gym

from sb3_shiro.envs.point_maze import ShiroPointMazeEnv


class NoSuccess(ShiroPointMazeEnv):
    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, {"distance": info["distance"]}


class LastStepSuccess(NoSuccess):
    def reset(self, **kwargs):
        self.steps = 0
        return super().reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self.steps += 1
        return obs, reward, terminated, truncated, {**info, **({"is_success": False} if self.steps == 20 else {})}


gym.register("NoSuccessPointMaze-v0", entry_point=NoSuccess, max_episode_steps=20)
gym.register("NoSuccessNoLimitPointMaze-v0", entry_point=NoSuccess)
gym.register("LastStepSuccessPointMaze-v0", entry_point=LastStepSuccess, max_episode_steps=20)
"""


def test_an_eval_env_that_reports_no_success_is_refused_before_writing(tmp_path, capsys, monkeypatch):
    """The evaluations score an episode by its last step's ``is_success`` (or ``success``): an env whose episode ends
    with neither in any step's info is refused at the start, naming the keys it does report, not at the first
    evaluation after eval_freq steps. One that reports it on the last step only is taken."""
    from sb3_shiro.run_setup import check_eval_env

    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "sb3_shiro_test_no_success.py").write_text(NO_SUCCESS_ENV)
    monkeypatch.syspath_prepend(str(tmp_path / "pkg"))
    folder = tmp_path / "run"
    env = "sb3_shiro_test_no_success:NoSuccessPointMaze-v0"
    err = refused(capsys, ["train", "--env", env, "--variant", "hiro", "--log-dir", str(folder), *TINY])
    assert f"--env {env}: the eval env's step info has none of ['is_success', 'success'] (its keys: ['distance'])" in err
    assert not os.path.exists(folder)
    check_eval_env("sb3_shiro_test_no_success:LastStepSuccessPointMaze-v0", None)  # no error
    # no time limit: the evaluation would score its capped episode's last step, which has no flag either
    unlimited = "sb3_shiro_test_no_success:NoSuccessNoLimitPointMaze-v0"
    err = refused(capsys, ["train", "--env", unlimited, "--variant", "hiro", "--log-dir", str(folder), *TINY])
    assert f"--env {unlimited}: the eval env's step info has none of ['is_success', 'success']" in err
    assert not os.path.exists(folder)


GRID = ["ablate", "--envs", ENV, "--variants", "hiro", "--seeds", "0", "--workers", "1"]
COMMANDS = pytest.mark.parametrize("command", [["train", "--env", ENV], GRID], ids=["train", "ablate"])


@COMMANDS
def test_eval_freq_must_be_a_multiple_of_n_envs(tmp_path, capsys, command):
    """Two envs step together: an --eval-freq of 75 would evaluate every 74 steps."""
    folder = tmp_path / "run"
    err = refused(capsys, [*command, "--log-dir", str(folder), *TINY, "--n-envs", "2"])
    assert (
        "--eval-freq 75 is no multiple of --n-envs 2: the 2 envs step together, so the evaluations would come every 74 steps"
        in err
    )
    assert not folder.exists()


@COMMANDS
def test_an_eval_freq_above_the_budget_is_refused(tmp_path, capsys, command):
    """No evaluation would run: the run would end with 'final success nan' and no evaluations.npz to plot."""
    folder = tmp_path / "run"
    err = refused(capsys, [*command, "--log-dir", str(folder), *TINY, "--eval-freq", "1000"])
    assert "--eval-freq 1000 is above --timesteps 150: the run would end before its first evaluation" in err
    assert not folder.exists()


@COMMANDS
def test_a_budget_within_the_warm_up_is_a_usage_error_for_ablate_as_for_train(tmp_path, capsys, command):
    folder = tmp_path / "run"
    err = refused(capsys, [*command, "--log-dir", str(folder), *TINY, "--timesteps", "40", "--eval-freq", "40"])
    assert "--timesteps 40 is at or below --learning-starts 50: the run would end in its warm-up" in err
    assert not folder.exists()


@COMMANDS
def test_a_seed_numpy_cannot_take_names_the_seed_option_not_the_env(tmp_path, capsys, command):
    """SB3 seeds numpy with it, which would fail once the model is built, under the env's name."""
    seed = ["--seed" if command[0] == "train" else "--seeds", "4294967296"]
    err = refused(capsys, [*command, "--log-dir", str(tmp_path / "run"), *TINY, *seed])
    message, hint = err.strip().splitlines()  # a usage error: the error, and where the help is
    assert f"argument {seed[0]}: must be <= 2**32 - 1 = 4294967295" in message and "--env" not in message
    assert hint.strip() == f"see: sb3-shiro {command[0]} --help"
    assert not (tmp_path / "run").exists()


def test_the_largest_seed_is_taken():
    from sb3_shiro.cli import build_parser

    assert build_parser().parse_args(["train", "--seed", "4294967295"]).seed == 4294967295
    assert build_parser().parse_args(["ablate", "--seeds", "0", "4294967295"]).seeds == [0, 4294967295]


@pytest.mark.parametrize("resume", [False, True], ids=["train", "resume"])
def test_a_progress_bar_with_status_lines_is_refused(tmp_path, capsys, resume):
    """The status lines are printed in place of a progress bar: with both, they were dropped without a word."""
    folder = tmp_path / "run"
    where = ["--resume", str(folder)] if resume else ["--env", ENV, "--log-dir", str(folder), *TINY]
    err = refused(capsys, ["train", *where, "--progress-bar", "--status-every", "50"])
    assert "--progress-bar and --status-every 50 do not go together: the status lines are printed in place of a " in err
    assert not folder.exists()


def test_a_progress_bar_with_no_status_lines_is_taken():
    from sb3_shiro.cli import build_parser, check_report_options

    for argv in (["--progress-bar", "--status-every", "0"], ["--progress-bar"], ["--status-every", "50"]):
        args = build_parser().parse_args(["train", *argv])
        args.argv = ["train", *argv]
        check_report_options(args)  # nothing refused


@pytest.mark.parametrize(
    "command, flag",
    [(["train", "--env", ENV, *TINY], "--log-dir"), (["flat-sac", *TINY], "--log-dir"), ([*GRID, *TINY], "--log-dir")]
    + [(["plot", "."], "--out")],
    ids=["train", "flat-sac", "ablate", "plot"],
)
def test_a_file_given_for_a_folder_to_write_is_a_usage_error(tmp_path, capsys, monkeypatch, command, flag):
    """Not the bare 'File exists' (status 1) that making the folder would end in."""
    monkeypatch.chdir(tmp_path)
    afile = tmp_path / "afile"
    afile.write_text("kept")
    err = refused(capsys, [*command, flag, str(afile)])
    assert f"argument {flag}: {str(afile)!r} is a file, not a folder" in err
    below = afile / "run"
    err = refused(capsys, [*command, flag, str(below)])
    assert f"argument {flag}: {str(below)!r} cannot be made: {str(afile)!r} is a file, not a folder" in err
    assert afile.read_text() == "kept" and os.listdir(tmp_path) == ["afile"]


@pytest.mark.parametrize(
    "option, message",
    [
        (["--low-kl-coef", "-1"], "low_kl_coef must be a non-negative"),
        (["--variant", "hiro", "--low-ent-coef", "0.1"], "low_ent_coef applies to a SAC level"),
    ],
)
def test_an_option_the_model_refuses_on_its_own_is_named_without_the_env(tmp_path, capsys, option, message):
    """The model's checks that need no env: the env is not what is wrong."""
    err = refused(capsys, ["train", "--env", ENV, "--log-dir", str(tmp_path / "run"), *TINY, *option])
    assert err.startswith(f"sb3-shiro train: {message}") and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "run").exists()


def test_an_option_that_does_not_fit_the_env_names_the_env(tmp_path, capsys):
    err = refused(capsys, ["train", "--env", ENV, "--log-dir", str(tmp_path / "run"), *TINY, "--subgoal-indices", "2"])
    assert f"sb3-shiro train: --env {ENV}: subgoal_limits is missing: the env's subgoal_space covers" in err
    assert not (tmp_path / "run").exists()
