"""rl-baselines3-zoo bridge: train, tune and replay ``HierarchicalSAC`` with rl_zoo3's own scripts.

    python -m sb3_shiro.zoo train --algo hsac --env ShiroAntMaze-v0 [-conf my_hsac.yml] [--variant hiro]
    python -m sb3_shiro.zoo train --algo hsac --env ShiroPointMaze-v0 -optimize --n-trials 20 --storage sqlite:///hsac.db
    python -m sb3_shiro.zoo enjoy --algo hsac --env ShiroPointMaze-v0 -f logs/

rl_zoo3 has no plugin mechanism (its ``--algo`` choices are fixed before ``--gym-packages`` are imported),
so this module registers the algorithm under the key ``hsac`` in rl_zoo3's ``ALGOS``,
``HYPERPARAMS_SAMPLER`` and ``HYPERPARAMS_CONVERTER`` and then runs rl_zoo3's ``train`` / ``enjoy``.

Only this module imports rl_zoo3, and only inside functions (``register``, ``main``, ``make_model``):
importing rl_zoo3 replaces Gymnasium's ``TimeLimit`` globally, so ``import sb3_shiro.zoo`` by itself
changes nothing and the sampler/converter can be used without the zoo.

What the bridge adds to the zoo's command line:

* ``train`` without ``-conf`` reads the shipped ``zoo_configs/<algo>.yml`` (``CONFIG_DIR``: ``hsac``; the flat
  baselines ``sac``, ``tqc`` and ``crossq`` on our env ids).
* ``train --variant NAME`` sets the ``variant`` hyperparameter (same as ``--hyperparams variant:"'NAME'"``): a
  preset, with the command line's modifiers (``PRESET[+high=KIND][+low=KIND][+code]``), which
  ``HierarchicalSAC`` reads as the command line does.
* ``-optimize`` samples the hierarchy's own hyperparameters (``sample_hsac_params``) and merges the sampled
  network sizes into the config's ``policy_kwargs`` instead of replacing them; reloading a trial with
  ``--storage ... --study-name ... --trial-id N`` merges the same way.
* a trial whose update produced a non-finite loss (``FloatingPointError``) is pruned, not fatal to the study.
* a budget (``-n``) at or below the config's ``learning_starts`` is warned about: no update would happen.
"""

from __future__ import annotations

import inspect
import sys
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import sb3_shiro  # noqa: F401  (registers the env ids before the zoo validates --env)
from sb3_shiro.envs import ENV_IDS
from sb3_shiro.hsac import VARIANTS, HierarchicalSAC
from sb3_shiro.hsac.config import LEVEL_KEYWORDS, SETTING_OF, HierarchyConfig, parse_variant
from sb3_shiro.hsac.levels import FLAT_BASELINES
from sb3_shiro.learners.spec import parse_ent_coef

#: rl_zoo3 key of the algorithm.
ALGO_KEY = "hsac"

#: Network sizes the sampler chooses from, per level (``high_net_arch`` / ``low_net_arch``).
NET_ARCHS: dict[str, list[int]] = {
    "small": [64, 64],
    "medium": [256, 256],
    "paper": [300, 300],
    "big": [400, 300],
}
SUBGOAL_FREQS = [5, 10, 15, 20]
#: log-uniform ranges around the paper's values (alpha_high 1.0, alpha_low 0.1, TD3 std 1.0)
TEMPERATURE_RANGES = {"high": (0.05, 5.0), "low": (0.005, 0.5)}
NOISE_STD_RANGE = (0.1, 2.0)
#: a KL constraint the config sets (``low_kl_coef`` or ``low_kl_target``) is tuned log-uniformly within this
#: factor either side of the config's value (its scale depends on the env and the low level's kind)
KL_SEARCH_FACTOR = 10.0

_USAGE = __doc__.split("\n\n")[1]
#: What ``train --help`` shows before rl_zoo3's own help, which does not know the bridge's option.
_TRAIN_HELP = (
    "the bridge's option (before rl_zoo3's, below):\n"
    "  --variant NAME   --algo hsac: a HierarchicalSAC preset, with the command line's modifiers\n"
    "                   (PRESET[+high=KIND][+low=KIND][+code]); sets the variant hyperparameter\n"
)
_SAMPLER_CONTEXT = threading.local()  # the hyperparameters of the study being optimized (per Optuna thread)


