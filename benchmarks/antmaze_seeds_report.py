"""The five-seed AntMaze study: every measure of its protocol (docs/studies/antmaze_seeds.md, "AntMaze, five seeds
per arm: the protocol") from the committed logs, as tables and figures.

    python -m benchmarks.antmaze_seeds_report [--runs docs/results/antmaze_seeds] [--seed0 docs/results/antmaze_long.csv]

``--runs`` holds ``VARIANT/seed_N/`` folders with ``config.json`` and ``evaluations.npz`` (seeds 1-4, as
``benchmarks/long_runs.sh antmaze_seeds collect`` copies them); seed 0's evaluations are the rows of ``--seed0`` (its raw
logs are lost). Everything is cut at 1.5M steps. A run still going counts with the evaluations it has: its
time to a threshold it has not reached is censored at its last evaluation, which Kaplan-Meier handles, and
the verdict is marked provisional until every arm has five seeds at 1.5M. Writes ``OUT/antmaze_seeds.csv``
(``docs/results/antmaze_long.csv``'s columns, all seeds), ``OUT/report.md`` (the tables printed) and the
figures ``OUT/success_by_goal.png``, ``OUT/kaplan_meier.png``, ``OUT/aggregates.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from collections import Counter
from dataclasses import dataclass

import numpy as np

from benchmarks.antmaze_long_results import FIELDS, read_csv
from sb3_shiro.common.arguments import at_least, existing_dir, existing_file
from sb3_shiro.common.run_files import CONFIG_FILE, EVALUATIONS_FILE
from sb3_shiro.plotting import align_seeds, steps_axis
from sb3_shiro.stats import (
    Interval,
    MedianRatio,
    TimeToEvent,
    first_reach,
    iqm,
    kaplan_meier,
    logrank_pvalue,
    median_ratio,
    probability_of_improvement,
)

HORIZON = 1_500_000
EVAL_EVERY = 50_000
SEEDS = (0, 1, 2, 3, 4)
ARMS = ("shiro-hl-learned", "hiro")  # (fast, slow) in the paper's claim: R = median(hiro) / median(shiro)
GOALS = ((16.0, 0.0), (16.0, 16.0), (0.0, 16.0))  # HIRO's evaluation order
PRIMARY = (2, ">= 0.5")  # goal (0, 16), first success >= 0.5
THRESHOLDS = {"> 0": (0.0, True), ">= 0.5": (0.5, False), ">= 0.9": (0.9, False)}  # name: (threshold, strict)
IQM_STEPS = (500_000, 1_000_000, 1_500_000)
REPS = 10_000
#: the fewest resamples that leave one beyond each end of a 95% percentile interval (2.5% of 40 is 1)
MIN_REPS = 40
Aggregates = dict[int, tuple[dict[str, Interval], Interval | None]]  # step: (IQM per arm, P(improvement))


@dataclass(frozen=True)
class StudyRun:
    """One run's evaluations up to the horizon: ``success`` and ``final_distance`` are ``(evals, goals)``."""

    arm: str
    seed: int
    source: str
    steps: np.ndarray
    success: np.ndarray
    final_distance: np.ndarray

    @property
    def last_step(self) -> int:
        return int(self.steps[-1])

    def time_to(self, goal: int, threshold: str) -> TimeToEvent:
        value, strict = THRESHOLDS[threshold]
        return first_reach(self.steps, self.success[:, goal], value, strict)


def _checked(run: StudyRun) -> StudyRun:
    """``run`` cut at the horizon, after checking it follows the protocol's evaluation grid."""
    keep = run.steps <= HORIZON
    steps = run.steps[keep]
    if len(steps) == 0:
        raise ValueError(f"{run.source}: no evaluation at or before {HORIZON:,} steps")
    expected = np.arange(1, len(steps) + 1) * EVAL_EVERY
    if not np.array_equal(steps, expected):
        raise ValueError(
            f"{run.source}: evaluated at {steps.tolist()[:5]}..., not every {EVAL_EVERY:,} steps from {EVAL_EVERY:,}"
        )
    return StudyRun(run.arm, run.seed, run.source, steps, run.success[keep], run.final_distance[keep])


