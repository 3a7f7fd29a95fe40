"""Figures from synthetic run folders (written as ``train`` writes them) and from arrays: find_runs, every
figure written, the multi-seed curve (mean / min-max over the steps all seeds share, a thin line per seed,
refusals of repeated seeds and of mismatched grids), goal order, success circles, per-goal contours, the
diagnostics grid, and clear failures for empty or missing folders."""

from __future__ import annotations

import csv
import json
import os

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.patches import Circle

from sb3_shiro import plotting
from sb3_shiro.cli import main
from sb3_shiro.envs import SUCCESS_RADIUS
from sb3_shiro.plotting import align_seeds, draw_seed_curves, find_runs, plot_all, plot_success, read_progress

ENV = "ShiroPointMaze-v0"
#: What ``plot_all`` draws for the point-maze grid: success curves, final positions, their stages, subgoals, diagnostics.
GRID_FIGURES = [
    "success_rate.png",
    f"final_xy_{ENV}.png",
    f"stages_{ENV}.png",
    f"subgoals_xy_{ENV}.png",
    f"diagnostics_{ENV}.png",
]
PNG = b"\x89PNG\r\n\x1a\n"
M, D = 4, 5  # episodes per evaluation, decisions per episode

#: successes per (variant, seed): one row per evaluation; shiro's seed 1 has one evaluation fewer
SUCCESSES = {
    ("hiro", 0): [[0, 0, 0, 0], [0, 1, 0, 0], [1, 1, 0, 0]],
    ("hiro", 1): [[0, 0, 0, 1], [1, 1, 1, 0], [1, 1, 1, 1]],
    ("shiro-hl-learned", 0): [[1, 0, 0, 0], [1, 1, 0, 1], [1, 1, 1, 1]],
    ("shiro-hl-learned", 1): [[0, 0, 0, 0], [0, 0, 1, 0]],
}


def write_run(folder, variant, seed, successes, with_subgoals=True, progress=True, timesteps=None):
    """A run folder as ``train`` writes it, evaluated at ``timesteps`` (default every 100 steps)."""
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
        timesteps=100 * np.arange(1, E + 1) if timesteps is None else np.asarray(timesteps),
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
        assert np.allclose(r.final_distance, np.linalg.norm(r.final_xy - [0, 16], axis=-1))  # as write_run wrote it
        assert r.path == str(grid / ENV / r.variant / f"seed_{r.seed}")


def test_find_runs_without_final_distance_leaves_it_none(grid):
    path = grid / ENV / "hiro" / "seed_0" / "evaluations.npz"
    data = dict(np.load(path))
    del data["final_distance"]
    np.savez(path, **data)
    run = next(r for r in find_runs([str(grid)]) if (r.variant, r.seed) == ("hiro", 0))
    assert run.final_distance is None


def test_read_progress_empty_cells_are_nan(grid):
    cols = read_progress(str(grid / ENV / "hiro" / "seed_0" / "progress.csv"))
    assert np.isnan(cols["train/low_ent_coef"]).all()
    assert cols["time/total_timesteps"][::2].tolist() == [100, 200, 300]
    assert np.isnan(cols["time/total_timesteps"][1::2]).all()


@pytest.fixture()
def drawn(monkeypatch):
    """The figures the plot functions save, by file name (closed, still inspectable)."""
    figures = {}
    save = plotting.style.save_figure

    def keep(fig, out, name, dpi=120):
        figures[name] = fig
        return save(fig, out, name, dpi=30)  # small PNGs: the tests read the figure objects

    monkeypatch.setattr(plotting.style, "save_figure", keep)
    return figures


def curves(ax):
    """``{label: (steps, values)}`` of the labelled lines of ``ax``, and the unlabelled (per-seed) lines."""
    labelled = {ln.get_label(): (ln.get_xdata(), ln.get_ydata()) for ln in ax.lines if not ln.get_label().startswith("_")}
    thin = [(ln.get_xdata(), ln.get_ydata()) for ln in ax.lines if ln.get_label().startswith("_")]
    return labelled, thin


def test_success_curve_is_mean_and_min_max_over_seeds(grid, tmp_path, drawn):
    out = tmp_path / "out"
    os.makedirs(out)
    path = plot_success(find_runs([str(grid)]), str(out))
    assert path == str(out / "success_rate.png") and is_png(path)
    ax = drawn["success_rate.png"].axes[0]
    labelled, thin = curves(ax)
    # shiro's seed 1 has one evaluation fewer: its mean stops where that seed ends, and says so
    assert set(labelled) == {"hiro (2 seeds)", "shiro-hl-learned (2 seeds; mean to 200)"}
    assert len(thin) == 4, "one thin line per run, at its own steps"
    for variant, label in (("hiro", "hiro (2 seeds)"), ("shiro-hl-learned", "shiro-hl-learned (2 seeds; mean to 200)")):
        rates = [np.array(SUCCESSES[(variant, s)], dtype=float).mean(1) for s in (0, 1)]
        n = min(len(r) for r in rates)
        stacked = np.stack([r[:n] for r in rates])
        steps, mean = labelled[label]
        assert np.array_equal(steps, 100 * np.arange(1, n + 1))
        assert np.allclose(mean, stacked.mean(0))
        # the shading drawn (fill_between's polygon, in the curve's colour): at each shared step its vertices
        # span from the seeds' min to their max, and it covers those steps only
        color = to_rgb(next(ln.get_color() for ln in ax.lines if ln.get_label() == label))
        (band,) = [c for c in ax.collections if np.allclose(c.get_facecolor()[0][:3], color)]
        (path,) = band.get_paths()
        xs, ys = path.vertices[:, 0], path.vertices[:, 1]
        assert sorted(set(xs.tolist())) == steps.tolist()
        for x, low, high in zip(steps, stacked.min(0), stacked.max(0)):
            assert ys[xs == x].min() == pytest.approx(low) and ys[xs == x].max() == pytest.approx(high)
    assert len(ax.collections) == 2, "one band per variant"
    # every seed's own curve is drawn whole, the longer shiro seed past the mean's end
    assert sorted(len(x) for x, _ in thin) == [2, 3, 3, 3]
    # hand-checked numbers for hiro: seed rates [0, .25, .5] and [.25, .75, 1]
    assert np.allclose(labelled["hiro (2 seeds)"][1], [0.125, 0.5, 0.75])
    assert ax.get_title() == f"{ENV}: success rate"
    assert drawn["success_rate.png"].legends[0].get_title().get_text() == plotting.SEED_CURVE_KEY


