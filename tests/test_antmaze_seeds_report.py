"""The five-seed AntMaze study's report: loading the logs by the protocol, the verdict's rules, the output files."""

import csv
import json
import os

import numpy as np
import pytest

from benchmarks import antmaze_seeds_report as rep
from sb3_shiro.stats import MedianRatio

EPISODES = 10


def write_run(root, arm, seed, first_half, last_step=rep.HORIZON, every=rep.EVAL_EVERY, goals=rep.GOALS):
    """A run folder as the pinned ``sb3-shiro train`` writes it: success on goal j turns on (all 10 episodes)
    from step ``first_half[j]`` (None: never); episodes goal-major."""
    path = os.path.join(root, arm, f"seed_{seed}")
    os.makedirs(path)
    steps = np.arange(every, last_step + 1, every)
    successes = np.zeros((len(steps), len(goals) * EPISODES), dtype=bool)
    for j, start in enumerate(first_half):
        if start is not None:
            successes[steps >= start, j * EPISODES : (j + 1) * EPISODES] = True
    distance = np.where(successes, 2.0, 12.0)
    np.savez(
        os.path.join(path, "evaluations.npz"),
        timesteps=steps,
        successes=successes,
        final_distance=distance,
        goals=np.array(goals),
    )
    with open(os.path.join(path, "config.json"), "w") as f:
        json.dump(dict(env="ShiroAntMaze-v0", variant=arm, seed=seed, sb3_shiro_commit="458342e"), f)
    return path