def load_run_folder(path: str) -> StudyRun:
    """A run folder as ``sb3-shiro train`` writes it (``config.json``, ``evaluations.npz`` with goal-major
    episodes on fixed goals)."""
    for name in (CONFIG_FILE, EVALUATIONS_FILE):
        if not os.path.exists(os.path.join(path, name)):
            raise FileNotFoundError(f"{path}: no {name}")
    with open(os.path.join(path, CONFIG_FILE)) as f:
        config = json.load(f)
    data = np.load(os.path.join(path, EVALUATIONS_FILE))
    if "goals" not in data:
        raise ValueError(f"{path}: evaluated on the env's own goals, not on HIRO's fixed ones")
    goals = tuple(tuple(float(v) for v in g[:2]) for g in data["goals"])
    if goals != GOALS:
        raise ValueError(f"{path}: evaluation goals {goals}, the protocol's are {GOALS}")
    n_evals = len(data["timesteps"])
    success = data["successes"].astype(float).reshape(n_evals, len(GOALS), -1).mean(-1)
    distance = data["final_distance"].reshape(n_evals, len(GOALS), -1).mean(-1)
    run = StudyRun(config["variant"], int(config["seed"]), path, data["timesteps"].astype(int), success, distance)
    return _checked(run)


def load_csv_runs(path: str, seeds: tuple[int, ...] = (0,)) -> list[StudyRun]:
    """The runs of ``seeds`` from a CSV of ``FIELDS`` rows (one per evaluation and goal)."""
    runs = []
    for (arm, seed), by_step in sorted(read_csv(path).items()):
        if seed not in seeds or arm not in ARMS:
            continue
        steps = np.array(sorted(by_step))
        for step in steps:
            if set(by_step[step]) != set(GOALS):
                raise ValueError(f"{path}: {arm} seed {seed} at {step:,} has goals {sorted(by_step[step])}, not {GOALS}")
        cells = np.array([[by_step[s][g] for g in GOALS] for s in steps])  # (evals, goals, 2)
        runs.append(_checked(StudyRun(arm, seed, f"{path} ({arm} seed {seed})", steps, cells[..., 0], cells[..., 1])))
    return runs


def run_folders(runs_dir: str) -> list[str]:
    """The ``ARM/seed_N`` folders under ``runs_dir`` that hold evaluations (a run not yet evaluated has none)."""
    folders = []
    for arm in ARMS:
        arm_dir = os.path.join(runs_dir, arm)
        for name in sorted(os.listdir(arm_dir)) if os.path.isdir(arm_dir) else []:
            if name.startswith("seed_") and os.path.exists(os.path.join(arm_dir, name, EVALUATIONS_FILE)):
                folders.append(os.path.join(arm_dir, name))
    return folders


def load_study(runs_dir: str, seed0_csv: str) -> list[StudyRun]:
    """Seed 0 from the CSV, every run folder under ``runs_dir`` (a folder that must exist: a mistyped one would
    leave a report of seed 0 alone); one run per arm and seed."""
    if not os.path.isdir(runs_dir):
        raise FileNotFoundError(f"{runs_dir!r} is not a folder (the VARIANT/seed_N run folders)")
    runs = load_csv_runs(seed0_csv)
    runs += [load_run_folder(folder) for folder in run_folders(runs_dir)]
    seen: dict[tuple[str, int], str] = {}
    for run in runs:
        if run.arm not in ARMS or run.seed not in SEEDS:
            raise ValueError(f"{run.source}: {run.arm} seed {run.seed} is not in the protocol ({ARMS}, seeds {SEEDS})")
        if (run.arm, run.seed) in seen:
            raise ValueError(f"{run.arm} seed {run.seed} twice: {seen[(run.arm, run.seed)]} and {run.source}")
        seen[(run.arm, run.seed)] = run.source
    return sorted(runs, key=lambda r: (ARMS.index(r.arm), r.seed))


