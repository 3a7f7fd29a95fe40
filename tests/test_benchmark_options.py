"""The benchmark scripts' options: a value that cannot work is refused (exit status 2, the problem named on
stderr) before any model is built, any run trains or any output is written; none of these tests trains."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import shutil

import numpy as np
import pytest

from benchmarks import (
    ant_low_level_probe,
    antmaze_long_results,
    antmaze_seeds_report,
    checkpoint_size,
    correction_agreement,
    dead_units,
    env_speed,
    point_maze_learning,
    subgoal_reach,
    subnormals,
    temperature_decay,
    throughput,
)
from sb3_shiro import HierarchicalSAC

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_fingerprint_script():
    """``scripts/param_fingerprint.py`` as a module (``scripts`` is no package)."""
    spec = importlib.util.spec_from_file_location("param_fingerprint", os.path.join(ROOT, "scripts", "param_fingerprint.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


param_fingerprint = load_fingerprint_script()


def refused(capsys, main, argv: list[str], code: int = 2) -> str:
    """The stderr of a command line that must exit with status ``code``."""
    with pytest.raises(SystemExit) as err:
        main(argv)
    assert err.value.code == code
    return capsys.readouterr().err


def forbid(monkeypatch, module, *names: str) -> None:
    """Make the work functions ``names`` of ``module`` fail the test if called: the refusal comes first."""
    for name in names:

        def work(*args, _name=name, **kwargs):
            raise AssertionError(f"{_name} ran before the option was refused")

        monkeypatch.setattr(module, name, work)


# -- antmaze_seeds_report ------------------------------------------------------------------------------------


def seed0_csv(tmp_path) -> str:
    path = tmp_path / "seed0.csv"
    with open(path, "w", newline="") as f:
        csv.DictWriter(f, fieldnames=antmaze_seeds_report.FIELDS).writeheader()
    return str(path)


@pytest.mark.parametrize(
    "option, message",
    [
        (["--runs", "no/such/runs"], "argument --runs: 'no/such/runs' is not a folder"),
        (["--seed0", "no/such.csv"], "argument --seed0: 'no/such.csv' is not a file"),
        (["--reps", "0"], "argument --reps: must be >= 40, got 0"),
        (["--reps", "-5"], "argument --reps: must be >= 40, got -5"),
        (["--reps", "1"], "argument --reps: must be >= 40, got 1"),
    ],
)
def test_antmaze_seeds_report_refuses(tmp_path, capsys, monkeypatch, option, message):
    forbid(monkeypatch, antmaze_seeds_report, "load_study")
    out = tmp_path / "out"
    runs = tmp_path / "runs"
    runs.mkdir()
    argv = ["--runs", str(runs), "--seed0", seed0_csv(tmp_path), "--out", str(out), *option]
    assert message in refused(capsys, antmaze_seeds_report.main, argv)
    assert not out.exists()


def test_antmaze_seeds_report_refuses_a_runs_folder_without_runs(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--runs", str(tmp_path), "--seed0", seed0_csv(tmp_path), "--out", str(out)]
    err = refused(capsys, antmaze_seeds_report.main, argv)
    assert f"--runs {str(tmp_path)!r} holds no shiro-hl-learned or hiro seed_N folder with evaluations.npz" in err
    assert not out.exists()


# -- point_maze_learning --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--report", "no/such/dir"], "argument --report: 'no/such/dir' is not a folder"),
        (
            ["--study", "kl-constraint", "--low-kl-coef", "10"],
            "--study kl-constraint sets the variants and the low level's options itself: drop --low-kl-coef",
        ),
        (
            ["--study", "kl-constraint", "--low-kl-target", "1e-3", "--low-ent-coef", "0.5"],
            "drop --low-ent-coef, --low-kl-target",
        ),
        (["--study", "kl-constraint", "--variants", "hiro"], "drop --variants"),
        (["--study", "kl-constraint", "--low-next-subgoal", "new"], "drop --low-next-subgoal"),
        (["--low-next-subgoal", "next"], "argument --low-next-subgoal: invalid choice: 'next'"),
        (["--study-kl-coef", "3"], "--study-kl-coef applies only with --study"),
        (["--study-kl-target", "1e-3"], "--study-kl-target applies only with --study"),
        (["--timesteps", "0"], "argument --timesteps: must be >= 1, got 0"),
        (["--workers", "0"], "argument --workers: must be >= 1, got 0"),
        (["--low-kl-coef", "nan"], "argument --low-kl-coef: must be a finite number, got 'nan'"),
    ],
)
def test_point_maze_learning_refuses(tmp_path, capsys, monkeypatch, option, message):
    import sb3_shiro.cli

    forbid(monkeypatch, sb3_shiro.cli, "cmd_ablate")
    forbid(monkeypatch, point_maze_learning, "finished_runs")
    out = tmp_path / "out"
    argv = [*option] if option[0] == "--report" else ["--out", str(out), *option]
    assert message in refused(capsys, point_maze_learning.main, argv)
    assert not out.exists()


def test_point_maze_learning_report_refuses_training_options(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, point_maze_learning, "finished_runs")
    err = refused(capsys, point_maze_learning.main, ["--report", str(tmp_path), "--timesteps", "100", "--variants", "hiro"])
    assert "--report trains nothing: --variants, --timesteps would be ignored" in err


def test_point_maze_learning_study_keeps_its_settings(tmp_path, monkeypatch):
    """Valid command lines are unchanged: the study's default coefficient and target reach ablate."""
    import sb3_shiro.cli

    calls = []
    monkeypatch.setattr(sb3_shiro.cli, "cmd_ablate", lambda grid: calls.append(grid))
    point_maze_learning.main(["--study", "kl-constraint", "--out", str(tmp_path), "--workers", "1"])
    soft, hard = calls[1:3]
    assert soft.variants == hard.variants == ["shiro-ll-learned", "shiro-bl-learned"]
    assert (soft.low_kl_coef, hard.low_kl_target) == (1.0, 1e-4)
    calls.clear()
    point_maze_learning.main(["--out", str(tmp_path), "--workers", "1"])
    assert calls[0].variants == ["hiro", "shiro-hl-learned"] and calls[0].low_next_subgoal == "transition"
    calls.clear()
    point_maze_learning.main(["--out", str(tmp_path), "--workers", "1", "--low-next-subgoal", "new"])
    assert calls[0].low_next_subgoal == "new"


