"""Ant low-level probe: how fast does each low-level learner learn to follow subgoals on the Ant maze?

Only the low level learns. The high level is replaced by uniform random subgoals in the subgoal box, a new
one every c = 10 steps, held through its period by the hierarchy's goal transition (the absolute target
s_0 + g stays put); it never trains, so there is no off-policy correction. Every ``--eval-every`` env steps
(and before training), deterministic episodes with fresh random subgoals measure the share of the subgoal
distance closed per period, ``sum(||g|| - ||s_0 + g - s_c||) / sum(||g||)`` over all periods, on all 15
subgoal dimensions and on x, y, next to the same episodes (same seeds, same subgoals) under zero torque.

    python benchmarks/ant_low_level_probe.py --kinds td3 sac crossq tqc --timesteps 300000 --out runs/ant_probe
    python benchmarks/ant_low_level_probe.py --kinds crossq --timesteps 300000 --out runs/ant_probe   # one kind per process
    python benchmarks/ant_low_level_probe.py --kinds td3 --seed 1 --out runs/ant_probe_seed1   # another seed
    python benchmarks/ant_low_level_probe.py --report runs/ant_probe runs/ant_probe_seed1        # tables, summary

Paper settings for the low level: (300, 300) nets, actor lr 1e-4, critic lr 1e-3, batch 100, 200k buffer,
2,500 warm-up steps; TD3 with exploration std 1.0 (HIRO), the SAC family with a learned temperature from 0.1
(SHIRO's low level); CrossQ and TQC otherwise with sb3-contrib's defaults. One torch thread. Each kind writes
``OUT/KIND.csv`` as it goes (a kind whose CSV is complete is skipped), then ``OUT/probe.png`` and a Markdown
table of all kinds found under OUT are printed.

Resumable: after each evaluation the kind's model is checkpointed to ``OUT/KIND_checkpoint/`` (the library's
checkpoints: model, replay buffers, random states; the training episode is cut there, as a resumption cuts
it), so a rerun of the same command continues an interrupted kind from its last checkpoint and gives the
rows the uninterrupted run would have given (evaluation leaves the training state as it was, so a row that
was not written before the kill is written on resumption). The checkpoint is removed once the kind is complete.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import time

import gymnasium as gym
import numpy as np
import torch as th

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.checkpoints import checkpoint_now, complete_checkpoints, load_checkpoint
from sb3_shiro.common.arguments import at_least, existing_dir, folder_to_write, given
from sb3_shiro.hsac.policies import GoalMlpPolicy
from sb3_shiro.learners import LEARNER_KINDS

ENV_ID = "ShiroAntMaze-v0"
FIELDS = ("kind", "step", "share_all", "share_xy", "zero_all", "zero_xy", "seconds")
#: the file in ``--out`` that records the settings its CSVs were made with (a rerun with others is refused)
SETTINGS_FILE = "probe_settings.json"
#: the options that shape a kind's rows: a CSV is complete, or resumable, under these only
SETTINGS = ("seed", "timesteps", "eval_every", "eval_episodes")


class RandomSubgoalPolicy(GoalMlpPolicy):
    """The hierarchy's policy with the high level replaced by uniform random subgoals in the subgoal box."""

    def choose_subgoal(self, obs: th.Tensor, goal: th.Tensor, deterministic: bool) -> th.Tensor:
        u = th.rand(obs.shape[0], self.subgoal_low.shape[0], device=obs.device)
        return self.subgoal_low + u * (self.subgoal_high - self.subgoal_low)


def make_probe(kind: str, seed: int, warmup: int = 2500) -> HierarchicalSAC:
    """A hierarchy whose high level never trains (and draws random subgoals), with a ``kind`` low level."""
    return HierarchicalSAC(
        RandomSubgoalPolicy,
        ENV_ID,
        variant="shiro-ll-learned",
        low_learner=kind,
        seed=seed,
        learning_starts=warmup,
        high_train_freq=10**12,
        high_buffer_size=1,
        kl_interval=0,
    )


