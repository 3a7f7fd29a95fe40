"""Command line for the paper's experiments.

    sb3-shiro train  --env ShiroPointMaze-v0 --variant shiro-hl-learned --timesteps 30000
    sb3-shiro ablate --envs ShiroPointMaze-v0 --variants hiro shiro-hl-learned sac --seeds 0 1 2 --log-dir runs/grid
    sb3-shiro plot   runs
    sb3-shiro zoo    train --algo hsac --env ShiroPointMaze-v0       (rl-zoo3, on the shipped zoo_configs/hsac.yml)

A variant is a HierarchicalSAC preset, optionally with other learner kinds for its levels
(shiro-hl-learned+low=crossq, hiro+high=sac+low=tqc) and/or +code (its SAC levels as SHIRO's code runs them:
shiro-hl-learned+code), or a flat baseline: sac (or the flat-sac command) trains SB3's plain SAC, the paper's
non-hierarchical baseline, and tqc / crossq sb3-contrib's TQC / CrossQ, all logged and evaluated the same way.
Each run has its folder, runs/ENV/VARIANT/seed_SEED unless --log-dir says otherwise; training into a folder that
holds the same run continues it.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

from sb3_shiro import failures, run_setup, runs
from sb3_shiro.checkpoints import KEEP_LAST
from sb3_shiro.cli_options import (
    RESUME_OPTIONS,
    RUN_OPTIONS,
    VARIANT_HELP,
    add_train_options,
    dest,
    flag,
    given_options,
    progress_bar,
    run_config,
)
from sb3_shiro.common.arguments import at_least, folder_to_write, random_seed
from sb3_shiro.hsac.levels import DEFAULT_VARIANT, FLAT_BASELINES


def check_hierarchy_options(args: argparse.Namespace, variants: Sequence[str]) -> None:
    """The hierarchy's options (``run_setup.HIERARCHY_OPTIONS``) are refused for the flat baselines, which have no low
    level and no subgoals, before any run folder is written."""
    defaults = {dest(name): options.get("default", False) for name, options in RUN_OPTIONS}
    given = [flag(key) for key in run_setup.HIERARCHY_OPTIONS if getattr(args, key) != defaults[key]]
    flat = [v for v in variants if v in FLAT_BASELINES]
    if given and flat:
        raise runs.BadOptions(
            f"{', '.join(given)} is for HierarchicalSAC variants (the flat {flat[0]} baseline has no "
            "low level and no subgoals)"
        )


def check_checkpoint_options(args: argparse.Namespace, variants: Sequence[str]) -> None:
    """``--keep-checkpoints`` needs ``--checkpoint-every``, and checkpoints need a hierarchy to checkpoint (the flat
    baselines write none): refused rather than ignored."""
    if args.keep_checkpoints != KEEP_LAST and not args.checkpoint_every:
        raise runs.BadOptions("--keep-checkpoints applies to checkpoints: give --checkpoint-every N too")
    if args.checkpoint_every and all(v in FLAT_BASELINES for v in variants):
        flat = f"the flat {variants[0]} baseline" if len(variants) == 1 else f"the flat baselines {', '.join(variants)}"
        raise runs.BadOptions(f"--checkpoint-every is for HierarchicalSAC variants, not {flat}")


def _check_grid_options(args: argparse.Namespace) -> None:
    """A grid's names are each given once (a repeated one would be one run counted twice), and ``--address`` is Ray's."""
    for option, values in (("--envs", args.envs), ("--variants", args.variants), ("--seeds", args.seeds)):
        repeated = sorted({str(v) for v in values if values.count(v) > 1})
        if repeated:
            raise runs.BadOptions(f"{option} repeats {', '.join(repeated)}: give each once")
    if args.address is not None and args.backend != "ray":
        raise runs.BadOptions("--address is a Ray cluster's: give --backend ray too")
    if args.address is not None and args.workers is not None:
        raise runs.BadOptions(
            f"--workers {args.workers} would be ignored: on the Ray cluster at --address the cluster's CPUs decide how "
            "many runs go at once (one CPU each)"
        )


def _resume_config(args: argparse.Namespace) -> dict[str, Any]:
    """The run's config.json, after refusing the options a resume cannot honour (it uses the run's own)."""
    config = runs.read_config(args.resume)
    if config is None:
        raise runs.BadOptions(f"--resume {args.resume!r}: no config.json there (not a run folder)")
    refused = sorted(given_options(args) - set(RESUME_OPTIONS))
    if refused:
        shown = ", ".join(f"{flag(d)} (the run's: {config.get(d, 'none')!r})" for d in refused)
        raise runs.BadOptions(
            f"--resume {args.resume!r} continues the run with its own config.json; refused: {shown}. "
            "With --resume only --timesteps (a new total), --verbose, --progress-bar and --status-every can be given"
        )
    return config


def check_report_options(args: argparse.Namespace) -> None:
    """``--progress-bar`` with status lines (``--status-every N``, N > 0) is refused: the status lines are printed in
    place of a progress bar, so one of the two would be dropped."""
    if args.progress_bar and args.status_every and "status_every" in given_options(args):
        raise runs.BadOptions(
            f"--progress-bar and --status-every {args.status_every} do not go together: the status lines are "
            "printed in place of a progress bar; give one of them (or --status-every 0 with the bar)"
        )


def cmd_train(args: argparse.Namespace) -> None:
    """Train one run, or resume one (``--resume``)."""
    check_report_options(args)
    if args.resume:
        config = _resume_config(args)
        timesteps = args.timesteps if "timesteps" in given_options(args) else None
        config.update(verbose=args.verbose, progress_bar=progress_bar(args), status_every=args.status_every)
        runs.train_run(config, resume=True, timesteps=timesteps)
        return
    run_setup.check_names([args.env], [args.variant])
    check_checkpoint_options(args, [args.variant])
    check_hierarchy_options(args, [args.variant])
    log_dir = args.log_dir or runs.run_folder("runs", args.env, args.variant, args.seed)
    config = {**run_config(args), "env": args.env, "variant": args.variant, "seed": args.seed, "log_dir": log_dir}
    runs.start_or_continue(config)


def cmd_flat_sac(args: argparse.Namespace) -> None:
    """``train --variant sac``."""
    args.variant = "sac"
    cmd_train(args)


def cmd_ablate(args: argparse.Namespace) -> list[str]:
    """Run the grid, skipping finished runs (their folder has ``done.json``) and resuming interrupted
    ones from their latest checkpoint; returns the folders run."""
    run_setup.check_names(args.envs, args.variants)
    _check_grid_options(args)
    check_checkpoint_options(args, args.variants)
    check_hierarchy_options(args, args.variants)
    base = run_config(args)
    runs.check_budget(base)  # the grid's runs share them: refused here, before any run, as train refuses them
    runs.check_eval_freq(base)
    grid = runs.grid_configs(base, args.envs, args.variants, args.seeds, args.log_dir)
    todo = [c for c in grid if not runs.finished(c)]
    print(f"{len(grid)} runs in the grid, {len(grid) - len(todo)} finished, {len(todo)} to run ({args.backend})", flush=True)
    if not todo:
        return []
    workers = args.workers or os.cpu_count() or 1
    results = runs.run_grid(todo, args.backend, workers, args.address)
    problems = [why for _, why in results if why is not None]
    if problems:
        raise runs.RunRefused(f"{len(problems)} of the grid's runs were not run:\n" + "\n".join(problems))
    return [log_dir for log_dir, _ in results]


def cmd_plot(args: argparse.Namespace) -> list[str]:
    """Draw the figures of the runs under the given folders; prints their paths."""
    from sb3_shiro.plotting import plot_all

    try:
        paths = plot_all(args.dirs, args.out)
    except (FileNotFoundError, ValueError) as err:  # no runs; runs that cannot be drawn together (it says which)
        raise runs.BadOptions(str(err)) from None
    for p in paths:
        print(p)
    return paths


def cmd_zoo(args: argparse.Namespace) -> None:
    """``python -m sb3_shiro.zoo`` (the rl-zoo3 bridge; its shipped configs are the default ``-conf``)."""
    from sb3_shiro.zoo import main as zoo_main

    zoo_main(args.zoo_args)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written, and each option's default after its help (where the help does not say it)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        hidden = action.default is None or action.default is False or action.default == argparse.SUPPRESS
        if "default" in text or hidden or not action.option_strings:
            return text
        shown = " ".join(map(str, action.default)) if isinstance(action.default, list) else action.default
        return f"{text} (default: {shown})"


class _Parser(argparse.ArgumentParser):
    """argparse's parser, whose usage error is the error and one line that says where the help is (not the usage
    block: a long command's usage buries its one line)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n  see: {self.prog} --help\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sb3-shiro", description=__doc__, formatter_class=_HelpFormatter)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help=f"show a failure's traceback (also: {failures.DEBUG_VARIABLE}=1)")
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, help_text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help_text, parents=[common], formatter_class=_HelpFormatter)

    for name, func, help_text in (
        ("train", cmd_train, "train one variant on one env"),
        ("flat-sac", cmd_flat_sac, "train SB3's flat SAC baseline on one env"),
    ):
        t = command(name, help_text)
        add_train_options(t, name)
        t.set_defaults(func=func)
    a = command("ablate", "the grid envs x variants x seeds, resumable, in parallel")
    a.add_argument("--envs", nargs="+", default=["ShiroPointMaze-v0"], help="goal envs' Gymnasium ids (or module:Id)")
    a.add_argument("--variants", nargs="+", default=["hiro", DEFAULT_VARIANT], help=f"each {VARIANT_HELP}")
    a.add_argument("--seeds", type=random_seed, nargs="+", default=[0, 1, 2], help="one run per seed")
    a.add_argument(
        "--log-dir",
        type=folder_to_write,
        default="runs/ablate",
        help="the grid's folder: a run per LOG_DIR/ENV/VARIANT/seed_S",
    )
    a.add_argument(
        "--workers",
        type=at_least(1),
        default=None,
        help="parallel runs (default: cores; with --address the Ray cluster's CPUs decide, and it is refused)",
    )
    a.add_argument("--backend", choices=("process", "ray"), default="process", help="worker processes, or Ray tasks")
    a.add_argument("--address", default=None, help="Ray cluster address, with --backend ray (default: a local Ray)")
    for name, options in RUN_OPTIONS:
        a.add_argument(name, **options)
    a.set_defaults(func=cmd_ablate)
    z = command("zoo", "rl-zoo3's train / enjoy / -optimize with HierarchicalSAC as --algo hsac (python -m sb3_shiro.zoo)")
    z.add_argument("zoo_args", nargs=argparse.REMAINDER, metavar="train|enjoy ...", help="rl-zoo3's command and options")
    z.set_defaults(func=cmd_zoo)
    p = command("plot", "draw the paper's figures from the runs under the given folders")
    p.add_argument("dirs", nargs="+", help="folders holding runs (searched below)")
    p.add_argument("--out", type=folder_to_write, default=None, help="folder for the PNGs (default: the first dir)")
    p.set_defaults(func=cmd_plot)
    return parser


class CommandFailed(SystemExit):
    """A failed command: its exit status (2 for a usage error), its message (printed to stderr) as ``str()``."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(status)
        self.message = message

    def __str__(self) -> str:
        return self.message


def main(argv: Sequence[str] | None = None) -> int:
    """Run a command; a failure prints one or two lines to stderr and exits with its status (no traceback
    unless ``--debug`` or ``SB3_SHIRO_DEBUG=1``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # for given_options
    debug = failures.debugging(args.debug)
    try:
        with failures.quiet_threads(not debug) as thread_failures:
            args.func(args)
    except (Exception, KeyboardInterrupt) as err:
        if debug:
            raise
        failure = failures.describe(err, getattr(args, "resume", None) or getattr(args, "log_dir", None))
        for line in failure.lines:
            print(f"sb3-shiro {args.command}: {line}" if line is failure.lines[0] else f"  {line}", file=sys.stderr)
        raise CommandFailed("\n".join(failure.lines), failure.status) from None
    for err in thread_failures:  # the command went on: say what failed beside it
        print(f"sb3-shiro {args.command}: {failures.describe(err).lines[0]} (in a background thread)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