def write_csv(runs: list[StudyRun], path: str) -> None:
    """``docs/results/antmaze_long.csv``'s format, every run of the study."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        for run in runs:
            for i, step in enumerate(run.steps):
                for j, goal in enumerate(GOALS):
                    writer.writerow(
                        dict(
                            variant=run.arm,
                            seed=run.seed,
                            step=int(step),
                            goal_x=goal[0],
                            goal_y=goal[1],
                            success=float(run.success[i, j]),
                            final_distance=round(float(run.final_distance[i, j]), 3),
                        )
                    )


def by_arm(runs: list[StudyRun]) -> dict[str, list[StudyRun]]:
    return {arm: [r for r in runs if r.arm == arm] for arm in ARMS}


def is_complete(runs: list[StudyRun]) -> bool:
    """Five seeds per arm, each evaluated at the horizon: what the verdict waits for."""
    return all(sorted(r.seed for r in group if r.last_step == HORIZON) == list(SEEDS) for group in by_arm(runs).values())


def time_comparison(runs: list[StudyRun], goal: int, threshold: str, reps: int = REPS) -> tuple[MedianRatio, float]:
    """R = median(hiro) / median(shiro-hl-learned) with its bootstrap interval, and the log-rank p-value."""
    groups = by_arm(runs)
    fast = [r.time_to(goal, threshold) for r in groups[ARMS[0]]]
    slow = [r.time_to(goal, threshold) for r in groups[ARMS[1]]]
    return median_ratio(slow, fast, cap=HORIZON, reps=reps, seed=0), logrank_pvalue(slow, fast)


def verdict(ratio: MedianRatio) -> str:
    """The protocol's reading of the primary measure."""
    if ratio.estimate >= 2 and ratio.low > 1:
        return "supported (R >= 2, interval above 1)"
    if ratio.low > 1:
        return "faster, but not 2-4x (interval above 1, R < 2)"
    if ratio.high < 1:
        return "contradicted (interval below 1: hiro faster)"
    return "not shown (the interval contains 1)"


def _steps(value: float) -> str:
    if not np.isfinite(value):
        return f"> {HORIZON / 1e6:g}M"
    return f"{value / 1e6:g}M" if value >= 1e6 else f"{value / 1e3:g}k"


def _ratio(r: MedianRatio) -> str:
    bound = "" if r.slow_reached and r.fast_reached else (">= " if not r.slow_reached and r.fast_reached else "<= ")
    if not (r.slow_reached or r.fast_reached):
        bound = "~ "
    return f"{bound}{r.estimate:.2f} [{r.low:.2f}, {r.high:.2f}]"


def _reached(runs: list[StudyRun], goal: int, threshold: str) -> str:
    return f"{sum(r.time_to(goal, threshold).observed for r in runs)}/{len(runs)}"