# -- subnormals and throughput -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--report-every", "0"], "argument --report-every: must be >= 1, got 0"),
        (["--blocks", "0"], "argument --blocks: must be >= 1, got 0"),
        (["--block-updates", "0"], "argument --block-updates: must be >= 1, got 0"),
        (["--updates", "-1"], "argument --updates: must be >= 0, got -1"),
        (["--checkpoint", "no/such/dir"], "argument --checkpoint: 'no/such/dir' is not a folder"),
        (["--variant", "bogus"], "argument --variant: unknown variant 'bogus'"),
        (["--variant", "sac"], "argument --variant: 'sac' is a flat baseline"),
    ],
)
def test_subnormals_refuses(capsys, monkeypatch, option, message):
    forbid(monkeypatch, subnormals, "model_to_study")
    assert message in refused(capsys, subnormals.main, option)


def test_subnormals_refuses_an_incomplete_checkpoint_and_unused_options(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, subnormals, "model_to_study")
    err = refused(capsys, subnormals.main, ["--checkpoint", str(tmp_path)])
    assert f"argument --checkpoint: {str(tmp_path)!r}: no model.zip or buffers.bin there" in err
    (tmp_path / "model.zip").touch()
    (tmp_path / "buffers.bin").touch()
    err = refused(capsys, subnormals.main, ["--checkpoint", str(tmp_path), "--warmup", "100"])
    assert "--warmup build a fresh model: with --checkpoint the saved one is studied" in err