def test_one_seed_legend_does_not_speak_of_seeds(tmp_path, drawn):
    write_run(str(tmp_path / "r" / "hiro" / "seed_0"), "hiro", 0, SUCCESSES[("hiro", 0)])
    plot_success(find_runs([str(tmp_path / "r")]), str(tmp_path))
    legend = drawn["success_rate.png"].legends[0]
    assert [t.get_text() for t in legend.get_texts()] == ["hiro (1 seed)"] and not legend.get_title().get_text()


def test_seed_curves_from_arrays():
    fig, ax = plt.subplots()
    band = draw_seed_curves(
        ax, [np.array([10, 20, 30]), np.array([10, 20, 30, 40])], [[0.0, 0.5, 1.0], [1.0, 1.0, 0.0, 0.5]], [3, 7], "arm", "C2"
    )
    assert band.steps.tolist() == [10, 20, 30] and band.mean.tolist() == [0.5, 0.75, 0.5]
    assert band.low.tolist() == [0.0, 0.5, 0.0] and band.high.tolist() == [1.0, 1.0, 1.0]
    assert band.seeds == (3, 7) and band.ends == (30, 40)
    labelled, thin = curves(ax)
    assert list(labelled) == ["arm (2 seeds; mean to 30)"]
    assert [x.tolist() for x, _ in thin] == [[10, 20, 30], [10, 20, 30, 40]]
    assert len(ax.collections) == 1, "one min-max band"
    assert {ln.get_color() for ln in ax.lines} == {"C2"}
    # one seed: its line alone, no band
    fig, ax = plt.subplots()
    draw_seed_curves(ax, [[10, 20]], [[0.0, 1.0]], [0], "arm")
    assert [ln.get_label() for ln in ax.lines] == ["arm (1 seed)"] and not ax.collections
    assert ax.lines[0].get_marker() in ("None", None, "", " "), "a curve of several evaluations is a line"
    # one evaluation: a point, drawn with a marker (a line of one point is invisible)
    fig, ax = plt.subplots()
    draw_seed_curves(ax, [[50]], [[0.0]], [0], "arm")
    assert ax.lines[0].get_marker() == "o"
    plt.close("all")


def test_seed_curves_align_on_the_steps_the_runs_share():
    # a run whose first evaluation is missing (or started later), on the same grid: the mean starts where
    # both have been evaluated, and each value is the one at its own step (not shifted onto the other's)
    band = align_seeds([[100, 200, 300, 400], [200, 300, 400]], [[0.0, 0.1, 0.2, 0.3], [1.0, 0.9, 0.8]], [0, 1])
    assert band.steps.tolist() == [200, 300, 400]
    np.testing.assert_allclose(band.mean, [0.55, 0.55, 0.55])


def test_seed_curves_refuse_mismatched_grids_naming_them():
    with pytest.raises(ValueError) as err:
        align_seeds([[100, 200, 300], [150, 300]], [[0, 0, 1], [0, 1]], [0, 1], names=["runs/a", "runs/b"])
    message = str(err.value)
    assert "different steps" in message
    assert "runs/a has none at 150" in message and "runs/b has none at 200" in message
    with pytest.raises(ValueError, match="no step at which every run was evaluated: seed 0 100-200, seed 1 300-400"):
        align_seeds([[100, 200], [300, 400]], [[0, 0], [1, 1]], [0, 1])
    with pytest.raises(ValueError, match="strictly increasing"):
        align_seeds([[200, 100]], [[0, 1]], [0])
    with pytest.raises(ValueError, match="of one length"):
        align_seeds([[100, 200]], [[0, 1, 1]], [0])
    with pytest.raises(ValueError, match="one steps array, values array, seed and name per run"):
        align_seeds([[100]], [[0]], [0, 1])


def test_seed_curves_refuse_two_runs_of_one_seed():
    with pytest.raises(ValueError) as err:
        align_seeds([[1], [1], [1]], [[0], [1], [1]], [0, 0, 2], names=["x/seed_0", "y/seed_0", "x/seed_2"])
    assert "seed 0: x/seed_0, y/seed_0" in str(err.value) and "counts each seed once" in str(err.value)
    assert "seed_2" not in str(err.value)