def period_shares(model: HierarchicalSAC, env: gym.Env, episodes: int, seed: int, zero_torque: bool) -> tuple[float, float]:
    """Share of the subgoal distance closed per period (all subgoal dims, x-y) over ``episodes`` deterministic
    episodes; the subgoals come from a forked torch generator seeded with ``seed``, so that the zero-torque
    episodes (``zero_torque``: the ant is sent zero actions) see the same ones."""
    idx, c = np.asarray(model.subgoal_indices), model.subgoal_freq
    sums = np.zeros((2, 2))  # (all, xy) x (closed, start distance)
    with th.random.fork_rng():
        th.manual_seed(seed)
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed + ep)
            state, start, done = None, True, False
            while not done:
                s0 = obs["observation"][idx]
                for i in range(c):
                    action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
                    if i == 0:
                        g = state[0][0].copy()
                    start = False
                    obs, _, terminated, truncated, _ = env.step(np.zeros_like(action) if zero_torque else action)
                    done = terminated or truncated
                    if done:
                        break
                left = s0 + g - obs["observation"][idx]
                for row, dims in enumerate((slice(None), slice(0, 2))):
                    d0, d1 = np.linalg.norm(g[dims]), np.linalg.norm(left[dims])
                    sums[row] += (d0 - d1, d0)
    return float(sums[0, 0] / sums[0, 1]), float(sums[1, 0] / sums[1, 1])


def read_rows(path: str) -> list[dict[str, str]]:
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def resume_point(kind: str, path: str, ckpt_root: str) -> tuple[HierarchicalSAC | None, list[dict[str, str]]]:
    """The kind's checkpointed model and the rows up to its step (later rows are dropped: the resumed run
    writes them again, the same); ``(None, [])`` where there is no checkpoint (a fresh start)."""
    found = complete_checkpoints(ckpt_root)
    if not found:
        return None, []
    step, folder = found[-1]
    model = load_checkpoint(folder, gym.make(ENV_ID))
    print(f"{kind}: resumed at step {step:,} from {folder}", flush=True)
    return model, [r for r in read_rows(path) if int(r["step"]) <= step]


def settings_of(args: argparse.Namespace) -> dict[str, int]:
    """The command's ``SETTINGS``, as ``SETTINGS_FILE`` records them."""
    return {name: getattr(args, name) for name in SETTINGS}


def settings_problem(out: str, settings: dict[str, int]) -> str | None:
    """Why a run with ``settings`` cannot go into ``out`` (its CSVs were made with other settings), or None.
    A folder from before ``SETTINGS_FILE`` is checked by its CSVs' evaluation steps alone."""
    path = os.path.join(out, SETTINGS_FILE)
    if os.path.exists(path):
        with open(path) as f:
            recorded = json.load(f)
        differ = [name for name in SETTINGS if recorded.get(name) != settings[name]]
        if differ:
            theirs = " ".join(f"--{n.replace('_', '-')} {recorded.get(n)}" for n in differ)
            mine = " ".join(f"--{n.replace('_', '-')} {settings[n]}" for n in differ)
            return (
                f"--out {out!r} holds a probe made with {theirs} ({path}), this command gives {mine}: "
                "rerun with its settings to continue it, or choose another --out"
            )
        return None
    points = list(range(0, settings["timesteps"] + 1, settings["eval_every"]))
    for kind in LEARNER_KINDS:
        steps = [int(r["step"]) for r in read_rows(os.path.join(out, f"{kind}.csv"))]
        if steps and steps != points[: len(steps)]:
            return (
                f"--out {out!r}: {kind}.csv has evaluations at steps {steps[:3]}... up to {steps[-1]:,}, not every "
                f"--eval-every {settings['eval_every']} up to --timesteps {settings['timesteps']}: it was made with "
                "other settings; choose another --out"
            )
    return None


def record_settings(out: str, settings: dict[str, int]) -> None:
    """Write ``SETTINGS_FILE`` in ``out`` where it is missing (a run starts, or a folder from before it continues)."""
    path = os.path.join(out, SETTINGS_FILE)
    if not os.path.exists(path):
        with open(path, "w") as f:
            json.dump(settings, f, indent=1)