@pytest.mark.parametrize(
    "option, message",
    [
        (["--rounds", "0"], "argument --rounds: must be >= 1, got 0"),
        (["--steps", "0"], "argument --steps: must be >= 1, got 0"),
        (["--agreement-batches", "0"], "argument --agreement-batches: must be >= 1, got 0"),
        (["--threads", "0"], "argument --threads: must be >= 1, got 0"),
        (["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
        (["--variants", "hiro", "bogus"], "argument --variants: unknown variant 'bogus'"),
        (["--trained-report-every", "0"], "argument --trained-report-every: must be >= 1, got 0"),
        (["--trained-updates", "100"], "--trained-updates applies only with --trained"),
        (
            ["--trained-blocks", "5", "--trained-block-updates", "3"],
            "--trained-blocks, --trained-block-updates apply only with --trained",
        ),
        (["--trained", "--trained-checkpoint", "no/such/dir"], "argument --trained-checkpoint: 'no/such/dir' is not a folder"),
    ],
)
def test_throughput_refuses(capsys, monkeypatch, option, message):
    forbid(monkeypatch, throughput, "make_sac", "make_hsac")
    assert message in refused(capsys, throughput.main, option)


def test_throughput_refuses_an_incomplete_trained_checkpoint_before_timing(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, throughput, "make_sac", "make_hsac")
    err = refused(capsys, throughput.main, ["--trained", "--trained-checkpoint", str(tmp_path)])
    assert "argument --trained-checkpoint:" in err and "no model.zip or buffers.bin there" in err


# -- param_fingerprint ---------------------------------------------------------------------------------------


def fingerprints(tmp_path, content) -> str:
    path = tmp_path / "before.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(path)


@pytest.mark.parametrize(
    "content, option, message",
    [
        (None, ["--compare", "no/such.json"], "argument --compare: 'no/such.json' is not a file"),
        ("{not json", [], "is not JSON"),
        ({"fingerprints": {}}, [], "is no fingerprint file (a --out file: steps and fingerprints)"),
        ({"steps": 1500, "fingerprints": {"hiro": "x"}}, ["--steps", "300"], "was made with --steps 1500, not 300"),
        (None, ["--steps", "0", "--out", "x.json"], "argument --steps: must be >= 1, got 0"),
        (None, ["--variants", "hiro+low=foo", "--out", "x.json"], "argument --variants: variant 'hiro+low=foo'"),
        (None, ["--out", "no/such/folder/x.json"], "argument --out: 'no/such/folder' is not a folder"),
        (None, ["--env", "ShiroAntPush-v0", "--out", "x.json"], "argument --env: invalid choice: 'ShiroAntPush-v0'"),
        (None, ["--code", "no/such/checkout", "--out", "x.json"], "argument --code: 'no/such/checkout' is not a folder"),
        (None, ["--code", os.path.join(ROOT, "tests"), "--out", "x.json"], "tests' holds no sb3_shiro package"),
        (
            {"steps": 1500, "env": "ShiroAntMaze-v0", "fingerprints": {"hiro": "x"}},
            [],
            "was made with --env ShiroAntMaze-v0, not ShiroPointMaze-v0",
        ),
    ],
)
def test_param_fingerprint_refuses_before_training(tmp_path, capsys, monkeypatch, content, option, message):
    forbid(monkeypatch, param_fingerprint, "run")
    argv = ["--compare", fingerprints(tmp_path, content), *option] if content is not None else option
    assert message in refused(capsys, param_fingerprint.main, argv)


def test_param_fingerprint_refuses_a_compare_that_shares_no_variant(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, param_fingerprint, "run")
    path = fingerprints(tmp_path, {"steps": 1500, "fingerprints": {"shiro-hl": "x"}})
    err = refused(capsys, param_fingerprint.main, ["--compare", path, "--variants", "hiro"], code=1)
    assert f"nothing to compare: {path} has none of the variants hiro (it has shiro-hl)" in err


def test_param_fingerprint_compares_the_shared_variants(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(param_fingerprint, "run", lambda variant, steps, env: f"{variant}:{steps}")
    path = fingerprints(tmp_path, {"steps": 1500, "fingerprints": {"hiro": "hiro:1500"}})
    with pytest.raises(SystemExit) as err:
        param_fingerprint.main(["--compare", path, "--variants", "hiro", "shiro-hl"])
    assert err.value.code == 0
    out = capsys.readouterr().out
    assert "not in" in out and "shiro-hl" in out and "identical (1 variants)" in out


# -- checkpoint_size -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--steps", "0"], "argument --steps: must be >= 1, got 0"),
        (["--steps", "25000", "-5"], "argument --steps: must be >= 1, got -5"),
        (["--dir", "no/such/dir"], "argument --dir: 'no/such/dir' is not a folder"),
        (["--variant", "crossq"], "argument --variant: 'crossq' is a flat baseline"),
    ],
)
def test_checkpoint_size_refuses(capsys, monkeypatch, option, message):
    forbid(monkeypatch, checkpoint_size, "build_ant_model")
    assert message in refused(capsys, checkpoint_size.main, option)


# -- subgoal_reach --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--episodes", "0"], "argument --episodes: must be >= 1, got 0"),
        (["--seed", "-2"], "argument --seed: must be >= 0, got -2"),
        (["--env", "NoSuchEnv-v0"], "argument --env: unknown env 'NoSuchEnv-v0'; choose a registered Gymnasium id"),
    ],
)
def test_subgoal_reach_refuses(tmp_path, capsys, monkeypatch, option, message):
    model = str(tmp_path / "model.zip")
    HierarchicalSAC("GoalMlp", "ShiroPointMaze-v0", buffer_size=10, policy_kwargs=dict(net_arch=[8])).save(model)
    forbid(monkeypatch, subgoal_reach.HierarchicalSAC, "load")
    assert message in refused(capsys, subgoal_reach.main, [model, *option])


