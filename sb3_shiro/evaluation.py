"""The paper's evaluation of episodes, apart from the callback that schedules and logs it: run deterministic
episodes of a model on a single-env VecEnv (on the env's own goals or on given ones) and score each by HIRO's
criterion, the env's success flag on the episode's last step; ``HierarchyEvalCallback`` decides when, seeds the
env and files the outcomes.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_shiro.envs.blocks import BLOCK_INFO_KEY
from sb3_shiro.hsac import HierarchicalSAC

#: Info keys an env may report success under: Gymnasium-Robotics' Fetch/Hand envs and ours use ``is_success``,
#: its mazes (PointMaze, AntMaze) ``success``.
SUCCESS_KEYS = ("is_success", "success")
#: Step cap of an evaluation episode where neither ``max_episode_steps`` nor the env's spec gives one.
DEFAULT_EVAL_EPISODE_CAP = 10_000


def success_key(info: dict[str, Any]) -> str | None:
    """The key of ``info`` holding the success flag (the first of ``SUCCESS_KEYS`` present), or None."""
    return next((key for key in SUCCESS_KEYS if key in info), None)


def episode_outcome(last_info: dict[str, Any]) -> tuple[bool, float]:
    """The paper's criterion from the info of an episode's **last** step: (success, final distance).

    Success is the env's ``is_success`` (or ``success``) on that step (our envs: distance < 5), not at any
    earlier step. The distance is the info's ``distance``, else that of the terminal observation's
    ``achieved_goal`` to its ``desired_goal``, else NaN.
    """
    key = success_key(last_info)
    if key is None:
        raise KeyError(
            f"the eval env's info has none of {list(SUCCESS_KEYS)}: the success criterion needs one on the last step"
        )
    if "distance" in last_info:
        distance = float(last_info["distance"])
    else:
        final = last_info.get("terminal_observation") or {}
        has_goals = isinstance(final, dict) and "achieved_goal" in final and "desired_goal" in final
        distance = float(np.linalg.norm(np.asarray(final["achieved_goal"]) - final["desired_goal"])) if has_goals else np.nan
    return bool(last_info[key]), distance


def goal_label(goal: Sequence[float]) -> str:
    """A goal as a log-key suffix: (16, 0) -> ``"16_0"``, (0, 27, 4.5) -> ``"0_27_4.5"``."""
    return "_".join(f"{float(v):g}" for v in goal)


def check_goal_taken(desired_goal: ArrayLike, goal: ArrayLike, env_name: str, option: str = "eval_goals") -> None:
    """``ValueError`` where a reset with ``options={"goal": goal}`` left another ``desired_goal``: the env picks its own
    goals (gymnasium-robotics' mazes and Fetch envs do), so its episodes would be recorded under a goal they never had."""
    if not np.allclose(np.asarray(desired_goal, dtype=np.float64), goal, rtol=1e-5, atol=1e-5):
        raise ValueError(
            f"{option}: {env_name} does not take a goal from reset(options={{'goal': ...}}) (asked for "
            f"{np.asarray(goal).tolist()}, its desired_goal is {np.asarray(desired_goal).tolist()}); leave {option} "
            "unset to evaluate on the env's own goals"
        )


def final_xy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """x, y of an observation's ``achieved_goal`` (NaN where it has none, or fewer than two dims)."""
    xy = np.full(2, np.nan)
    if "achieved_goal" in observation:
        values = np.asarray(observation["achieved_goal"], dtype=np.float64).reshape(-1)[:2]
        xy[: len(values)] = values
    return xy


def final_block(last_info: dict[str, Any]) -> np.ndarray | None:
    """The movable blocks' x, y, z on an episode's last step (the env's ``info["block_xyz"]``), None for an env
    that reports no block."""
    if BLOCK_INFO_KEY not in last_info:
        return None
    return np.asarray(last_info[BLOCK_INFO_KEY], dtype=np.float64).reshape(-1)


class EpisodeOutcome(NamedTuple):
    """One evaluation episode: the paper's success, the final distance to the goal, the final position (x, y of
    the achieved goal), the absolute x, y of every subgoal the high level chose ``(n, 2)``, return, length, and
    the movable blocks' final x, y, z (None for an env without one)."""

    success: bool
    final_distance: float
    final_xy: np.ndarray
    subgoals_xy: np.ndarray
    ret: float
    length: int
    final_block: np.ndarray | None


def model_obs(model: BaseAlgorithm, env: VecEnv, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray] | np.ndarray:
    """The observation as the model takes it: flattened (as gymnasium's ``FlattenObservation`` does) for a flat
    model trained on flattened observations (sb3-contrib's CrossQ has no Dict policy)."""
    space = env.observation_space
    if isinstance(space, spaces.Dict) and isinstance(model.observation_space, spaces.Box):
        return np.stack([spaces.flatten(space, {k: v[i] for k, v in obs.items()}) for i in range(env.num_envs)])
    return obs


def run_episode(
    model: BaseAlgorithm, env: VecEnv, obs: dict[str, np.ndarray], cap: int, deterministic: bool = True
) -> tuple[EpisodeOutcome, Any]:
    """One episode of ``model`` on the single-env ``env`` from ``obs``, at most ``cap`` steps long, and the next
    episode's first observation (the VecEnv resets by itself at an episode's end; a capped episode is reset here,
    scored on its last step, with a warning). Flat SB3 models are evaluated too (no subgoals)."""
    hierarchical = isinstance(model, HierarchicalSAC)
    n_xy = min(2, model.policy.subgoal_box.dim) if hierarchical else 0  # y NaN for a one-dim subgoal
    state, start, ret, length, subgoals = None, np.ones(1, dtype=bool), 0.0, 0, []
    for _ in range(cap):
        action, new_state = model.predict(
            model_obs(model, env, obs), state=state, episode_start=start, deterministic=deterministic
        )
        if hierarchical and new_state.decided(model.subgoal_freq)[0]:
            subgoal = np.full(2, np.nan)
            subgoal[:n_xy] = model.subgoal_values(obs)[0, :n_xy] + new_state.subgoal[0, :n_xy]
            subgoals.append(subgoal)
        state = new_state
        obs, reward, done, info = env.step(action)
        ret, length = ret + float(reward[0]), length + 1
        start = done
        if done[0]:
            return _outcome(info[0], info[0]["terminal_observation"], subgoals, ret, length), obs
    warnings.warn(
        f"an evaluation episode reached the cap of {cap} steps without ending: scored on its "
        "last step (does the eval env end its episodes?)",
        stacklevel=3,
    )
    return _outcome(info[0], {k: v[0] for k, v in obs.items()}, subgoals, ret, length), env.reset()


def _outcome(
    last_info: dict[str, Any], last_obs: dict[str, np.ndarray], subgoals: list[np.ndarray], ret: float, length: int
) -> EpisodeOutcome:
    """An episode's outcome from its last step's info and observation (the terminal one where the env ended it)."""
    success, distance = episode_outcome(last_info)
    subgoals_xy = np.asarray(subgoals).reshape(-1, 2)
    return EpisodeOutcome(success, distance, final_xy(last_obs), subgoals_xy, ret, length, final_block(last_info))


def run_episodes(
    model: BaseAlgorithm,
    env: VecEnv,
    n_episodes: int,
    cap: int,
    goals: np.ndarray | None = None,
    deterministic: bool = True,
    env_name: str = "the eval env",
) -> list[EpisodeOutcome]:
    """``n_episodes`` episodes on the env's own goals, or ``n_episodes`` per goal of ``goals`` (each passed as the
    reset option ``goal``; refused where the env picks its own), goal-major. The env is reset first: a seed given
    to it before applies to these episodes."""
    runs = []
    if goals is None:
        obs = env.reset()
        for _ in range(n_episodes):
            outcome, obs = run_episode(model, env, obs, cap, deterministic)
            runs.append(outcome)
        return runs
    for goal in goals:
        for _ in range(n_episodes):  # reset options hold for one reset only
            env.set_options({"goal": goal.tolist()})
            obs = env.reset()
            check_goal_taken(obs["desired_goal"][0], goal, env_name)
            outcome, _ = run_episode(model, env, obs, cap, deterministic)
            runs.append(outcome)
    return runs


def outcome_arrays(runs: Sequence[EpisodeOutcome]) -> dict[str, np.ndarray]:
    """One evaluation's episodes as arrays, one row per episode: ``successes``, ``final_distance``, ``final_xy``
    (n, 2), ``subgoals_xy`` (n, longest episode's subgoals, 2; NaN-padded), ``results`` (returns), ``ep_lengths``."""
    longest = max(len(r.subgoals_xy) for r in runs)
    subgoals = np.full((len(runs), longest, 2), np.nan)
    for i, r in enumerate(runs):
        subgoals[i, : len(r.subgoals_xy)] = r.subgoals_xy
    return {
        "successes": np.array([r.success for r in runs], dtype=bool),
        "final_distance": np.array([r.final_distance for r in runs]),
        "final_xy": np.stack([r.final_xy for r in runs]),
        "subgoals_xy": subgoals,
        "results": np.array([r.ret for r in runs]),
        "ep_lengths": np.array([r.length for r in runs]),
    }
