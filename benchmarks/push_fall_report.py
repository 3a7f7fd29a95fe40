"""AntPush and AntFall, first runs (and the AntMaze ablation's seed 0): every measure of the protocol
(``docs/results/push_fall/PROTOCOL.md``) from the committed logs alone, as tables.

    python -m benchmarks.push_fall_report [--runs docs/results/push_fall] [--ablation docs/results/antmaze_ablation]

``--runs`` and ``--ablation`` hold ``ENV/VARIANT/seed_N/`` folders with ``config.json``, ``evaluations.npz`` and
``progress.csv.gz``, as ``benchmarks/long_runs.sh push_fall collect docs/results`` copies them. A run still going
counts with the evaluations it has: a threshold it has not reached is "not by" its last evaluation, a step it has
not reached is "-", and every reading is marked provisional until its run reaches its budget. ``--ablation``,
``--seeds-runs`` and ``--seed0`` default to the committed folders where those exist; one given must exist, and a
run of another env (or an ablation run not evaluated on (0, 16)) is refused, not left out. Writes
``--runs/report.md`` (what it prints). The figures are ``sb3-shiro plot``'s (``block_ENV.png``, ``stages_ENV.png``,
...): ``sb3-shiro plot docs/results/push_fall --out docs/results/push_fall/figures``.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass

import numpy as np

from benchmarks.antmaze_seeds_report import load_study
from sb3_shiro.common.arguments import existing_dir, existing_file
from sb3_shiro.common.run_files import CONFIG_FILE, DONE_FILE, EVALUATIONS_FILE
from sb3_shiro.plotting import block_measures, find_runs, maze_geometry, progress_path, read_progress
from sb3_shiro.plotting.run_logs import Run, episodes_per_goal
from sb3_shiro.stats import TimeToEvent, first_reach

TASKS = ("ShiroAntPush-v0", "ShiroAntFall-v0")
ABLATION_ENV = "ShiroAntMaze-v0"
ARMS = ("hiro", "shiro-hl-learned")
#: The protocol's budgets: 3M steps on AntPush and AntFall, 1.5M for the AntMaze ablation.
BUDGET = {"ShiroAntPush-v0": 3_000_000, "ShiroAntFall-v0": 3_000_000, ABLATION_ENV: 1_500_000}
CHECK_STEPS = {"ShiroAntPush-v0": (1_000_000, 2_000_000, 3_000_000), "ShiroAntFall-v0": (1_000_000, 2_000_000, 3_000_000)}
ABLATION_STEPS = (500_000, 1_000_000, 1_500_000)
EVAL_EVERY = 50_000
#: The ablation's primary goal (the five-seed study's): (0, 16), the third of HIRO's evaluation goals.
ABLATION_GOAL = (0.0, 16.0)
#: Where the episodes ended is summed up per window of this many steps of evaluations.
WINDOW = 500_000
#: A task's own region of the aim table (where the high level put its subgoals): its name, its rectangle
#: (x_min, y_min, x_max, y_max) and what it means. AntPush's: the free cells left of the block's start, the way
#: around the block from which it is pushed aside (+x) rather than forward into the goal corridor.
AIM_REGIONS = {
    "ShiroAntPush-v0": (
        "left of the block",
        (-12.0, -4.0, -4.0, 12.0),
        "x in [-12, -4], y in [-4, 12]: the way around the block",
    )
}
LOGGED = (("train/high_ent_coef", "high temperature"), ("train/low_ent_coef", "low temperature"), ("train/low_kl", "low KL"))

#: The published figures these runs are set beside, with their sources.
PUBLISHED = (
    (
        "HIRO paper (Nachum et al. 2018), Fig. 3 / Table 1",
        "first leaves 0 near 0.75M; ~0.38 at 2M; 0.92 at 10M",
        "0.66 at 10M",
    ),
    ("SHIRO's authors' PFRL HIRO (hiro_pytorch issue #2)", "starts learning near 8M", "starts learning near 8M"),
    ("h-baselines (issue #226)", "solved in 3-4 of 10 seeds", "-"),
    ("rl_hiro (issue #1)", "solved in about half of its runs", "never solved"),
)


@dataclass(frozen=True)
class RunLog:
    """One run's committed logs: its evaluations (``Run``, as the figures read them), ``progress.csv`` columns and
    whether it is finished (``done.json``)."""

    run: Run
    progress: dict[str, np.ndarray]
    done: bool

    @property
    def budget(self) -> int:
        return BUDGET[self.run.env_id]

    @property
    def steps_reached(self) -> int:
        steps = self.progress.get("time/total_timesteps", np.zeros(0))
        steps = steps[np.isfinite(steps)]
        return int(steps.max()) if steps.size else int(self.run.timesteps[-1])


def load_runs(folder: str) -> list[RunLog]:
    """Every run folder under ``folder`` (``config.json`` + ``evaluations.npz``), with its progress log."""
    logs = []
    for run in find_runs(folder):
        path = progress_path(run.path)
        progress = read_progress(path) if path else {}
        if run.final_distance is None:
            raise SystemExit(f"{run.path}: its {EVALUATIONS_FILE} has no final_distance")
        logs.append(RunLog(run, progress, os.path.exists(os.path.join(run.path, DONE_FILE))))
    return logs


def short(step: float) -> str:
    """A step count as the tables write it: ``750k``, ``1.5M``."""
    return f"{step / 1e6:g}M" if step >= 1e6 else f"{step / 1e3:g}k"


def time_text(event: TimeToEvent) -> str:
    return short(event.time) if event.observed else f"not by {short(event.time)}"


def success_of(run: Run, goal: tuple[float, ...] | None = None) -> np.ndarray:
    """Success rate per evaluation, on one goal of a multi-goal evaluation (``goal``) or over all episodes."""
    if goal is None:
        return run.success_rate
    goals = [tuple(float(v) for v in g[: len(goal)]) for g in run.goals]
    return run.success_by_goal()[:, goals.index(goal)]


def at(steps: np.ndarray, values: np.ndarray, step: int) -> float | None:
    """The value of the evaluation at ``step``; None where there is none (the run has not got there)."""
    hit = np.flatnonzero(steps == step)
    return float(values[hit[0]]) if hit.size else None


def last_logged(progress: dict[str, np.ndarray], key: str, step: int) -> float | None:
    """The last finite value of ``key`` logged at or before ``step``; None where none is (or the run is short of it)."""
    steps = progress.get("time/total_timesteps")
    if steps is None or key not in progress:
        return None
    ok = np.isfinite(steps) & np.isfinite(progress[key]) & (steps <= step)
    if not ok.any() or np.nanmax(steps) < step:
        return None
    return float(progress[key][ok][-1])


def fmt(value: float | None, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table."""
    return ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def running_text(log: RunLog) -> str:
    """The run's time running, wall clock, from ``progress.csv``'s ``time/time_elapsed``: each process of the run (it
    restarts at 0 when a run resumes) counts to its last row; with the steps reached per second. "-" where none is
    logged."""
    elapsed = log.progress.get("time/time_elapsed", np.zeros(0))
    elapsed = elapsed[np.isfinite(elapsed)]
    if not elapsed.size:
        return "-"
    seconds = float(elapsed[np.r_[np.flatnonzero(np.diff(elapsed) < 0), elapsed.size - 1]].sum())
    return f"{seconds / 3600:.1f} h ({log.steps_reached / seconds:.0f} steps/s)" if seconds > 0 else "-"


