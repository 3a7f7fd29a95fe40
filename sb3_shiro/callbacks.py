"""Callbacks for hierarchical runs: the paper's success evaluation on a schedule (its episodes are run and scored
by ``sb3_shiro.evaluation``; this files them, with final positions and subgoals, and logs them), the KL and
temperature records, a one-line training status, and (re-exported) ``HierarchyCheckpointCallback``.

Constructors never need the model (rl-zoo builds callbacks before the model exists).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from typing import Any, TextIO

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_shiro.checkpoints import HierarchyCheckpointCallback, checkpoint_seed
from sb3_shiro.common.checks import check_bool, check_float, check_int
from sb3_shiro.common.env_checks import ObservationShapeCheck, space_misfit
from sb3_shiro.common.files import replacing
from sb3_shiro.common.run_files import BLOCK_KEY, EVALUATIONS_FILE, EVALUATIONS_TMP
from sb3_shiro.envs.blocks import BLOCK_INFO_KEY
from sb3_shiro.evaluation import (  # noqa: F401 (re-exported: the evaluation's names, where they lived before)
    DEFAULT_EVAL_EPISODE_CAP,
    SUCCESS_KEYS,
    EpisodeOutcome,
    check_goal_taken,
    episode_outcome,
    final_block,
    final_xy,
    goal_label,
    outcome_arrays,
    run_episodes,
    success_key,
)
from sb3_shiro.hsac import HierarchicalSAC

#: What ``HierarchyEvalCallback`` records per evaluation (the keys of ``evaluations.npz`` but ``goals`` and
#: ``BLOCK_KEY``).
RESULT_KEYS = ("timesteps", "results", "ep_lengths", "successes", "final_distance", "final_xy", "subgoals_xy")


class HierarchyEvalCallback(BaseCallback):
    """Every ``eval_freq`` calls, run ``n_eval_episodes`` deterministic episodes on ``eval_env`` and log
    the paper's criterion: success = ``info["is_success"]`` (or ``info["success"]``) on the last step
    (distance < 5 for our envs).

    Logs ``eval/success_rate``, ``eval/mean_final_distance``, ``eval/mean_reward`` and writes
    ``evaluations.npz`` under ``log_path``, readable by SB3's and rl-zoo3's tools: SB3's keys ``timesteps``
    (n_evals,), ``results`` (episode returns) and ``ep_lengths``, ``successes`` (each (n_evals, episodes)),
    and ours: ``final_distance`` (per episode), ``final_xy`` (episode's final achieved goal, first two dims)
    and ``subgoals_xy`` (absolute x, y of every high-level subgoal: the subgoal dims' values + subgoal on the
    first two subgoal dimensions; NaN-padded to the longest episode), and for an env with movable blocks (its
    step info has ``block_xyz``: AntPush, AntFall) ``final_block_xyz``, the blocks' x, y, z on each episode's
    last step (n_evals, episodes, 3 * n_blocks).

    With ``eval_goals`` (HIRO evaluates AntMaze at (16, 0), (16, 16) and (0, 16)), each evaluation runs
    ``n_eval_episodes`` episodes per goal (passed as the env's ``goal`` reset option), the per-episode
    arrays hold the goals' episodes one goal after the other (goal-major), ``evaluations.npz`` gains
    ``goals`` (n_goals, goal_dim), and ``eval/success_rate_<x>_<y>`` / ``eval/mean_final_distance_<x>_<y>``
    are logged per goal besides the rates over all episodes.

    :param eval_env: an env, env id, or a single-env VecEnv
    :param eval_freq: evaluate every this many callback calls (vec-env steps)
    :param n_eval_episodes: episodes per evaluation (per goal, with ``eval_goals``)
    :param log_path: folder for ``evaluations.npz`` (no file if None)
    :param deterministic: use the mean action at both levels
    :param seed: the evaluations' seed: each evaluation reseeds the eval env with one derived from it and the
        step (``checkpoint_seed``), so that its episodes (goals, start noise) depend on the run's seed and step
        only, not on the evaluations before it (a resumed run evaluates as the uninterrupted one); None: never
        reseeded
    :param resume: continue an existing ``evaluations.npz`` in ``log_path`` (evaluations past the model's
        current step, made after the checkpoint a run resumes from, are dropped)
    :param eval_goals: goals to evaluate on, each of the env's goal dimension (None: the env's own goals)
    :param max_episode_steps: cap on an evaluation episode's steps (None: the env spec's
        ``max_episode_steps``, else ``DEFAULT_EVAL_EPISODE_CAP``): an env that never ends its episodes
        cannot hang the evaluation; a capped episode is scored on its last step (with a warning)
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv | str,
        eval_freq: int = 10_000,
        n_eval_episodes: int = 10,
        log_path: str | None = None,
        deterministic: bool = True,
        seed: int | None = None,
        resume: bool = False,
        eval_goals: Sequence[Sequence[float]] | None = None,
        max_episode_steps: int | None = None,
        verbose: int = 1,
    ) -> None:
        super().__init__(verbose)
        self.max_episode_steps = None if max_episode_steps is None else check_int("max_episode_steps", max_episode_steps)
        self._cap = DEFAULT_EVAL_EPISODE_CAP
        if resume and log_path is None:
            raise ValueError("resume=True continues the evaluations.npz in log_path: give log_path")
        self.seed, self.resume = seed, resume
        self._next_eval = 0
        self._eval_env_arg = eval_env
        self.eval_freq = check_int("eval_freq", eval_freq)
        self.n_eval_episodes = check_int("n_eval_episodes", n_eval_episodes)
        self.log_path, self.deterministic = log_path, check_bool("deterministic", deterministic)
        self.results: dict[str, list[Any]] = {k: [] for k in RESULT_KEYS}
        self.eval_env: VecEnv | None = None
        self.last_success_rate: float | None = None
        self.eval_goals: np.ndarray | None = None
        if eval_goals is not None:
            goals = np.array(eval_goals, dtype=np.float64)
            if goals.ndim != 2 or len(goals) == 0 or goals.shape[1] == 0:
                raise ValueError(f"eval_goals must be a non-empty list of goals (each a list of numbers), got {eval_goals!r}")
            if not np.all(np.isfinite(goals)):
                raise ValueError(f"eval_goals contains NaN or inf: {goals.tolist()}")
            self.eval_goals = goals

    def _init_callback(self) -> None:
        env = self._eval_env_arg
        if isinstance(env, str):
            env_id = env
            env = DummyVecEnv([lambda: ObservationShapeCheck(gym.make(env_id))])
        elif not isinstance(env, VecEnv):
            single = env
            env = DummyVecEnv([lambda: ObservationShapeCheck(single)])
        if env.num_envs != 1:
            raise ValueError(f"HierarchyEvalCallback needs a single eval env, got {env.num_envs}")
        self.eval_env = env
        spec = env.get_attr("spec", [0])[0]
        self._env_id = getattr(spec, "id", None) or "the eval env"
        limit = getattr(spec, "max_episode_steps", None)
        self._cap = int(self.max_episode_steps or limit or DEFAULT_EVAL_EPISODE_CAP)
        if self.eval_goals is not None:
            goal_dim = env.observation_space["desired_goal"].shape[0]
            if self.eval_goals.shape[1] != goal_dim:
                raise ValueError(
                    f"eval_goals have {self.eval_goals.shape[1]} dims, but the eval env's desired_goal has {goal_dim}"
                )
        self._check_spaces(env)
        if self.log_path is not None:
            path = os.path.join(self.log_path, EVALUATIONS_FILE)
            if not self.resume and os.path.exists(path):
                raise ValueError(
                    f"{path} exists: resume=True continues it, or give another log_path (its evaluations would be lost)"
                )
            os.makedirs(self.log_path, exist_ok=True)
            leftover = os.path.join(self.log_path, EVALUATIONS_TMP)  # of a writer killed mid-write
            if os.path.exists(leftover):
                os.remove(leftover)
            if self.resume:
                self._load_results()
        # scheduled on env steps, not calls, so that a resumed run evaluates where the original would
        self._period = self.eval_freq * self.training_env.num_envs
        self._next_eval = (self.model.num_timesteps // self._period + 1) * self._period

    def _check_spaces(self, env: VecEnv) -> None:
        """``ValueError`` naming the eval env where its observations or actions do not fit the model's (found here,
        not at the first evaluation)."""
        model = self.model
        for what, mine, theirs, bounds in (
            ("observations", model.observation_space, env.observation_space, False),
            ("actions", model.action_space, env.action_space, True),
        ):
            if problem := space_misfit(mine, theirs, bounds):
                raise ValueError(f"the eval env {self._env_id} does not fit the model: {what} {problem}")

    def _load_results(self) -> None:
        """Continue ``evaluations.npz`` of a resumed run: keep the evaluations up to the current step. Refused: a
        file of another writer, or of other goals or episode counts (its evaluations would be filed under these)."""
        path = os.path.join(self.log_path, EVALUATIONS_FILE)
        if not os.path.exists(path):
            return
        data = dict(np.load(path))
        missing = [key for key in RESULT_KEYS if key not in data]
        if missing:
            raise ValueError(
                f"{path} lacks {missing}: written by another writer (SB3's EvalCallback) or an older sb3-shiro, "
                "so it cannot be resumed"
            )
        stored = data.get("goals")
        if (stored is None) != (self.eval_goals is None) or (
            stored is not None and (stored.shape != self.eval_goals.shape or not np.allclose(stored, self.eval_goals))
        ):
            theirs = "the env's own" if stored is None else stored.tolist()
            mine = "the env's own" if self.eval_goals is None else self.eval_goals.tolist()
            raise ValueError(
                f"{path} holds evaluations on goals {theirs}, this callback evaluates on {mine}: cannot resume it"
            )
        episodes = self.n_eval_episodes * (1 if self.eval_goals is None else len(self.eval_goals))
        if len(data["successes"]) and data["successes"].shape[1] != episodes:
            raise ValueError(
                f"{path} holds {data['successes'].shape[1]} episodes per evaluation, this callback runs {episodes}: "
                "cannot resume it"
            )
        keep = data["timesteps"] <= self.model.num_timesteps
        if BLOCK_KEY in data:
            self.results[BLOCK_KEY] = []
        for key in self.results:
            self.results[key] = list(data[key][keep])

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self.evaluate()
            self._next_eval = (self.num_timesteps // self._period + 1) * self._period
        return True

    def evaluate(self) -> float:
        """Run the evaluation now; returns the success rate."""
        if self.seed is not None:  # applied at the next reset, this evaluation's first
            self.eval_env.seed(checkpoint_seed(self.seed, self.num_timesteps))
        runs = run_episodes(
            self.model, self.eval_env, self.n_eval_episodes, self._cap, self.eval_goals, self.deterministic, self._env_id
        )
        arrays = outcome_arrays(runs)
        successes, distances = arrays["successes"], arrays["final_distance"]
        rate = float(successes.mean())
        self._record_blocks(runs)
        self.results["timesteps"].append(self.num_timesteps)
        for key, value in arrays.items():
            self.results[key].append(value)
        self.last_success_rate = rate
        self.logger.record("eval/success_rate", rate)
        self.logger.record("eval/mean_final_distance", float(np.nanmean(distances)))
        self.logger.record("eval/mean_reward", float(np.mean(arrays["results"])))
        if self.eval_goals is not None:
            n = self.n_eval_episodes
            for i, goal in enumerate(self.eval_goals):
                name = goal_label(goal)
                self.logger.record(f"eval/success_rate_{name}", float(successes[i * n : (i + 1) * n].mean()))
                self.logger.record(f"eval/mean_final_distance_{name}", float(np.nanmean(distances[i * n : (i + 1) * n])))
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")  # as SB3's EvalCallback
        self.logger.dump(self.num_timesteps)
        if self.verbose:
            print(self.summary(successes, distances), flush=True)
        if self.log_path is not None:
            self._save()
        return rate

    def _record_blocks(self, runs: list[EpisodeOutcome]) -> None:
        """Append this evaluation's final block positions (before the other results of it) where the env reports
        them. Refused: an env that reports a block on some episodes, or evaluations, and not on others."""
        blocks = [r.final_block for r in runs]
        has = [b is not None for b in blocks]
        if not any(has) and BLOCK_KEY not in self.results:
            return
        if not all(has) or len({b.shape for b in blocks}) != 1:
            raise ValueError(
                f"{self._env_id} reported info['{BLOCK_INFO_KEY}'] on some evaluation episodes and not on others "
                f"(or of varying sizes): the block positions of {BLOCK_KEY} could not be filed per episode"
            )
        if BLOCK_KEY not in self.results:
            if self.results["timesteps"]:  # evaluations of a file written before blocks were recorded
                raise ValueError(
                    f"{self._env_id} reports block positions, but the evaluations.npz this run resumed holds "
                    f"{len(self.results['timesteps'])} evaluations without {BLOCK_KEY}: they cannot be filed "
                    "beside them (start the run's evaluations afresh, or resume it with the code that wrote them)"
                )
            self.results[BLOCK_KEY] = []
        self.results[BLOCK_KEY].append(np.stack(blocks))

    def summary(self, successes: np.ndarray, distances: np.ndarray) -> str:
        """One evaluation as a line: its step, the success rate and mean final distance, and with ``eval_goals``
        the same per goal, e.g. ``eval at 20000 steps: success 0.40, final distance 6.32 | goal (16, 0): 1.00,
        2.10 | ...``."""
        line = (
            f"eval at {self.num_timesteps} steps: success {successes.mean():.2f}, final distance {np.nanmean(distances):.2f}"
        )
        if self.eval_goals is None:
            return line
        n, parts = self.n_eval_episodes, [line]
        for i, goal in enumerate(self.eval_goals):
            where = ", ".join(f"{float(v):g}" for v in goal)
            chunk = slice(i * n, (i + 1) * n)
            parts.append(f"goal ({where}): {successes[chunk].mean():.2f}, {np.nanmean(distances[chunk]):.2f}")
        return " | ".join(parts)

    def _save(self) -> None:
        longest = max(a.shape[1] for a in self.results["subgoals_xy"])
        episodes = self.n_eval_episodes * (1 if self.eval_goals is None else len(self.eval_goals))
        subgoals = np.full((len(self.results["subgoals_xy"]), episodes, longest, 2), np.nan)
        for i, a in enumerate(self.results["subgoals_xy"]):
            subgoals[i, :, : a.shape[1]] = a
        with replacing(os.path.join(self.log_path, EVALUATIONS_FILE), os.path.join(self.log_path, EVALUATIONS_TMP)) as tmp:
            self._write_npz(tmp, subgoals)

    def _write_npz(self, tmp: str, subgoals: np.ndarray) -> None:
        np.savez(
            tmp,
            timesteps=np.array(self.results["timesteps"]),
            successes=np.array(self.results["successes"]),
            final_distance=np.array(self.results["final_distance"]),
            final_xy=np.array(self.results["final_xy"]),
            subgoals_xy=subgoals,
            results=np.array(self.results["results"]),
            ep_lengths=np.array(self.results["ep_lengths"]),
            **({} if self.eval_goals is None else {"goals": self.eval_goals}),
            **({BLOCK_KEY: np.array(self.results[BLOCK_KEY])} if BLOCK_KEY in self.results else {}),
        )


class KLDivergenceCallback(BaseCallback):
    """Records the run-long summary of the low-level KL between consecutive policy snapshots (the quantity
    SHIRO's theory needs small): ``kl/low_mean`` (the mean of the model's ``train/low_kl`` records) and
    ``kl/low_max``. The measurements themselves are the model's ``train/low_kl``; the summary is the model's
    (``low_kl_sum``, ``low_kl_records``, ``low_kl_max``, saved with it), so a resumed run goes on from where it stood.

    The model measures the KL across one update on a fixed probe batch every ``interval`` actor updates of
    the low level (each of its updates for SAC, each ``policy_delay``-th for TD3); ``interval`` (>= 1: the
    model's ``kl_interval=0`` is how to measure nothing) and ``probe_size`` (None: keep the model's settings)
    are applied to it here.
    Under a low-level KL constraint (``low_kl_coef`` / ``low_kl_target``) it records instead the KL of every
    actor update on its batch, as the constraint measures it (the probe's is logged as ``train/low_kl_probe``).
    """

    def __init__(self, interval: int | None = None, probe_size: int | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.interval = None if interval is None else check_int("interval", interval)
        self.probe_size = None if probe_size is None else check_int("probe_size", probe_size)
        self._seen = 0

    def _init_callback(self) -> None:
        if not isinstance(self.model, HierarchicalSAC):
            raise TypeError(f"KLDivergenceCallback needs a HierarchicalSAC model, got {type(self.model).__name__}")
        self.model.set_kl_measurement(self.interval, self.probe_size)
        self._seen = self.model.n_kl_measurements

    @property
    def max_kl(self) -> float:
        """The largest ``train/low_kl`` record of the model's life so far."""
        return self.model.low_kl_max

    def _on_step(self) -> bool:
        model = self.model
        if model.n_kl_measurements != self._seen:
            self._seen = model.n_kl_measurements
            self.logger.record("kl/low_mean", model.low_kl_sum / model.low_kl_records)
            self.logger.record("kl/low_max", model.low_kl_max)
        return True


class TemperatureCallback(BaseCallback):
    """Records each SAC-family level's target entropy, ``temperature/{level}_target_entropy``, beside what the
    model logs itself: the temperature ``train/{level}_ent_coef`` and the policy's measured entropy
    ``train/{level}_entropy`` (the mean of -log pi over the update's batch)."""

    def _init_callback(self) -> None:
        if not isinstance(self.model, HierarchicalSAC):
            raise TypeError(f"TemperatureCallback needs a HierarchicalSAC model, got {type(self.model).__name__}")

    def _on_step(self) -> bool:
        for level in ("high", "low"):
            learner = getattr(self.model.policy, level)
            if learner.temperature is None:
                continue
            self.logger.record(f"temperature/{level}_target_entropy", learner.target_entropy)
        return True


class StatusLineCallback(BaseCallback):
    """Every ``every`` env steps, and at least every ``every_seconds`` seconds, print one line: steps done (of the
    run's total), steps/s since the previous line, and the latest evaluation's success rate (from
    ``eval_callback``, when given and it has evaluated).

    For runs whose output is no terminal (logs, ``make demo`` piped); a terminal gets SB3's progress bar.
    """

    def __init__(
        self,
        every: int = 10_000,
        eval_callback: HierarchyEvalCallback | None = None,
        file: TextIO | None = None,
        every_seconds: float = 60.0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.every, self.eval_callback, self.file = check_int("every", every), eval_callback, file
        self.every_seconds = check_float("every_seconds", every_seconds, 0.0, low_open=True)
        self._next, self._last_step, self._last_time, self._total = 0, 0, 0.0, None

    def _on_training_start(self) -> None:
        self._total = self.locals.get("total_timesteps")  # learn's total (the steps done included), as SB3's progress bar
        self._last_step, self._last_time = self.num_timesteps, time.perf_counter()
        self._next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next or time.perf_counter() - self._last_time >= self.every_seconds:
            self.print_status()
            self._next = (self.num_timesteps // self.every + 1) * self.every
        return True

    def status(self) -> str:
        """The status line for now."""
        now = time.perf_counter()
        rate = (self.num_timesteps - self._last_step) / max(now - self._last_time, 1e-9)
        total = self._total
        success = None if self.eval_callback is None else self.eval_callback.last_success_rate
        return (
            f"steps {self.num_timesteps}"
            + (f"/{total}" if total else "")
            + f" | {rate:.0f} steps/s | last success "
            + ("-" if success is None else f"{success:.2f}")
        )

    def print_status(self) -> None:
        print(self.status(), file=self.file or sys.stdout, flush=True)
        self._last_step, self._last_time = self.num_timesteps, time.perf_counter()


__all__ = [
    "SUCCESS_KEYS",
    "HierarchyCheckpointCallback",
    "HierarchyEvalCallback",
    "KLDivergenceCallback",
    "StatusLineCallback",
    "TemperatureCallback",
    "episode_outcome",
    "goal_label",
    "success_key",
]
