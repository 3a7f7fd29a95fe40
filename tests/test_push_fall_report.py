"""The AntPush / AntFall report from run folders: first success, success at the check steps, the block's measures,
the last logged temperatures and KL, the protocol's reading of one seed, and refusals."""

from __future__ import annotations

import csv
import gzip
import json
import os

import numpy as np
import pytest

from benchmarks import push_fall_report as report
from sb3_shiro.plotting import maze_geometry
from sb3_shiro.stats import TimeToEvent
from tests.test_antmaze_seeds_report import write_run, write_seed0
from tests.test_plotting import FALL, PUSH, write_block_run


def write_progress(folder, rows, keys=("time/total_timesteps", "train/high_ent_coef", "train/low_kl", "time/time_elapsed")):
    with gzip.open(os.path.join(folder, "progress.csv.gz"), "wt", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        w.writerows(rows)


def push_run(top, variant, first_success_eval, aside_from, evals=24):
    """A 50k-grid AntPush run of 10 episodes an evaluation: success 0.6 from evaluation ``first_success_eval`` on
    (0.1 the one before), the block aside in 5 episodes from evaluation ``aside_from`` on."""
    succ = np.zeros((evals, 10), dtype=bool)
    succ[first_success_eval - 1, 0] = True
    succ[first_success_eval:, :6] = True
    blocks = np.tile([0.0, 8.0, 2.0], (evals, 10, 1))
    blocks[aside_from:, :5, 0] = 5.0
    folder = write_block_run(str(top / PUSH / variant / "seed_0"), PUSH, variant, blocks, succ)
    # 1000 s per 50k steps, the clock back at 0 where the run resumed (after the 12th row): 2 x 12000 s at 24 rows
    elapsed = [1000 * (k if k <= 12 else k - 12) for k in range(1, evals + 1)]
    write_progress(folder, [[50_000 * k, 1.0 / k, 0.1 * k, elapsed[k - 1]] for k in range(1, evals + 1)])
    return folder


def test_report_of_two_push_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no default folder (the ablation's, the five-seed study's) exists here
    top = tmp_path / "push_fall"
    push_run(top, "hiro", 10, 12)
    push_run(top, "shiro-hl-learned", 6, 8)
    report.main(["--runs", str(top)])
    out = capsys.readouterr().out
    assert out == (top / "report.md").read_text()
    # hiro: first success (0.1) at the 10th evaluation, 500k; >= 0.5 at the 11th, 550k; success 0.6 at 1M
    first_table = [line for line in out.splitlines() if "running, 1,200,000 of 3,000,000" in line]
    assert first_table[0] == (
        "| hiro | 0 | running, 1,200,000 of 3,000,000 (provisional) | 6.7 h (50 steps/s) | 500k | 550k | 0.60 | - | - "
        "| 0.60 at 1.2M |"
    )
    assert first_table[1].startswith(
        "| shiro-hl-learned | 0 | running, 1,200,000 of 3,000,000 (provisional) | 6.7 h (50 steps/s) | 300k | 350k |"
    )
    assert "| hiro | 0 | aside | 650k | 12 of 24 | 0.50 | 0.50 | - | - | 0.50 at 1.2M |" in out
    assert "| hiro | 0 | forward | not by 1.2M | 0 of 24 | 0.00 | 0.00 | - | - | 0.00 at 1.2M |" in out
    # the last logged value at or before 1M: the 20th row (1 / 20, 0.1 * 20); none logged for the low temperature
    assert "| hiro | 0 | high temperature (`train/high_ent_coef`) | 0.05 | - | - |" in out
    assert "| hiro | 0 | low temperature (`train/low_ent_coef`) | - | - | - |" in out
    assert "| hiro | 0 | low KL (`train/low_kl`) | 2 | - | - |" in out
    assert "**SHIRO first so far (provisional: a run is short of its budget)** (hiro 550k, shiro-hl-learned 350k)" in out
    assert "## ShiroAntFall-v0\n\nNo evaluation yet (no run has reached its first)." in out
    assert "| HIRO paper (Nachum et al. 2018), Fig. 3 / Table 1 |" in out


def test_where_the_episodes_ended_per_window(tmp_path):
    top = tmp_path / "push_fall"
    folder = push_run(top, "hiro", 10, 12)  # 24 evaluations, 50k to 1.2M; the block at x 5 in 5 episodes from the 13th
    path = os.path.join(folder, "evaluations.npz")
    data = dict(np.load(path))
    distance = np.full((24, 10), 9.0)
    distance[3, 2] = 4.5  # 200k: one close episode
    distance[15] = 12.0  # 800k: a far evaluation
    xy = np.zeros((24, 10, 2))
    xy[..., 0] = np.arange(24)[:, None]
    xy[..., 1] = 10.0
    blocks = data["final_block_xyz"]
    blocks[21, 0] = [0.0, 11.5, 1.0]  # 1.1M: pushed 3.5 forward and sunk 1
    np.savez(path, **{**data, "final_distance": distance, "final_xy": xy, "final_block_xyz": blocks})
    (log,) = report.load_runs(str(top))
    assert report.ending_rows(log) == [
        ["hiro", "0", "50k-500k (10)", "8.55-9.00", "4.50", "0.0 to 9.0", "10.0 to 10.0", "0.00", "0.00", "0.00"],
        ["hiro", "0", "550k-1M (10)", "9.00-12.00", "9.00", "10.0 to 19.0", "10.0 to 10.0", "5.00", "0.00", "0.00"],
        ["hiro", "0", "1.05M-1.2M (4)", "9.00-9.00", "9.00", "20.0 to 23.0", "10.0 to 10.0", "5.00", "3.50", "-1.00"],
    ]
    lines = report.ending_lines([log])
    assert lines[3].startswith("| arm | seed | evaluations (count) | mean final distance | closest episode |")
    assert lines[3].endswith("| block: max abs dx | block: max dy | block: min dz |")
    assert lines[5] == "| hiro | 0 | 50k-500k (10) | 8.55-9.00 | 4.50 | 0.0 to 9.0 | 10.0 to 10.0 | 0.00 | 0.00 | 0.00 |"


def test_where_the_high_level_aimed_per_window(tmp_path):
    top = tmp_path / "push_fall"
    folder = push_run(top, "hiro", 10, 12)  # 24 evaluations of 10 episodes, 3 subgoals an episode
    path = os.path.join(folder, "evaluations.npz")
    data = dict(np.load(path))
    subgoals = np.zeros((24, 10, 3, 2))
    subgoals[:10] = [0.0, 19.0]  # 50k-500k: on the goal
    subgoals[10:20, :5] = [-8.0, 0.0]  # 550k-1M: half left of the block (20.62 from the goal) ...
    subgoals[10:20, 5:] = [0.0, 8.0]  # ... half on its start (11 from the goal)
    subgoals[20:] = [-16.0, 0.0]  # 1.05M-1.2M: in the wall left of the start cell (24.84 from the goal) ...
    subgoals[20:, :, 2] = np.nan  # ... where the episodes' third decisions are padding
    np.savez(path, **{**data, "subgoals_xy": subgoals})
    (log,) = report.load_runs(str(top))
    assert report.aim_rows(log) == [
        ["hiro", "0", "50k-500k (10)", "300", "1.00", "0.00", "0.00", "0.00", "0.0"],
        ["hiro", "0", "550k-1M (10)", "300", "0.00", "0.00", "0.50", "0.50", "15.8"],
        ["hiro", "0", "1.05M-1.2M (4)", "80", "0.00", "1.00", "0.00", "0.00", "24.8"],
    ]
    lines = report.aim_lines(PUSH, [log])
    assert lines[3] == (
        "| arm | seed | evaluations (count) | subgoals | within 5 of the goal (x, y) | in a wall | on the block's start "
        "| left of the block | median distance to the goal |"
    )
    assert report.aim_lines(PUSH, []) == []


def test_where_the_high_level_aimed_on_antfall_counts_the_chasm(tmp_path):
    blocks = np.tile([8.0, 8.0, 6.0], (2, 10, 1))
    folder = write_block_run(str(tmp_path / "push_fall" / FALL / "hiro" / "seed_0"), FALL, "hiro", blocks, np.zeros((2, 10)))
    path = os.path.join(folder, "evaluations.npz")
    data = dict(np.load(path))
    subgoals = np.zeros((2, 10, 3, 2))
    subgoals[:, :, :2] = [0.0, 16.0]  # in the chasm's left cell, 11 from the goal's x, y (0, 27) ...
    subgoals[:, :, 2] = [8.0, 8.0]  # ... and on the block's start, 20.62 from it
    np.savez(path, **{**data, "subgoals_xy": subgoals})
    (log,) = report.load_runs(str(tmp_path / "push_fall"))
    assert report.aim_rows(log) == [["hiro", "0", "50k-100k (2)", "60", "0.00", "0.00", "0.67", "0.33", "11.0"]]
    assert report.aim_lines(FALL, [log])[3] == (
        "| arm | seed | evaluations (count) | subgoals | within 5 of the goal (x, y) | in a wall | in the chasm "
        "| on the block's start | median distance to the goal |"
    )


def test_antpush_aim_region_is_the_free_way_left_of_the_block():
    geometry = maze_geometry(PUSH)
    x0, y0, x1, y1 = report.AIM_REGIONS[PUSH][1]
    (block,) = geometry.blocks
    assert x1 == block[0] and y1 == block[3]  # it ends at the block's left edge and the corridor row's floor
    grid = np.stack(np.meshgrid(np.linspace(x0 + 0.1, x1 - 0.1, 9), np.linspace(y0 + 0.1, y1 - 0.1, 9)), -1)
    assert not report._inside(grid.reshape(-1, 2), geometry.walls).any()  # free floor throughout
    outside = np.array([[x0 - 0.5, (y0 + y1) / 2], [(x0 + x1) / 2, y0 - 0.5], [(x0 + x1) / 2, y1 + 0.5]])
    assert report._inside(outside, geometry.walls).all()  # walled on the left, below and above


def test_report_refuses_evaluations_without_final_distance(tmp_path):
    top = tmp_path / "push_fall"
    folder = push_run(top, "hiro", 10, 12)
    path = os.path.join(folder, "evaluations.npz")
    data = dict(np.load(path))
    del data["final_distance"]
    np.savez(path, **data)
    with pytest.raises(SystemExit, match="evaluations.npz has no final_distance"):
        report.load_runs(str(top))


@pytest.mark.parametrize(
    "hiro, shiro, finished, expected",
    [
        (TimeToEvent(600_000, True), TimeToEvent(550_000, True), True, "SHIRO first"),
        (TimeToEvent(600_000, True), TimeToEvent(600_000, True), True, "no order"),
        (TimeToEvent(3_000_000, False), TimeToEvent(2_000_000, True), True, "SHIRO first"),
        (TimeToEvent(1_000_000, True), TimeToEvent(3_000_000, False), True, "HIRO first"),
        (TimeToEvent(3_000_000, False), TimeToEvent(3_000_000, False), True, "no order"),
        (TimeToEvent(600_000, True), TimeToEvent(500_000, True), False, "SHIRO first so far (provisional"),
    ],
)
def test_the_protocol_reading_of_one_seed(hiro, shiro, finished, expected):
    assert report.order_text(hiro, shiro, finished).startswith(expected)


def test_last_logged_is_none_before_the_run_gets_there():
    progress = {"time/total_timesteps": np.array([100.0, np.nan, 200.0]), "k": np.array([1.0, 5.0, np.nan])}
    assert report.last_logged(progress, "k", 150) == 1.0
    assert report.last_logged(progress, "k", 200) == 1.0, "the last finite value at or before the step"
    assert report.last_logged(progress, "k", 300) is None, "the run has not reached the step"
    assert report.last_logged(progress, "other", 100) is None


def test_time_running_sums_each_process_of_the_run(tmp_path):
    push_run(tmp_path / "push_fall", "hiro", 10, 12)
    (log,) = report.load_runs(str(tmp_path / "push_fall"))
    steps = np.array([100_000.0, 200_000.0, np.nan, 300_000.0])
    elapsed = np.array([900.0, 1800.0, np.nan, 600.0])  # 1800 s, then 600 s after the resume: 300k steps in 2400 s
    resumed = report.RunLog(log.run, {"time/total_timesteps": steps, "time/time_elapsed": elapsed}, False)
    assert report.running_text(resumed) == "0.7 h (125 steps/s)"
    assert report.running_text(report.RunLog(log.run, {"time/total_timesteps": steps}, False)) == "-"


def test_report_refuses_a_folder_of_another_env(tmp_path):
    folder = tmp_path / "runs" / "x"
    os.makedirs(folder)
    (folder / "config.json").write_text(json.dumps({"env": "Pendulum-v1", "variant": "sac", "seed": 0}))
    np.savez(folder / "evaluations.npz", timesteps=np.array([1]))
    with pytest.raises(SystemExit, match="is a run of 'Pendulum-v1', not of ShiroAntPush-v0, ShiroAntFall-v0"):
        report.main(["--runs", str(tmp_path / "runs")])


def ablation_study(tmp_path):
    """The ablation's two runs (shiro-bl-learned finished, success 1 on (0, 16) from 450k; shiro-hl running at
    700k, never) and a five-seed study (hiro at 1M on every seed, shiro-hl-learned at 400k): the arguments."""
    maze = tmp_path / "antmaze_ablation" / "ShiroAntMaze-v0"
    finished = write_run(maze, "shiro-bl-learned", 0, [None, None, 450_000])
    open(os.path.join(finished, "done.json"), "w").write("{}")
    # 30 rows, 50k to 1.5M, 300 s each: the low temperature 0.1 / k, the high one 1 / k
    keys = ("time/total_timesteps", "train/high_ent_coef", "train/low_ent_coef", "time/time_elapsed")
    write_progress(finished, [[50_000 * k, 1.0 / k, 0.1 / k, 300 * k] for k in range(1, 31)], keys)
    write_run(maze, "shiro-hl", 0, [None, None, None], last_step=700_000)
    for seed in (1, 2, 3, 4):
        write_run(tmp_path / "seeds", "hiro", seed, [1_000_000] * 3)
        write_run(tmp_path / "seeds", "shiro-hl-learned", seed, [400_000] * 3)
    seed0 = write_seed0(tmp_path / "seed0.csv", {"hiro": 1_000_000, "shiro-hl-learned": 400_000})
    push_run(tmp_path / "push_fall", "hiro", 10, 12)
    return ["--runs", str(tmp_path / "push_fall"), "--ablation", str(tmp_path / "antmaze_ablation"),
            "--seeds-runs", str(tmp_path / "seeds"), "--seed0", str(seed0)]  # fmt: skip


def test_ablation_table_on_the_primary_goal_beside_the_five_seed_study(tmp_path, capsys):
    report.main(ablation_study(tmp_path))
    out = capsys.readouterr().out
    section = out[out.index("## ShiroAntMaze-v0: the ablation's seed 0") :].splitlines()
    assert section[2] == (
        "| arm | seed | state | time running | first success > 0 | first success >= 0.5 | success at 500k "
        "| success at 1M | success at 1.5M |"
    )
    # only (0, 16), the third goal, counts: the other two are never reached; 1.5M steps in 9000 s
    assert section[4] == "| shiro-bl-learned | 0 | finished | 2.5 h (167 steps/s) | 450k | 450k | 1.00 | 1.00 | 1.00 |"
    assert section[5] == (
        "| shiro-hl | 0 | running, 700,000 of 1,500,000 (provisional) | - | not by 700k | not by 700k | 0.00 | - | - |"
    )
    # the last logged value at or before 500k (the 10th row), 1M (20th) and 1.5M (30th); shiro-hl logged none
    assert "| shiro-bl-learned | 0 | high temperature (`train/high_ent_coef`) | 0.1 | 0.05 | 0.0333 |" in section
    assert "| shiro-bl-learned | 0 | low temperature (`train/low_ent_coef`) | 0.01 | 0.005 | 0.00333 |" in section
    assert "| shiro-hl | 0 | low KL (`train/low_kl`) | - | - | - |" in section
    beside = section.index("Beside the five-seed study (first success >= 0.5 on (0, 16), per seed 0-4):")
    assert section[beside + 2 : beside + 4] == [
        "- hiro: 1M, 1M, 1M, 1M, 1M",
        "- shiro-hl-learned: 400k, 400k, 400k, 400k, 400k",
    ]


def test_ablation_folder_before_its_first_evaluation(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    push_run(tmp_path / "push_fall", "hiro", 10, 12)
    started = tmp_path / "antmaze_ablation" / "ShiroAntMaze-v0" / "shiro-hl" / "seed_0"
    os.makedirs(started)
    (started / "config.json").write_text(json.dumps({"env": "ShiroAntMaze-v0", "variant": "shiro-hl", "seed": 0}))
    report.main(["--runs", str(tmp_path / "push_fall"), "--ablation", str(tmp_path / "antmaze_ablation")])
    out = capsys.readouterr().out
    assert "the five-seed study's primary goal)\n\nNo evaluation yet (no run has reached its first)." in out
    assert "Beside the five-seed study" not in out  # no study given, and none at the default paths here


def test_ablation_runs_are_antmaze_runs_on_the_primary_goal(tmp_path):
    argv = ablation_study(tmp_path)
    maze = tmp_path / "antmaze_ablation" / "ShiroAntMaze-v0"
    other = write_run(maze, "shiro-bl", 0, [None, None], goals=((16.0, 0.0), (16.0, 16.0)))
    with pytest.raises(SystemExit, match=r"shiro-bl/seed_0 was not evaluated on \(0.0, 16.0\)"):
        report.main(argv)
    os.remove(os.path.join(other, "evaluations.npz"))
    write_block_run(str(maze / "push"), PUSH, "hiro", np.zeros((2, 10, 3)), np.zeros((2, 10)))
    with pytest.raises(SystemExit, match="--ablation: .*push is a run of 'ShiroAntPush-v0', not of ShiroAntMaze-v0"):
        report.main(argv)


def test_an_antmaze_run_among_the_task_runs_is_refused(tmp_path):
    argv = ablation_study(tmp_path)
    write_run(tmp_path / "push_fall", "shiro-hl", 1, [None, None, None])
    with pytest.raises(SystemExit, match="--runs: .*is a run of 'ShiroAntMaze-v0', not of ShiroAntPush-v0"):
        report.main(argv)


@pytest.mark.parametrize(
    "drop, replace, message",
    [
        ((), ("--ablation", "no/such"), "argument --ablation: 'no/such' is not a folder"),
        ((), ("--seeds-runs", "no/such"), "argument --seeds-runs: 'no/such' is not a folder"),
        ((), ("--seed0", "no/such.csv"), "argument --seed0: 'no/such.csv' is not a file"),
        (("--seed0",), (), "--seeds-runs and --seed0 go together"),
        (("--seeds-runs",), (), "--seeds-runs and --seed0 go together"),
    ],
)
def test_report_options_given_must_exist_and_the_study_needs_both(tmp_path, capsys, drop, replace, message):
    argv = ablation_study(tmp_path)
    for flag in drop:
        i = argv.index(flag)
        del argv[i : i + 2]
    if replace:
        argv[argv.index(replace[0]) + 1] = replace[1]
    with pytest.raises(SystemExit):
        report.main(argv)
    assert message in capsys.readouterr().err


def test_ant_in_the_chasm_from_its_xy_and_the_3d_distance(tmp_path):
    """AntFall logs no z: an ant over the chasm is in it where the 3-D distance leaves more than 2 of z below the
    goal's 4.5 (on the chasm's floor, z 0.6), not where it stands on the fallen block (z 4.6), nor off the chasm."""
    blocks = np.tile([8.0, 8.0, 6.0], (2, 10, 1))
    folder = write_block_run(str(tmp_path / "push_fall" / FALL / "hiro" / "seed_0"), FALL, "hiro", blocks, np.zeros((2, 10)))
    path = os.path.join(folder, "evaluations.npz")
    data = dict(np.load(path))
    xy = np.tile([0.0, 8.0], (2, 10, 1))  # on the raised floor before the chasm, z 4.6
    z = np.full((2, 10), 4.6)
    xy[0, :4], z[0, :4] = [0.0, 15.0], 0.6  # the first evaluation: 4 episodes in the chasm ...
    xy[0, 4], z[0, 4] = [8.0, 16.0], 4.6  # ... one on the fallen block (over the chasm, at floor height)
    xy[1, :1], z[1, :1] = [2.0, 14.0], 0.6  # the second: 1 in the chasm
    distance = np.sqrt(((xy - [0.0, 27.0]) ** 2).sum(-1) + (z - 4.5) ** 2)
    np.savez(path, **{**data, "final_xy": xy, "final_distance": distance})
    (log,) = report.load_runs(str(tmp_path / "push_fall"))
    expected = np.zeros((2, 10), dtype=bool)
    expected[0, :4] = expected[1, 0] = True
    assert (report.in_chasm(log.run) == expected).all()
    assert report.ending_rows(log)[0][-1] == "0.25"  # 5 of the window's 20 episodes
    lines = report.ending_lines([log])
    assert lines[3].endswith("| block: min dz | ant in the chasm |")
    assert "the share of them that ended with the ant in the chasm" in lines[1]


def test_ant_in_the_chasm_reads_each_episodes_own_goal(tmp_path):
    """Episodes are goal-major: with two goals of 5 episodes each, the second five are measured from the second goal
    (an ant on the chasm's floor at z 0.6 counts against either; one at z 4.6 against neither)."""
    blocks = np.tile([8.0, 8.0, 6.0], (1, 10, 1))
    folder = write_block_run(str(tmp_path / "push_fall" / FALL / "hiro" / "seed_0"), FALL, "hiro", blocks, np.zeros((1, 10)))
    path = os.path.join(folder, "evaluations.npz")
    data = dict(np.load(path))
    goals = np.array([[0.0, 27.0, 4.5], [8.0, 24.0, 4.5]])
    xy = np.tile([2.0, 15.0], (1, 10, 1))  # all over the chasm
    z = np.array([[0.6, 4.6, 0.6, 4.6, 4.6, 0.6, 0.6, 4.6, 4.6, 4.6]])
    goal_xy = np.repeat(goals[:, :2], 5, axis=0)
    distance = np.sqrt(((xy - goal_xy) ** 2).sum(-1) + (z - 4.5) ** 2)
    np.savez(path, **{**data, "goals": goals, "final_xy": xy, "final_distance": distance})
    (log,) = report.load_runs(str(tmp_path / "push_fall"))
    assert report.in_chasm(log.run).tolist() == [(z < 2.0)[0].tolist()]
    del data["goals"]
    np.savez(path, **{**data, "final_xy": xy, "final_distance": distance})
    (log,) = report.load_runs(str(tmp_path / "push_fall"))
    with pytest.raises(SystemExit, match="records no goals, which the chasm's count needs"):
        report.in_chasm(log.run)