def state_text(log: RunLog) -> str:
    return "finished" if log.done else f"running, {log.steps_reached:,} of {log.budget:,} (provisional)"


def windows(steps: np.ndarray) -> list[tuple[np.ndarray, str]]:
    """The evaluations per window of ``WINDOW`` steps that holds any: (their mask, the window's label, as
    ``550k-1M (10)``: its first and last evaluation and their count)."""
    out = []
    for low in range(0, int(steps.max()), WINDOW):
        window = (steps > low) & (steps <= low + WINDOW)
        if window.any():
            span = steps[window]
            out.append((window, f"{short(span[0])}{'' if span[0] == span[-1] else '-' + short(span[-1])} ({window.sum()})"))
    return out


def ending_rows(log: RunLog) -> list[list[str]]:
    """Per window of ``WINDOW`` steps of evaluations: the lowest and highest of the evaluations' mean final distance
    to the goal, the closest episode, the range of the ant's mean final x and y, and the block's largest moves
    from its start (the largest absolute dx, the largest dy, the lowest dz) where the env has one."""
    run = log.run
    geometry = maze_geometry(run.env_id)
    fallen = in_chasm(run) if geometry.chasms else None
    rows = []
    for window, label in windows(run.timesteps):
        distance = run.final_distance[window]
        mean = distance.mean(axis=1)
        x, y = (run.final_xy[window][..., axis].mean(axis=1) for axis in (0, 1))
        row = [
            run.variant,
            str(run.seed),
            label,
            f"{mean.min():.2f}-{mean.max():.2f}",
            f"{distance.min():.2f}",
            f"{x.min():.1f} to {x.max():.1f}",
            f"{y.min():.1f} to {y.max():.1f}",
        ]
        if run.final_block_xyz is not None and geometry.block_starts:
            moved = run.final_block_xyz[window][..., :3] - np.asarray(geometry.block_starts[0])
            row += [f"{np.abs(moved[..., 0]).max():.2f}", f"{moved[..., 1].max():.2f}", f"{moved[..., 2].min():.2f}"]
        if fallen is not None:
            row.append(f"{fallen[window].mean():.2f}")
        rows.append(row)
    return rows


