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


def test_ablate_refuses_what_it_would_ignore(tmp_path, capsys):
    grid = ["ablate", "--envs", ENV, "--workers", "1", "--log-dir", str(tmp_path / "g"), *TINY]
    err = refused(capsys, [*grid, "--variants", "hiro", "--seeds", "0", "0"])
    assert "--seeds repeats 0: give each once" in err
    err = refused(capsys, [*grid, "--variants", "hiro", "hiro", "--seeds", "0"])
    assert "--variants repeats hiro: give each once" in err
    err = refused(capsys, [*grid, "--variants", "hiro", "--seeds", "0", "--address", "ray://nowhere:10001"])
    assert "--address is a Ray cluster's: give --backend ray too" in err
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


def test_eval_freq_must_be_a_multiple_of_n_envs(tmp_path, capsys):
    """Two envs step together: an --eval-freq of 75 would evaluate every 74 steps."""
    folder = tmp_path / "run"
    err = refused(capsys, ["train", "--env", ENV, "--log-dir", str(folder), *TINY, "--n-envs", "2"])
    assert (
        "--eval-freq 75 is no multiple of --n-envs 2: the 2 envs step together, so the evaluations would come every 74 steps"
        in err
    )
    assert not folder.exists()