def test_plot_refuses_runs_of_one_seed_or_of_other_grids(tmp_path):
    top = tmp_path / "runs"
    first = write_run(str(top / "a" / "hiro" / "seed_0"), "hiro", 0, SUCCESSES[("hiro", 0)])
    again = write_run(str(top / "b" / "hiro" / "seed_0"), "hiro", 0, SUCCESSES[("hiro", 1)])
    with pytest.raises(SystemExit) as err:
        main(["plot", str(top)])
    assert "more than one run of a seed" in str(err.value) and first in str(err.value) and again in str(err.value)
    # seeds 0 and 1 of one variant, one evaluated every 100 steps, the other every 150
    top = tmp_path / "grids"
    write_run(str(top / "hiro" / "seed_0"), "hiro", 0, SUCCESSES[("hiro", 0)])
    other = write_run(str(top / "hiro" / "seed_1"), "hiro", 1, SUCCESSES[("hiro", 1)], timesteps=[150, 300, 450])
    with pytest.raises(SystemExit) as err:
        main(["plot", str(top)])
    # within each run's span, the steps the other was evaluated at and it was not
    assert f"{top / 'hiro' / 'seed_0'} has none at 150;" in str(err.value) and f"{other} has none at 200" in str(err.value)


def test_plot_command_writes_every_figure(grid, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["plot", str(grid), "--out", str(out)]) == 0
    names = GRID_FIGURES
    for name in names:
        assert is_png(out / name), f"{name} missing or empty"
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(out / n) for n in names)
    # default output folder: the first dir
    paths = plot_all([str(grid)])
    assert sorted(paths) == sorted(str(grid / n) for n in names) and all(is_png(p) for p in paths)


def test_plot_flat_runs_without_subgoals_or_progress(tmp_path):
    # flat SAC evaluations have no subgoals (D = 0): no subgoal figure; a run may also lack progress.csv
    top = tmp_path / "flat"
    write_run(str(top / "sac" / "seed_0"), "sac", 0, [[0, 1, 0, 0], [1, 1, 0, 0]], with_subgoals=False, progress=False)
    write_run(str(top / "sac" / "seed_1"), "sac", 1, [[0, 0, 0, 0], [0, 1, 0, 0]], with_subgoals=False, progress=False)
    paths = plot_all([str(top)])
    assert sorted(os.path.basename(p) for p in paths) == sorted(
        ["success_rate.png", f"final_xy_{ENV}.png", f"stages_{ENV}.png"]
    )
    assert all(is_png(p) for p in paths)
    assert not os.path.exists(top / f"diagnostics_{ENV}.png"), "no diagnostics without progress.csv"
    assert not os.path.exists(top / f"subgoals_xy_{ENV}.png"), "no subgoal figure without subgoals"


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
    with pytest.raises(FileNotFoundError, match=r"no runs \(config.json or an rl-zoo3 ENV/args.yml") as err:
        plotting.find_runs([str(empty)])
    assert f"found under {[str(empty)]}" in str(err.value)
    with pytest.raises(FileNotFoundError) as err:
        plotting.find_runs([str(tmp_path / "nowhere")])
    assert str(err.value) == f"{str(tmp_path / 'nowhere')!r} is not a folder"


HIRO_GOALS = ((16.0, 0.0), (16.0, 16.0), (0.0, 16.0))


