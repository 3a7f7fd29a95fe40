"""Reading run folders for the figures: ours (``config.json`` + ``evaluations.npz``) and rl-zoo3's, and ``progress.csv``."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sb3_shiro.common.run_files import BLOCK_KEY, CONFIG_FILE, EVALUATIONS_FILE, PROGRESS_FILE


@dataclass
class Run:
    """One training run's evaluations."""

    path: str
    env_id: str
    variant: str  # the preset, with the run's low-level overrides appended (``run_label``)
    seed: int
    timesteps: np.ndarray
    success_rate: np.ndarray
    final_xy: np.ndarray  # (n_evals, episodes, 2)
    subgoals_xy: np.ndarray  # (n_evals, episodes, decisions, 2)
    successes: np.ndarray | None = None  # (n_evals, episodes), goal-major when ``goals`` is set
    goals: np.ndarray | None = None  # (n_goals, goal_dim): the evaluation goals, None: the env's own
    final_block_xyz: np.ndarray | None = None  # (n_evals, episodes, 3 * n_blocks): None for an env without a block
    final_distance: np.ndarray | None = None  # (n_evals, episodes): each episode's last distance to its goal

    def success_by_goal(self) -> np.ndarray:
        """``(n_evals, n_goals)`` success rates, one column per evaluation goal."""
        if self.goals is None or self.successes is None:
            raise ValueError(f"{self.path}: its evaluations.npz has no per-goal evaluations")
        per_goal = episodes_per_goal(self.path, "successes", self.successes.shape[1], len(self.goals))
        return self.successes.reshape(len(self.successes), len(self.goals), per_goal).mean(-1)

    @property
    def has_successes(self) -> bool:
        """Whether the run recorded successes (a zoo run whose env reports no ``is_success`` has none)."""
        return self.successes is not None and self.successes.size > 0


def episodes_per_goal(path: str, what: str, n_episodes: int, n_goals: int) -> int:
    """Episodes per goal of a goal-major array of ``n_episodes`` episodes an evaluation; ValueError naming the
    run folder where they do not split evenly over its ``n_goals`` goals (each goal has as many episodes)."""
    if n_goals < 1 or n_episodes % n_goals:
        raise ValueError(
            f"{path}: evaluations.npz holds {n_episodes} episodes an evaluation in {what!r}, which do not split "
            f"evenly over its {n_goals} goals"
        )
    return n_episodes // n_goals


def run_label(config: dict) -> str:
    """The run's variant and the low-level settings that set it apart from the preset (temperature, KL
    constraint, x, y zeroed, the stored next subgoal), so that runs of one preset with different settings are
    drawn as different lines."""
    parts = [config["variant"]]
    if config.get("low_ent_coef") is not None:
        parts.append(f"alpha_low {config['low_ent_coef']}")
    if config.get("low_kl_coef"):
        parts.append(f"KL coef {config['low_kl_coef']:g}")
    if config.get("low_kl_target") is not None:
        parts.append(f"KL <= {config['low_kl_target']:g}")
    if config.get("low_zero_xy"):
        parts.append("x, y zeroed")
    if config.get("low_next_subgoal", "transition") != "transition":
        parts.append(f"next subgoal {config['low_next_subgoal']}")
    return ", ".join(parts)


def zoo_variant_label(config: dict) -> str:
    """A zoo run's variant in the command line's spelling (its ``config.yml``: the preset, ``+high=`` / ``+low=``
    for learner kinds it sets, ``+code`` for ``reference: shiro-code``)."""
    parts = [str(config.get("variant", "shiro-hl-learned"))]
    parts += [f"{level}={config[f'{level}_learner']}" for level in ("high", "low") if config.get(f"{level}_learner")]
    if config.get("reference") == "shiro-code":
        parts.append("code")
    return "+".join(parts)


