"""A level's learned temperature and entropy in two or more runs, side by side, and how fast the temperature falls.

    python benchmarks/temperature_decay.py runs/ant_temperature/paper runs/ant_temperature/code \
        --out docs/results/ant_temperature/high_temperature.png --csv docs/results/ant_temperature/decay.csv

Each argument is an ``sb3-shiro train`` run folder (``config.json``, ``progress.csv``). Drawn: the level's
temperature ``train/{level}_ent_coef`` (log axis) and its policy's entropy ``train/{level}_entropy`` against env
steps, with the target entropy. Printed: the temperature at a few steps, the late entropy, and the decay rate
``-d log(alpha) / dt`` fitted by least squares over ``--fit-from`` to ``--fit-to`` env steps, against the fastest
fall Adam allows while the entropy stays below its target: the log-temperature's learning rate per temperature
step (Adam's step is at most about its rate), times the temperature steps per env step (one per ``high_train_freq``
low-level updates, every ``policy_delay``-th update where the SAC level has one: SHIRO's code's mode, ``+code``).
"""

from __future__ import annotations

import argparse
import csv
import inspect
import json
import os

import numpy as np

from sb3_shiro.common.arguments import existing_dir, file_to_write, finite
from sb3_shiro.common.run_files import CONFIG_FILE, PROGRESS_FILE

#: env steps at which the temperature is printed
REPORT_STEPS = (50_000, 100_000, 200_000, 300_000)


def read_run(folder: str, level: str) -> dict:
    """The run's label, its temperature and entropy columns (finite rows only) and its temperature steps per env step."""
    from sb3_shiro import HierarchicalSAC
    from sb3_shiro.hsac.config import HierarchyConfig
    from sb3_shiro.plotting import read_progress, run_label

    with open(os.path.join(folder, CONFIG_FILE)) as f:
        config = json.load(f)
    columns = read_progress(os.path.join(folder, PROGRESS_FILE))
    key = f"train/{level}_ent_coef"
    if key not in columns:
        raise SystemExit(f"{folder}: its progress.csv has no {key} (the {level} level is no SAC-family level)")
    steps, alpha = columns["time/total_timesteps"], columns[key]
    entropy = columns.get(f"train/{level}_entropy", np.full(len(steps), np.nan))
    target = columns.get(f"temperature/{level}_target_entropy", np.full(len(steps), np.nan))
    keep = np.isfinite(steps) & np.isfinite(alpha)
    defaults = {k: p.default for k, p in inspect.signature(HierarchicalSAC).parameters.items()}
    code = HierarchyConfig.from_keywords(config["variant"]).levels[level].get("shiro_code", False)
    delay = defaults["policy_delay"] if code else 1  # the SAC family's own delay is 1 unless learner kwargs say so
    per_step = 1.0 / (config.get("subgoal_freq") or defaults["subgoal_freq"]) if level == "high" else 1.0
    return dict(
        folder=folder,
        label=run_label(config),
        steps=steps[keep],
        alpha=alpha[keep],
        entropy=entropy[keep],
        target=float(np.nanmean(target)) if np.isfinite(target).any() else float("nan"),
        adam_limit=defaults["ent_coef_learning_rate"] * per_step / delay,
    )


def decay_rate(steps: np.ndarray, alpha: np.ndarray, start: float, end: float) -> float:
    """``-d log(alpha) / dt`` per env step: the least-squares slope of ``log(alpha)`` over ``[start, end]``."""
    inside = (steps >= start) & (steps <= end) & (alpha > 0)
    if inside.sum() < 2:
        return float("nan")
    return float(-np.polyfit(steps[inside], np.log(alpha[inside]), 1)[0])


def at(steps: np.ndarray, values: np.ndarray, step: float) -> float:
    """The logged value at the last row at or before ``step`` (NaN before the first row or past the run's end)."""
    if len(steps) == 0 or step < steps[0] or step > steps[-1] + 1:
        return float("nan")
    return float(values[np.searchsorted(steps, step, side="right") - 1])


