"""The command line: train / flat-sac write a complete run folder, unknown names are refused with the
valid ones, ablate runs the grid (1 or 2 workers), resumes without touching finished runs, and
refuses the ray backend clearly when Ray is missing, and runs it as Ray tasks (the sweep extra)."""

from __future__ import annotations

import csv
import json
import os
import sys

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC

from sb3_shiro.cli import build_parser, main
from sb3_shiro.hsac import VARIANTS, HierarchicalSAC
from sb3_shiro.hsac.config import parse_variant
from sb3_shiro.hsac.levels import all_variants
from sb3_shiro.run_setup import train_ids

th.set_num_threads(1)

ENV = "ShiroPointMaze-v0"
TINY = [
    "--timesteps",
    "150",
    "--learning-starts",
    "50",
    "--net-arch",
    "16",
    "16",
    "--eval-freq",
    "75",
    "--eval-episodes",
    "1",
    "--log-interval",
    "1",
]
RUN_FILES = ("config.json", "progress.csv", "evaluations.npz", "model.zip", "done.json")


def columns(path) -> set[str]:
    with open(path, newline="") as f:
        return set(next(csv.reader(f)))


def check_run_folder(folder, variant, seed=0):
    for name in RUN_FILES:
        assert os.path.isfile(os.path.join(folder, name)), f"{name} missing from {folder}"
    with open(os.path.join(folder, "config.json")) as f:
        cfg = json.load(f)
    assert (cfg["env"], cfg["variant"], cfg["seed"], cfg["net_arch"]) == (ENV, variant, seed, [16, 16])
    with open(os.path.join(folder, "done.json")) as f:
        assert json.load(f)["timesteps"] == 150
    # the point maze's default evaluation goals: HIRO's three AntMaze goals, recorded in the config
    assert cfg["eval_goals"] == [[16.0, 0.0], [16.0, 16.0], [0.0, 16.0]]
    data = np.load(os.path.join(folder, "evaluations.npz"))
    assert data["timesteps"].tolist() == [75, 150]
    assert data["goals"].tolist() == cfg["eval_goals"]
    assert data["successes"].shape == (2, 3) and data["final_xy"].shape == (2, 3, 2)
    # one episode per goal, goal-major: each final distance is measured to its own goal
    assert np.allclose(data["final_distance"], np.linalg.norm(data["final_xy"] - data["goals"][None], axis=-1))
    cols = columns(os.path.join(folder, "progress.csv"))
    assert {"eval/success_rate", "eval/mean_final_distance", "time/total_timesteps"} <= cols
    assert {"eval/success_rate_16_0", "eval/success_rate_16_16", "eval/success_rate_0_16"} <= cols
    return data, cols


def parse(argv):
    return build_parser().parse_args(argv)


def mtimes(folder):
    return {n: os.stat(os.path.join(folder, n)).st_mtime_ns for n in RUN_FILES}