# ------------------------------------------------------------------------------------------------
# Optuna: sampler and converter
def _levels(hyperparams: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each level's options (kind, temperature or noise) of the config's hierarchy: its variant and level keywords."""
    variant = hyperparams.get("variant", sb3_shiro.DEFAULT_VARIANT)
    explicit = {k: hyperparams[k] for k in LEVEL_KEYWORDS if k in hyperparams}
    return HierarchyConfig.from_keywords(variant, hyperparams.get("reference"), explicit).levels


def convert_hsac_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Optuna parameters (``trial.params``) -> ``HierarchicalSAC`` keywords.

    ``{high,low}_net`` (a ``NET_ARCHS`` name) -> ``policy_kwargs`` ``{high,low}_net_arch``;
    ``{level}_ent_coef_init`` (learned temperature) -> ``{level}_ent_coef="auto_<init>"``;
    everything else is already a constructor keyword. The returned ``policy_kwargs`` hold only the
    sampled entries: the bridge merges them into the config's ``policy_kwargs``.
    """
    hyperparams = dict(sampled_params)
    policy_kwargs: dict[str, Any] = {}
    for level in ("high", "low"):
        net = hyperparams.pop(f"{level}_net", None)
        if net is not None:
            policy_kwargs[f"{level}_net_arch"] = list(NET_ARCHS[net])
        init = hyperparams.pop(f"{level}_ent_coef_init", None)
        if init is not None:
            hyperparams[f"{level}_ent_coef"] = f"auto_{init}"
    if policy_kwargs:
        hyperparams["policy_kwargs"] = policy_kwargs
    return hyperparams


def sample_hsac_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """rl_zoo3 sampler for the hierarchy: critic and actor learning rates, ``subgoal_freq``, both reward
    scales, per-level network sizes, per level its temperature (SAC, CrossQ, TQC: constant, or the initial
    value when learned, as in the config's variant; plus ``ent_coef_learning_rate``) or exploration std (TD3),
    and the low level's KL constraint where the config sets one (within ``KL_SEARCH_FACTOR`` of its value).

    The result's ``policy_kwargs`` are the config's (``activation_fn``, ``n_critics``, ``net_arch``, ...)
    updated with the sampled sizes.
    """
    base = getattr(_SAMPLER_CONTEXT, "hyperparams", None) or {}
    raw: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "actor_learning_rate": trial.suggest_float("actor_learning_rate", 1e-5, 1e-3, log=True),
        "subgoal_freq": trial.suggest_categorical("subgoal_freq", SUBGOAL_FREQS),
        "high_reward_scale": trial.suggest_float("high_reward_scale", 0.01, 1.0, log=True),
        "low_reward_scale": trial.suggest_float("low_reward_scale", 0.1, 10.0, log=True),
        "high_net": trial.suggest_categorical("high_net", list(NET_ARCHS)),
        "low_net": trial.suggest_categorical("low_net", list(NET_ARCHS)),
    }
    any_learned = False
    for level, options in _levels(base).items():  # a temperature where the level has one, else its noise
        if SETTING_OF[f"{level}_ent_coef"].takes(options):
            learned = parse_ent_coef(options["ent_coef"])[1]
            name = f"{level}_ent_coef_init" if learned else f"{level}_ent_coef"
            raw[name] = trial.suggest_float(name, *TEMPERATURE_RANGES[level], log=True)
            any_learned |= learned
        elif SETTING_OF[f"{level}_noise_std"].takes(options):
            raw[f"{level}_noise_std"] = trial.suggest_float(f"{level}_noise_std", *NOISE_STD_RANGE, log=True)
    if any_learned:
        raw["ent_coef_learning_rate"] = trial.suggest_float("ent_coef_learning_rate", 1e-5, 1e-3, log=True)
    for name in ("low_kl_coef", "low_kl_target"):
        value = base.get(name)
        if value:  # 0 or None: no constraint to tune
            raw[name] = trial.suggest_float(name, value / KL_SEARCH_FACTOR, value * KL_SEARCH_FACTOR, log=True)
    hyperparams = convert_hsac_params(raw)
    for key in ("high_ent_coef", "low_ent_coef"):
        if key in hyperparams:
            trial.set_user_attr(key, hyperparams[key])
    hyperparams["policy_kwargs"] = {**(base.get("policy_kwargs") or {}), **hyperparams.get("policy_kwargs", {})}
    return hyperparams


