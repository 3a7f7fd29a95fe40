"""The command line's options of a run, each written once: the parser adds them, a run's config.json holds their values
under their names (``--n-envs`` -> ``n_envs``), and ``runs`` builds the model from them; the levels' settings come
from ``hsac.config.SETTINGS`` (``--high-ent-coef``, ``--policy-delay``, ...), with help that says which level kinds
take them. Also the argparse types that read a hierarchy's names and files (for the benchmark scripts too)."""

from __future__ import annotations

import argparse
import ast
import inspect
import math
from collections.abc import Callable
from typing import Any

from sb3_shiro import runs
from sb3_shiro.checkpoints import KEEP_LAST
from sb3_shiro.common.arguments import at_least, finite, folder_to_write, random_seed, torch_device
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.config import SETTINGS, LevelSetting, parse_variant
from sb3_shiro.hsac.levels import CODE_MODIFIER, DEFAULT_NET_ARCH, DEFAULT_VARIANT, FLAT_BASELINES, VARIANTS
from sb3_shiro.hsac.model_file import check_model_file
from sb3_shiro.hsac.options import LOW_NEXT_SUBGOALS
from sb3_shiro.hsac.subgoal_space import SUBGOAL_KEYS
from sb3_shiro.learners import LEARNER_KINDS