# ------------------------------------------------------------------------------------------------
def test_train_writes_a_run_folder(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert main(["train", "--env", ENV, "--variant", "hiro", "--seed", "3", "--log-dir", out, *TINY]) == 0
    data, cols = check_run_folder(out, "hiro", seed=3)
    # a line per evaluation: the step, success and final distance, and per goal
    evals = [line for line in capsys.readouterr().out.splitlines() if line.startswith("eval at ")]
    s, d = data["successes"][-1], data["final_distance"][-1]
    per_goal = [f"goal ({x:g}, {y:g}): {s[i]:.2f}, {d[i]:.2f}" for i, (x, y) in enumerate(data["goals"])]
    assert len(evals) == 2 and evals[-1] == " | ".join(
        [f"eval at 150 steps: success {s.mean():.2f}, final distance {d.mean():.2f}", *per_goal]
    )
    assert data["subgoals_xy"].shape == (2, 3, 10, 2)  # 100-step episodes, a decision every 10 steps
    assert {"kl/low_mean", "train/low_kl", "rollout/subgoal_dist"} <= cols  # the hierarchical callbacks ran
    model = HierarchicalSAC.load(os.path.join(out, "model.zip"), device="cpu")
    assert model.variant == "hiro" and model.num_timesteps == 150


def test_flat_sac_writes_a_run_folder(tmp_path):
    out = str(tmp_path / "flat")
    assert main(["flat-sac", "--env", ENV, "--log-dir", out, *TINY]) == 0
    data, cols = check_run_folder(out, "sac")
    assert data["subgoals_xy"].shape == (2, 3, 0, 2)  # no subgoals for a flat policy
    assert not [c for c in cols if c.startswith(("kl/", "temperature/"))]
    model = SAC.load(os.path.join(out, "model.zip"), device="cpu")
    assert model.num_timesteps == 150


def test_unknown_env_or_variant_lists_the_valid_ones(tmp_path):
    with pytest.raises(SystemExit) as err:
        main(["train", "--env", "NoSuchMaze-v0", "--log-dir", str(tmp_path / "a"), *TINY])
    msg = str(err.value)
    # the package's training ids (sb3_shiro/envs/__init__.py registers these and their Eval twins), by name
    known = ["ShiroAntMaze-v0", "ShiroAntPush-v0", "ShiroAntFall-v0", "ShiroPointMaze-v0"]
    assert train_ids() == known
    assert "NoSuchMaze-v0" in msg and all(e in msg for e in known) and ENV in msg
    assert str(known) in msg, "the valid ids are listed"
    assert "ShiroPointMazeEval-v0" not in msg and "ShiroAntMazeEval-v0" not in msg, "evaluation twins are not offered"
    with pytest.raises(SystemExit) as err:
        main(["train", "--variant", "shiro-xl", "--log-dir", str(tmp_path / "b"), *TINY])
    msg = str(err.value)
    assert "shiro-xl" in msg and all(v in msg for v in [*VARIANTS, "sac", "tqc", "crossq"])
    assert set(all_variants()) == {*VARIANTS, "sac", "tqc", "crossq"}
    with pytest.raises(SystemExit) as err:
        main(["ablate", "--variants", "hiro", "nope", "--seeds", "0", "--log-dir", str(tmp_path / "c"), *TINY])
    assert "nope" in str(err.value) and "hiro" in str(err.value)
    assert not any(os.path.exists(tmp_path / d) for d in "abc"), "nothing is run or written for a refused grid"


def test_ablate_sequential_resumes(tmp_path):
    log = str(tmp_path / "grid")
    argv = ["ablate", "--envs", ENV, "--variants", "hiro", "sac", "--seeds", "0", "--workers", "1", "--log-dir", log, *TINY]
    folders = [os.path.join(log, ENV, v, "seed_0") for v in ("hiro", "sac")]
    args = parse(argv)
    assert sorted(args.func(args)) == sorted(folders)
    for folder, variant in zip(folders, ("hiro", "sac")):
        check_run_folder(folder, variant)
    before = {f: mtimes(f) for f in folders}
    args = parse(argv)
    assert args.func(args) == [], "finished runs are skipped"
    assert {f: mtimes(f) for f in folders} == before, "a skipped run's files are not touched"
    # an unfinished run (no done.json) is run again, the finished one is left alone
    os.remove(os.path.join(folders[1], "done.json"))
    args = parse(argv)
    assert args.func(args) == [folders[1]]
    assert mtimes(folders[0]) == before[folders[0]]
    assert mtimes(folders[1])["model.zip"] > before[folders[1]]["model.zip"]


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_ablate_two_workers(tmp_path):
    log = str(tmp_path / "grid")
    argv = ["ablate", "--envs", ENV, "--variants", "hiro", "--seeds", "0", "1", "--workers", "2", "--log-dir", log, *TINY]
    folders = [os.path.join(log, ENV, "hiro", f"seed_{s}") for s in (0, 1)]
    args = parse(argv)
    assert sorted(args.func(args)) == folders
    for seed, folder in enumerate(folders):
        check_run_folder(folder, "hiro", seed=seed)
    a = np.load(os.path.join(folders[0], "evaluations.npz"))["final_xy"]
    b = np.load(os.path.join(folders[1], "evaluations.npz"))["final_xy"]
    assert not np.allclose(a, b), "different seeds give different runs"
    before = {f: mtimes(f) for f in folders}
    args = parse(argv)
    assert args.func(args) == []
    assert {f: mtimes(f) for f in folders} == before
    assert main(argv) == 0  # through main too


def test_ablate_ray_backend_without_ray(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as where the sweep extra is not installed
    log = tmp_path / "grid"
    with pytest.raises(SystemExit) as err:
        main(["ablate", "--backend", "ray", "--variants", "hiro", "--seeds", "0", "--log-dir", str(log), *TINY])
    assert "sweep" in str(err.value) and "ray" in str(err.value).lower()
    assert not os.path.exists(log / ENV / "hiro" / "seed_0" / "done.json")


def test_parser_defaults_and_choices(capsys):
    args = parse(["ablate"])
    assert args.backend == "process" and args.envs == [ENV] and args.seeds == [0, 1, 2]
    capsys.readouterr()
    with pytest.raises(SystemExit) as err:
        parse(["ablate", "--backend", "dask"])
    assert err.value.code == 2, "argparse's usage error"
    message = capsys.readouterr().err
    assert "argument --backend: invalid choice: 'dask'" in message
    assert "'process'" in message and "'ray'" in message, "the valid choices are listed"
    assert parse(["flat-sac"]).func.__name__ == "cmd_flat_sac"
    assert parse(["plot", "a", "b"]).dirs == ["a", "b"]


@pytest.mark.filterwarnings("ignore:rich is experimental")  # SB3's ProgressBarCallback uses tqdm.rich, which says so
def test_train_with_progress_bar(tmp_path, capsys, monkeypatch):
    """SB3's progress_bar=True works on a HierarchicalSAC run (tqdm + rich are dependencies), and --progress-bar
    is what turns it on: under capsys stdout is no terminal, which would turn it on by itself."""
    from sb3_shiro.cli import main

    learn, bars = HierarchicalSAC.learn, []

    def recording_learn(self, *args, **kwargs):
        bars.append(kwargs.get("progress_bar"))
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(HierarchicalSAC, "learn", recording_learn)
    assert not sys.stdout.isatty()
    run = tmp_path / "pb"
    main(
        [
            "train",
            "--timesteps",
            "200",
            "--net-arch",
            "8",
            "--learning-starts",
            "50",
            "--eval-freq",
            "100",
            "--eval-episodes",
            "1",
            "--progress-bar",
            "--log-dir",
            str(run),
        ]
    )
    assert json.loads((run / "done.json").read_text())["timesteps"] == 200
    assert bars == [True], "learn was called once, with SB3's progress bar on"
    assert json.loads((run / "config.json").read_text())["progress_bar"] is True


@pytest.mark.filterwarnings("ignore:rich is experimental")
@pytest.mark.parametrize(
    "options, bar, lines",
    [([], True, False), (["--status-every", "50"], False, True), (["--status-every", "0"], True, False)],
    ids=["default", "status-every", "status-every-0"],
)
def test_a_terminal_shows_the_bar_unless_status_lines_are_asked_for(tmp_path, capsys, monkeypatch, options, bar, lines):
    """On a terminal SB3's bar is the default; an explicit --status-every N (N > 0) gets its status lines instead
    (it was dropped for the default bar), as a resume of the run does."""
    from sb3_shiro.cli import main

    learn, bars = HierarchicalSAC.learn, []

    def recording_learn(self, *args, **kwargs):
        bars.append(kwargs.get("progress_bar"))
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(HierarchicalSAC, "learn", recording_learn)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    run = tmp_path / "tty"
    tiny = ["--net-arch", "8", "--learning-starts", "50", "--eval-freq", "100", "--eval-episodes", "1"]
    main(["train", "--timesteps", "150", *tiny, *options, "--checkpoint-every", "100", "--log-dir", str(run)])
    main(["train", "--resume", str(run), "--timesteps", "200", *options])
    assert bars == [bar, bar]
    assert ("steps 100/150 |" in capsys.readouterr().out) is lines


def _grid_with_a_failing_run(tmp_path, *options):
    """An ablate command line over seeds 0 and 1, where seed 1's run fails inside its worker: its progress.csv
    is a folder, so its logger cannot open it once the run has started (config.json written)."""
    argv = ["ablate", "--envs", ENV, "--variants", "hiro", "--seeds", "0", "1", "--log-dir", str(tmp_path), *TINY, *options]
    folders = [tmp_path / ENV / "hiro" / f"seed_{s}" for s in (0, 1)]
    os.makedirs(folders[1] / "progress.csv")
    return argv, folders


def test_a_run_that_fails_inside_its_worker_ends_that_run_only(tmp_path):
    argv, folders = _grid_with_a_failing_run(tmp_path, "--workers", "1")
    with pytest.raises(SystemExit, match=r"(?s)1 of the grid's runs were not run.*seed_1' failed: IsADirectoryError"):
        main(argv)
    assert (folders[0] / "done.json").exists() and not (folders[1] / "done.json").exists()


def test_ablate_on_a_local_ray_resumes_and_reports_a_failed_run(tmp_path):
    """--backend ray runs the grid as Ray tasks (needs the sweep extra; skipped without Ray): a run that fails
    inside its task is reported and the other finishes; run again (with a new total), the grid resumes the
    interrupted run from its checkpoint and starts the failed one afresh."""
    ray = pytest.importorskip("ray")
    argv, folders = _grid_with_a_failing_run(tmp_path, "--workers", "2", "--backend", "ray", "--checkpoint-every", "75")
    with pytest.raises(SystemExit, match=r"(?s)1 of the grid's runs were not run.*seed_1' failed: IsADirectoryError"):
        main(argv)
    assert not ray.is_initialized(), "the local Ray the command started is stopped"
    assert json.loads((folders[0] / "done.json").read_text())["timesteps"] == 150
    assert (folders[1] / "config.json").exists() and not (folders[1] / "done.json").exists()
    os.rmdir(folders[1] / "progress.csv")
    (folders[0] / "done.json").unlink()  # as if killed after its final checkpoint
    ray.init(num_cpus=2)  # a Ray already running (as a cluster's, with --address) is used and left running
    try:
        assert main([*argv, "--timesteps", "225"]) == 0
        assert ray.is_initialized()
    finally:
        ray.shutdown()
    for folder in folders:
        assert json.loads((folder / "done.json").read_text())["timesteps"] == 225
    assert np.load(folders[0] / "evaluations.npz")["timesteps"].tolist() == [75, 150, 225], "continued, not redone"
    assert sorted(os.listdir(folders[0] / "checkpoints")) == ["step_100", "step_150", "step_225"]  # at episode ends


def test_train_eval_goals_and_low_zero_xy_options(tmp_path):
    out = str(tmp_path / "run")
    assert (
        main(
            [
                "train",
                "--env",
                ENV,
                "--variant",
                "hiro",
                "--log-dir",
                out,
                "--eval-goals",
                "8",
                "0",
                "0",
                "8",
                "--low-zero-xy",
                *TINY,
            ]
        )
        == 0
    )
    with open(os.path.join(out, "config.json")) as f:
        cfg = json.load(f)
    assert cfg["eval_goals"] == [[8.0, 0.0], [0.0, 8.0]] and cfg["low_zero_xy"] is True
    assert "sb3_shiro_commit" in cfg  # a git commit when run from a checkout, else None
    assert np.load(os.path.join(out, "evaluations.npz"))["goals"].tolist() == [[8.0, 0.0], [0.0, 8.0]]
    assert HierarchicalSAC.load(os.path.join(out, "model.zip"), device="cpu").policy.low_zero_dims == [0, 1]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["train", "--eval-goals", "1", "2", "3"], "multiple of the goal dimension \\(2\\)"),
        (["flat-sac", "--low-zero-xy"], "--low-zero-xy is for HierarchicalSAC"),
    ],
)
def test_train_option_errors(tmp_path, argv, match):
    with pytest.raises(SystemExit, match=match):
        main([*argv, "--env", ENV, "--log-dir", str(tmp_path / "x"), *TINY])


