"""Command line for the paper's experiments.

    sb3-shiro train  --env ShiroPointMaze-v0 --variant shiro-hl-learned --timesteps 30000 --log-dir runs/demo
    sb3-shiro ablate --envs ShiroPointMaze-v0 --variants hiro shiro-hl-learned sac --seeds 0 1 2 --log-dir runs/grid
    sb3-shiro plot   runs/grid

A variant is a HierarchicalSAC preset, optionally with other learner kinds for its levels
(``shiro-hl-learned+low=crossq``, ``hiro+high=sac+low=tqc``) and/or ``+code`` (its SAC levels as SHIRO's code
runs them, ``reference="shiro-code"``: ``shiro-hl-learned+code``), or a flat baseline: ``sac`` (or the
``flat-sac`` command) trains SB3's plain SAC, the paper's non-hierarchical baseline, and ``tqc`` / ``crossq``
sb3-contrib's TQC / CrossQ, all logged and evaluated the same way.
"""

from __future__ import annotations

import argparse
import inspect
import os
import sys
from collections.abc import Sequence
from typing import Any

from sb3_shiro import failures, runs
from sb3_shiro.checkpoints import KEEP_LAST
from sb3_shiro.common.arguments import at_least, finite, folder_to_write, random_seed, torch_device
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.hsac import LOW_NEXT_SUBGOALS
from sb3_shiro.hsac.levels import DEFAULT_NET_ARCH, DEFAULT_VARIANT, FLAT_BASELINES, LEARNER_KINDS
from sb3_shiro.learners.spec import parse_ent_coef


def _ent_coef_arg(text: str) -> float | str:
    """A temperature as ``HierarchicalSAC`` takes it: a float, or ``auto`` / ``auto_<init>`` kept as text."""
    try:
        _, learned = parse_ent_coef(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text if learned else float(text)


#: The options every training command shares, one entry each: the parser adds them, and a run's config holds
#: their values under their names (``--n-envs`` -> ``n_envs``); ``runs.HIERARCHY_OPTIONS`` are the model's.
RUN_OPTIONS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("--timesteps", dict(type=at_least(1), default=30_000, help="env steps of the run (a total)")),
    ("--n-envs", dict(type=at_least(1), default=1, help="training envs, stepped together")),
    (
        "--learning-starts",
        dict(
            type=at_least(0),
            default=inspect.signature(HierarchicalSAC).parameters["learning_starts"].default,
            help="warm-up steps of random actions before the first update",
        ),
    ),
    (
        "--net-arch",
        dict(type=at_least(1), nargs="+", default=list(DEFAULT_NET_ARCH), help="hidden layers of every network"),
    ),
    (
        "--eval-freq",
        dict(type=at_least(1), default=5000, help="env steps between evaluations (at most --timesteps, so that one runs)"),
    ),
    ("--eval-episodes", dict(type=at_least(1), default=10, help="episodes per evaluation goal")),
    (
        "--eval-goals",
        dict(
            type=finite,
            nargs="+",
            default=None,
            metavar="X",
            help="goals to evaluate on, one after another (e.g. 16 0 16 16 0 16); default: the env's "
            "(HIRO's three AntMaze goals for the U-mazes)",
        ),
    ),
    (
        "--low-zero-xy",
        dict(
            action="store_true",
            help="zero x, y in the low level's input, as HIRO's official code does (default: it sees them)",
        ),
    ),
    (
        "--low-next-subgoal",
        dict(
            choices=LOW_NEXT_SUBGOALS,
            default=LOW_NEXT_SUBGOALS[0],
            help="the subgoal in the low level's stored next input where a segment ends: h(s, g, s') carried on "
            "(transition), or the next segment's, chosen from s' as HIRO's TF code does (new)",
        ),
    ),
    (
        "--low-ent-coef",
        dict(
            type=_ent_coef_arg,
            default=None,
            metavar="ALPHA",
            help="the low level's SAC temperature: a number (constant), 'auto' or 'auto_<init>' (default: the variant's)",
        ),
    ),
    (
        "--low-kl-coef",
        dict(
            type=finite,
            default=0.0,
            metavar="C",
            help="soft KL constraint: each low-level actor step minimises its loss plus C * KL(pi_new || pi_old) (0: off)",
        ),
    ),
    (
        "--low-kl-target",
        dict(
            type=finite,
            default=None,
            metavar="EPS",
            help="hard KL constraint: a learned multiplier holds the mean KL per low-level actor update at or below EPS",
        ),
    ),
    (
        "--subgoal-key",
        dict(
            choices=("observation", "achieved_goal"),
            default=None,
            help="observation key the subgoal dims index into (default: the env's: achieved_goal for "
            "gymnasium-robotics' AntMaze, else observation)",
        ),
    ),
    (
        "--subgoal-indices",
        dict(
            type=int,
            nargs="+",
            default=None,
            metavar="I",
            help="subgoal dims of that key (default: the env's declaration, or those derived for gymnasium-robotics' "
            "mazes and Fetch envs, else all of its dims)",
        ),
    ),
    (
        "--subgoal-limits",
        dict(
            type=finite,
            nargs="+",
            default=None,
            metavar="L",
            help="half-range of each subgoal dim (default: the env's subgoal_space, or the limits derived for "
            "gymnasium-robotics' mazes and Fetch envs)",
        ),
    ),
    ("--log-interval", dict(type=at_least(1), default=4, help="episodes between log dumps")),
    ("--device", dict(type=torch_device, default="auto", help="torch device (auto: a GPU where there is one)")),
    ("--threads", dict(type=at_least(1), default=1, help="torch threads per run (runs in parallel want 1 each)")),
    (
        "--checkpoint-every",
        dict(
            type=at_least(0),
            default=0,
            help="env steps between checkpoints of a hierarchy (model, buffers, random states; 0: none; the flat "
            "baselines write none)",
        ),
    ),
    (
        "--keep-checkpoints",
        dict(type=at_least(1), default=KEEP_LAST, help="complete checkpoints kept per run (with --checkpoint-every)"),
    ),
)
#: The options of ``train --resume``: the others come from the run's config.json.
RESUME_OPTIONS = ("resume", *runs.RESUMABLE)