def write_seed0(path, steps_by_arm, last_step=2_000_000):
    """A CSV of seed 0 in ``antmaze_long.csv``'s format, success 1 on every goal from the given step."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=rep.FIELDS)
        w.writeheader()
        for arm, start in steps_by_arm.items():
            for step in range(50_000, last_step + 1, 50_000):
                for gx, gy in rep.GOALS:
                    w.writerow(
                        dict(
                            variant=arm,
                            seed=0,
                            step=step,
                            goal_x=gx,
                            goal_y=gy,
                            success=1.0 if step >= start else 0.0,
                            final_distance=1.0,
                        )
                    )
    return path


@pytest.fixture
def study(tmp_path):
    """A complete study: hiro reaches every goal at 1M on every seed, shiro-hl-learned at 400k."""
    runs = tmp_path / "runs"
    for seed in (1, 2, 3, 4):
        write_run(runs, "hiro", seed, [1_000_000] * 3)
        write_run(runs, "shiro-hl-learned", seed, [400_000] * 3)
    seed0 = write_seed0(tmp_path / "seed0.csv", {"hiro": 1_000_000, "shiro-hl-learned": 400_000})
    return str(runs), str(seed0)


def test_load_study_reads_folders_and_the_seed0_csv_cut_at_the_horizon(study):
    runs = rep.load_study(*study)
    assert [(r.arm, r.seed) for r in runs] == [(a, s) for a in rep.ARMS for s in rep.SEEDS]
    assert all(r.last_step == rep.HORIZON and len(r.steps) == 30 for r in runs)  # seed 0's 2M rows cut at 1.5M
    primary = [r.time_to(*rep.PRIMARY) for r in runs]
    assert {(r.arm, t.time, t.observed) for r, t in zip(runs, primary)} == {
        ("hiro", 1_000_000.0, True),
        ("shiro-hl-learned", 400_000.0, True),
    }
    assert rep.is_complete(runs)


def test_a_run_off_the_protocols_grid_or_goals_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not every 50,000 steps"):
        rep.load_run_folder(write_run(tmp_path, "hiro", 1, [None] * 3, every=40_000))
    with pytest.raises(ValueError, match="evaluation goals"):
        rep.load_run_folder(write_run(tmp_path, "hiro", 2, [None] * 3, goals=((0.0, 16.0), (16.0, 0.0), (16.0, 16.0))))
    with pytest.raises(FileNotFoundError, match="config.json"):
        rep.load_run_folder(str(tmp_path))


def test_the_same_seed_twice_is_refused(study, tmp_path):
    runs_dir, seed0 = study
    write_run(runs_dir, "hiro", 0, [None] * 3)  # seed 0 is already the CSV's
    with pytest.raises(ValueError, match="hiro seed 0 twice"):
        rep.load_study(runs_dir, seed0)


def test_a_csv_evaluation_missing_a_goal_is_refused(tmp_path):
    path = write_seed0(tmp_path / "s0.csv", {"hiro": 100_000})
    rows = open(path).read().splitlines()
    with open(path, "w") as f:
        f.write("\n".join(rows[:-1]) + "\n")  # the last evaluation loses one goal
    with pytest.raises(ValueError, match="has goals"):
        rep.load_csv_runs(str(path))


@pytest.mark.parametrize(
    "estimate, low, high, word",
    [(2.5, 1.4, 3.0, "supported"), (1.5, 1.1, 2.5, "not 2-4x"), (2.5, 0.8, 3.0, "not shown"), (0.5, 0.3, 0.9, "contradicted")],
)
def test_verdict_follows_the_protocols_rules(estimate, low, high, word):
    assert word in rep.verdict(MedianRatio(estimate, low, high, 1.0, 1.0))


def test_report_of_a_complete_study_gives_the_ratio_and_the_verdict(study):
    runs = rep.load_study(*study)
    lines = "\n".join(rep.report_lines(runs, rep.aggregates(runs, reps=50), reps=200))
    assert "(final)" in lines and "PROVISIONAL" not in lines
    assert "R = median(hiro) / median(shiro-hl-learned) = 2.50 [2.50, 2.50]" in lines
    assert "supported (R >= 2, interval above 1)" in lines
    # at 500k shiro-hl-learned succeeds everywhere and hiro nowhere: P(improvement) = 1, at 1.5M both: 0.5
    assert "| 0.5M | 0.00 [0.00, 0.00] (n=5) | 1.00 [1.00, 1.00] (n=5) | 1.00 [1.00, 1.00] |" in lines
    assert "| 1.5M | 1.00 [1.00, 1.00] (n=5) | 1.00 [1.00, 1.00] (n=5) | 0.50 [0.50, 0.50] |" in lines
    # area under the curve: success from 1M is 11 of 30 evaluations for hiro, from 400k 23 of 30 for shiro
    assert f"| hiro | 5 | {11 / 30:.2f} ({11 / 30:.2f}-{11 / 30:.2f})" in lines
    assert f"| shiro-hl-learned | 5 | {23 / 30:.2f}" in lines


def test_a_run_still_going_is_censored_where_it_stands_and_the_verdict_is_provisional(study):
    runs_dir, seed0 = study
    path = os.path.join(runs_dir, "hiro", "seed_4")
    for name in os.listdir(path):
        os.remove(os.path.join(path, name))
    os.rmdir(path)
    write_run(runs_dir, "hiro", 4, [None] * 3, last_step=700_000)  # not reached by 700k: censored there
    runs = rep.load_study(runs_dir, seed0)
    assert not rep.is_complete(runs)
    (late,) = [r for r in runs if (r.arm, r.seed) == ("hiro", 4)]
    assert late.time_to(*rep.PRIMARY).observed is False and late.time_to(*rep.PRIMARY).time == 700_000
    lines = "\n".join(rep.report_lines(runs, rep.aggregates(runs, reps=50), reps=200))
    assert "PROVISIONAL" in lines and "(provisional)" in lines
    assert "| 1M | 1.00 [1.00, 1.00] (n=4) |" in lines  # the IQM at 1M counts the runs evaluated there


def test_main_writes_the_csv_the_report_and_the_figures(study, tmp_path, monkeypatch):
    runs_dir, seed0 = study
    out = tmp_path / "out"
    monkeypatch.setattr("sys.argv", ["report", "--runs", runs_dir, "--seed0", seed0, "--out", str(out), "--reps", "50"])
    rep.main()
    with open(out / "antmaze_seeds.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 10 * 30 * 3 and set(rows[0]) == set(rep.FIELDS)
    assert max(int(r["step"]) for r in rows) == rep.HORIZON
    for name in ("report.md", "success_by_goal.png", "kaplan_meier.png", "aggregates.png"):
        assert (out / name).stat().st_size > 0
