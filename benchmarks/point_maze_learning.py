"""Does the hierarchy learn the point maze? Trains variants side by side and prints success figures.

    python benchmarks/point_maze_learning.py --variants hiro shiro-hl-learned --seeds 0 --timesteps 40000
    python benchmarks/point_maze_learning.py --variants shiro-bl-learned --low-kl-target 1e-4 --out runs/kl_hard
    python benchmarks/point_maze_learning.py --study kl-constraint --seeds 0 1 2 --out runs/kl_study
    python benchmarks/point_maze_learning.py --report runs/kl_study          # the table of finished runs only
    python benchmarks/point_maze_learning.py --report runs/kl_study --figure kl_study.png   # and the figure
    python benchmarks/point_maze_learning.py --variants shiro-hl-learned shiro-hl-learned+low=crossq \
        shiro-hl-learned+low=tqc tqc crossq --seeds 0 1 2 --timesteps 60000 --workers 1 --out runs/bench_point_maze_kinds
    python benchmarks/point_maze_learning.py --variants shiro-hl-learned shiro-hl-learned+code shiro-bl-learned \
        shiro-bl-learned+code --seeds 0 1 2 --timesteps 60000 --workers 1 --out runs/bench_point_maze_code
    python benchmarks/point_maze_learning.py --report runs/bench_point_maze_code --csv docs/results/point_maze_code

Runs through ``sb3-shiro ablate`` (resumable: finished runs are not rerun, and with ``--checkpoint-every N``
interrupted hierarchies continue from their last checkpoint), one worker process and
one torch thread per run; ``--variants`` takes the CLI's names (presets, ``PRESET+low=KIND``, flat
baselines). Evaluation is the paper's protocol (deterministic episodes, success = distance
< 5 on the last step) on ``ablate``'s evaluation goals, for the point maze HIRO's three AntMaze goals
(16, 0), (16, 16) and (0, 16), or on ``--eval-goals``; the success rate is over all of their episodes. Prints one line per run, then
one per setting, then a Markdown table: steps to 50% and to 80% success (mean and min-max over the seeds that
reach it, and how many do), final success per seed. ``--csv DIR`` also writes them as ``DIR/runs.csv`` (one row
per run) and ``DIR/curves.csv`` (every evaluation: run, seed, env steps, success rate).

``--study kl-constraint`` is the low-level KL constraint's study (docs/studies/kl_study.md): ``shiro-ll-learned``
and ``shiro-bl-learned`` unconstrained, with the soft coefficient and with the hard target, and ``shiro-bl``
at the low-level temperature 1.0 with and without the target; one sub-folder of ``--out`` per setting.
The table's KL columns are means over the last quarter of each run's log rows: ``probe``, the KL across
one actor update on the fixed probe batch every ``kl_interval`` updates, in every run (``KL(old || new)``;
``train/low_kl``, or ``train/low_kl_probe`` under a constraint), and ``update``, the constraint's KL of
every actor update on its batch (``KL(new || old)``, ``train/low_kl``; constrained runs only). The two
directions agree to second order in the step; the batch's KL is the larger, since the actor moves most on
the states it trains on.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import defaultdict

import numpy as np

from sb3_shiro.common.arguments import at_least, existing_dir, file_to_write, finite, folder_to_write, given
from sb3_shiro.common.run_files import CONFIG_FILE, DONE_FILE, EVALUATIONS_FILE, PROGRESS_FILE
from sb3_shiro.hsac.options import LOW_NEXT_SUBGOALS

#: the soft coefficient and the hard target of the study: the sweep's picks (docs/studies/kl_study.md)
STUDY_KL_COEF = 1.0
STUDY_KL_TARGET = 1e-4


def kl_study(coef: float, target: float) -> list[tuple[str, list[str], list[str]]]:
    """The KL-constraint study's settings: (sub-folder, variants, extra ``ablate`` flags)."""
    learned = ["shiro-ll-learned", "shiro-bl-learned"]
    return [
        ("unconstrained", learned, []),
        ("soft", learned, ["--low-kl-coef", repr(coef)]),
        ("hard", learned, ["--low-kl-target", repr(target)]),
        ("alpha_low_1", ["shiro-bl"], ["--low-ent-coef", "1.0"]),
        ("alpha_low_1_hard", ["shiro-bl"], ["--low-ent-coef", "1.0", "--low-kl-target", repr(target)]),
    ]


