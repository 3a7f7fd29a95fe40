"""What the long AntMaze runs show so far: one CSV row per evaluation and goal, the figures, a summary.

    python -m benchmarks.antmaze_long_results [RUNS] [--out docs/results]
    python -m benchmarks.antmaze_long_results --from-csv docs/results/antmaze_long.csv [--out docs/results]

RUNS (default ``$BENCH/runs/antmaze_long``, ``BENCH`` defaulting to ``bench/`` beside the checkout, as in
``STUDY=antmaze_long ... benchmarks/long_runs.sh grid``) holds run folders as ``sb3-shiro train`` writes them. Writes
``OUT/antmaze_long.csv`` (``variant, seed, step, goal_x, goal_y, success, final_distance``: the success
rate and mean final distance over that goal's episodes), the figures of ``sb3-shiro plot`` under
``OUT/antmaze_long/``, and prints, per run, the steps reached, the latest evaluation and the best
success per goal, and the mean success per goal over the evaluations from ``--mean-from`` (default 1M: the
second half of the 2M-step runs) to the last step every run has been evaluated at: one window for all runs,
so that their means compare side by side.

``--from-csv CSV`` draws the success figures (``success_rate.png``, ``success_by_goal_ENV.png``) from such a CSV
alone, for runs whose logs are gone: the CSV holds success rates, not positions or training logs, so the
other figures need the runs themselves.
"""

from __future__ import annotations

import argparse
import csv
import os

import numpy as np

from sb3_shiro.common.arguments import at_least, existing_dir, existing_file, folder_to_write
from sb3_shiro.common.run_files import EVALUATIONS_FILE, PROGRESS_FILE
from sb3_shiro.plotting import Run, find_runs, plot_all, plot_success, plot_success_by_goal, read_progress

FIELDS = ("variant", "seed", "step", "goal_x", "goal_y", "success", "final_distance")
ENV_ID = "ShiroAntMaze-v0"
EPISODES = 10  # evaluation episodes per goal in the long runs


def evaluation_rows(run: Run, final_distance: np.ndarray) -> list[dict[str, object]]:
    """One row per (evaluation, goal) of ``run``; ``final_distance`` is its ``(n_evals, episodes)`` array."""
    if run.goals is None:
        raise ValueError(f"{run.path} was evaluated on the env's own goals, not on fixed ones")
    n_goals = len(run.goals)
    success = run.success_by_goal()
    distance = final_distance.reshape(len(final_distance), n_goals, -1).mean(-1)
    return [
        dict(
            variant=run.variant,
            seed=run.seed,
            step=int(step),
            goal_x=float(goal[0]),
            goal_y=float(goal[1]),
            success=float(success[i, j]),
            final_distance=round(float(distance[i, j]), 3),
        )
        for i, step in enumerate(run.timesteps)
        for j, goal in enumerate(run.goals)
    ]


#: a CSV's evaluations: ``{(variant, seed): {step: {(goal_x, goal_y): (success, final_distance)}}}``
CsvRuns = dict[tuple[str, int], dict[int, dict[tuple[float, float], tuple[float, float]]]]


def read_csv(path: str) -> CsvRuns:
    """A CSV of ``FIELDS`` rows (one per evaluation and goal), runs, steps and goals in the file's order."""
    runs: CsvRuns = {}
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [k for k in FIELDS if k not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)} (the columns are {', '.join(FIELDS)})")
        for r in reader:
            by_step = runs.setdefault((r["variant"], int(r["seed"])), {})
            by_step.setdefault(int(r["step"]), {})[(float(r["goal_x"]), float(r["goal_y"]))] = (
                float(r["success"]),
                float(r["final_distance"]),
            )
    return runs


def runs_from_csv(path: str, env_id: str = ENV_ID, episodes: int = EPISODES) -> list[Run]:
    """The runs of a CSV of ``FIELDS`` rows as :class:`Run` objects for the success figures: each goal's rate
    as that many successes of ``episodes`` (the figures read only the rates), goals in the CSV's order (the
    order evaluated), no positions."""
    csv_runs = read_csv(path)
    if not csv_runs:
        raise ValueError(f"{path}: no rows")
    runs = []
    for (variant, seed), by_step in sorted(csv_runs.items()):
        name = f"{path} ({variant} seed {seed})"
        steps = sorted(by_step)
        goals = list(by_step[steps[0]])
        for step in steps:
            if list(by_step[step]) != goals:
                raise ValueError(f"{name}: goals {list(by_step[step])} at {step:,}, {goals} at {steps[0]:,}")
        counts = np.array([[by_step[s][g][0] for g in goals] for s in steps]) * episodes  # (evals, goals)
        if not np.allclose(counts, np.round(counts), atol=1e-6) or counts.min() < 0 or counts.max() > episodes:
            raise ValueError(f"{name}: success rates that are not a count of {episodes} episodes")
        successes = (np.arange(episodes) < np.round(counts)[..., None]).reshape(len(steps), -1)  # goal-major
        n = len(steps)
        runs.append(
            Run(
                name,
                env_id,
                variant,
                seed,
                np.array(steps),
                successes.mean(1),
                np.zeros((n, 0, 2)),
                np.zeros((n, 0, 0, 2)),
                successes,
                np.array(goals),
            )
        )
    return runs


