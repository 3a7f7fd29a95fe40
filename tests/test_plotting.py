"""Figures from synthetic run folders: find_runs, every figure written, the success curve's
mean / min-max over seeds, and clear failures for empty or missing folders."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
from matplotlib.axes import Axes

from sb3_shiro import plotting
from sb3_shiro.cli import main
from sb3_shiro.plotting import find_runs, plot_all, plot_success, read_progress

ENV = "ShiroPointMaze-v0"
PNG = b"\x89PNG\r\n\x1a\n"
M, D = 4, 5  # episodes per evaluation, decisions per episode

#: successes per (variant, seed): one row per evaluation; shiro's seed 1 has one evaluation fewer
SUCCESSES = {
    ("hiro", 0): [[0, 0, 0, 0], [0, 1, 0, 0], [1, 1, 0, 0]],
    ("hiro", 1): [[0, 0, 0, 1], [1, 1, 1, 0], [1, 1, 1, 1]],
    ("shiro-hl-learned", 0): [[1, 0, 0, 0], [1, 1, 0, 1], [1, 1, 1, 1]],
    ("shiro-hl-learned", 1): [[0, 0, 0, 0], [0, 0, 1, 0]],
}


def write_run(folder, variant, seed, successes, with_subgoals=True, progress=True):
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"env": ENV, "variant": variant, "seed": seed, "timesteps": 300}, f)
    succ = np.array(successes, dtype=bool)
    E = len(succ)
    rng = np.random.default_rng(seed)
    final_xy = rng.uniform(-4, 20, size=(E, M, 2))
    d = D if with_subgoals else 0
    subgoals = rng.uniform(-4, 20, size=(E, M, d, 2))
    if d:
        subgoals[:, 0, -2:] = np.nan  # a shorter episode: NaN padding
    np.savez(
        os.path.join(folder, "evaluations.npz"),
        timesteps=100 * np.arange(1, E + 1),
        successes=succ,
        final_distance=np.linalg.norm(final_xy - [0, 16], axis=-1),
        final_xy=final_xy,
        subgoals_xy=subgoals,
        results=-rng.uniform(0, 100, size=(E, M)),
        ep_lengths=np.full((E, M), 100),
    )
    if progress:
        keys = [
            "time/total_timesteps",
            "train/low_kl",
            "train/high_ent_coef",
            "train/low_ent_coef",
            "train/low_actor_loss",
            "train/high_critic_loss",
            "rollout/subgoal_dist",
            "eval/success_rate",
        ]
        with open(os.path.join(folder, "progress.csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(keys)
            for i in range(1, 4):
                w.writerow([100 * i, 0.01 * i, 1.0 / i, "", -i, 2.0 * i, 5.0 - i, ""])
                w.writerow(["", "", "", "", "", "", "", 0.25 * i])  # an eval row: no total_timesteps
    return folder


@pytest.fixture()
def grid(tmp_path):
    top = tmp_path / "runs"
    for (variant, seed), succ in SUCCESSES.items():
        write_run(str(top / ENV / variant / f"seed_{seed}"), variant, seed, succ)
    os.makedirs(top / "not_a_run")  # a folder without evaluations is ignored
    with open(top / "not_a_run" / "config.json", "w") as f:
        json.dump({"env": ENV, "variant": "hiro", "seed": 9}, f)
    return top


def is_png(path) -> bool:
    with open(path, "rb") as f:
        return os.path.getsize(path) > 1000 and f.read(8) == PNG


def test_find_runs_reads_what_was_written(grid):
    runs = find_runs([str(grid)])
    assert [(r.variant, r.seed) for r in runs] == sorted(SUCCESSES)
    for r in runs:
        succ = np.array(SUCCESSES[(r.variant, r.seed)], dtype=float)
        assert r.env_id == ENV
        assert np.allclose(r.success_rate, succ.mean(1))
        assert r.timesteps.tolist() == [100 * (i + 1) for i in range(len(succ))]
        assert r.final_xy.shape == (len(succ), M, 2) and r.subgoals_xy.shape == (len(succ), M, D, 2)
        assert r.path == str(grid / ENV / r.variant / f"seed_{r.seed}")


def test_read_progress_empty_cells_are_nan(grid):
    cols = read_progress(str(grid / ENV / "hiro" / "seed_0" / "progress.csv"))
    assert np.isnan(cols["train/low_ent_coef"]).all()
    assert cols["time/total_timesteps"][::2].tolist() == [100, 200, 300]
    assert np.isnan(cols["time/total_timesteps"][1::2]).all()


def test_success_curve_is_mean_and_min_max_over_seeds(grid, tmp_path, monkeypatch):
    lines, fills = {}, []
    orig_plot, orig_fill = Axes.plot, Axes.fill_between

    def spy_plot(self, *args, **kwargs):
        lines[kwargs.get("label")] = (np.asarray(args[0]), np.asarray(args[1]))
        return orig_plot(self, *args, **kwargs)

    def spy_fill(self, x, y1, y2, **kwargs):
        fills.append((np.asarray(x), np.asarray(y1), np.asarray(y2)))
        return orig_fill(self, x, y1, y2, **kwargs)

    monkeypatch.setattr(Axes, "plot", spy_plot)
    monkeypatch.setattr(Axes, "fill_between", spy_fill)
    out = tmp_path / "out"
    os.makedirs(out)
    path = plot_success(find_runs([str(grid)]), str(out))
    assert path == str(out / "success_rate.png") and is_png(path)
    assert set(lines) == {"hiro (n=2)", "shiro-hl-learned (n=2)"}
    expected = {}
    for variant in ("hiro", "shiro-hl-learned"):
        rates = [np.array(SUCCESSES[(variant, s)], dtype=float).mean(1) for s in (0, 1)]
        n = min(len(r) for r in rates)  # seeds are cut to the shortest
        stacked = np.stack([r[:n] for r in rates])
        expected[variant] = (100 * np.arange(1, n + 1), stacked.mean(0), stacked.min(0), stacked.max(0))
        steps, mean = lines[f"{variant} (n=2)"]
        assert np.array_equal(steps, expected[variant][0])
        assert np.allclose(mean, expected[variant][1])
    assert len(fills) == 2
    for (x, lo, hi), variant in zip(fills, ("hiro", "shiro-hl-learned")):
        assert np.array_equal(x, expected[variant][0])
        assert np.allclose(lo, expected[variant][2]) and np.allclose(hi, expected[variant][3])
    # hand-checked numbers for hiro: seed rates [0, .25, .5] and [.25, .75, 1]
    assert np.allclose(expected["hiro"][1], [0.125, 0.5, 0.75])


def test_plot_command_writes_every_figure(grid, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["plot", str(grid), "--out", str(out)]) == 0
    names = ["success_rate.png", f"final_xy_{ENV}.png", f"subgoals_xy_{ENV}.png", f"diagnostics_{ENV}.png"]
    for name in names:
        assert is_png(out / name), f"{name} missing or empty"
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(out / n) for n in names)
    # default output folder: the first dir
    paths = plot_all([str(grid)])
    assert sorted(paths) == sorted(str(grid / n) for n in names) and all(is_png(p) for p in paths)


def test_plot_flat_runs_without_subgoals_or_progress(tmp_path):
    # flat SAC evaluations have no subgoals (D = 0); a run may also lack progress.csv
    top = tmp_path / "flat"
    write_run(str(top / "sac" / "seed_0"), "sac", 0, [[0, 1, 0, 0], [1, 1, 0, 0]], with_subgoals=False, progress=False)
    write_run(str(top / "sac" / "seed_1"), "sac", 1, [[0, 0, 0, 0], [0, 1, 0, 0]], with_subgoals=False, progress=False)
    paths = plot_all([str(top)])
    assert sorted(os.path.basename(p) for p in paths) == sorted(
        ["success_rate.png", f"final_xy_{ENV}.png", f"subgoals_xy_{ENV}.png"]
    )
    assert all(is_png(p) for p in paths)
    assert not os.path.exists(top / f"diagnostics_{ENV}.png"), "no diagnostics without progress.csv"


def test_plot_empty_or_missing_folder_fails_clearly(tmp_path):
    empty = tmp_path / "empty"
    os.makedirs(empty / "sub")
    with pytest.raises(SystemExit) as err:
        main(["plot", str(empty)])
    assert "no runs" in str(err.value) and str(empty) in str(err.value)
    assert not os.listdir(empty / "sub")
    with pytest.raises(SystemExit) as err:
        main(["plot", str(tmp_path / "nowhere")])
    assert "nowhere" in str(err.value) and "not a folder" in str(err.value)
    with pytest.raises(FileNotFoundError):
        plotting.find_runs([str(empty)])


def write_goal_run(folder, variant, seed, per_goal):
    """A run evaluated on three goals: ``per_goal[e][j]`` = successes of goal j's 2 episodes at evaluation e."""
    goals = np.array([[16.0, 0.0], [16.0, 16.0], [0.0, 16.0]])
    succ = np.array([[s for goal_eps in row for s in goal_eps] for row in per_goal], dtype=bool)  # goal-major
    E, n = succ.shape
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"env": ENV, "variant": variant, "seed": seed}, f)
    xy = np.broadcast_to(np.repeat(goals, n // len(goals), axis=0), (E, n, 2)).copy()  # each episode ends on its goal
    np.savez(
        os.path.join(folder, "evaluations.npz"),
        timesteps=100 * np.arange(1, E + 1),
        successes=succ,
        final_distance=np.ones((E, n)),
        final_xy=xy,
        subgoals_xy=np.zeros((E, n, 1, 2)),
        results=np.zeros((E, n)),
        goals=goals,
    )


def test_success_by_goal_curves(tmp_path, monkeypatch):
    top = tmp_path / "g"
    write_goal_run(str(top / "hiro" / "s0"), "hiro", 0, [[[0, 0], [1, 0], [1, 1]], [[1, 0], [1, 1], [1, 1]]])
    write_goal_run(str(top / "hiro" / "s1"), "hiro", 1, [[[0, 0], [0, 0], [1, 0]], [[0, 0], [1, 0], [1, 1]]])
    runs = find_runs([str(top)])
    np.testing.assert_allclose(runs[0].success_by_goal(), [[0, 0.5, 1], [0.5, 1, 1]])
    lines: dict[str, list] = {}
    orig_plot = Axes.plot

    def spy_plot(self, *args, **kwargs):
        lines.setdefault(self.get_title() or "?", []).append((kwargs.get("label"), np.asarray(args[1])))
        return orig_plot(self, *args, **kwargs)

    monkeypatch.setattr(Axes, "plot", spy_plot)
    paths = plotting.plot_success_by_goal(runs, str(tmp_path))
    assert paths == [str(tmp_path / f"success_by_goal_{ENV}.png")] and is_png(paths[0])
    drawn = [(label, y.tolist()) for _, group in lines.items() for label, y in group]
    # panels in sorted goal order: (0, 16), (16, 0), (16, 16); the mean over both seeds
    assert drawn == [("hiro (n=2)", [0.75, 1.0]), ("hiro (n=2)", [0.0, 0.25]), ("hiro (n=2)", [0.25, 0.75])]
    assert f"success_by_goal_{ENV}.png" in [os.path.basename(p) for p in plot_all([str(top)])]


def test_no_goal_figure_without_goals(grid, tmp_path):
    assert plotting.plot_success_by_goal(find_runs([str(grid)]), str(tmp_path)) == []
    with pytest.raises(ValueError, match="no per-goal evaluations"):
        find_runs([str(grid)])[0].success_by_goal()


def test_positions_are_grouped_by_goal(tmp_path, monkeypatch):
    top = tmp_path / "g"
    write_goal_run(str(top / "hiro" / "s0"), "hiro", 0, [[[0, 0], [1, 0], [1, 1]]])
    scattered = {}
    orig = Axes.scatter

    def spy(self, x, y, **kwargs):
        scattered[kwargs.get("label")] = np.column_stack([x, y])
        return orig(self, x, y, **kwargs)

    monkeypatch.setattr(Axes, "scatter", spy)
    plotting.plot_positions(find_runs([str(top)]), str(tmp_path), "final")
    assert sorted(scattered) == ["s0 goal (0, 16)", "s0 goal (16, 0)", "s0 goal (16, 16)"]
    for label, goal in (("s0 goal (16, 0)", [16, 0]), ("s0 goal (16, 16)", [16, 16]), ("s0 goal (0, 16)", [0, 16])):
        assert scattered[label].shape == (2, 2) and np.all(scattered[label] == goal)