def run_kind(kind: str, args: argparse.Namespace) -> None:
    path = os.path.join(args.out, f"{kind}.csv")
    ckpt_root = os.path.join(args.out, f"{kind}_checkpoint")
    points = list(range(0, args.timesteps + 1, args.eval_every))
    if len(read_rows(path)) == len(points):
        print(f"{kind}: {path} is complete, skipped", flush=True)
        return
    model, rows = resume_point(kind, path, ckpt_root)
    resumed_at = -1 if model is None else model.num_timesteps  # that step's checkpoint exists
    if model is None:
        model = make_probe(kind, args.seed)
    env = gym.make(ENV_ID)
    zero = period_shares(model, env, args.eval_episodes, args.seed + 1000, zero_torque=True)
    start = time.time() - (float(rows[-1]["seconds"]) if rows else 0.0)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        writer.writerows(rows)
        f.flush()
        for step in points[len(rows) :]:
            if step > model.num_timesteps:
                model.learn(step - model.num_timesteps, reset_num_timesteps=False)
            share = period_shares(model, env, args.eval_episodes, args.seed + 1000, zero_torque=False)
            if resumed_at < step < points[-1]:
                checkpoint_now(model, ckpt_root, keep_last=1)
            row = dict(
                kind=kind,
                step=step,
                share_all=share[0],
                share_xy=share[1],
                zero_all=zero[0],
                zero_xy=zero[1],
                seconds=time.time() - start,
            )
            writer.writerow(row)
            f.flush()
            rate = step / max(row["seconds"], 1e-9)
            print(
                f"{kind:>7} {step:>8} steps: closed {share[0]:+.3f} (all dims) {share[1]:+.3f} (x, y); zero torque "
                f"{zero[0]:+.3f} / {zero[1]:+.3f}; {row['seconds']:.0f} s ({rate:.0f} steps/s)",
                flush=True,
            )
    shutil.rmtree(ckpt_root, ignore_errors=True)


def probe_runs(out: str) -> dict[str, list[dict[str, str]]]:
    """The rows of each kind's CSV in ``out``, for the kinds that have any (in ``LEARNER_KINDS`` order)."""
    runs = {k: read_rows(os.path.join(out, f"{k}.csv")) for k in LEARNER_KINDS}
    return {k: rows for k, rows in runs.items() if rows}