def write_goal_run(folder, variant, seed, per_goal, goals=HIRO_GOALS, env=ENV):
    """A run evaluated on ``goals`` (in that order): ``per_goal[e][j]`` = successes of goal j's 2 episodes at
    evaluation e; every episode ends on its goal."""
    goals = np.array(goals)
    succ = np.array([[s for goal_eps in row for s in goal_eps] for row in per_goal], dtype=bool)  # goal-major
    E, n = succ.shape
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"env": env, "variant": variant, "seed": seed, "eval_goals": goals.tolist()}, f)
    xy = np.broadcast_to(np.repeat(goals, n // len(goals), axis=0), (E, n, 2)).copy()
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
    return folder


def test_success_by_goal_curves_in_the_evaluated_order(tmp_path, drawn):
    top = tmp_path / "g"
    write_goal_run(str(top / "hiro" / "s0"), "hiro", 0, [[[0, 0], [1, 0], [1, 1]], [[1, 0], [1, 1], [1, 1]]])
    write_goal_run(str(top / "hiro" / "s1"), "hiro", 1, [[[0, 0], [0, 0], [1, 0]], [[0, 0], [1, 0], [1, 1]]])
    runs = find_runs([str(top)])
    np.testing.assert_allclose(runs[0].success_by_goal(), [[0, 0.5, 1], [0.5, 1, 1]])
    paths = plotting.plot_success_by_goal(runs, str(tmp_path))
    assert paths == [str(tmp_path / f"success_by_goal_{ENV}.png")] and is_png(paths[0])
    fig = drawn[f"success_by_goal_{ENV}.png"]
    # HIRO's order, as evaluated (not sorted); the mean over both seeds
    assert [ax.get_title() for ax in fig.axes] == ["goal (16, 0)", "goal (16, 16)", "goal (0, 16)"]
    means = [curves(ax)[0]["hiro (2 seeds)"][1].tolist() for ax in fig.axes]
    assert means == [[0.0, 0.25], [0.25, 0.75], [0.75, 1.0]]
    assert "per evaluation goal" in fig.get_suptitle()
    plotting.plot_success(runs, str(tmp_path))
    assert drawn["success_rate.png"].axes[0].get_title() == f"{ENV}: success rate, mean over goals (16, 0), (16, 16), (0, 16)"
    assert f"success_by_goal_{ENV}.png" in [os.path.basename(p) for p in plot_all([str(top)])]


def test_goal_order_is_the_recorded_one(tmp_path):
    top = tmp_path / "g"
    write_goal_run(str(top / "a"), "hiro", 0, [[[1, 0], [0, 0]]], goals=((0.0, 16.0), (16.0, 0.0)))
    write_goal_run(str(top / "b"), "hiro", 1, [[[1, 0], [0, 0], [0, 0]]], goals=((0.0, 16.0), (16.0, 16.0), (16.0, 0.0)))
    assert plotting.goal_order(find_runs([str(top)])) == [(0.0, 16.0), (16.0, 0.0), (16.0, 16.0)]


def test_no_goal_figure_without_goals(grid, tmp_path):
    assert plotting.plot_success_by_goal(find_runs([str(grid)]), str(tmp_path)) == []
    with pytest.raises(ValueError, match="no per-goal evaluations"):
        find_runs([str(grid)])[0].success_by_goal()


def test_positions_per_goal_with_success_circles_and_contours(tmp_path, monkeypatch, drawn):
    top = tmp_path / "g"
    write_goal_run(str(top / "hiro" / "s0"), "hiro", 0, [[[0, 0], [1, 0], [1, 1]]])
    write_goal_run(str(top / "hiro" / "s1"), "hiro", 1, [[[0, 0], [1, 0], [1, 1]]])
    write_goal_run(str(top / "shiro" / "s0"), "shiro-hl-learned", 0, [[[0, 0], [1, 0], [1, 1]]])
    contoured = []
    monkeypatch.setattr(plotting.positions, "_density_contour", lambda ax, pts, color: contoured.append((pts.copy(), color)))
    plotting.plot_positions(find_runs([str(top)]), str(tmp_path), "final")
    fig = drawn[f"final_xy_{ENV}.png"]
    assert len(fig.axes) == 2, "one panel per variant"
    hiro = fig.axes[0]
    assert hiro.get_title().startswith("hiro (2 seeds): final positions")
    # one scatter per goal, pooling the seeds' episodes of that goal, in the goal's colour
    scatters = [c.get_offsets() for c in hiro.collections if c.get_offsets().shape[0]]
    assert [s.shape for s in scatters] == [(4, 2)] * 3
    assert [s[0].tolist() for s in scatters] == [list(g) for g in HIRO_GOALS]
    # a contour per goal (never one over all goals), of that goal's points only
    assert len(contoured) == 6
    for (pts, _), goal in zip(contoured[:3], HIRO_GOALS):
        assert pts.shape == (4, 2) and np.all(pts == goal)
    # the success circle of the env's radius around each goal, in its colour
    circles = [p for p in hiro.patches if isinstance(p, Circle)]
    assert [c.center for c in circles] == list(HIRO_GOALS)
    assert {c.get_radius() for c in circles} == {SUCCESS_RADIUS}
    assert [c.get_edgecolor() for c in circles] == [color for _, color in contoured[:3]]
    # the legend is the figure's, outside the mazes
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["goal (16, 0)", "goal (16, 16)", "goal (0, 16)"]
    assert f"success: within {SUCCESS_RADIUS:g} of the goal" in labels


def test_positions_without_recorded_goals_circle_the_envs_goal(grid, tmp_path, drawn):
    plotting.plot_positions(find_runs([str(grid)]), str(tmp_path), "final")
    circles = [p for p in drawn[f"final_xy_{ENV}.png"].axes[0].patches if isinstance(p, Circle)]
    assert [(c.center, c.get_radius()) for c in circles] == [((0.0, 16.0), SUCCESS_RADIUS)]


def test_subgoal_figure_draws_each_variants_last_subgoals_pooled_over_seeds(grid, tmp_path, drawn):
    """The subgoals panel of a variant holds exactly the finite subgoals of its seeds' last evaluation (the NaN
    padding of a shorter episode left out), read from evaluations.npz independently here."""
    plotting.plot_positions(find_runs([str(grid)]), str(tmp_path), "subgoals")
    fig = drawn[f"subgoals_xy_{ENV}.png"]
    assert [ax.get_title().split(" (")[0] for ax in fig.axes] == ["hiro", "shiro-hl-learned"]
    for ax, variant in zip(fig.axes, ["hiro", "shiro-hl-learned"]):
        expected = []
        for seed in (0, 1):
            last = np.load(grid / ENV / variant / f"seed_{seed}" / "evaluations.npz")["subgoals_xy"][-1].reshape(-1, 2)
            expected.append(last[np.isfinite(last).all(axis=1)])
        expected = np.concatenate(expected)
        assert len(expected) == 2 * (M * D - 2), "two seeds, each with one episode two decisions short"
        drawn_points = np.concatenate([c.get_offsets() for c in ax.collections if c.get_offsets().shape[0]])
        np.testing.assert_array_equal(np.asarray(drawn_points), expected)


def test_find_runs_and_plot_all_take_several_folders(grid, tmp_path):
    other = tmp_path / "other"
    write_run(str(other / "run"), "hiro", 7, [[1, 1, 0, 0], [1, 1, 1, 1], [1, 1, 1, 1]])
    runs = find_runs([str(grid), str(other)])
    assert [(r.variant, r.seed) for r in runs] == sorted([*SUCCESSES, ("hiro", 7)])
    with pytest.raises(FileNotFoundError, match=r"'.*missing' is not a folder"):
        find_runs([str(grid), str(tmp_path / "missing")])
    out = tmp_path / "figures"
    paths = plot_all([str(grid), str(other)], str(out))
    assert os.path.join(str(out), "success_rate.png") in paths and all(is_png(p) for p in paths)
    assert sorted(os.listdir(grid)) == [ENV, "not_a_run"], "figures go to --out, not into the first folder"


def test_positions_of_an_unknown_kind_are_refused_naming_it(grid, tmp_path):
    runs = find_runs([str(grid)])
    for which in ("final_xy", "subgoal", ""):
        with pytest.raises(ValueError) as err:
            plotting.plot_positions(runs, str(tmp_path), which)
        assert str(err.value) == f"which must be 'final' or 'subgoals', got {which!r}"
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".png")], "nothing drawn"