def test_subgoal_reach_refuses_a_missing_model(tmp_path, capsys):
    err = refused(capsys, subgoal_reach.main, [str(tmp_path / "model.zip")])
    assert "argument model: no model file at" in err


def test_subgoal_reach_refuses_a_model_of_another_env(tmp_path, capsys, monkeypatch):
    from sb3_shiro import HierarchicalSAC

    model = HierarchicalSAC("GoalMlp", "ShiroPointMaze-v0", policy_kwargs=dict(net_arch=[8]), buffer_size=100)
    model.save(tmp_path / "model.zip")
    forbid(monkeypatch, subgoal_reach, "run")
    err = refused(capsys, subgoal_reach.main, [str(tmp_path / "model.zip")])
    assert f"the model {tmp_path / 'model.zip'} does not fit --env ShiroAntMaze-v0: its observation space is" in err


# -- env_speed -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--steps", "0"], "argument --steps: must be >= 1, got 0"),
        (["--steps=-1"], "argument --steps: must be >= 1, got -1"),
        (["--ids"], "argument --ids: expected at least one argument"),
        (
            ["--ids", "ShiroPointMaze-v0", "NoSuchEnv-v0"],
            "argument --ids: unknown env 'NoSuchEnv-v0'; choose a registered Gymnasium id",
        ),
    ],
)
def test_env_speed_refuses(capsys, monkeypatch, option, message):
    forbid(monkeypatch, env_speed, "steps_per_second")
    assert message in refused(capsys, env_speed.main, option)


def test_env_speed_takes_a_small_step_count(capsys):
    env_speed.main(["--steps", "3", "--ids", "ShiroPointMaze-v0"])
    assert "ShiroPointMaze-v0" in capsys.readouterr().out


# -- temperature_decay -------------------------------------------------------------------------------------


def run_folder(tmp_path) -> str:
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"variant": "shiro-hl-learned"}))
    (folder / "progress.csv").write_text("time/total_timesteps\n1\n")
    return str(folder)