# ------------------------------------------------------------------------------------------------
# other learner kinds and the sb3-contrib flat baselines
def test_parse_variant():
    assert parse_variant("hiro") == ("hiro", {})
    assert parse_variant("shiro-hl-learned+low=crossq") == ("shiro-hl-learned", {"low_learner": "crossq"})
    assert parse_variant("hiro+high=sac+low=tqc") == ("hiro", {"high_learner": "sac", "low_learner": "tqc"})
    assert parse_variant("tqc") == ("tqc", {})
    for bad, match in [
        ("hiro+low=ppo", "'low=ppo' is not"),
        ("hiro+mid=sac", "'mid=sac' is not"),
        ("hiro+low", "'low' is not"),
        ("hiro+low=sac+low=td3", "sets the low level twice"),
        ("tqc+low=sac", "unknown variant"),
        ("shiro+low=sac", "unknown variant 'shiro\\+low=sac'"),
    ]:
        with pytest.raises(ValueError, match=match):
            parse_variant(bad)


@pytest.mark.parametrize("variant, cls", [("tqc", "TQC"), ("crossq", "CrossQ")])
def test_flat_contrib_baselines_write_a_run_folder(tmp_path, variant, cls):
    import sb3_contrib

    out = str(tmp_path / variant)
    assert main(["train", "--env", ENV, "--variant", variant, "--log-dir", out, *TINY]) == 0
    data, cols = check_run_folder(out, variant)
    assert data["subgoals_xy"].shape == (2, 3, 0, 2)
    assert not [c for c in cols if c.startswith(("kl/", "temperature/"))]
    model = getattr(sb3_contrib, cls).load(os.path.join(out, "model.zip"), device="cpu")
    assert (
        model.num_timesteps == 150
        and model.batch_size == 100
        and model.policy.net_arch in ([16, 16], {"pi": [16, 16], "qf": [16, 16]})
    )
    assert data["results"].shape == data["ep_lengths"].shape == (2, 3)  # SB3's keys, for rl-zoo3's plots
    with pytest.raises(SystemExit, match=f"not the flat {variant} baseline"):
        main(
            ["train", "--env", ENV, "--variant", variant, "--checkpoint-every", "50", "--log-dir", str(tmp_path / "x"), *TINY]
        )
    with pytest.raises(SystemExit, match=f"--subgoal-key is for HierarchicalSAC variants \\(the flat {variant} baseline"):
        main(
            [
                "train",
                "--env",
                ENV,
                "--variant",
                variant,
                "--subgoal-key",
                "achieved_goal",
                "--log-dir",
                str(tmp_path / "y"),
                *TINY,
            ]
        )
    # the locked, resumable train path: a finished run is left alone, options of another run are refused
    before = mtimes(out)
    assert main(["train", "--resume", out]) == 0 and mtimes(out) == before
    with pytest.raises(SystemExit, match=r"refused: --net-arch \(the run's: \[16, 16\]\)"):
        main(["train", "--resume", out, "--net-arch", "8"])