def _load_yaml(path: str) -> dict:
    """An rl-zoo3 ``args.yml`` / ``config.yml`` (OrderedDict dumps), read without running arbitrary tags."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def ordered(loader, node):
        return dict(pair for item in loader.construct_sequence(node, deep=True) for pair in item)

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    with open(path) as f:
        return yaml.load(f, Loader=Loader) or {}


def _zoo_run_info(root: str, folders: list[str]) -> tuple[str, str, int] | None:
    """``(env, variant, seed)`` of an rl-zoo3 run folder (its ``ENV/args.yml``), or None if it is not one."""
    for name in folders:
        args_path = os.path.join(root, name, "args.yml")
        if os.path.exists(args_path):
            args = _load_yaml(args_path)
            config_path = os.path.join(root, name, "config.yml")
            config = _load_yaml(config_path) if os.path.exists(config_path) else {}
            algo = str(args.get("algo", "zoo"))
            variant = zoo_variant_label(config) if algo == "hsac" else algo
            return str(args.get("env", name)), variant, int(args.get("seed") or 0)
    return None


def _read_run(root: str, env_id: str, variant: str, seed: int) -> Run:
    data = np.load(os.path.join(root, EVALUATIONS_FILE))
    n = len(data["timesteps"])
    # a zoo run whose env reports no ``is_success`` has no successes; neither has it positions or subgoals
    successes = data["successes"].astype(bool) if "successes" in data else None
    rate = successes.mean(axis=1) if successes is not None and successes.size else np.full(n, np.nan)
    final_xy = data["final_xy"] if "final_xy" in data else np.zeros((n, 0, 2))
    subgoals_xy = data["subgoals_xy"] if "subgoals_xy" in data else np.zeros((n, 0, 0, 2))
    if "goals" in data:
        for what, episodes in (("successes", successes), ("final_xy", final_xy), ("subgoals_xy", subgoals_xy)):
            if episodes is not None and episodes.shape[1]:
                episodes_per_goal(root, what, episodes.shape[1], len(data["goals"]))
    return Run(
        root,
        env_id,
        variant,
        seed,
        data["timesteps"],
        rate,
        final_xy,
        subgoals_xy,
        successes,
        data["goals"] if "goals" in data else None,
        data[BLOCK_KEY] if BLOCK_KEY in data else None,
        np.asarray(data["final_distance"], dtype=float) if "final_distance" in data else None,
    )


#: What a run's ``config.json`` must hold for the figures.
CONFIG_KEYS = ("env", "variant")


Folders = str | os.PathLike | Sequence[str | os.PathLike]


def as_folders(dirs: Folders) -> list[str]:
    """``dirs`` as a list of folders: a single str or path is one folder (not its characters)."""
    return [os.fspath(dirs)] if isinstance(dirs, (str, os.PathLike)) else [os.fspath(d) for d in dirs]


def _read_config(path: str) -> dict:
    """A run's ``config.json``; ValueError naming the file where it is not an object with :data:`CONFIG_KEYS`."""
    with open(path) as f:
        cfg = json.load(f)
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: not a run's config (a JSON object), got a {type(cfg).__name__}")
    missing = [key for key in CONFIG_KEYS if key not in cfg]
    if missing:
        raise ValueError(f"{path}: a run's config needs {', '.join(map(repr, missing))}, which it lacks")
    return cfg


def find_runs(dirs: Folders) -> list[Run]:
    """Every run folder under ``dirs`` (one folder, or several): ``config.json`` + ``evaluations.npz`` (ours), or
    ``evaluations.npz`` + ``ENV/args.yml`` (rl-zoo3's, algo ``hsac`` labelled by its variant, others by the algo)."""
    dirs = as_folders(dirs)
    runs = []
    for top in dirs:
        if not os.path.isdir(top):
            raise FileNotFoundError(f"{top!r} is not a folder")
        for root, folders, files in os.walk(top):
            if EVALUATIONS_FILE not in files:
                continue
            if CONFIG_FILE in files:
                cfg = _read_config(os.path.join(root, CONFIG_FILE))
                runs.append(_read_run(root, cfg["env"], run_label(cfg), int(cfg.get("seed") or 0)))
            elif (info := _zoo_run_info(root, folders)) is not None:
                runs.append(_read_run(root, *info))
    if not runs:
        raise FileNotFoundError(
            f"no runs (config.json or an rl-zoo3 ENV/args.yml, with evaluations.npz) found under {list(dirs)}"
        )
    return sorted(runs, key=lambda r: (r.env_id, r.variant, r.seed))


def goal_order(runs: Sequence[Run]) -> list[tuple[float, ...]]:
    """The evaluation goals of ``runs`` in the order they were evaluated in (as each run's ``evaluations.npz``
    records them: HIRO's (16, 0), (16, 16), (0, 16) on the U-mazes), each once; runs without goals add none."""
    order: dict[tuple[float, ...], None] = {}
    for r in runs:
        for goal in [] if r.goals is None else r.goals:
            order.setdefault(tuple(float(v) for v in goal), None)
    return list(order)


def progress_path(run_folder: str) -> str | None:
    """A run folder's ``progress.csv``, else its gzipped copy ``progress.csv.gz``; None where it has neither."""
    for name in (PROGRESS_FILE, PROGRESS_FILE + ".gz"):
        if os.path.exists(path := os.path.join(run_folder, name)):
            return path
    return None


def read_progress(path: str) -> dict[str, np.ndarray]:
    """SB3's ``progress.csv`` (or a gzipped copy, ``progress.csv.gz``, as studies commit it) as columns of floats
    (empty cells become NaN)."""
    import csv
    import gzip

    with gzip.open(path, "rt", newline="") if path.endswith(".gz") else open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    columns: dict[str, np.ndarray] = {}
    for key in rows[0].keys() if rows else ():
        columns[key] = np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows])
    return columns