@pytest.mark.parametrize(
    "option, message",
    [
        (["--fit-from", "200000", "--fit-to", "100000"], "--fit-from (200000) must be below --fit-to (100000)"),
        (["--fit-from", "100000", "--fit-to", "100000"], "--fit-from (100000) must be below --fit-to (100000)"),
        (["--fit-to", "nan"], "argument --fit-to: must be a finite number, got 'nan'"),
        (["--fit-from", "inf"], "argument --fit-from: must be a finite number, got 'inf'"),
        (["--csv", "FOLDER"], "argument --csv: 'FOLDER' is a folder, not a file"),
        (["--out", "FOLDER"], "argument --out: 'FOLDER' is a folder, not a file"),
    ],
)
def test_temperature_decay_refuses(tmp_path, capsys, monkeypatch, option, message):
    forbid(monkeypatch, temperature_decay, "read_run")
    option = [str(tmp_path) if o == "FOLDER" else o for o in option]
    message = message.replace("FOLDER", str(tmp_path))
    assert message in refused(capsys, temperature_decay.main, [run_folder(tmp_path), *option])


def test_temperature_decay_refuses_missing_run_folders(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, temperature_decay, "read_run")
    err = refused(capsys, temperature_decay.main, [str(tmp_path / "nope")])
    assert f"argument runs: {str(tmp_path / 'nope')!r} is not a folder" in err
    err = refused(capsys, temperature_decay.main, [str(tmp_path)])
    assert f"argument runs: {str(tmp_path)!r} has no config.json or progress.csv" in err


# -- correction_agreement, dead_units, antmaze_long_results --------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--batches", "0"], "argument --batches: must be >= 1, got 0"),
        (["--collect", "-1"], "argument --collect: must be >= 0, got -1"),
        (["no/such/model.zip"], "argument model: no model file at 'no/such/model.zip'"),
        (["--env", "NoSuchEnv-v0"], "argument --env: unknown env 'NoSuchEnv-v0'; choose a registered Gymnasium id"),
        (["--env", "nosuchmodule:ShiroPointMaze-v0"], "argument --env: the module 'nosuchmodule' cannot be imported"),
    ],
)
def test_correction_agreement_refuses(capsys, monkeypatch, option, message):
    forbid(monkeypatch, correction_agreement, "collect")
    assert message in refused(capsys, correction_agreement.main, option)


@pytest.mark.parametrize(
    "option, message",
    [
        (["--warmup", "0"], "argument --warmup: must be >= 1, got 0"),
        (["--updates", "-1"], "argument --updates: must be >= 0, got -1"),
        (["--checkpoint", "no/such/dir"], "argument --checkpoint: 'no/such/dir' is not a folder"),
    ],
)
def test_dead_units_refuses(capsys, monkeypatch, option, message):
    forbid(monkeypatch, dead_units, "run_setting", "from_checkpoint")
    assert message in refused(capsys, dead_units.main, option)