@pytest.mark.parametrize("variant", ["shiro-hl-learned+low=crossq", "shiro-bl-learned+code"])
def test_ablate_other_low_level_kinds_and_resume(tmp_path, variant):
    """A variant with modifiers: its run folder and label carry the full name, its checkpoint resumes it."""
    log = str(tmp_path / "grid")
    argv = [
        "ablate",
        "--envs",
        ENV,
        "--variants",
        variant,
        "--seeds",
        "0",
        "--workers",
        "1",
        "--log-dir",
        log,
        "--checkpoint-every",
        "100",
        *TINY,
    ]
    folder = os.path.join(log, ENV, variant, "seed_0")
    args = parse(argv)
    assert args.func(args) == [folder]
    check_run_folder(folder, variant)
    model = HierarchicalSAC.load(os.path.join(folder, "model.zip"), device="cpu")
    assert model.variant == variant, "the model holds the variant's whole name, as the command line gave it"
    if variant.endswith("+code"):
        assert model.reference == "shiro-code"
        assert model.policy.low.policy_delay == model.policy.high.policy_delay == 2
    else:
        assert model.policy.low.kind == "crossq" and model.policy.high.kind == "sac"
    from sb3_shiro.plotting import find_runs

    assert [r.variant for r in find_runs([log])] == [variant]
    # interrupted after its checkpoint: the grid resumes it
    os.remove(os.path.join(folder, "done.json"))
    args = parse(argv)
    assert args.func(args) == [folder]
    with open(os.path.join(folder, "done.json")) as f:
        assert json.load(f)["timesteps"] == 150