def summary(runs: list[dict], start: float, end: float) -> list[dict]:
    """One row per run: temperatures at ``REPORT_STEPS``, the late entropy, the fitted and Adam's decay rates."""
    rows = []
    for r in runs:
        late = r["entropy"][r["steps"] >= 0.75 * r["steps"][-1]]
        rows.append(
            {
                "run": r["label"],
                **{f"alpha_{s // 1000}k": at(r["steps"], r["alpha"], s) for s in REPORT_STEPS},
                "late_entropy": float(np.nanmean(late)) if np.isfinite(late).any() else float("nan"),
                "target_entropy": r["target"],
                "decay_per_step": decay_rate(r["steps"], r["alpha"], start, end),
                "adam_limit_per_step": r["adam_limit"],
            }
        )
    first = rows[0]["decay_per_step"]
    for row in rows:
        row["decay_vs_first"] = row["decay_per_step"] / first if first else float("nan")
    return rows


def plot(runs: list[dict], level: str, path: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_e) = plt.subplots(1, 2, figsize=(10, 3.8))
    for i, r in enumerate(runs):
        color = f"C{i}"
        ax_t.plot(r["steps"], r["alpha"], color=color, label=r["label"])
        ok = np.isfinite(r["entropy"])
        ax_e.plot(r["steps"][ok], r["entropy"][ok], color=color, lw=0.8, label=r["label"])
    targets = {r["target"] for r in runs if np.isfinite(r["target"])}
    for t in targets:
        ax_e.axhline(t, color="k", ls="--", lw=0.8, label=f"target {t:g}")
    ax_t.set_yscale("log")
    ax_t.set_ylabel(f"{level}-level temperature alpha")
    ax_e.set_ylabel(f"{level}-level policy entropy (-log pi)")
    for ax in (ax_t, ax_e):
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def step_bound(text: str) -> float:
    """An argparse type: env steps as a number, ``inf`` allowed (the run's end), ``nan`` not."""
    if text.strip().lower() in ("inf", "+inf", "infinity", "+infinity"):
        return float("inf")
    return finite(text)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "runs", type=existing_dir, nargs="+", help="sb3-shiro train run folders; the first is the rates' reference"
    )
    parser.add_argument("--level", choices=("high", "low"), default="high")
    parser.add_argument("--fit-from", type=finite, default=50_000, help="env steps: the fit's start")
    parser.add_argument("--fit-to", type=step_bound, default=float("inf"), help="env steps: the fit's end (inf: the run's)")
    parser.add_argument(
        "--out", type=file_to_write, default=None, metavar="PNG", help="draw the temperatures and entropies here"
    )
    parser.add_argument("--csv", type=file_to_write, default=None, metavar="CSV", help="write the summary rows here")
    args = parser.parse_args(argv)
    if args.fit_from >= args.fit_to:
        parser.error(f"--fit-from ({args.fit_from:g}) must be below --fit-to ({args.fit_to:g})")
    for folder in args.runs:
        missing = [name for name in (CONFIG_FILE, PROGRESS_FILE) if not os.path.isfile(os.path.join(folder, name))]
        if missing:
            parser.error(f"argument runs: {folder!r} has no {' or '.join(missing)} (not an sb3-shiro train run folder)")
    runs = [read_run(folder, args.level) for folder in args.runs]
    rows = summary(runs, args.fit_from, args.fit_to)
    keys = list(rows[0])
    print(" | ".join(keys))
    for row in rows:
        print(" | ".join(row[k] if isinstance(row[k], str) else f"{row[k]:.4g}" for k in keys))
    if args.csv:
        os.makedirs(os.path.dirname(os.path.abspath(args.csv)), exist_ok=True)
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=keys)
            writer.writeheader()
            writer.writerows(rows)
    if args.out:
        print(plot(runs, args.level, args.out))


if __name__ == "__main__":
    main()