def _merge_policy_kwargs(current: Any, trial_kwargs: dict[str, Any], current_wins: bool) -> Any:
    """Merge a reloaded trial's ``policy_kwargs`` with the config's (an eval-able string, a dict or None)."""
    if current is None:
        return dict(trial_kwargs)
    if isinstance(current, str):  # rl_zoo3 evaluates it later, in rl_zoo3.exp_manager's namespace
        return f"dict({trial_kwargs!r}, **{current})" if current_wins else f"dict({current}, **{trial_kwargs!r})"
    return {**trial_kwargs, **current} if current_wins else {**current, **trial_kwargs}


# ------------------------------------------------------------------------------------------------
# registration
_MANAGER_CLASS: type | None = None


def _experiment_manager_class() -> type:
    """rl_zoo3's ``ExperimentManager`` with the bridge's ``policy_kwargs`` merging and NaN pruning."""
    global _MANAGER_CLASS
    if _MANAGER_CLASS is not None:
        return _MANAGER_CLASS
    import optuna
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import ALGOS

    class ShiroExperimentManager(ExperimentManager):
        _trial_policy_kwargs: dict[str, Any] | None = None

        def load_trial(
            self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True
        ) -> dict[str, Any]:
            params = super().load_trial(storage, study_name, trial_id, convert)
            if convert and self.algo == ALGO_KEY and "policy_kwargs" in params:
                params = dict(params)
                self._trial_policy_kwargs = params.pop("policy_kwargs")  # merged in read_hyperparameters
            return params

        def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
            hyperparams, saved = super().read_hyperparameters()
            if self._trial_policy_kwargs:
                cli_given = "policy_kwargs" in (self.custom_hyperparams or {})
                merged = _merge_policy_kwargs(hyperparams.get("policy_kwargs"), self._trial_policy_kwargs, cli_given)
                hyperparams["policy_kwargs"] = saved["policy_kwargs"] = merged
                print(f"policy_kwargs merged with the trial's: {merged}")
            return hyperparams, saved

        def setup_experiment(self) -> tuple[Any, dict[str, Any]] | None:
            result = super().setup_experiment()
            if result is not None:
                warn_if_no_update(result[0], self.n_timesteps)
            elif self.optimize_hyperparameters:  # the trials' models are built later, from these hyperparameters
                warm_up = inspect.signature(ALGOS[self.algo]).parameters.get("learning_starts")
                if warm_up is not None:  # an off-policy algorithm
                    starts = int(self._hyperparams.get("learning_starts", warm_up.default))
                    _warn_no_update(self.n_timesteps, starts, "every trial")
            return result

        def objective(self, trial: optuna.Trial) -> float:
            _SAMPLER_CONTEXT.hyperparams = self._hyperparams
            try:
                return super().objective(trial)
            except FloatingPointError as e:  # HierarchicalSAC raises it on a non-finite loss
                print(f"trial {trial.number} pruned: {e}")
                raise optuna.TrialPruned() from e

    _MANAGER_CLASS = ShiroExperimentManager
    return _MANAGER_CLASS


def warn_if_no_update(model: Any, n_timesteps: int) -> bool:
    """Warn where an off-policy model's budget is at or below its warm-up (``learning_starts``): the zoo would
    train no update and still save a "best" model; returns whether it warned."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    return isinstance(model, OffPolicyAlgorithm) and _warn_no_update(n_timesteps, model.learning_starts, "the run")


def _warn_no_update(n_timesteps: int, learning_starts: int, what: str) -> bool:
    """``warn_if_no_update``'s warning, for ``what`` (the run, or every trial of a study)."""
    if n_timesteps > learning_starts:
        return False
    warnings.warn(
        f"-n {n_timesteps} is at or below learning_starts {learning_starts}: {what} ends in its warm-up of "
        "random actions, with no gradient update (its saved and 'best' models are untrained); give -n more than "
        f"{learning_starts}, or a shorter warm-up (--hyperparams learning_starts:N)",
        UserWarning,
        stacklevel=3,
    )
    return True