def test_crossq_levels_and_flat_crossq_on_a_gymnasium_robotics_maze(tmp_path):
    """A CrossQ low level with subgoals in the achieved goal, checkpointed and continued by ``--resume``, and flat
    CrossQ on the flattened observation, evaluated on the maze's ``success``."""
    from sb3_contrib import CrossQ

    maze = [
        "--env",
        "PointMaze_UMaze-v3",
        "--learning-starts",
        "50",
        "--net-arch",
        "8",
        "--eval-freq",
        "100",
        "--eval-episodes",
        "1",
        "--status-every",
        "0",
    ]
    out = str(tmp_path / "levels")
    main(
        [
            "train",
            "--variant",
            "hiro+low=crossq",
            "--subgoal-key",
            "achieved_goal",
            "--subgoal-limits",
            "1",
            "1",
            "--timesteps",
            "100",
            "--checkpoint-every",
            "100",
            "--log-dir",
            out,
            *maze,
        ]
    )
    assert main(["train", "--resume", out, "--timesteps", "200"]) == 0
    model = HierarchicalSAC.load(os.path.join(out, "model.zip"), device="cpu")
    assert (model.policy.high.kind, model.policy.low.kind, model.subgoal_key) == ("td3", "crossq", "achieved_goal")
    assert model.num_timesteps == 200 and model.policy.low.n_updates == 150
    assert np.load(os.path.join(out, "evaluations.npz"))["timesteps"].tolist() == [100, 200]
    with pytest.raises(SystemExit, match=r"refused: --variant \(the run's: 'hiro\+low=crossq'\)"):
        main(["train", "--resume", out, "--variant", "hiro"])
    flat = str(tmp_path / "flat")
    main(["train", "--variant", "crossq", "--timesteps", "200", "--log-dir", flat, *maze])
    data = np.load(os.path.join(flat, "evaluations.npz"))
    assert data["timesteps"].tolist() == [100, 200] and data["successes"].shape == data["results"].shape == (2, 1)
    assert np.all(np.isfinite(data["final_distance"])) and np.all(data["ep_lengths"] > 0)
    model = CrossQ.load(os.path.join(flat, "model.zip"), device="cpu")
    assert len(model.observation_space.shape) == 1  # observation, achieved_goal and desired_goal in one vector