#: An ant over the chasm whose z is this far below the goal's has fallen in (it stands about 0.1 from the goal's
#: z of 4.5 on the raised floor and on the fallen block, about 3.9 below it on the chasm's floor).
FALLEN_DZ = 2.0


def in_chasm(run: Run) -> np.ndarray:
    """(evals, episodes): whether the episode ended with the ant in the chasm: its x, y over it and its z more than
    ``FALLEN_DZ`` below the goal's. The z is not logged; the 3-D final distance and the x, y give its distance
    from the goal's z."""
    if run.goals is None:
        raise SystemExit(f"{run.path}: its {EVALUATIONS_FILE} records no goals, which the chasm's count needs")
    xy = run.final_xy
    per_goal = episodes_per_goal(run.path, "final_xy", xy.shape[1], len(run.goals))
    goal_xy = np.repeat(np.asarray(run.goals, dtype=float)[:, :2], per_goal, axis=0)  # episodes are goal-major
    over = _inside(xy.reshape(-1, 2), maze_geometry(run.env_id).chasms).reshape(xy.shape[:2])
    dz2 = run.final_distance**2 - ((xy - goal_xy) ** 2).sum(axis=-1)
    return over & (dz2 > FALLEN_DZ**2)


def ending_lines(logs: list[RunLog]) -> list[str]:
    """The table of where the evaluation episodes ended, per run and window (``ending_rows``)."""
    header = ["arm", "seed", "evaluations (count)", "mean final distance", "closest episode", "ant's mean final x"]
    header.append("ant's mean final y")
    if any(log.run.final_block_xyz is not None for log in logs):
        header += ["block: max abs dx", "block: max dy", "block: min dz"]
    chasm = any(maze_geometry(log.run.env_id).chasms for log in logs)
    if chasm:
        header.append("ant in the chasm")
    intro = (
        f"Where the evaluation episodes ended, per {short(WINDOW)} steps: the lowest and highest of the evaluations' "
        "mean final distance to the goal, the closest single episode, the range of the evaluations' mean final x and "
        "y of the ant, and the block's largest moves from its start, over all the window's episodes"
    )
    if chasm:
        intro += (
            f"; the share of them that ended with the ant in the chasm (its x, y over it, its z more than {FALLEN_DZ:g} "
            "below the goal's, from the 3-D final distance)"
        )
    intro += ":"
    return ["", intro, "", *table(header, [row for log in logs for row in ending_rows(log)])]


def _inside(points: np.ndarray, rects: tuple) -> np.ndarray:
    """Which of ``points`` (n, 2) lie in any of ``rects`` ((x_min, y_min, x_max, y_max), edges included)."""
    hit = np.zeros(len(points), dtype=bool)
    for x0, y0, x1, y1 in rects:
        hit |= (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)
    return hit


def aim_regions(env_id: str) -> list[tuple[str, tuple, str]]:
    """The regions the aim table counts subgoals in, as (column, rectangles, what the intro says of it): the walls,
    the env's chasms and movable blocks' start footprints where it has them, and the task's own region
    (``AIM_REGIONS``)."""
    geometry = maze_geometry(env_id)
    regions = [("in a wall", geometry.walls, "inside a wall, out of the ant's reach")]
    if geometry.chasms:
        regions.append(("in the chasm", geometry.chasms, "in the chasm, which the ant crosses only on the fallen block"))
    if geometry.blocks:
        regions.append(("on the block's start", geometry.blocks, "on the block's start footprint"))
    if env_id in AIM_REGIONS:
        name, rect, meaning = AIM_REGIONS[env_id]
        regions.append((name, (rect,), f"{name}, {meaning}"))
    return regions