def steps_reached(run: Run) -> int:
    """The last ``time/total_timesteps`` in the run's ``progress.csv`` (0 when there is none)."""
    path = os.path.join(run.path, PROGRESS_FILE)
    if not os.path.exists(path):
        return 0
    steps = read_progress(path).get("time/total_timesteps", np.array([]))
    steps = steps[np.isfinite(steps)]
    return int(steps.max()) if len(steps) else 0


def print_window_means(runs: list[Run], start: int) -> None:
    """Mean success per run and goal over the evaluations from ``start`` to the last step all runs reached."""
    if not runs:
        return
    end = min(int(run.timesteps[-1]) for run in runs)
    if end < start:
        print(f"mean success from {start:,}: not every run has been evaluated there yet")
        return
    print(f"mean success per goal over the evaluations from {start:,} to {end:,} steps:")
    for run in runs:
        window = run.success_by_goal()[(run.timesteps >= start) & (run.timesteps <= end)]  # (n, goals)
        cells = [
            f"({goal[0]:g}, {goal[1]:g}) {window[:, j].mean():.2f} (min {window[:, j].min():.1f}, n={len(window)})"
            for j, goal in enumerate(run.goals)
        ]
        print(f"  {run.variant} seed {run.seed}: " + "; ".join(cells))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    checkout = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    default = os.path.join(os.environ.get("BENCH", os.path.join(os.path.dirname(checkout), "bench")), "runs", "antmaze_long")
    parser.add_argument("runs", nargs="?", help=f"the run folders' folder (default {default})")
    parser.add_argument("--out", type=folder_to_write, default="docs/results")
    parser.add_argument("--mean-from", type=at_least(0), default=1_000_000, help="first step of the mean-success window")
    parser.add_argument(
        "--from-csv", metavar="CSV", type=existing_file, help="draw the success figures from this CSV instead of from RUNS"
    )
    args = parser.parse_args(argv)

    if args.from_csv is not None:
        if args.runs is not None:
            parser.error("--from-csv draws from the CSV alone: give RUNS or --from-csv, not both")
        try:
            runs = runs_from_csv(args.from_csv)
        except ValueError as err:  # a CSV of other columns, or rates that are no episode counts
            parser.error(f"argument --from-csv: {err}")
        out = os.path.join(args.out, "antmaze_long")
        os.makedirs(out, exist_ok=True)
        for figure in [plot_success(runs, out), *plot_success_by_goal(runs, out)]:
            print(figure)
        return
    args.runs = default if args.runs is None else args.runs
    try:
        existing_dir(args.runs)
    except argparse.ArgumentTypeError as err:
        parser.error(f"argument runs: {err}")

    try:
        runs = find_runs([args.runs])
    except FileNotFoundError as err:  # a folder without runs: a mistyped RUNS
        parser.error(f"argument runs: {err}")
    rows = []
    for run in runs:
        data = np.load(os.path.join(run.path, EVALUATIONS_FILE))
        run_rows = evaluation_rows(run, data["final_distance"])
        rows += run_rows
        print(f"{run.variant} seed {run.seed}: {steps_reached(run):,} steps, {len(run.timesteps)} evaluations")
        for goal in run.goals:
            mine = [r for r in run_rows if (r["goal_x"], r["goal_y"]) == (float(goal[0]), float(goal[1]))]
            last, best = mine[-1], max(mine, key=lambda r: r["success"])
            print(
                f"  goal ({goal[0]:g}, {goal[1]:g}): at {last['step']:,} success {last['success']:.2f}, "
                f"final distance {last['final_distance']:.2f}; best {best['success']:.2f} at {best['step']:,}"
            )
    print_window_means(runs, args.mean_from)
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "antmaze_long.csv")
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    print(path)
    for figure in plot_all([args.runs], os.path.join(args.out, "antmaze_long")):
        print(figure)


if __name__ == "__main__":
    main()