@pytest.mark.slow  # 2,600 AntMaze steps
@pytest.mark.parametrize(
    "env_id, steps, key, limits",
    [("AntMaze_UMaze-v5", "2600", "achieved_goal", [5.0, 5.0]), ("PointMaze_Medium-v3", "200", "observation", [1.25, 1.25])],
)
def test_gymnasium_robotics_mazes_train_with_no_subgoal_option(tmp_path, env_id, steps, key, limits):
    """The subgoal space is derived from the env (key, dims and limits), recorded in the model."""
    out = str(tmp_path / "run")
    argv = ["train", "--env", env_id, "--timesteps", steps, "--net-arch", "16", "16", "--eval-episodes", "1"]
    if steps == "200":
        argv += ["--learning-starts", "50"]
    assert main([*argv, "--eval-freq", steps, "--log-dir", out]) == 0
    model = HierarchicalSAC.load(os.path.join(out, "model.zip"), device="cpu")
    assert (model.subgoal_key, model.subgoal_indices, model.subgoal_high) == (key, [0, 1], limits)
    assert model.num_timesteps == int(steps) and np.load(os.path.join(out, "evaluations.npz"))["timesteps"].tolist() == [
        int(steps)
    ]


def test_help_shows_the_defaults(capsys):
    """Each option's help ends with its default, where the help does not say it already."""
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the lines
    assert exit_.value.code == 0
    for shown in ("(a total) (default: 30000)", "(default: ShiroPointMaze-v0)", "(default: 5000)", "(default: 300 300)"):
        assert shown in text, shown
    assert "--debug" in text and "SB3_SHIRO_DEBUG=1" in text


# ------------------------------------------------------------------------------------------------
# a user's own env, as gym.make's module:Id
def user_env_module(folder, module: str, body: str | None = None) -> str:
    """A user's module in ``folder`` that registers our point maze as ``UserPointMaze_<module>-v0`` when imported (or
    runs ``body``); returns that id."""
    env_id = f"UserPointMaze_{module}-v0"
    folder.mkdir(exist_ok=True)
    (folder / f"{module}.py").write_text(
        body
        or "import gymnasium as gym\n"
        f"gym.register({env_id!r}, entry_point='sb3_shiro.envs.point_maze:ShiroPointMazeEnv', max_episode_steps=100)\n"
    )
    return env_id