def _dest(flag: str) -> str:
    """The config key (and argparse dest) of a flag."""
    return flag.lstrip("-").replace("-", "_")


def _flag(key: str) -> str:
    """The flag of a config key."""
    return f"--{key.replace('_', '-')}"


def _add_train_options(t: argparse.ArgumentParser, command: str) -> None:
    """``train``'s and ``flat-sac``'s options: the run's own (env, variant, seed, folder, reporting, resume) and
    ``RUN_OPTIONS``."""
    t.add_argument(
        "--env",
        default="ShiroPointMaze-v0",
        help="a goal env's Gymnasium id, or module:Id (as gym.make takes it) for an env the module registers",
    )
    if command == "train":
        t.add_argument(
            "--variant",
            default=DEFAULT_VARIANT,
            help="a HierarchicalSAC preset (PRESET+low=KIND / +high=KIND: another learner kind for a "
            f"level: {', '.join(LEARNER_KINDS)}; +code: its SAC levels as SHIRO's code runs them), or a flat "
            f"baseline: {', '.join(FLAT_BASELINES)}",
        )
    t.add_argument("--seed", type=random_seed, default=0, help="seed of the model and the envs (0 to 2**32 - 1)")
    t.add_argument("--log-dir", type=folder_to_write, default="runs/demo", help="the run folder (logs, checkpoints, model)")
    for flag, options in RUN_OPTIONS:
        t.add_argument(flag, **options)
    t.add_argument(
        "--progress-bar",
        action="store_true",
        default=None,  # not given: the bar on a terminal unless --status-every asks for status lines
        help="SB3's progress bar (default on a terminal, unless --status-every is given), in place of the status "
        "lines: refused with a --status-every other than 0",
    )
    t.add_argument(
        "--status-every",
        type=at_least(0),
        default=10_000,
        metavar="N",
        help="without a progress bar, print a one-line status every N env steps and at least once a minute (0: "
        "none), and a line per evaluation; a terminal shows the bar instead unless N is given (--progress-bar takes "
        "only N = 0)",
    )
    t.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR from its newest intact checkpoint, with its config.json (only "
        "--timesteps, a new total, --verbose, --progress-bar and --status-every can be given); a finished run is "
        "left alone unless --timesteps asks for more steps",
    )
    t.add_argument("--verbose", action="store_true", help="also print SB3's log table")