def test_steps_axis_labels_steps_in_thousands_and_millions():
    fig, ax = plt.subplots()
    ax.plot([0, 1_200_000], [0, 1])
    ax.set_xlim(0, 1_200_000)
    ax.set_xticks([0, 200_000, 1_000_000, 1_200_000])
    plotting.steps_axis(ax)
    fig.canvas.draw()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0", "200k", "1M", "1.2M"]
    formatter = ax.xaxis.get_major_formatter()
    assert [formatter(v) for v in (500, 2_500, 150_000, 1_500_000, 30_000_000)] == ["500", "2.5k", "150k", "1.5M", "30M"]
    assert ax.get_xlabel() == "environment steps"
    plt.close(fig)


def write_progress(folder, columns):
    """A ``progress.csv`` of ``columns`` (name: values, one per row) besides ``time/total_timesteps``."""
    n = len(next(iter(columns.values())))
    with open(os.path.join(folder, "progress.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", *columns])
        for i in range(n):
            w.writerow([100 * (i + 1), *(v[i] for v in columns.values())])


def test_diagnostics_grid_without_empty_panels(tmp_path, drawn):
    top = tmp_path / "runs"
    logged = {  # six of the seven panels' columns: no run logs the KL multiplier
        "train/low_kl": [1e-3, 1e-4],
        "train/high_ent_coef": [1.0, 0.9],
        "train/low_actor_loss": [-1.0, -2.0],
        "train/high_critic_loss": [3.0, 2.0],
        "rollout/subgoal_dist": [5.0, 4.0],
        "rollout/subgoal_progress": [0.1, 0.2],
    }
    for variant, seed in (("hiro", 0), ("hiro", 1), ("shiro-hl-learned", 0)):
        folder = write_run(str(top / variant / f"seed_{seed}"), variant, seed, [[0, 0, 0, 0], [1, 0, 0, 0]], progress=False)
        write_progress(
            folder, logged if variant == "hiro" else {k: logged[k] for k in ("train/low_kl", "rollout/subgoal_dist")}
        )
    write_run(str(top / "sac" / "seed_0"), "sac", 0, [[0, 0, 0, 0], [1, 0, 0, 0]], progress=False)  # nothing logged
    assert plotting.plot_diagnostics(find_runs([str(top)]), str(tmp_path)) == [str(tmp_path / f"diagnostics_{ENV}.png")]
    fig = drawn[f"diagnostics_{ENV}.png"]
    titles = [ax.get_title() for ax in fig.axes]
    # one panel per logged quantity, in the appendix's order; none for the KL multiplier no run logged
    assert titles == [
        "low-level KL between updates",  # train/low_kl
        "temperatures",  # train/high_ent_coef
        "low-level policy loss",  # train/low_actor_loss
        "high-level Q loss",  # train/high_critic_loss
        "distance to subgoal",  # rollout/subgoal_dist
        "subgoal progress",  # rollout/subgoal_progress
    ]
    # a grid of three columns, two rows, every panel labelled on both axes
    assert [ax.get_subplotspec().get_geometry()[:2] for ax in fig.axes] == [(2, 3)] * 6
    assert all(ax.get_xlabel() == "environment steps" and ax.get_ylabel() for ax in fig.axes)
    # one colour per run, the same in every panel: hiro's two seeds in each, shiro's in the two it logged
    colors = [[ln.get_color() for ln in ax.lines] for ax in fig.axes]
    kl, dist = colors[titles.index("low-level KL between updates")], colors[titles.index("distance to subgoal")]
    assert len(set(kl)) == 3 and kl == dist
    assert all(
        c == kl[:2] for i, c in enumerate(colors) if titles[i] not in ("low-level KL between updates", "distance to subgoal")
    )
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert sorted(legend) == ["hiro seed 0", "hiro seed 1", "shiro-hl-learned seed 0"], "runs that logged nothing are left out"
    plt.close("all")


@pytest.mark.parametrize("n, columns", [(1, 1), (2, 2), (3, 3), (4, 2), (5, 3), (7, 3)])
def test_diagnostics_columns(n, columns):
    assert plotting.diagnostics_columns(n) == columns