def test_antmaze_long_results_refuses_a_missing_or_empty_runs_folder(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    monkeypatch.setenv("BENCH", str(tmp_path / "bench"))
    err = refused(capsys, antmaze_long_results.main, ["--out", str(out)])  # the default RUNS is not there
    assert f"argument runs: {str(tmp_path / 'bench' / 'runs' / 'antmaze_long')!r} is not a folder" in err
    err = refused(capsys, antmaze_long_results.main, [str(tmp_path / "typo"), "--out", str(out)])
    assert "is not a folder" in err
    err = refused(capsys, antmaze_long_results.main, [str(tmp_path), "--out", str(out)])
    assert "argument runs: no runs" in err
    err = refused(capsys, antmaze_long_results.main, [str(tmp_path), "--mean-from", "-1"])
    assert "argument --mean-from: must be >= 0, got -1" in err
    assert not out.exists()


# -- ant_low_level_probe -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, message",
    [
        (["--eval-episodes", "0"], "argument --eval-episodes: must be >= 1, got 0"),
        (["--timesteps", "0"], "argument --timesteps: must be >= 1, got 0"),
        (["--eval-every", "0"], "argument --eval-every: must be >= 1, got 0"),
        (["--timesteps", "100", "--eval-every", "200"], "--eval-every must be at most --timesteps, got 200 and 100"),
        (["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
    ],
)
def test_ant_probe_refuses(tmp_path, capsys, monkeypatch, option, message):
    forbid(monkeypatch, ant_low_level_probe, "run_kind")
    out = tmp_path / "out"
    assert message in refused(capsys, ant_low_level_probe.main, ["--out", str(out), *option])
    assert not out.exists()


def test_ant_probe_records_its_settings_and_refuses_a_rerun_with_others(tmp_path, capsys, monkeypatch):
    done = []
    monkeypatch.setattr(ant_low_level_probe, "run_kind", lambda kind, args: done.append(kind))
    out = str(tmp_path / "out")
    ant_low_level_probe.main(["--out", out, "--kinds", "td3", "--timesteps", "1000", "--eval-every", "500"])
    with open(os.path.join(out, ant_low_level_probe.SETTINGS_FILE)) as f:
        assert json.load(f) == dict(seed=0, timesteps=1000, eval_every=500, eval_episodes=4)
    ant_low_level_probe.main(["--out", out, "--kinds", "sac", "--timesteps", "1000", "--eval-every", "500"])  # the same
    assert done == ["td3", "sac"]
    capsys.readouterr()
    err = refused(
        capsys, ant_low_level_probe.main, ["--out", out, "--timesteps", "1000", "--eval-every", "500", "--seed", "1"]
    )
    assert f"--out {out!r} holds a probe made with --seed 0" in err and "this command gives --seed 1" in err
    err = refused(capsys, ant_low_level_probe.main, ["--out", out, "--eval-episodes", "2"])
    assert "made with --timesteps 1000 --eval-every 500 --eval-episodes 4" in err
    assert "this command gives --timesteps 300000 --eval-every 25000 --eval-episodes 2" in err
    assert done == ["td3", "sac"]


def test_ant_probe_checks_a_folder_from_before_the_settings_file_by_its_steps(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, ant_low_level_probe, "run_kind")
    out = tmp_path / "old"
    out.mkdir()
    with open(out / "td3.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ant_low_level_probe.FIELDS)
        w.writeheader()
        for step in (0, 25_000, 50_000):
            w.writerow(dict(kind="td3", step=step, share_all=0, share_xy=0, zero_all=0, zero_xy=0, seconds=1))
    err = refused(capsys, ant_low_level_probe.main, ["--out", str(out), "--eval-every", "10000"])
    assert "td3.csv has evaluations at steps [0, 25000, 50000]... up to 50,000, not every --eval-every 10000" in err
    assert not (out / ant_low_level_probe.SETTINGS_FILE).exists()


def test_ant_probe_report_reads_the_committed_folders_without_a_settings_file(tmp_path, capsys, monkeypatch):
    committed = os.path.join(ROOT, "docs", "results", "ant_probe")
    if not os.path.isdir(committed):
        pytest.skip("docs/results/ant_probe is not in this checkout")
    copy = tmp_path / "ant_probe"
    shutil.copytree(committed, copy, ignore=shutil.ignore_patterns("*.png"))
    monkeypatch.setattr(ant_low_level_probe, "report", lambda out, runs=None: None)  # the figure is not the point
    ant_low_level_probe.main(["--report", str(copy), str(copy / "seed1")])
    assert "second-half mean" in capsys.readouterr().out
    err = refused(capsys, ant_low_level_probe.main, ["--report", str(tmp_path / "nope")])
    assert f"argument --report: {str(tmp_path / 'nope')!r} is not a folder" in err
    err = refused(capsys, ant_low_level_probe.main, ["--report", str(copy), "--seed", "1"])
    assert "--report trains nothing: --seed would be ignored" in err
    assert np.all([not name.endswith(".json") for name in os.listdir(copy)])


def test_env_ids_in_module_form_are_taken():
    """``module:Id`` is what gym.make takes too: the module registers the id when imported."""
    from sb3_shiro.common.arguments import env_id

    assert env_id("sb3_shiro:ShiroPointMaze-v0") == "sb3_shiro:ShiroPointMaze-v0"


def _long_csv(path, rows) -> str:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=antmaze_long_results.FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    return str(path)


def _long_rows(variant: str, rates: dict[int, list[float]]) -> list[dict]:
    goals = [(16.0, 0.0), (16.0, 16.0), (0.0, 16.0)]
    return [
        dict(variant=variant, seed=0, step=step, goal_x=g[0], goal_y=g[1], success=rate, final_distance=1.0)
        for step, per_goal in rates.items()
        for g, rate in zip(goals, per_goal)
    ]


def test_antmaze_long_results_draws_the_success_figures_from_its_csv(tmp_path, capsys):
    """Runs whose logs are gone: the CSV's rates come back as the runs' per-goal success, goals in the CSV's
    order, and the two success figures are drawn from them."""
    rates = {50_000: [0.0, 0.0, 0.0], 100_000: [0.3, 0.1, 0.0], 150_000: [1.0, 0.7, 0.5]}
    path = _long_csv(tmp_path / "long.csv", _long_rows("hiro", rates) + _long_rows("shiro-hl-learned", rates))
    runs = antmaze_long_results.runs_from_csv(path)
    assert [(r.variant, r.seed) for r in runs] == [("hiro", 0), ("shiro-hl-learned", 0)]
    for run in runs:
        np.testing.assert_allclose(run.success_by_goal(), np.array(list(rates.values())))
        assert run.goals.tolist() == [[16.0, 0.0], [16.0, 16.0], [0.0, 16.0]] and run.timesteps.tolist() == list(rates)
        assert run.successes.shape == (3, 30)  # 10 episodes per goal, goal-major
    antmaze_long_results.main(["--from-csv", path, "--out", str(tmp_path / "out")])
    drawn = capsys.readouterr().out.split()
    assert [os.path.basename(p) for p in drawn] == ["success_rate.png", "success_by_goal_ShiroAntMaze-v0.png"]
    assert all(os.path.getsize(p) > 0 for p in drawn)


def test_antmaze_long_results_refuses_a_csv_it_cannot_draw(tmp_path, capsys):
    out = tmp_path / "out"
    odd = _long_csv(tmp_path / "odd.csv", _long_rows("hiro", {50_000: [0.55, 0.0, 0.0]}))
    err = refused(capsys, antmaze_long_results.main, ["--from-csv", odd, "--out", str(out)])
    assert "success rates that are not a count of 10 episodes" in err
    rows = _long_rows("hiro", {50_000: [0.0, 0.0, 0.0], 100_000: [0.0, 0.0, 0.0]})
    swapped = _long_csv(tmp_path / "swapped.csv", rows[:3] + [rows[4], rows[3], rows[5]])
    err = refused(capsys, antmaze_long_results.main, ["--from-csv", swapped, "--out", str(out)])
    assert "goals [(16.0, 16.0), (16.0, 0.0), (0.0, 16.0)] at 100,000" in err
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    err = refused(capsys, antmaze_long_results.main, ["--from-csv", str(tmp_path / "other.csv"), "--out", str(out)])
    assert "no column variant, seed, step, goal_x, goal_y, success" in err
    err = refused(capsys, antmaze_long_results.main, ["--from-csv", str(tmp_path / "none.csv"), "--out", str(out)])
    assert "argument --from-csv: " in err and "none.csv' is not a file" in err
    err = refused(capsys, antmaze_long_results.main, [str(tmp_path), "--from-csv", odd, "--out", str(out)])
    assert "give RUNS or --from-csv, not both" in err
    assert not out.exists()