def aim_rows(log: RunLog) -> list[list[str]]:
    """Per window of ``WINDOW`` steps of evaluations, where the high level put its subgoals (their absolute x, y
    over all the window's episodes and decisions): how many, the share within the success radius of the goal's
    x, y and in each of ``aim_regions``, and their median distance to the goal's x, y."""
    run = log.run
    geometry = maze_geometry(run.env_id)
    regions = aim_regions(run.env_id)
    rows = []
    for window, label in windows(run.timesteps):
        points = run.subgoals_xy[window].reshape(-1, 2)
        points = points[np.isfinite(points).all(axis=1)]
        if not points.size:
            continue
        distance = np.linalg.norm(points - np.asarray(geometry.goal[:2]), axis=1)
        shares = [distance < geometry.success_radius, *(_inside(points, rects) for _, rects, _ in regions)]
        rows.append(
            [run.variant, str(run.seed), label, f"{len(points):,}", *(f"{s.mean():.2f}" for s in shares)]
            + [f"{np.median(distance):.1f}"]
        )
    return rows


def aim_lines(env_id: str, logs: list[RunLog]) -> list[str]:
    """The table of where the high level aimed, per run and window (``aim_rows``); none where no run logged
    subgoals."""
    rows = [row for log in logs for row in aim_rows(log)]
    if not rows:
        return []
    regions = aim_regions(env_id)
    header = [
        "arm",
        "seed",
        "evaluations (count)",
        "subgoals",
        f"within {maze_geometry(env_id).success_radius:g} of the goal (x, y)",
    ]
    header += [name for name, _, _ in regions] + ["median distance to the goal"]
    intro = (
        f"Where the high level aimed, per {short(WINDOW)} steps: the x, y of every subgoal of the window's evaluation "
        "episodes, as shares of them (within the success radius of the goal's x, y; "
        + "; ".join(meaning for _, _, meaning in regions)
        + ") and their median distance to the goal's x, y:"
    )
    return ["", intro, "", *table(header, rows)]


def first_times(log: RunLog, goal: tuple[float, ...] | None = None) -> tuple[TimeToEvent, TimeToEvent]:
    """(first success > 0, first success >= 0.5), censored at the last evaluation."""
    values = success_of(log.run, goal)
    return first_reach(log.run.timesteps, values, 0.0, strict=True), first_reach(log.run.timesteps, values, 0.5)


def order_text(hiro: TimeToEvent, shiro: TimeToEvent, finished: bool) -> str:
    """The protocol's reading of one seed: "SHIRO first" where shiro-hl-learned's time is at least one evaluation
    earlier, or it reached and hiro did not by the budget; "HIRO first" the mirror; else "no order"."""
    if shiro.observed and (not hiro.observed or hiro.time - shiro.time >= EVAL_EVERY):
        verdict = "SHIRO first"
    elif hiro.observed and (not shiro.observed or shiro.time - hiro.time >= EVAL_EVERY):
        verdict = "HIRO first"
    else:
        verdict = "no order"
    return verdict if finished else f"{verdict} so far (provisional: a run is short of its budget)"


def logged_table(logs: list[RunLog], checks: tuple[int, ...]) -> list[str]:
    """The temperatures and the low level's KL per run: the last value logged at or before each check step."""
    rows = [
        [
            log.run.variant,
            str(log.run.seed),
            f"{name} (`{key}`)",
            *[fmt(last_logged(log.progress, key, step), ".3g") for step in checks],
        ]
        for log in logs
        for key, name in LOGGED
    ]
    return table(["arm", "seed", "logged (last value at or before)", *[f"at {short(step)}" for step in checks]], rows)