def given_options(args: argparse.Namespace) -> set[str]:
    """The options of a train / flat-sac command line that were given (not left at their defaults); for
    ``args`` not parsed by ``main``, those whose value differs from the default."""
    probe = argparse.ArgumentParser(add_help=False)
    _add_train_options(probe, getattr(args, "command", "train"))
    defaults = vars(probe.parse_args([]))
    argv = getattr(args, "argv", None)
    if argv is None:
        return {dest for dest, default in defaults.items() if getattr(args, dest, default) != default}
    unset = object()  # attributes already in the namespace are not given their defaults
    parsed = probe.parse_known_args(argv[1:], namespace=argparse.Namespace(**dict.fromkeys(defaults, unset)))[0]
    return {dest for dest, value in vars(parsed).items() if value is not unset}


def run_config(args: argparse.Namespace) -> dict[str, Any]:
    """The run config of parsed options (a grid's runs each add their env, variant, seed and folder)."""
    config = {_dest(flag): getattr(args, _dest(flag)) for flag, _ in RUN_OPTIONS}
    config.update(
        verbose=getattr(args, "verbose", False), progress_bar=progress_bar(args), status_every=getattr(args, "status_every", 0)
    )
    return config


def progress_bar(args: argparse.Namespace) -> bool | None:
    """The run's ``progress_bar``: True with ``--progress-bar``; False where ``--status-every N`` (N > 0) is given
    without it, so that a terminal shows the status lines asked for, not its default bar; else None (the bar on a
    terminal, status lines elsewhere: ``runs``)."""
    if getattr(args, "progress_bar", None):
        return True
    if getattr(args, "status_every", 0) and "status_every" in given_options(args):
        return False
    return None


def check_hierarchy_options(args: argparse.Namespace, variants: Sequence[str]) -> None:
    """The hierarchy's options (``runs.HIERARCHY_OPTIONS``) are refused for the flat baselines, which have no low
    level and no subgoals, before any run folder is written."""
    defaults = {_dest(flag): options.get("default", False) for flag, options in RUN_OPTIONS}
    given = [_flag(key) for key in runs.HIERARCHY_OPTIONS if getattr(args, key) != defaults[key]]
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
    for flag, values in (("--envs", args.envs), ("--variants", args.variants), ("--seeds", args.seeds)):
        repeated = sorted({str(v) for v in values if values.count(v) > 1})
        if repeated:
            raise runs.BadOptions(f"{flag} repeats {', '.join(repeated)}: give each once")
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
        shown = ", ".join(f"{_flag(d)} (the run's: {config.get(d, 'none')!r})" for d in refused)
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
    runs.check_names([args.env], [args.variant])
    check_checkpoint_options(args, [args.variant])
    check_hierarchy_options(args, [args.variant])
    config = {**run_config(args), "env": args.env, "variant": args.variant, "seed": args.seed, "log_dir": args.log_dir}
    runs.train_run(config)


def cmd_flat_sac(args: argparse.Namespace) -> None:
    """``train --variant sac``."""
    args.variant = "sac"
    cmd_train(args)


def cmd_ablate(args: argparse.Namespace) -> list[str]:
    """Run the grid, skipping finished runs (their folder has ``done.json``) and resuming interrupted
    ones from their latest checkpoint; returns the folders run."""
    runs.check_names(args.envs, args.variants)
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


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written, and each option's default after its help (where the help does not say it)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        hidden = action.default is None or action.default is False or action.default == argparse.SUPPRESS
        if "default" in text or hidden or not action.option_strings:
            return text
        shown = " ".join(map(str, action.default)) if isinstance(action.default, list) else action.default
        return f"{text} (default: {shown})"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-shiro", description=__doc__, formatter_class=_HelpFormatter)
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
        _add_train_options(t, name)
        t.set_defaults(func=func)
    a = command("ablate", "the grid envs x variants x seeds, resumable, in parallel")
    a.add_argument("--envs", nargs="+", default=["ShiroPointMaze-v0"], help="goal envs' Gymnasium ids (or module:Id)")
    a.add_argument(
        "--variants",
        nargs="+",
        default=["hiro", DEFAULT_VARIANT],
        help="presets (PRESET+low=KIND for another low-level learner, PRESET+code for SHIRO's code's SAC levels) "
        f"and flat baselines ({', '.join(FLAT_BASELINES)})",
    )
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
    for flag, options in RUN_OPTIONS:
        a.add_argument(flag, **options)
    a.set_defaults(func=cmd_ablate)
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