def first_reach(steps: np.ndarray, rate: np.ndarray, level: float) -> float:
    hit = np.flatnonzero(rate >= level)
    return float(steps[hit[0]]) if len(hit) else float("nan")


def late_mean(columns: dict[str, np.ndarray], key: str) -> float:
    """Mean of a ``progress.csv`` column over the last quarter of the rows that have it (NaN: none)."""
    values = columns.get(key)
    if values is None or not np.isfinite(values).any():
        return float("nan")
    values = values[np.isfinite(values)]
    return float(values[-max(1, len(values) // 4) :].mean())


def kl_keys(config: dict) -> tuple[str, str | None]:
    """The run's ``progress.csv`` keys of (the probe's KL, the constrained per-update KL; None without a
    constraint): under a constraint ``train/low_kl`` is the per-update KL and the probe's is ``train/low_kl_probe``."""
    if constraint_of(config) == "unconstrained":
        return "train/low_kl", None
    return "train/low_kl_probe", "train/low_kl"


def late_kls(columns: dict[str, np.ndarray], config: dict) -> tuple[float, float]:
    """The run's late (probe KL, per-update KL); the second is NaN without a constraint."""
    probe, update = kl_keys(config)
    return late_mean(columns, probe), float("nan") if update is None else late_mean(columns, update)


def finished_runs(dirs: list[str]) -> list[dict]:
    """Every finished run (``done.json`` beside ``config.json`` and ``evaluations.npz``) under ``dirs``."""
    from sb3_shiro.plotting import read_progress, run_label

    runs = []
    for top in dirs:
        for root, _, files in os.walk(top):
            if {DONE_FILE, CONFIG_FILE, EVALUATIONS_FILE} <= set(files):
                with open(os.path.join(root, CONFIG_FILE)) as f:
                    cfg = json.load(f)
                with open(os.path.join(root, DONE_FILE)) as f:
                    secs = json.load(f)["seconds"]
                data = np.load(os.path.join(root, EVALUATIONS_FILE))
                progress = os.path.join(root, PROGRESS_FILE)
                columns = read_progress(progress) if os.path.exists(progress) else {}
                probe, update = late_kls(columns, cfg)
                runs.append(
                    dict(
                        config=cfg,
                        progress=columns,
                        label=run_label(cfg),
                        seed=cfg["seed"],
                        steps=data["timesteps"],
                        rate=data["successes"].mean(axis=1),
                        probe_kl=probe,
                        update_kl=update,
                        seconds=secs,
                    )
                )
    return sorted(runs, key=lambda r: (r["label"], r["seed"]))


def print_table(runs: list[dict]) -> None:
    """One row per run, then one per setting: steps to 80% (mean over the seeds that got there), final success."""
    print(
        f"{'run':<44} {'seed':>4} {'first 50%':>10} {'first 80%':>10} {'final':>6} {'best':>6} "
        f"{'KL probe':>9} {'KL update':>9} {'run s':>6}"
    )
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in runs:
        groups[r["label"]].append(r)
        print(
            f"{r['label']:<44} {r['seed']:>4} {first_reach(r['steps'], r['rate'], 0.5):>10.0f} "
            f"{first_reach(r['steps'], r['rate'], 0.8):>10.0f} {r['rate'][-1]:>6.2f} {r['rate'].max():>6.2f} "
            f"{r['probe_kl']:>9.2e} {r['update_kl']:>9.2e} {r['seconds']:>6.0f}"
        )
    print(
        f"\n{'setting':<44} {'seeds':>5} {'to 80%: mean':>13} {'reached':>8} {'final: mean':>12} {'KL probe':>9} {'KL update':>9}"
    )
    for label, members in groups.items():
        reach = np.array([first_reach(r["steps"], r["rate"], 0.8) for r in members])
        hit = reach[np.isfinite(reach)]
        mean_reach = f"{hit.mean():.0f}" if len(hit) else "never"
        kls = [finite_mean([r[key] for r in members]) for key in ("probe_kl", "update_kl")]
        print(
            f"{label:<44} {len(members):>5} {mean_reach:>13} {len(hit):>5}/{len(members):<2} "
            f"{np.mean([r['rate'][-1] for r in members]):>12.2f} {kls[0]:>9.2e} {kls[1]:>9.2e}"
        )
    print("\n| setting | steps to 50% success: mean (min-max) | steps to 80% | final success | run time per seed |")
    print("| --- | --- | --- | --- | --- |")
    for label, members in groups.items():
        finals = ", ".join(f"{r['rate'][-1]:.2f}" for r in members)
        reach = [[first_reach(r["steps"], r["rate"], level) for r in members] for level in (0.5, 0.8)]
        print(
            f"| {label} | {spread(reach[0])} | {spread(reach[1])} | {finals} | "
            f"{np.mean([r['seconds'] for r in members]) / 60:.1f} min |"
        )


def write_csvs(runs: list[dict], folder: str) -> list[str]:
    """``runs.csv`` (per run: steps to 50% / 80% success, final and best success, run time) and ``curves.csv``
    (per evaluation: the success rate) in ``folder``; returns their paths."""
    import csv

    os.makedirs(folder, exist_ok=True)
    paths = [os.path.join(folder, "runs.csv"), os.path.join(folder, "curves.csv")]
    with open(paths[0], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", "seed", "first_50", "first_80", "final", "best", "seconds"])
        for r in runs:
            reach = [first_reach(r["steps"], r["rate"], level) for level in (0.5, 0.8)]
            w.writerow([r["label"], r["seed"], *reach, r["rate"][-1], r["rate"].max(), round(r["seconds"], 1)])
    with open(paths[1], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", "seed", "timesteps", "success_rate"])
        for r in runs:
            w.writerows([r["label"], r["seed"], int(t), float(v)] for t, v in zip(r["steps"], r["rate"]))
    return paths


def constraint_of(config: dict) -> str:
    """The run's constraint setting, as the study names it: ``unconstrained``, ``soft C`` or ``hard EPS``."""
    if config.get("low_kl_target") is not None:
        return f"hard {config['low_kl_target']:g}"
    if config.get("low_kl_coef"):
        return f"soft {config['low_kl_coef']:g}"
    return "unconstrained"


def preset_of(config: dict) -> str:
    """The run's preset, with the low-level temperature where the run sets one (the study's columns)."""
    alpha = config.get("low_ent_coef")
    return config["variant"] + ("" if alpha is None else f", alpha_low {alpha}")


def kl_curve(columns: dict[str, np.ndarray], key: str, grid: np.ndarray, window: int = 5) -> np.ndarray:
    """A KL column of a run's ``progress.csv`` (``columns``), smoothed (running mean of ``window`` logged
    values) and interpolated onto ``grid`` env steps (NaN outside the logged range, or where it is not logged)."""
    values, steps = columns.get(key), columns.get("time/total_timesteps")
    if values is None or steps is None:
        return np.full(len(grid), np.nan)
    keep = np.isfinite(values) & np.isfinite(steps)
    values, steps = values[keep], steps[keep]
    if len(values) < window:
        return np.full(len(grid), np.nan)
    smooth = np.convolve(values, np.ones(window) / window, mode="valid")
    at = steps[window - 1 :]
    return np.where((grid >= at[0]) & (grid <= at[-1]), np.interp(grid, at, smooth), np.nan)


def plot_study(runs: list[dict], path: str) -> str:
    """The study's figure: one column per preset (and low temperature), one line per constraint setting, mean
    over seeds. Top: success rate (band: min-max). Bottom, log axis: the probe's KL across one actor update
    (solid; every run measures it the same way, so the settings compare) and, for constrained runs, the KL of
    every actor update on its batch, which the constraint bounds (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = sorted({preset_of(r["config"]) for r in runs})
    fig, axes = plt.subplots(2, len(columns), figsize=(4.6 * len(columns), 6.4), squeeze=False, sharex=True)
    for col, name in enumerate(columns):
        members = [r for r in runs if preset_of(r["config"]) == name]
        grid = np.linspace(0, max(float(r["steps"][-1]) for r in members), 200)
        order = {"unconstrained": 0, "soft": 1, "hard": 2}
        for setting in sorted({constraint_of(r["config"]) for r in members}, key=lambda x: order[x.split()[0]]):
            group = [r for r in members if constraint_of(r["config"]) == setting]
            color = f"C{order[setting.split()[0]]}"  # one colour per kind of setting, in every column
            n = min(len(r["rate"]) for r in group)
            rates = np.stack([r["rate"][:n] for r in group])
            axes[0, col].plot(group[0]["steps"][:n], rates.mean(0), color=color, label=f"{setting} (n={len(group)})")
            axes[0, col].fill_between(group[0]["steps"][:n], rates.min(0), rates.max(0), color=color, alpha=0.15)
            for key, style in zip(kl_keys(group[0]["config"]), ("-", "--")):
                if key is None:
                    continue
                curves = np.stack([kl_curve(r["progress"], key, grid) for r in group])
                ok = np.isfinite(curves).all(axis=0)
                if ok.any():
                    axes[1, col].plot(grid[ok], curves[:, ok].mean(0), style, color=color, lw=1.2)
        axes[0, col].set_title(name, fontsize=10)
        axes[0, col].set_ylim(-0.02, 1.02)
        axes[0, col].legend(fontsize=8, loc="upper left")
        axes[1, col].set_yscale("log")
        axes[1, col].set_xlabel("environment steps")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("success rate (mean, min-max)")
    axes[1, 0].set_ylabel("low-level KL per actor update\n(solid: probe batch; dashed: constrained batch)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def finite_mean(values: list[float]) -> float:
    values = np.asarray(values, dtype=float)
    return float(values[np.isfinite(values)].mean()) if np.isfinite(values).any() else float("nan")


def spread(values: list[float]) -> str:
    """``mean (min-max)`` over the finite values, with how many of them there are when some are missing."""
    reached = [v for v in values if np.isfinite(v)]
    if not reached:
        return "not reached"
    text = f"{np.mean(reached):,.0f} ({min(reached):,.0f}-{max(reached):,.0f})"
    return text if len(reached) == len(values) else f"{text}, {len(reached)} of {len(values)} seeds"


#: the options of a training run (ignored by --report) and the study's own
TRAINING = (
    "variants",
    "seeds",
    "timesteps",
    "eval_freq",
    "net_arch",
    "workers",
    "out",
    "checkpoint_every",
    "eval_goals",
    "low_ent_coef",
    "low_kl_coef",
    "low_kl_target",
    "low_next_subgoal",
    "study",
    "study_kl_coef",
    "study_kl_target",
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=None, help="the CLI's variant names (default: hiro shiro-hl-learned)")
    parser.add_argument("--seeds", type=at_least(0), nargs="+", default=[0])
    parser.add_argument("--timesteps", type=at_least(1), default=40_000)
    parser.add_argument("--eval-freq", type=at_least(1), default=4000)
    parser.add_argument("--net-arch", type=at_least(1), nargs="+", default=[64, 64])
    parser.add_argument("--workers", type=at_least(1), default=os.cpu_count() or 1)
    parser.add_argument("--out", type=folder_to_write, default="runs/bench_point_maze")
    parser.add_argument(
        "--checkpoint-every",
        type=at_least(0),
        default=0,
        help="passed to ablate: checkpoint the hierarchies every N steps, so that a rerun of the same command "
        "resumes interrupted runs where they were (finished runs are always skipped)",
    )
    parser.add_argument(
        "--eval-goals",
        type=finite,
        nargs="+",
        default=None,
        metavar="X",
        help="passed to ablate: the goals to evaluate on, one after another (e.g. 0 16); default ablate's, HIRO's three",
    )
    parser.add_argument("--low-ent-coef", default=None, help="passed to ablate (the low level's SAC temperature)")
    parser.add_argument("--low-kl-coef", type=finite, default=None, help="passed to ablate (soft KL constraint)")
    parser.add_argument("--low-kl-target", type=finite, default=None, help="passed to ablate (hard KL constraint)")
    parser.add_argument(
        "--low-next-subgoal",
        choices=LOW_NEXT_SUBGOALS,
        default=None,
        help="passed to ablate (the low level's stored next subgoal where a segment ends)",
    )
    parser.add_argument(
        "--study",
        choices=["kl-constraint"],
        default=None,
        help="run a predefined study instead of --variants (one sub-folder of --out per setting; it sets the "
        "variants and the low level's --low-* options itself)",
    )
    parser.add_argument(
        "--study-kl-coef",
        type=finite,
        default=None,
        help=f"the study's soft coefficient (with --study; default {STUDY_KL_COEF:g})",
    )
    parser.add_argument(
        "--study-kl-target",
        type=finite,
        default=None,
        help=f"the study's hard target (with --study; default {STUDY_KL_TARGET:g})",
    )
    parser.add_argument(
        "--report",
        type=existing_dir,
        nargs="+",
        default=None,
        metavar="DIR",
        help="train nothing: print the table of the finished runs under these folders",
    )
    parser.add_argument(
        "--csv", type=folder_to_write, default=None, metavar="DIR", help="also write runs.csv and curves.csv here"
    )
    parser.add_argument(
        "--figure",
        type=file_to_write,
        default=None,
        metavar="PNG",
        help="also draw success and low-level KL per preset and constraint setting (the KL study's figure)",
    )
    args = parser.parse_args(argv)
    if args.report:
        ignored = given(parser, args, TRAINING)
        if ignored:
            parser.error(f"--report trains nothing: {', '.join(ignored)} would be ignored")
    elif args.study:
        ignored = given(parser, args, ("variants", "low_ent_coef", "low_kl_coef", "low_kl_target", "low_next_subgoal"))
        if ignored:
            parser.error(
                f"--study {args.study} sets the variants and the low level's options itself: drop {', '.join(ignored)}"
            )
    else:
        ignored = given(parser, args, ("study_kl_coef", "study_kl_target"))
        if ignored:
            parser.error(f"{', '.join(ignored)} {'applies' if len(ignored) == 1 else 'apply'} only with --study")
    if args.report:
        runs = finished_runs(args.report)
        print_table(runs)
        if args.csv and runs:
            print(*write_csvs(runs, args.csv), sep="\n")
        if args.figure and runs:
            print(plot_study(runs, args.figure))
        return

    from sb3_shiro.cli import build_parser, cmd_ablate

    if args.study:
        coef = STUDY_KL_COEF if args.study_kl_coef is None else args.study_kl_coef
        target = STUDY_KL_TARGET if args.study_kl_target is None else args.study_kl_target
        settings = [(os.path.join(args.out, name), variants, flags) for name, variants, flags in kl_study(coef, target)]
    else:
        flags = [
            token
            for flag, value in (
                ("--low-ent-coef", args.low_ent_coef),
                ("--low-kl-coef", args.low_kl_coef),
                ("--low-kl-target", args.low_kl_target),
                ("--low-next-subgoal", args.low_next_subgoal),
            )
            if value is not None
            for token in (flag, str(value))
        ]
        settings = [(args.out, args.variants or ["hiro", "shiro-hl-learned"], flags)]
    start, n_runs = time.time(), 0
    for out, variants, flags in settings:
        argv = [
            "ablate",
            "--envs",
            "ShiroPointMaze-v0",
            "--variants",
            *variants,
            "--seeds",
            *map(str, args.seeds),
            "--timesteps",
            str(args.timesteps),
            "--eval-freq",
            str(args.eval_freq),
            "--net-arch",
            *map(str, args.net_arch),
            "--workers",
            str(args.workers),
            "--log-dir",
            out,
            "--checkpoint-every",
            str(args.checkpoint_every),
            *(["--eval-goals", *map(str, args.eval_goals)] if args.eval_goals else []),
            *flags,
        ]
        grid = build_parser().parse_args(argv)
        cmd_ablate(grid)
        n_runs += len(grid.envs) * len(grid.variants) * len(grid.seeds)
    print(f"\n{n_runs} runs done in {time.time() - start:.0f} s wall ({args.workers} workers)\n")
    runs = finished_runs([out for out, _, _ in settings])
    print_table(runs)
    if args.csv and runs:
        print(*write_csvs(runs, args.csv), sep="\n")
    if args.figure and runs:
        print(plot_study(runs, args.figure))


if __name__ == "__main__":
    main()