def test_maze_geometry_of_each_kind_of_env():
    """Ours give their walls, evaluation goal and radius; gymnasium-robotics' mazes their wall cells (no goal,
    no radius), each cell a square of the maze's scale around its centre; other envs nothing."""
    import gymnasium as gym

    # HIRO's U-maze (maze_layouts.MAZE), cells of 8, the robot's cell (row 1, col 1) at the origin:
    #   1 1 1 1 1    row 0: 5 wall cells
    #   1 r 0 0 1    row 1: 2
    #   1 1 1 0 1    row 2: 4 (cols 0, 1, 2, 4)
    #   1 0 0 0 1    row 3: 2
    #   1 1 1 1 1    row 4: 5            -> 18 wall rectangles, one per cell
    # cell (i, j) is centred at ((j - 1) * 8, (i - 1) * 8), a square of half-width 4 around it: the inner wall
    # cells (2, 1) and (2, 2) are [-4, 4] x [4, 12] and [4, 12] x [4, 12], the corner (0, 0) [-12, -4]^2 and
    # the corner (4, 4) [20, 28]^2; the free corridor lies in [-4, 20]^2
    for env_id in ("ShiroAntMaze-v0", "ShiroPointMaze-v0"):
        ours = plotting.maze_geometry(env_id)
        assert len(ours.walls) == 18, env_id
        for rect in ((-4.0, 4.0, 4.0, 12.0), (4.0, 4.0, 12.0, 12.0), (-12.0, -12.0, -4.0, -4.0), (20.0, 20.0, 28.0, 28.0)):
            assert rect in ours.walls, (env_id, rect)
        assert all(x1 - x0 == 8.0 and y1 - y0 == 8.0 for x0, y0, x1, y1 in ours.walls), env_id
        assert (min(r[0] for r in ours.walls), max(r[2] for r in ours.walls)) == (-12.0, 28.0), env_id
        assert not any(x0 < 0 < x1 and y0 < 0 < y1 for x0, y0, x1, y1 in ours.walls), "the start is free"
        assert ours.goal == (0.0, 16.0) and ours.success_radius == SUCCESS_RADIUS

    theirs = plotting.maze_geometry("PointMaze_UMaze-v3")
    env = gym.make("PointMaze_UMaze-v3")
    maze = env.unwrapped.maze
    assert len(theirs.walls) == int(np.sum(np.array(maze.maze_map) == 1))
    assert theirs.goal is None and theirs.success_radius is None
    x0, y0, x1, y1 = theirs.walls[0]
    assert x1 - x0 == pytest.approx(maze.maze_size_scaling) and y1 - y0 == pytest.approx(maze.maze_size_scaling)
    assert tuple(maze.cell_rowcol_to_xy(np.array([0, 0]))) == pytest.approx(((x0 + x1) / 2, (y0 + y1) / 2))
    env.close()

    for env_id in ("AntMaze_UMaze-v4", "AntMaze_UMaze-v3"):  # the two maze base classes (v4, v5 share one)
        assert len(plotting.maze_geometry(env_id).walls) == len(theirs.walls), env_id
    assert plotting.maze_geometry("Pendulum-v1") == plotting.MazeGeometry((), None, None)


def test_maze_geometry_of_an_env_that_cannot_be_made_here_is_none_with_a_note(capsys):
    """A run of a user's module:Id env is plotted where the module is not importable: no walls, said on stderr."""
    assert plotting.maze_geometry("no_such_module_xyz:Goal-v0") == plotting.MazeGeometry((), None, None)
    err = capsys.readouterr().err
    assert "note: the position figures of no_such_module_xyz:Goal-v0 are drawn without its walls" in err
    assert "ModuleNotFoundError" in err


def test_one_folder_may_be_given_as_a_str_or_a_path(grid, tmp_path):
    # a str is one folder, not a sequence of one-character folders ("/" would be walked whole)
    expected = [(r.variant, r.seed) for r in find_runs([str(grid)])]
    assert [(r.variant, r.seed) for r in find_runs(str(grid))] == expected
    assert [(r.variant, r.seed) for r in find_runs(grid)] == expected
    paths = plot_all(str(grid), str(tmp_path / "a"))
    assert sorted(os.path.basename(p) for p in paths) == sorted(
        os.path.basename(p) for p in plot_all([grid], str(tmp_path / "b"))
    )
    assert all(p.startswith(str(grid)) for p in plot_all(grid)), "default output folder: that folder"


@pytest.mark.parametrize("config, match", [({"variant": "hiro"}, "'env'"), ({"env": ENV}, "'variant'"), ([1], "JSON object")])
def test_a_foreign_config_is_refused_naming_the_file_and_the_key(tmp_path, config, match):
    folder = write_run(str(tmp_path / "r" / "x"), "hiro", 0, SUCCESSES[("hiro", 0)])
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump(config, f)
    with pytest.raises(ValueError, match=match) as err:
        find_runs([str(tmp_path / "r")])
    assert os.path.join(folder, "config.json") in str(err.value)


def test_episodes_that_do_not_split_over_the_goals_are_refused_naming_the_run(tmp_path):
    # 2 goals, 3 episodes an evaluation: which goal's are they? (a reshape error before, a silent floor after)
    folder = write_goal_run(str(tmp_path / "g" / "hiro" / "s0"), "hiro", 0, [[[1, 0], [0, 1]]], goals=HIRO_GOALS[:2])
    data = dict(np.load(os.path.join(folder, "evaluations.npz")))
    for key in ("successes", "final_xy", "subgoals_xy", "final_distance", "results"):
        data[key] = data[key][:, :3]
    np.savez(os.path.join(folder, "evaluations.npz"), **data)
    with pytest.raises(
        ValueError, match="3 episodes an evaluation in 'successes', which do not split evenly over its 2 goals"
    ) as err:
        find_runs([str(tmp_path / "g")])
    assert folder in str(err.value)
    # a Run built by hand is checked where it is split, too
    run = plotting.Run(
        folder,
        ENV,
        "hiro",
        0,
        np.array([100]),
        np.zeros(1),
        np.zeros((1, 3, 2)),
        np.zeros((1, 3, 0, 2)),
        np.zeros((1, 3), dtype=bool),
        np.array(HIRO_GOALS[:2]),
    )
    with pytest.raises(ValueError, match=f"{folder}: .*3 episodes"):
        run.success_by_goal()
    with pytest.raises(ValueError, match=f"{folder}: .*'final_xy'"):
        plotting.plot_positions([run], str(tmp_path), "final")