def task_lines(env_id: str, logs: list[RunLog]) -> list[str]:
    """The tables of one task: first success, success and block measures at the check steps, temperatures and KL,
    and the protocol's reading of the order."""
    checks = CHECK_STEPS[env_id]
    rules = maze_geometry(env_id).block_rules
    lines = [f"## {env_id}", ""]
    if not logs:
        return [*lines, "No evaluation yet (no run has reached its first).", ""]
    at_steps = [f"at {short(step)}" for step in checks]
    rows = []
    for log in logs:
        first, half = first_times(log)
        rates = [fmt(at(log.run.timesteps, log.run.success_rate, step)) for step in checks]
        last = f"{log.run.success_rate[-1]:.2f} at {short(log.run.timesteps[-1])}"
        rows.append(
            [
                log.run.variant,
                str(log.run.seed),
                state_text(log),
                running_text(log),
                time_text(first),
                time_text(half),
                *rates,
                last,
            ]
        )
    header = ["arm", "seed", "state", "time running", "first success > 0", "first success >= 0.5"]
    lines += table([*header, *[f"success {a}" for a in at_steps], "latest evaluation"], rows)
    lines += ["", f"The block (share of the 10 episodes; rules: `{env_id}`'s `block_rules`):", ""]
    for rule in rules:
        lines.append(f"- **{rule.name}**: {rule.meaning}")
    rows = []
    for log in logs:
        measures = block_measures(log.run)
        for rule in rules:
            values = measures[rule.name]
            seen = np.flatnonzero(values > 0)
            first = short(log.run.timesteps[seen[0]]) if seen.size else f"not by {short(log.run.timesteps[-1])}"
            marks = [fmt(at(log.run.timesteps, values, step)) for step in checks]
            last = f"{values[-1]:.2f} at {short(log.run.timesteps[-1])}"
            count = f"{seen.size} of {values.size}"
            rows.append(
                [log.run.variant, str(log.run.seed), rule.name, first, count, f"{np.nanmax(values):.2f}", *marks, last]
            )
    header = ["arm", "seed", "measure", "first > 0", "evaluations > 0", "highest", *at_steps, "latest evaluation"]
    lines += ["", *table(header, rows)]
    lines += ending_lines(logs)
    lines += aim_lines(env_id, logs)
    lines += ["", *logged_table(logs, checks)]
    by_arm = {log.run.variant: log for log in logs if log.run.seed == 0}
    if all(arm in by_arm for arm in ARMS):
        hiro, shiro = (first_times(by_arm[arm])[1] for arm in ARMS)
        finished = all(by_arm[arm].done for arm in ARMS)
        lines += ["", f"Seed 0, first success >= 0.5: **{order_text(hiro, shiro, finished)}** (hiro {time_text(hiro)}, "
                  f"shiro-hl-learned {time_text(shiro)}). One seed per arm cannot carry the paper's claim (the protocol)."]  # fmt: skip
    return [*lines, ""]


def ablation_lines(logs: list[RunLog], seeds_runs: str | None, seed0_csv: str | None) -> list[str]:
    """The AntMaze ablation's runs on (0, 16), beside the five-seed study's ten runs where their logs are given."""
    lines = [f"## {ABLATION_ENV}: the ablation's seed 0 (goal (0, 16), the five-seed study's primary goal)", ""]
    if not logs:
        return [*lines, "No evaluation yet (no run has reached its first).", ""]
    rows = []
    for log in logs:
        first, half = first_times(log, ABLATION_GOAL)
        rates = [fmt(at(log.run.timesteps, success_of(log.run, ABLATION_GOAL), step)) for step in ABLATION_STEPS]
        rows.append(
            [log.run.variant, str(log.run.seed), state_text(log), running_text(log), time_text(first), time_text(half), *rates]
        )
    header = ["arm", "seed", "state", "time running", "first success > 0", "first success >= 0.5"]
    lines += table([*header, *[f"success at {short(step)}" for step in ABLATION_STEPS]], rows)
    lines += ["", *logged_table(logs, ABLATION_STEPS)]
    if seeds_runs and seed0_csv:
        study = load_study(seeds_runs, seed0_csv)
        lines += ["", "Beside the five-seed study (first success >= 0.5 on (0, 16), per seed 0-4):", ""]
        for arm in ("hiro", "shiro-hl-learned"):
            runs = sorted((r for r in study if r.arm == arm), key=lambda r: r.seed)
            lines.append(f"- {arm}: " + ", ".join(time_text(r.time_to(2, ">= 0.5")) for r in runs))
    return [*lines, ""]