@pytest.mark.filterwarnings("ignore:.*Overriding environment")  # the resume imports the module again
def test_a_users_env_in_module_form_trains_ablates_and_resumes(tmp_path, monkeypatch):
    """``--env module:Id`` imports the module, which registers Id, as gym.make does; a resume needs it again."""
    import importlib

    import gymnasium as gym

    module = "sb3_shiro_test_user_envs"
    env_id = user_env_module(tmp_path / "pkg", module)
    monkeypatch.syspath_prepend(str(tmp_path / "pkg"))
    assert env_id not in gym.registry, "only importing the module registers it"
    env, run = f"{module}:{env_id}", str(tmp_path / "run")
    assert main(["train", "--env", env, "--variant", "hiro", "--checkpoint-every", "75", "--log-dir", run, *TINY]) == 0
    assert json.loads(open(os.path.join(run, "config.json")).read())["env"] == env
    assert np.load(os.path.join(run, "evaluations.npz"))["timesteps"].tolist() == [75, 150]
    # gone from the Python path: the resume says which module it cannot import, and changes nothing
    os.rename(tmp_path / "pkg", tmp_path / "moved")
    monkeypatch.delitem(sys.modules, module)
    importlib.invalidate_caches()
    before = mtimes(run)
    with pytest.raises(SystemExit) as err:
        main(["train", "--resume", run, "--timesteps", "225"])
    assert err.value.code == 2
    assert f"cannot resume {run!r} (the env of its config.json): --env {env}: the module {module!r} cannot be imported" in str(
        err.value
    )
    assert mtimes(run) == before
    os.rename(tmp_path / "moved", tmp_path / "pkg")
    importlib.invalidate_caches()
    assert main(["train", "--resume", run, "--timesteps", "225"]) == 0
    assert np.load(os.path.join(run, "evaluations.npz"))["timesteps"].tolist() == [75, 150, 225]
    grid = str(tmp_path / "grid")
    assert (
        main(["ablate", "--envs", env, "--variants", "hiro", "--seeds", "0", "--workers", "1", "--log-dir", grid, *TINY]) == 0
    )
    assert os.path.exists(os.path.join(grid, env, "hiro", "seed_0", "done.json"))


@pytest.mark.parametrize("command", [["train", "--env"], ["ablate", "--seeds", "0", "--workers", "1", "--envs"]])
def test_a_module_form_env_that_cannot_be_had_is_a_usage_error_naming_the_module(tmp_path, monkeypatch, command):
    monkeypatch.syspath_prepend(str(tmp_path / "pkg"))
    user_env_module(tmp_path / "pkg", "sb3_shiro_test_broken", body="raise RuntimeError('no licence')\n")
    user_env_module(tmp_path / "pkg", "sb3_shiro_test_empty", body="")
    for env, message in (
        ("sb3_shiro_test_missing:Goal-v0", "the module 'sb3_shiro_test_missing' cannot be imported (ModuleNotFoundError"),
        ("sb3_shiro_test_broken:Goal-v0", "the module 'sb3_shiro_test_broken' cannot be imported (RuntimeError: no licence)"),
        (
            "sb3_shiro_test_empty:Goal-v0",
            "unknown env 'sb3_shiro_test_empty:Goal-v0' (importing 'sb3_shiro_test_empty' registers",
        ),
    ):
        with pytest.raises(SystemExit) as err:
            main([*command, env, "--log-dir", str(tmp_path / "run"), *TINY])
        assert err.value.code == 2 and message in str(err.value), str(err.value)
    assert not (tmp_path / "run").exists()


def test_our_env_in_module_form_trains_and_evaluates_on_its_evaluation_twin(tmp_path):
    """``sb3_shiro.envs:ShiroPointMaze-v0`` (the README's gym.make form) is ShiroPointMaze-v0, evaluated on its twin."""
    from sb3_shiro.run_setup import gym_id

    env = "sb3_shiro.envs:ShiroPointMaze-v0"
    assert gym_id(env, evaluation=True) == "sb3_shiro.envs:ShiroPointMazeEval-v0"
    assert gym_id(ENV, evaluation=True) == "sb3_shiro:ShiroPointMazeEval-v0" and gym_id(ENV) == f"sb3_shiro:{ENV}"
    run = str(tmp_path / "run")
    assert main(["train", "--env", env, "--variant", "hiro", "--log-dir", run, *TINY]) == 0
    assert np.load(os.path.join(run, "evaluations.npz"))["timesteps"].tolist() == [75, 150]