def test_runs_without_success_records_are_left_out_of_the_success_figures_with_a_note(grid, tmp_path, capsys, drawn):
    # a zoo-like run whose env reports no is_success: no successes in its evaluations.npz
    folder = write_run(str(grid / "other" / "sac" / "seed_0"), "sac", 0, SUCCESSES[("hiro", 0)])
    data = dict(np.load(os.path.join(folder, "evaluations.npz")))
    del data["successes"]
    np.savez(os.path.join(folder, "evaluations.npz"), **data)
    paths = plot_all([str(grid)], str(tmp_path))
    names = GRID_FIGURES
    assert sorted(paths) == sorted(str(tmp_path / n) for n in names), "the other figures are kept"
    assert not any(label.startswith("sac") for label in curves(drawn["success_rate.png"].axes[0])[0])
    err = capsys.readouterr().err
    assert "1 run(s) have no success records" in err and folder in err
    # drawn directly, such a run is refused by name rather than drawn as an empty curve
    with pytest.raises(ValueError, match="no success records in .*seed_0"):
        plot_success([r for r in find_runs([str(grid)]) if r.variant == "sac"], str(tmp_path))
    # only such runs: no success figure, the note, the rest still drawn
    only = tmp_path / "only"
    os.makedirs(only)
    os.rename(grid / "other", only / "other")
    paths = plot_all([str(only)], str(tmp_path / "out"))
    assert "success_rate.png" not in [os.path.basename(p) for p in paths] and paths
    assert "no success records" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# the movable block and the chasm (AntPush, AntFall)
PUSH, FALL = "ShiroAntPush-v0", "ShiroAntFall-v0"


def write_block_run(folder, env_id, variant, blocks, successes, steps=None):
    """A run folder of a block task: ``blocks`` (evals, episodes, 3) the final block positions."""
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"env": env_id, "variant": variant, "seed": 0}, f)
    blocks, succ = np.asarray(blocks, dtype=float), np.asarray(successes, dtype=bool)
    E, M = succ.shape
    xy = np.random.default_rng(0).uniform(-4, 4, size=(E, M, 2))
    np.savez(
        os.path.join(folder, "evaluations.npz"),
        timesteps=50_000 * np.arange(1, E + 1) if steps is None else np.asarray(steps),
        successes=succ,
        final_distance=np.full((E, M), 9.0),
        final_xy=xy,
        subgoals_xy=np.zeros((E, M, 3, 2)),
        results=np.zeros((E, M)),
        ep_lengths=np.full((E, M), 500),
        goals=np.array([[0.0, 19.0]] if env_id == PUSH else [[0.0, 27.0, 4.5]]),
        final_block_xyz=blocks,
    )
    return folder


def test_maze_geometry_of_the_block_tasks():
    push, fall = plotting.maze_geometry(PUSH), plotting.maze_geometry(FALL)
    assert push.blocks == ((-4.0, 4.0, 4.0, 12.0),) and push.chasms == () and push.block_starts == ((0.0, 8.0, 2.0),)
    assert [r.name for r in push.block_rules] == ["aside", "forward", "moved"]
    assert fall.chasms == ((-4.0, 12.0, 4.0, 20.0), (4.0, 12.0, 12.0, 20.0))
    assert np.allclose(fall.blocks, [(4.04, 4.04, 11.96, 11.96)]) and fall.block_starts == ((8.0, 8.0, 6.0),)
    assert [r.name for r in fall.block_rules] == ["fallen", "toward_chasm", "moved"]
    maze = plotting.maze_geometry("ShiroAntMaze-v0")
    assert maze.chasms == maze.blocks == maze.block_starts == maze.block_rules == ()