def hierarchy_variant(text: str) -> str:
    """A hierarchy's variant as the command line names it (``PRESET[+high=KIND][+low=KIND][+code]``), not a flat
    baseline."""
    try:
        preset, _ = parse_variant(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    if preset not in VARIANTS:
        raise argparse.ArgumentTypeError(f"{text!r} is a flat baseline, not a hierarchy; choose one of {sorted(VARIANTS)}")
    return text


def model_file(text: str) -> str:
    """A readable HierarchicalSAC model zip, found as ``HierarchicalSAC.load`` finds it (``.zip`` added where missing)."""
    try:
        check_model_file(text)
    except (FileNotFoundError, ValueError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _setting_type(setting: LevelSetting, keyword: str) -> Callable[[str], Any]:
    """The argparse type of a level setting: its text parsed, then checked as the model checks it."""

    def parse(text: str) -> Any:
        try:
            value = setting.parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {setting.expects}, got {text!r}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        try:
            return setting.check(keyword, value)
        except (TypeError, ValueError) as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    parse.__name__ = keyword  # argparse names the type in its own messages
    return parse


class _LearnerOptions(argparse.Action):
    """``KEY=VALUE ...`` into a dict of a level's learner options (a VALUE is a Python literal: 10, 0.5, [256, 256];
    a bare word stays text: critic_loss=mse); the model checks them against the level's kind."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        options = {}
        for text in values:
            key, eq, value = text.partition("=")
            if not eq or not key.isidentifier():
                raise argparse.ArgumentError(self, f"expected KEY=VALUE, got {text!r}")
            try:
                options[key] = ast.literal_eval(value)
            except (ValueError, SyntaxError):
                options[key] = value
        setattr(namespace, self.dest, options)


def _setting_options() -> tuple[tuple[str, dict[str, Any]], ...]:
    """The flag of each level setting: ``--high-ent-coef`` ... ``--low-kl-multiplier-lr``."""
    options = []
    for setting in SETTINGS:
        for level, keyword in (
            zip(setting.levels, setting.keywords) if setting.per_level else [(setting.levels[-1], setting.keywords[0])]
        ):
            what = setting.help.replace("the level", f"the {level} level", 1) if setting.per_level else setting.help
            help_text = f"{what}; for {setting.applies_to}"
            metavar = None if setting.choices else setting.metavar
            kind = dict(choices=setting.choices) if setting.choices else dict(type=_setting_type(setting, keyword))
            options.append(
                (f"--{keyword.replace('_', '-')}", dict(**kind, default=setting.default, metavar=metavar, help=help_text))
            )
    for level in ("high", "low"):
        help_text = (
            f"options of the {level} level's learner kind that the hierarchy does not set, as HierarchicalSAC's "
            f"{level}_learner_kwargs (e.g. n_quantiles=10 for TQC, critic_net_arch=[256,256] for CrossQ, actor_q=first "
            "for SAC; VALUE a Python literal)"
        )
        learner = dict(action=_LearnerOptions, nargs="+", default=None, metavar="KEY=VALUE", help=help_text)
        options.append((f"--{level}-learner-kwargs", learner))
    return tuple(options)


#: The options every training command shares, one entry each; ``runs.HIERARCHY_OPTIONS`` are the model's.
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
    ("--net-arch", dict(type=at_least(1), nargs="+", default=list(DEFAULT_NET_ARCH), help="hidden layers of every network")),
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
    *_setting_options(),
    (
        "--subgoal-key",
        dict(
            choices=SUBGOAL_KEYS,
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
#: What ``--variant`` takes, in words.
VARIANT_HELP = (
    f"a HierarchicalSAC preset: {', '.join(sorted(VARIANTS))}; optionally +high=KIND / +low=KIND (another learner "
    f"kind for a level: {', '.join(LEARNER_KINDS)}) and +{CODE_MODIFIER} (its SAC levels as SHIRO's code runs them), "
    f"e.g. {DEFAULT_VARIANT}+low=tqc; or a flat baseline: {', '.join(FLAT_BASELINES)}"
)


def dest(flag: str) -> str:
    """The config key (and argparse dest) of a flag."""
    return flag.lstrip("-").replace("-", "_")


def flag(key: str) -> str:
    """The flag of a config key."""
    return f"--{key.replace('_', '-')}"


def add_train_options(t: argparse.ArgumentParser, command: str) -> None:
    """``train``'s and ``flat-sac``'s options: the run's own (env, variant, seed, folder, reporting, resume) and
    ``RUN_OPTIONS``."""
    t.add_argument(
        "--env",
        default="ShiroPointMaze-v0",
        help="a goal env's Gymnasium id, or module:Id (as gym.make takes it) for an env the module registers",
    )
    if command == "train":
        t.add_argument("--variant", default=DEFAULT_VARIANT, help=VARIANT_HELP)
    t.add_argument("--seed", type=random_seed, default=0, help="seed of the model and the envs (0 to 2**32 - 1)")
    t.add_argument(
        "--log-dir",
        type=folder_to_write,
        default=None,
        help="the run folder (logs, checkpoints, model); default runs/ENV/VARIANT/seed_SEED, as ablate lays out its "
        "runs; a folder that holds this run already continues it (or says it is finished)",
    )
    for name, options in RUN_OPTIONS:
        t.add_argument(name, **options)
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
    add_train_options(probe, getattr(args, "command", "train"))
    defaults = vars(probe.parse_args([]))
    argv = getattr(args, "argv", None)
    if argv is None:
        return {name for name, default in defaults.items() if getattr(args, name, default) != default}
    unset = object()  # attributes already in the namespace are not given their defaults
    parsed = probe.parse_known_args(argv[1:], namespace=argparse.Namespace(**dict.fromkeys(defaults, unset)))[0]
    return {name for name, value in vars(parsed).items() if value is not unset}


def progress_bar(args: argparse.Namespace) -> bool | None:
    """The run's ``progress_bar``: True with ``--progress-bar``; False where ``--status-every N`` (N > 0) is given
    without it, so that a terminal shows the status lines asked for, not its default bar; else None (the bar on a
    terminal, status lines elsewhere: ``runs``)."""
    if getattr(args, "progress_bar", None):
        return True
    if getattr(args, "status_every", 0) and "status_every" in given_options(args):
        return False
    return None


def run_config(args: argparse.Namespace) -> dict[str, Any]:
    """The run config of parsed options (a grid's runs each add their env, variant, seed and folder)."""
    config = {dest(name): getattr(args, dest(name)) for name, _ in RUN_OPTIONS}
    config.update(
        verbose=getattr(args, "verbose", False), progress_bar=progress_bar(args), status_every=getattr(args, "status_every", 0)
    )
    return config