def report_lines(runs: list[StudyRun], results: Aggregates, reps: int = REPS) -> list[str]:
    """Every table of the protocol, as Markdown lines; ``results`` are ``aggregates(runs)``."""
    groups = by_arm(runs)
    complete = is_complete(runs)
    out = [
        "## Runs",
        "",
        "| arm | seed | last evaluation | (0, 16) first >= 0.5 | source |",
        "| --- | --- | --- | --- | --- |",
    ]
    for run in runs:
        t = run.time_to(*PRIMARY)
        out.append(
            f"| {run.arm} | {run.seed} | {run.last_step:,} | "
            f"{_steps(t.time) if t.observed else 'not by ' + _steps(t.time)} | {run.source} |"
        )
    ratio, p = time_comparison(runs, *PRIMARY, reps=reps)
    status = "final" if complete else "PROVISIONAL: not every arm has five seeds at 1.5M"
    out += [
        "",
        f"## Primary measure: goal (0, 16), first success >= 0.5 ({status})",
        "",
        f"- Kaplan-Meier median: hiro {_steps(ratio.slow_median)} ({_reached(groups[ARMS[1]], *PRIMARY)} runs reached), "
        f"shiro-hl-learned {_steps(ratio.fast_median)} ({_reached(groups[ARMS[0]], *PRIMARY)} reached)",
        f"- R = median(hiro) / median(shiro-hl-learned) = {_ratio(ratio)} (95% bootstrap interval, {reps:,} resamples)",
        f"- log-rank p = {p:.3f}",
        f'- verdict on "two to four times faster": {verdict(ratio)}' + ("" if complete else " (provisional)"),
        "",
        "## Time to a threshold, every goal (Kaplan-Meier medians; R with its 95% interval; log-rank p)",
        "",
        "| goal | threshold | hiro | shiro-hl-learned | R | log-rank p |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for j, goal in enumerate(GOALS):
        for name in THRESHOLDS:
            r, p = time_comparison(runs, j, name, reps=reps)
            out.append(
                f"| ({goal[0]:g}, {goal[1]:g}) | {name} | {_steps(r.slow_median)} ({_reached(groups[ARMS[1]], j, name)}) | "
                f"{_steps(r.fast_median)} ({_reached(groups[ARMS[0]], j, name)}) | {_ratio(r)} | {p:.3f} |"
            )
    out += [
        "",
        "## Area under the success curve (mean success over the evaluations 50k-1.5M; mean, min-max over runs)",
        "",
        "| arm | runs at 1.5M | " + " | ".join(f"({g[0]:g}, {g[1]:g})" for g in GOALS) + " |",
        "| --- | --- |" + " --- |" * len(GOALS),
    ]
    for arm in ARMS:
        done = [r for r in groups[arm] if r.last_step == HORIZON]
        if not done:
            out.append(f"| {arm} | 0 |" + " |" * len(GOALS))
            continue
        area = np.array([r.success.mean(0) for r in done])  # (runs, goals)
        cells = [f"{area[:, j].mean():.2f} ({area[:, j].min():.2f}-{area[:, j].max():.2f})" for j in range(len(GOALS))]
        out.append(f"| {arm} | {len(done)} | " + " | ".join(cells) + " |")
    out += [
        "",
        "## Success at fixed steps: interquartile mean over runs x goals, P(shiro-hl-learned > hiro)",
        "",
        "| step | hiro IQM | shiro-hl-learned IQM | P(improvement) |",
        "| --- | --- | --- | --- |",
    ]
    for step, (scores, pi) in results.items():
        cells = [
            f"{scores[a].estimate:.2f} [{scores[a].low:.2f}, {scores[a].high:.2f}] (n={len(at_step(groups[a], step))})"
            if a in scores
            else "no run yet"
            for a in (ARMS[1], ARMS[0])
        ]
        pi_cell = f"{pi.estimate:.2f} [{pi.low:.2f}, {pi.high:.2f}]" if pi is not None else "-"
        out.append(f"| {step / 1e6:g}M | {cells[0]} | {cells[1]} | {pi_cell} |")
    return out


def at_step(runs: list[StudyRun], step: int) -> np.ndarray:
    """``(runs, goals)`` success at ``step``, of the runs evaluated there."""
    rows = [r.success[r.steps == step][0] for r in runs if step in r.steps]
    return np.array(rows).reshape(len(rows), len(GOALS))


def aggregates(runs: list[StudyRun], reps: int = REPS) -> Aggregates:
    """Per IQM step: each arm's IQM (arms with a run there) and the probability of improvement (both arms)."""
    groups = by_arm(runs)
    out = {}
    for step in IQM_STEPS:
        scores = {arm: at_step(groups[arm], step) for arm in ARMS}
        scores = {arm: s for arm, s in scores.items() if len(s)}
        pi = probability_of_improvement(scores[ARMS[0]], scores[ARMS[1]], reps=reps) if len(scores) == 2 else None
        out[step] = (iqm(scores, reps=reps) if scores else {}, pi)
    return out


COLORS = {"shiro-hl-learned": "tab:orange", "hiro": "tab:blue"}


#: Where the step axes end: a little past the horizon, so that the last evaluations and the runs censored at the
#: horizon stay in view.
X_END = HORIZON * 1.07
#: One marker per seed, the same in every panel, so that a seed's line can be followed across goals.
SEED_MARKERS = ("o", "s", "^", "v", "D", "P", "X")


def _study_steps_axis(ax) -> None:
    """Steps from 0 to a little past the horizon, with the horizon labelled and drawn dotted."""
    steps_axis(ax)
    ax.set_xlim(0, X_END)
    ax.set_xticks([0, 500_000, 1_000_000, HORIZON])
    ax.axvline(HORIZON, color="0.4", ls=":", lw=1)


def plot_success(runs: list[StudyRun], path: str) -> None:
    """Success per goal against steps, a row per arm: one line per seed (its own marker, the same in every panel)
    and the mean over seeds, thick."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    arms = {arm: group for arm, group in by_arm(runs).items() if group}
    seeds = sorted({r.seed for r in runs})
    fig, axes = plt.subplots(len(arms), len(GOALS), figsize=(13, 2.9 * len(arms)), sharex=True, sharey=True, squeeze=False)
    for i, (arm, group) in enumerate(arms.items()):
        for j, goal in enumerate(GOALS):
            ax = axes[i, j]
            for r in group:
                marker = SEED_MARKERS[seeds.index(r.seed) % len(SEED_MARKERS)]
                ax.plot(r.steps, r.success[:, j], color=COLORS[arm], lw=0.8, alpha=0.6, marker=marker, ms=3)
            band = align_seeds(
                [r.steps for r in group], [r.success[:, j] for r in group], [r.seed for r in group], [r.source for r in group]
            )
            ax.plot(band.steps, band.mean, color=COLORS[arm], lw=2.4)
            ax.set_title(f"{arm}, goal ({goal[0]:g}, {goal[1]:g})" + (": primary" if j == PRIMARY[0] else ""), fontsize=9)
            ax.axhline(0.5, color="0.5", ls="--", lw=0.8)
            _study_steps_axis(ax)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("success (10 episodes)")
            if i < len(arms) - 1:
                ax.set_xlabel("")
    handles = [Line2D([], [], color=COLORS[a], lw=2.4, label=f"{a}: mean over seeds") for a in arms]
    handles += [
        Line2D([], [], color="0.4", lw=0.8, marker=SEED_MARKERS[k % len(SEED_MARKERS)], ms=4, label=f"seed {s}")
        for k, s in enumerate(seeds)
    ]
    handles.append(Line2D([], [], color="0.5", ls="--", lw=0.8, label="0.5: the primary threshold"))
    fig.tight_layout()
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=5, fontsize=8, frameon=False)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_kaplan_meier(runs: list[StudyRun], path: str) -> None:
    """P(not yet reached) against steps per arm, one panel per goal and threshold (the primary one marked), drawn a
    little past the horizon: the curves end there, each censored run is a tick (with the count where several
    share one), the horizon and the 0.5 level (the median) are drawn."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(THRESHOLDS), len(GOALS), figsize=(12, 8.5), sharex=True, sharey=True)
    for i, name in enumerate(THRESHOLDS):
        for j, goal in enumerate(GOALS):
            ax = axes[i, j]
            for k, (arm, group) in enumerate(by_arm(runs).items()):
                if not group:
                    continue
                sample = [r.time_to(j, name) for r in group]
                t, s = kaplan_meier(sample)
                ax.step(np.r_[0, t, HORIZON], np.r_[1, s, s[-1]], where="post", color=COLORS[arm], label=arm, lw=1.6)
                censored = Counter(e.time for e in sample if not e.observed)
                for c, count in censored.items():  # a censored run: a tick where it left the study
                    y = float(np.interp(c, np.r_[0, t], np.r_[1, s]))
                    ax.plot(c, y, "|", color=COLORS[arm], ms=12, mew=2)
                    if count > 1:
                        ax.annotate(
                            f"{count}",
                            (c, y),
                            xytext=(5, 4 - 12 * k),
                            textcoords="offset points",
                            fontsize=7,
                            color=COLORS[arm],
                        )
            primary = (j, name) == PRIMARY
            ax.set_title(
                f"({goal[0]:g}, {goal[1]:g}), first success {name}" + ("  [primary]" if primary else ""),
                fontsize=9,
                fontweight="bold" if primary else "normal",
            )
            ax.axhline(0.5, color="0.5", ls="--", lw=0.8)
            _study_steps_axis(ax)
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("P(not reached yet)")
            if i < len(THRESHOLDS) - 1:
                ax.set_xlabel("")
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.suptitle(
        "Kaplan-Meier estimates of the steps to a success threshold\n"
        f"(| = a run censored: not reached by its last evaluation; dotted: the {HORIZON / 1e6:g}M horizon; dashed: 0.5, "
        "the median)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_aggregates(results: Aggregates, path: str) -> None:
    """IQM of success at each IQM step per arm, and the probability of improvement, with 95% intervals."""
    import matplotlib.pyplot as plt

    fig, (ax, ax_p) = plt.subplots(1, 2, figsize=(11, 3.4), gridspec_kw=dict(width_ratios=[3, 2]))
    for k, arm in enumerate((ARMS[1], ARMS[0])):
        for s, step in enumerate(IQM_STEPS):
            est = results[step][0].get(arm)
            if est is not None:
                y = s + (0.15 if k else -0.15)
                ax.errorbar(
                    est.estimate,
                    y,
                    xerr=[[est.estimate - est.low], [est.high - est.estimate]],
                    fmt="o",
                    color=COLORS[arm],
                    capsize=4,
                    label=arm if s == 0 else None,
                )
    ax.set_yticks(range(len(IQM_STEPS)), [f"{s / 1e6:g}M steps" for s in IQM_STEPS])
    ax.set_xlabel("IQM of success over runs x goals (95% stratified bootstrap)")
    ax.set_xlim(-0.02, 1.02)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    for s, step in enumerate(IQM_STEPS):
        pi = results[step][1]
        if pi is not None:
            ax_p.errorbar(
                pi.estimate, s, xerr=[[pi.estimate - pi.low], [pi.high - pi.estimate]], fmt="o", color="k", capsize=4
            )
    ax_p.axvline(0.5, color="grey", ls="--", lw=1)
    ax_p.set_yticks(range(len(IQM_STEPS)), [f"{s / 1e6:g}M" for s in IQM_STEPS])
    ax_p.set_xlabel("P(shiro-hl-learned > hiro)")
    ax_p.set_xlim(-0.02, 1.02)
    ax_p.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--runs", type=existing_dir, default="docs/results/antmaze_seeds", help="VARIANT/seed_N run folders (seeds 1-4)"
    )
    parser.add_argument(
        "--seed0", type=existing_file, default="docs/results/antmaze_long.csv", help="the CSV with seed 0's evaluations"
    )
    parser.add_argument("--out", default="docs/results/antmaze_seeds")
    parser.add_argument(
        "--reps",
        type=at_least(MIN_REPS),
        default=REPS,
        help=f"bootstrap resamples (the protocol: 10,000; at least {MIN_REPS}, the fewest that leave one resample "
        "beyond each end of a 95%% interval)",
    )
    args = parser.parse_args(argv)
    if not run_folders(args.runs):
        parser.error(
            f"--runs {args.runs!r} holds no {' or '.join(ARMS)} seed_N folder with evaluations.npz "
            "(the report would be seed 0's alone)"
        )

    runs = load_study(args.runs, args.seed0)
    os.makedirs(args.out, exist_ok=True)
    write_csv(runs, os.path.join(args.out, "antmaze_seeds.csv"))
    results = aggregates(runs, args.reps)
    lines = report_lines(runs, results, args.reps)
    with open(os.path.join(args.out, "report.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    plot_success(runs, os.path.join(args.out, "success_by_goal.png"))
    plot_kaplan_meier(runs, os.path.join(args.out, "kaplan_meier.png"))
    plot_aggregates(results, os.path.join(args.out, "aggregates.png"))
    for name in ("antmaze_seeds.csv", "report.md", "success_by_goal.png", "kaplan_meier.png", "aggregates.png"):
        print(os.path.join(args.out, name))


if __name__ == "__main__":
    main()