def register(key: str = ALGO_KEY) -> None:
    """Add ``HierarchicalSAC`` and its sampler/converter to rl_zoo3 under ``key`` (idempotent).

    Refuses to replace an entry that rl_zoo3 (or someone else) already holds under that key.
    """
    import rl_zoo3.exp_manager
    import rl_zoo3.train
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS

    entries = (
        ("ALGOS", ALGOS, HierarchicalSAC),
        ("HYPERPARAMS_SAMPLER", HYPERPARAMS_SAMPLER, sample_hsac_params),
        ("HYPERPARAMS_CONVERTER", HYPERPARAMS_CONVERTER, convert_hsac_params),
    )
    for name, table, value in entries:
        current = table.get(key)
        if current is not None and current is not value:
            raise RuntimeError(f"rl_zoo3's {name} already holds {key!r} ({current!r}); refusing to overwrite it")
    for _, table, value in entries:
        table[key] = value
    # the zoo's modules imported the dicts by name: the same objects, rebound in case a version copies them
    for module in (rl_zoo3.train, rl_zoo3.exp_manager):
        module.ALGOS = ALGOS
    rl_zoo3.exp_manager.HYPERPARAMS_SAMPLER = HYPERPARAMS_SAMPLER
    rl_zoo3.exp_manager.HYPERPARAMS_CONVERTER = HYPERPARAMS_CONVERTER
    rl_zoo3.train.ExperimentManager = _experiment_manager_class()


# ------------------------------------------------------------------------------------------------
# configs
#: Where the shipped configs live: the copy an installed wheel carries in the package (setup.py puts it there), else
#: the checkout's top-level ``zoo_configs/`` (an editable install, or a checkout on the path).
_PACKAGE = Path(__file__).resolve().parent
CONFIG_DIR = _PACKAGE / "zoo_configs" if (_PACKAGE / "zoo_configs").is_dir() else _PACKAGE.parent / "zoo_configs"


def default_config(algo: str, env_id: str | None = None) -> str | None:
    """The shipped config for ``algo`` (``hsac`` always, the ``FLAT_BASELINES`` for our env ids), or None."""
    if algo != ALGO_KEY and not (algo in FLAT_BASELINES and env_id in ENV_IDS):
        return None
    path = CONFIG_DIR / f"{algo}.yml"
    if path.is_file():
        return str(path)
    if algo == ALGO_KEY:
        raise SystemExit(f"no shipped {algo}.yml found (looked in {CONFIG_DIR}); pass -conf PATH")
    return None


def _option_value(args: list[str], names: Sequence[str]) -> str | None:
    value = None
    for i, token in enumerate(args):
        name, eq, rest = token.partition("=")
        if name in names:
            value = rest if eq else (args[i + 1] if i + 1 < len(args) else None)
    return value


def _is_hyperparams_flag(token: str) -> bool:
    name = token.partition("=")[0]
    return name == "-params" or (len(name) >= 4 and "--hyperparams".startswith(name))


def prepare_train_args(args: Sequence[str]) -> list[str]:
    """The bridge's ``train`` options -> rl_zoo3's: ``--variant`` into ``--hyperparams``, default ``-conf``."""
    args = list(args)
    variant = None
    for i, token in enumerate(args):
        if token == "--variant" or token.startswith("--variant="):
            if token == "--variant":
                if i + 1 >= len(args):
                    raise SystemExit("--variant needs a value")
                variant = args[i + 1]
                del args[i : i + 2]
            else:
                variant = token.partition("=")[2]
                del args[i]
            break
    if any(t == "--variant" or t.startswith("--variant=") for t in args):
        raise SystemExit("--variant given twice")
    flags = [i for i, t in enumerate(args) if _is_hyperparams_flag(t)]
    if len(flags) > 1:
        names = " and ".join(args[i].partition("=")[0] for i in flags)
        raise SystemExit(
            f"{names}: hyperparameters given {len(flags)} times; rl_zoo3 keeps only the last, so give them all after "
            "one -params"
        )
    algo = _option_value(args, ["--algo"]) or "ppo"
    env_id = _option_value(args, ["--env"])
    if variant is not None:
        if algo != ALGO_KEY:
            raise SystemExit(f"--variant applies to --algo {ALGO_KEY}, not {algo}")
        try:
            preset, implied = parse_variant(variant)
        except ValueError as err:
            raise SystemExit(f"--variant: {err}") from None
        if preset not in VARIANTS:
            raise SystemExit(f"--variant {variant!r} is a flat baseline: use --algo {preset}")
        given = [f"variant:{variant!r}"]  # HierarchicalSAC reads the whole name, as the command line does
        named = {"variant", *implied}  # what the name sets: refused in --hyperparams too, before anything runs
        if flags:  # the one --hyperparams: add the variant to it
            i = flags[0]
            name, eq, first = args[i].partition("=")
            values = args[i + 1 :]
            end = next((j for j, t in enumerate(values) if t.startswith("-")), len(values))
            for value in ([first] if eq else []) + values[:end]:
                key = value.partition(":")[0]
                if key in named:
                    raise SystemExit(f"{key} is given both by --variant {variant} and by --hyperparams")
            args[i : i + 1] = [name, *given] + ([first] if eq else [])
        else:
            args += ["--hyperparams", *given]
    if _option_value(args, ["-conf", "--conf-file", "--conf"]) is None:
        conf = default_config(algo, env_id)
        if conf is not None:
            print(f"sb3_shiro.zoo: using the shipped config {conf}")
            args = ["-conf", conf, *args]  # first, so that any spelling of -conf given later wins
    return args