def test_read_progress_reads_a_gzipped_log(tmp_path):
    import gzip

    plain = tmp_path / "progress.csv"
    plain.write_text("time/total_timesteps,train/low_kl\n100,0.5\n200,\n")
    with open(plain, "rb") as f, gzip.open(tmp_path / "copy.csv.gz", "wb") as g:
        g.write(f.read())
    a, b = read_progress(str(plain)), read_progress(str(tmp_path / "copy.csv.gz"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    assert plotting.progress_path(str(tmp_path)) == str(plain)
    plain.unlink()
    (tmp_path / "copy.csv.gz").rename(tmp_path / "progress.csv.gz")
    assert plotting.progress_path(str(tmp_path)) == str(tmp_path / "progress.csv.gz")
    assert plotting.progress_path(str(tmp_path / "nowhere")) is None


def _push_blocks():
    """Three evaluations of four episodes: the block aside in 0, 2 and 3 of them, forward in 1, 1, 0."""
    start = np.array([0.0, 8.0, 2.0])
    blocks = np.tile(start, (3, 4, 1))
    blocks[1, :2, 0] += 5.0  # two aside
    blocks[2, :3, 0] -= 4.0  # three aside (to the left counts too)
    blocks[0, 3, 1] += 6.0  # one forward
    blocks[1, 3, 1] += 4.0
    return blocks


def test_block_story_figure_draws_the_shares_of_each_rule(tmp_path, drawn):
    top = tmp_path / "runs"
    succ = [[0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0]]
    write_block_run(str(top / PUSH / "hiro" / "seed_0"), PUSH, "hiro", _push_blocks(), succ)
    write_run(str(top / ENV / "hiro" / "seed_0"), "hiro", 0, SUCCESSES[("hiro", 0)])  # a point-maze run: no block
    runs = find_runs(str(top))
    run = next(r for r in runs if r.env_id == PUSH)
    measures = plotting.block_measures(run)
    assert list(measures) == ["aside", "forward", "moved"]
    assert measures["aside"].tolist() == [0.0, 0.5, 0.75]
    assert measures["forward"].tolist() == [0.25, 0.25, 0.0]
    assert measures["moved"].tolist() == [0.25, 0.75, 0.75]
    assert plotting.block_measures(next(r for r in runs if r.env_id == ENV)) == {}
    assert plotting.plot_block_story(runs, str(tmp_path)) == [str(tmp_path / f"block_{PUSH}.png")]
    fig = drawn[f"block_{PUSH}.png"]
    top_ax, block_ax = fig.axes[:2]
    primary = {ln.get_label(): ln for ln in block_ax.lines if not ln.get_label().startswith("_")}
    assert list(primary) == ["hiro (1 seed)"]
    np.testing.assert_array_equal(primary["hiro (1 seed)"].get_ydata(), [0.0, 0.5, 0.75])
    styled = {ln.get_linestyle(): ln.get_ydata().tolist() for ln in block_ax.lines if ln.get_label().startswith("_")}
    assert styled == {"--": [0.25, 0.25, 0.0], ":": [0.25, 0.75, 0.75]}
    np.testing.assert_array_equal(curves(top_ax)[0]["hiro (1 seed)"][1], [0.0, 0.25, 0.5])
    assert "aside" in block_ax.get_title()
    assert is_png(tmp_path / f"block_{PUSH}.png")


def test_final_positions_draw_the_chasm_the_block_start_and_its_final_positions(tmp_path, drawn):
    top = tmp_path / "runs"
    blocks = np.tile([8.0, 8.0, 6.0], (2, 3, 1))
    blocks[1, 0] = [8.0, 16.0, 2.0]  # fallen into the chasm in the last evaluation's first episode
    write_block_run(str(top / FALL / "hiro" / "seed_0"), FALL, "hiro", blocks, [[0, 0, 0], [1, 0, 0]])
    plotting.plot_positions(find_runs(str(top)), str(tmp_path), "final")
    ax = drawn[f"final_xy_{FALL}.png"].axes[0]
    hatched = [p for p in ax.patches if p.get_hatch() == "//"]
    assert sorted((p.get_x(), p.get_y(), p.get_width()) for p in hatched) == [(-4.0, 12.0, 8.0), (4.0, 12.0, 8.0)]
    starts = [
        p
        for p in ax.patches
        if p.get_linestyle() == "--" and not p.get_fill() and to_rgb(p.get_edgecolor()) == to_rgb("tab:red")
    ]
    assert len(starts) == 1 and np.allclose(starts[0].get_xy(), (4.04, 4.04))
    squares = [c for c in ax.collections if len(c.get_offsets()) == 3 and to_rgb(c.get_facecolor()[0]) == to_rgb("tab:red")]
    assert len(squares) == 1 and np.allclose(squares[0].get_offsets(), [[8, 16], [8, 8], [8, 8]])
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x", "y")
    legend = [t.get_text() for t in drawn[f"final_xy_{FALL}.png"].legends[0].get_texts()]
    assert {"chasm", "movable block at its start", "block at the episode's end"} <= set(legend)


def test_stage_steps_spread_over_the_shared_evaluations():
    def run(steps):
        return plotting.Run(
            "r",
            ENV,
            "hiro",
            0,
            np.asarray(steps),
            np.zeros(len(steps)),
            np.zeros((len(steps), 1, 2)),
            np.zeros((len(steps), 1, 0, 2)),
        )

    eight = 50_000 * np.arange(1, 9)
    assert plotting.stage_steps([run(eight)]) == [100_000, 200_000, 300_000, 400_000]
    assert plotting.stage_steps([run(eight), run(eight[:4])]) == [50_000, 100_000, 150_000, 200_000]
    assert plotting.stage_steps([run(eight[:2])]) == [50_000, 100_000]
    assert plotting.stage_steps([run(eight[:4]), run(eight[4:])]) == []


def test_position_stages_figure_a_row_per_variant_and_a_column_per_stage(tmp_path, drawn):
    top = tmp_path / "runs"
    blocks = np.tile([0.0, 8.0, 2.0], (8, 4, 1))
    blocks[5:, 0, 0] = 6.0
    succ = np.zeros((8, 4))
    for variant in ("hiro", "shiro-hl-learned"):
        write_block_run(str(top / PUSH / variant / "seed_0"), PUSH, variant, blocks, succ)
    assert plotting.plot_position_stages(find_runs(str(top)), str(tmp_path)) == [str(tmp_path / f"stages_{PUSH}.png")]
    fig = drawn[f"stages_{PUSH}.png"]
    titles = [ax.get_title() for ax in fig.axes]
    assert len(titles) == 8
    assert titles[0] == "hiro (1 seed)\nat 100k steps" and titles[7] == "shiro-hl-learned (1 seed)\nat 400k steps"
    # the last stage (400k, the 8th evaluation) has the block aside in its first episode
    last = fig.axes[3]
    squares = [c for c in last.collections if len(c.get_facecolor()) and to_rgb(c.get_facecolor()[0]) == to_rgb("tab:red")]
    assert len(squares) == 1 and np.allclose(squares[0].get_offsets(), [[6, 8], [0, 8], [0, 8], [0, 8]])
    assert plotting.plot_position_stages([], str(tmp_path)) == []
