"""What a run is built from, checked before its folder is touched: its env (an id, ``module:Id``), its evaluation env
and goals, its model (a HierarchicalSAC variant, or a flat baseline); and the refusals of runs that cannot work
(``RunRefused``; ``BadOptions`` among them, the command line's fault, exit status 2)."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from sb3_shiro.common.run_files import PROGRESS_FILE
from sb3_shiro.evaluation import DEFAULT_EVAL_EPISODE_CAP, SUCCESS_KEYS, check_goal_taken, success_key
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.config import SETTING_OF, parse_variant
from sb3_shiro.hsac.levels import FLAT_BASELINES

#: The evaluation env of each training env (the paper's fixed goal); the others evaluate on themselves.
EVAL_IDS = {"ShiroAntMaze-v0": "ShiroAntMazeEval-v0", "ShiroPointMaze-v0": "ShiroPointMazeEval-v0"}
#: Config entries that are ``HierarchicalSAC`` keywords of the same name (None or absent: its default): the
#: levels' settings (``hsac.config.SETTINGS``) and the subgoals'; a flat baseline has no low level and no subgoals,
#: so none of them applies to it.
HIERARCHY_OPTIONS = ("low_zero_xy", "low_next_subgoal", *SETTING_OF, "high_learner_kwargs", "low_learner_kwargs")
HIERARCHY_OPTIONS += ("subgoal_key", "subgoal_indices", "subgoal_limits")
#: The flat baselines' settings that follow the hierarchy's instead of their library's defaults.
FLAT_SETTINGS = dict(buffer_size=200_000, batch_size=100)


class RunRefused(RuntimeError):
    """A run that cannot be started or resumed as asked (the message says why)."""


class BadOptions(RunRefused):
    """Options that cannot work: an unknown name, an env of the wrong kind, a missing or impossible option (a
    usage error: the command line exits with status 2)."""


class RunLocked(RunRefused):
    """Another process is writing the run folder."""


# ------------------------------------------------------------------------------------------------
# what a run is built from
def train_ids() -> list[str]:
    """Our env ids that train (their evaluation twins left out)."""
    from sb3_shiro.envs import ENV_IDS

    return [e for e in ENV_IDS if e not in EVAL_IDS.values()]


def check_env(env: str) -> None:
    """``BadOptions`` for an env id ``gym.make`` would not find, listing the valid ones: any registered Gymnasium
    id works (e.g. gymnasium-robotics' PointMaze_UMaze-v3), and ``module:Id``, gym.make's form for a user's env,
    imports the module first (it registers the id)."""
    from sb3_shiro.common.env_checks import find_env_id

    try:
        find_env_id(env, train_ids())
    except ImportError as err:
        raise BadOptions(f"--env {env}: {err}") from None
    except ValueError as err:
        raise BadOptions(str(err)) from None


def gym_id(env: str, evaluation: bool = False) -> str:
    """The id ``gym.make`` is given for a run's env (``evaluation``: its evaluation twin, ``EVAL_IDS``), with the
    module that registers it, so that worker processes register it too: ``module:Id`` as given, else ours."""
    module, _, name = env.rpartition(":")
    return f"{module or 'sb3_shiro'}:{EVAL_IDS.get(name, name) if evaluation else name}"


def check_names(envs: Sequence[str], variants: Sequence[str]) -> None:
    """Unknown names are refused with the list of valid ones (``check_env``)."""
    for env in envs:
        check_env(env)
    for variant in variants:
        try:
            parse_variant(variant)
        except ValueError as err:
            raise BadOptions(str(err)) from None


def make_eval_env(env: str) -> gym.Env:
    """The evaluation env of a training env id; ``BadOptions`` where it cannot be made or is no goal env (a Dict
    observation with ``observation`` and ``desired_goal``, which every run here needs)."""
    try:
        made = gym.make(gym_id(env, evaluation=True))
    except gym.error.Error as err:  # a missing dependency, an unknown version, ...
        raise BadOptions(f"--env {env} cannot be made: {type(err).__name__}: {err}") from None
    space = made.observation_space
    if not isinstance(space, gym.spaces.Dict) or not {"observation", "desired_goal"} <= set(space.spaces):
        made.close()
        raise BadOptions(
            f"--env {env} is not a goal env: its observation space is {space}, and sb3-shiro trains envs whose "
            "observation is a Dict with 'observation' and 'desired_goal' (ours, or gymnasium-robotics' mazes and "
            "Fetch envs)"
        )
    return made


def build_env(config: dict[str, Any]):
    """The run's training VecEnv (string entry point, so SubprocVecEnv workers know the id), each env's
    observations checked against its space; flattened after the check for CrossQ, which has no policy for Dict
    observations."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_shiro.common.env_checks import ObservationShapeCheck

    wrapper = _checked_flat_env if config["variant"] == "crossq" else ObservationShapeCheck
    return make_vec_env(gym_id(config["env"]), n_envs=config["n_envs"], seed=config["seed"], wrapper_class=wrapper)


def _checked_flat_env(env):
    """``ObservationShapeCheck`` on the Dict observations, then gymnasium's ``FlattenObservation``."""
    from gymnasium.wrappers import FlattenObservation

    from sb3_shiro.common.env_checks import ObservationShapeCheck

    return FlattenObservation(ObservationShapeCheck(env))


def build_model(config: dict[str, Any], env):
    """HierarchicalSAC for a variant name; SB3's SAC, sb3-contrib's TQC or CrossQ for a flat baseline (their
    own defaults, with the run's nets and warm-up and ``FLAT_SETTINGS``); same env. ``BadOptions`` where a
    hierarchy's options fail its checks that need no env; a ``ValueError`` where they do not fit the env."""
    common = dict(
        seed=config["seed"],
        learning_starts=config["learning_starts"],
        device=config["device"],
        verbose=0,
        policy_kwargs=dict(net_arch=list(config["net_arch"])),
    )
    variant = config["variant"]
    if variant in FLAT_BASELINES:
        flat = {**FLAT_SETTINGS, **common}
        if variant == "sac":
            from stable_baselines3 import SAC

            return SAC("MultiInputPolicy", env, learning_rate=3e-4, **flat)
        if variant == "tqc":
            from sb3_contrib import TQC

            return TQC("MultiInputPolicy", env, **flat)
        from sb3_contrib import CrossQ

        return CrossQ("MlpPolicy", env, **flat)
    options = {k: config[k] for k in HIERARCHY_OPTIONS if config.get(k) is not None}
    settings = dict(variant=variant, **options, **common)
    try:  # the checks that need no env (as ``load`` builds it): their failure is the options' alone, not the env's
        HierarchicalSAC("GoalMlp", None, **settings, _init_setup_model=False)
    except (TypeError, ValueError) as err:
        raise BadOptions(str(err)) from None
    return HierarchicalSAC("GoalMlp", env, **settings)


def resolve_eval_goals(flat: Sequence[float] | None, eval_env) -> list[list[float]] | None:
    """``eval_goals`` (flat numbers, one goal after another) as goals of the eval env's goal dimension;
    none given: the env's ``eval_goals`` (HIRO's three for the U-mazes), else None (the env's own goals)."""
    goal_dim = eval_env.observation_space["desired_goal"].shape[0]
    if flat is None:
        goals = getattr(eval_env.unwrapped, "eval_goals", None)
        return None if goals is None else [[float(v) for v in g] for g in goals]
    if len(flat) == 0 or len(flat) % goal_dim:
        raise BadOptions(
            f"--eval-goals needs a multiple of the goal dimension ({goal_dim}) of numbers, got {len(flat)}: {list(flat)}"
        )
    return [[float(v) for v in flat[i : i + goal_dim]] for i in range(0, len(flat), goal_dim)]


def check_eval_env(env: str, goals: Sequence[Sequence[float]] | None) -> None:
    """``BadOptions``, before training, for an eval env the evaluations would fail on only later (at the first
    evaluation, maybe hours in): one that picks its own goals whatever reset's options say (gymnasium-robotics'
    envs; checked for given ``goals`` only), or one whose episode ends with no success flag (none of
    ``SUCCESS_KEYS``) in any step's info. Tried on a copy of the eval env (so that the run's own keeps its state),
    from a reset as an evaluation's (with the last given goal), with random actions, until a step reports a flag or
    the episode ends; an env with no time limit is scored, as the evaluation scores it, on its
    ``DEFAULT_EVAL_EPISODE_CAP``-th step. An env that drops the flag on the last step only is not caught."""
    probe = make_eval_env(env)
    try:
        for goal in goals or ():
            observation, _ = probe.reset(seed=0, options={"goal": list(goal)})
            check_goal_taken(observation["desired_goal"], goal, f"the eval env of --env {env}", option="--eval-goals")
        if not goals:
            probe.reset(seed=0)
        probe.action_space.seed(0)
        ended = False
        for _ in range(DEFAULT_EVAL_EPISODE_CAP):
            *_, terminated, truncated, info = probe.step(probe.action_space.sample())
            if success_key(info) is not None:
                return
            if terminated or truncated:
                ended = True
                break
        if not ended and getattr(probe.spec, "max_episode_steps", None) is not None:
            return  # a time limit beyond the cap: its last step cannot be seen here
    except ValueError as err:
        raise BadOptions(str(err)) from None
    finally:
        probe.close()
    raise BadOptions(
        f"--env {env}: the eval env's step info has none of {list(SUCCESS_KEYS)} (its keys: {sorted(info)}), and "
        "the evaluations score an episode by that flag on its last step"
    )


def code_revision() -> str | None:
    """The git commit this package runs from (``+dirty`` with uncommitted changes); None outside a checkout."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(
            ["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", here, "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


def make_logger(log_dir: str, verbose: bool, resume_step: int | None):
    """CSV + TensorBoard (+ stdout) logger; on a resume the CSV is continued, cut back to ``resume_step``
    (evaluations once each), and TensorBoard drops the earlier events past that step."""
    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    from sb3_shiro.log_formats import AppendingCSVOutputFormat, TensorBoardOutputFormat

    formats = [
        AppendingCSVOutputFormat(os.path.join(log_dir, PROGRESS_FILE), resume_step),
        TensorBoardOutputFormat(log_dir, None if resume_step is None else resume_step + 1),
    ]
    if verbose:
        formats.insert(0, HumanOutputFormat(sys.stdout))
    return Logger(log_dir, formats)