def make_model(
    env_id: str,
    algo: str = ALGO_KEY,
    conf: str | None = None,
    hyperparams: dict[str, Any] | None = None,
    log_folder: str = "logs",
    seed: int = 0,
    verbose: int = 0,
) -> tuple[Any, dict[str, Any]]:
    """Build (do not train) the model that ``train --algo ALGO --env ENV_ID -conf CONF`` would train:
    rl_zoo3's ``ExperimentManager`` reads and preprocesses the config (``hyperparams`` act like
    ``--hyperparams``), creates the env and the model; logs and config.yml go under ``log_folder``.
    Returns ``(model, saved_hyperparams)``; this imports rl_zoo3 (see the module docstring)."""
    import argparse

    register()
    conf = conf or default_config(algo, env_id)
    manager = _experiment_manager_class()(
        argparse.Namespace(),
        algo,
        env_id,
        log_folder,
        eval_freq=-1,
        hyperparams=hyperparams,
        seed=seed,
        verbose=verbose,
        config=conf,
        device="cpu",
    )
    model, saved = manager.setup_experiment()
    return model, saved


# ------------------------------------------------------------------------------------------------
# enjoy: the zoo's list of off-policy algorithms (which get buffer_size=1 for replay) lacks ours
class _ReplayLoader:
    """``ALGOS[key]`` during ``enjoy``: loads a ``HierarchicalSAC`` without allocating its replay buffers."""

    @staticmethod
    def load(path: Any, *args: Any, **kwargs: Any) -> HierarchicalSAC:
        kwargs.setdefault("buffer_size", 1)
        kwargs.setdefault("high_buffer_size", 1)
        return HierarchicalSAC.load(path, *args, **kwargs)


def _run_enjoy() -> None:
    import rl_zoo3.enjoy
    from rl_zoo3.utils import ALGOS

    ALGOS[ALGO_KEY] = _ReplayLoader
    try:
        rl_zoo3.enjoy.enjoy()
    finally:
        ALGOS[ALGO_KEY] = HierarchicalSAC


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sb3_shiro.zoo {train,enjoy} [rl_zoo3 options]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_USAGE.rstrip() + "\n\nrl_zoo3's options: python -m sb3_shiro.zoo train --help (or enjoy --help)")
        return 0
    command, rest = argv[0], argv[1:]
    if command not in ("train", "enjoy"):
        raise SystemExit(f"unknown command {command!r}: use train or enjoy")
    register()
    if command == "train" and any(t in ("-h", "--help") for t in rest):
        print(_TRAIN_HELP)
    if command == "train":
        rest = prepare_train_args(rest)
    saved_argv = sys.argv
    sys.argv = [f"python -m sb3_shiro.zoo {command}", *rest]
    try:
        if command == "train":
            import rl_zoo3.train

            rl_zoo3.train.train()
        else:
            _run_enjoy()
    finally:
        sys.argv = saved_argv
    return 0


__all__ = [
    "ALGO_KEY",
    "CONFIG_DIR",
    "KL_SEARCH_FACTOR",
    "NET_ARCHS",
    "convert_hsac_params",
    "default_config",
    "main",
    "make_model",
    "prepare_train_args",
    "register",
    "sample_hsac_params",
    "warn_if_no_update",
]

if __name__ == "__main__":  # run the imported module, so that a later ``import sb3_shiro.zoo`` gets the same objects
    from sb3_shiro.zoo import main as _main

    sys.exit(_main())