def published_lines() -> list[str]:
    return ["## The published figures", "", *table(["source", "AntPush", "AntFall"], [list(p) for p in PUBLISHED]), ""]


def report_lines(runs: list[RunLog], ablation: list[RunLog], seeds_runs: str | None, seed0_csv: str | None) -> list[str]:
    lines = ["# AntPush and AntFall, first runs: the report", ""]
    lines += ["Every number below is computed by `python -m benchmarks.push_fall_report` from the committed logs.", ""]
    for env_id in TASKS:
        lines += task_lines(env_id, sorted((r for r in runs if r.run.env_id == env_id), key=_order))
    lines += published_lines()
    lines += ablation_lines(sorted(ablation, key=_order), seeds_runs, seed0_csv)
    return lines


def _order(log: RunLog) -> tuple:
    return (ARMS.index(log.run.variant) if log.run.variant in ARMS else len(ARMS), log.run.variant, log.run.seed)


def _check_folder(path: str, what: str, envs: tuple[str, ...]) -> None:
    """``SystemExit`` naming a run folder whose env is not one of ``envs`` (its runs would be left out of every table)."""
    for root, _, files in os.walk(path):
        if EVALUATIONS_FILE in files and CONFIG_FILE in files:
            with open(os.path.join(root, CONFIG_FILE)) as f:
                env = json.load(f).get("env")
            if env not in envs:
                raise SystemExit(f"{what}: {root} is a run of {env!r}, not of {', '.join(envs)}")


def _check_ablation(logs: list[RunLog]) -> None:
    """``SystemExit`` naming an ablation run not evaluated on the study's goal (0, 16), which its table reads."""
    for log in logs:
        goals = [] if log.run.goals is None else [tuple(float(v) for v in g[:2]) for g in log.run.goals]
        if ABLATION_GOAL not in goals:
            raise SystemExit(f"--ablation: {log.run.path} was not evaluated on {ABLATION_GOAL} (its goals: {goals})")


#: The defaults of the folders that need not exist (``--ablation`` before its runs start); one given on the command
#: line must exist, so that a mistyped one is not read as "no runs".
DEFAULT_ABLATION = "docs/results/antmaze_ablation"
DEFAULT_SEEDS_RUNS = "docs/results/antmaze_seeds"
DEFAULT_SEED0 = "docs/results/antmaze_long.csv"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=existing_dir, default="docs/results/push_fall", help="AntPush / AntFall run folders")
    parser.add_argument(
        "--ablation", type=existing_dir, help=f"the AntMaze ablation's run folders (default: {DEFAULT_ABLATION}, if it exists)"
    )
    parser.add_argument(
        "--seeds-runs",
        type=existing_dir,
        help=f"the five-seed study's seeds 1-4 (default: {DEFAULT_SEEDS_RUNS}, if it exists)",
    )
    parser.add_argument(
        "--seed0", type=existing_file, help=f"the five-seed study's seed 0 (CSV; default: {DEFAULT_SEED0}, if it exists)"
    )
    args = parser.parse_args(argv)
    if (args.seeds_runs is None) != (args.seed0 is None):
        parser.error("--seeds-runs and --seed0 go together (the five-seed study's seeds 1-4 and its seed 0)")
    ablation_dir = args.ablation or (DEFAULT_ABLATION if os.path.isdir(DEFAULT_ABLATION) else None)
    seeds_runs, seed0 = args.seeds_runs, args.seed0
    if seeds_runs is None and os.path.isdir(DEFAULT_SEEDS_RUNS) and os.path.isfile(DEFAULT_SEED0):
        seeds_runs, seed0 = DEFAULT_SEEDS_RUNS, DEFAULT_SEED0
    _check_folder(args.runs, "--runs", TASKS)
    runs = load_runs(args.runs)
    ablation: list[RunLog] = []
    if ablation_dir is not None:
        _check_folder(ablation_dir, "--ablation", (ABLATION_ENV,))
        ablation = load_runs(ablation_dir) if _has_runs(ablation_dir) else []  # runs before their first evaluation
        _check_ablation(ablation)
    lines = report_lines(runs, ablation, seeds_runs, seed0)
    with open(os.path.join(args.runs, "report.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def _has_runs(folder: str) -> bool:
    return any(EVALUATIONS_FILE in files for _, _, files in os.walk(folder))


if __name__ == "__main__":
    main()