def report(out: str, runs: dict[str, list[dict[str, str]]] | None = None) -> None:
    """The Markdown table (every eval step, one column pair per kind) and ``probe.png`` in ``out``, from ``runs``
    (``probe_runs(out)``, read here when not given)."""
    runs = probe_runs(out) if runs is None else runs
    if not runs:
        return
    kinds = list(runs)
    steps = sorted({int(r["step"]) for rows in runs.values() for r in rows})
    print("\n| steps | " + " | ".join(f"{k}: all dims / x, y" for k in kinds) + " |")
    print("| --- |" + " --- |" * len(kinds))
    for step in steps:
        cells = []
        for k in kinds:
            row = next((r for r in runs[k] if int(r["step"]) == step), None)
            cells.append("" if row is None else f"{float(row['share_all']):+.3f} / {float(row['share_xy']):+.3f}")
        print(f"| {step:,} | " + " | ".join(cells) + " |")
    first = next(iter(runs.values()))[0]
    print(f"| zero torque | {float(first['zero_all']):+.3f} / {float(first['zero_xy']):+.3f} (the same subgoals) |")
    for k in kinds:
        print(f"{k}: {float(runs[k][-1]['seconds']) / 60:.0f} min for {int(runs[k][-1]['step']):,} steps")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, (col, zero_col, title) in zip(
        axes, (("share_all", "zero_all", "all 15 subgoal dims"), ("share_xy", "zero_xy", "x, y"))
    ):
        for k in kinds:
            xs, ys = [int(r["step"]) for r in runs[k]], [float(r[col]) for r in runs[k]]
            ax.plot(xs, ys, marker="o", ms=3, label=k, color=f"C{LEARNER_KINDS.index(k)}")  # one colour per kind
        ax.axhline(float(first[zero_col]), color="k", ls="--", lw=1, label="zero torque")
        ax.set_title(f"share of the subgoal distance closed per period: {title}", fontsize=9)
        ax.set_xlabel("env steps (low level only)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("share closed")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(out, "probe.png")
    fig.savefig(path, dpi=120)
    print(path)


def late_means(rows: list[dict[str, str]]) -> tuple[float, float, int]:
    """Mean shares (all dims, x-y) over the evaluations of the second half of training (step >= half the last
    step), and their count: one evaluation swings by ~0.03, so a run is summed up by several."""
    last = int(rows[-1]["step"])
    late = [r for r in rows if 2 * int(r["step"]) >= last]
    return (
        float(np.mean([float(r["share_all"]) for r in late])),
        float(np.mean([float(r["share_xy"]) for r in late])),
        len(late),
    )


def summary(found: dict[str, dict[str, list[dict[str, str]]]]) -> None:
    """Per kind and output folder (one seed each; ``found`` maps a folder to its ``probe_runs``): the final
    shares and the second-half means, then their mean over the folders that reached the kind's furthest step."""
    print("\n| kind | run (folder) | last step | final: all dims / x, y | second-half mean: all dims / x, y (evals) |")
    print("| --- | --- | --- | --- | --- |")
    for kind in LEARNER_KINDS:
        done = [(out, runs[kind], late_means(runs[kind])) for out, runs in found.items() if kind in runs]
        for out, rows, (a, xy, n) in done:
            final = f"{float(rows[-1]['share_all']):+.3f} / {float(rows[-1]['share_xy']):+.3f}"
            print(f"| {kind} | {out} | {int(rows[-1]['step']):,} | {final} | {a:+.3f} / {xy:+.3f} ({n}) |")
        last = max((int(rows[-1]["step"]) for _, rows, _ in done), default=0)
        full = [late[:2] for _, rows, late in done if int(rows[-1]["step"]) == last]  # a run still going would skew it
        if len(full) > 1:
            means = np.mean(full, axis=0)
            print(f"| {kind} | mean of {len(full)} | {last:,} | | {means[0]:+.3f} / {means[1]:+.3f} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kinds", nargs="+", default=list(LEARNER_KINDS), choices=LEARNER_KINDS)
    parser.add_argument("--timesteps", type=at_least(1), default=300_000)
    parser.add_argument("--eval-every", type=at_least(1), default=25_000)
    parser.add_argument(
        "--eval-episodes", type=at_least(1), default=4, help="500-step episodes (50 periods each) per evaluation"
    )
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument(
        "--out",
        type=folder_to_write,
        default="runs/ant_probe",
        help=f"the kinds' CSVs and checkpoints, and {SETTINGS_FILE} (their settings)",
    )
    parser.add_argument(
        "--report",
        type=existing_dir,
        nargs="+",
        metavar="OUT",
        help="train nothing: print each folder's table and probe.png, then the summary over the folders (one per seed)",
    )
    args = parser.parse_args(argv)
    if args.report:
        ignored = given(parser, args, ("kinds", *SETTINGS, "out"))
        if ignored:
            parser.error(f"--report trains nothing: {', '.join(ignored)} would be ignored")
        found = {out: probe_runs(out) for out in args.report}
        empty = [out for out, runs in found.items() if not runs]
        if empty:
            parser.error(f"--report: no probe CSV (KIND.csv with rows) in: {', '.join(empty)}")
        for out, runs in found.items():
            report(out, runs)
        summary(found)
        return
    if args.timesteps < args.eval_every:
        parser.error(f"--eval-every must be at most --timesteps, got {args.eval_every} and {args.timesteps}")
    settings = settings_of(args)
    if problem := settings_problem(args.out, settings):
        parser.error(problem)
    th.set_num_threads(1)
    os.makedirs(args.out, exist_ok=True)
    record_settings(args.out, settings)
    for kind in args.kinds:
        run_kind(kind, args)
    runs = probe_runs(args.out)
    report(args.out, runs)
    summary({args.out: runs})


if __name__ == "__main__":
    main()
