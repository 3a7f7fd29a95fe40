"""Callbacks for hierarchical runs: the paper's success evaluation (with final positions and subgoals).

Constructors never need the model (rl-zoo builds callbacks before the model exists).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv


def episode_outcome(last_info: dict[str, Any]) -> tuple[bool, float]:
    """The paper's criterion from the info of an episode's **last** step: (success, final distance).

    Success is the env's ``is_success`` on that step (our envs: distance < 5), not at any earlier step.
    """
    if "is_success" not in last_info:
        raise KeyError("the eval env's info has no 'is_success': the success criterion needs it on the last step")
    return bool(last_info["is_success"]), float(last_info.get("distance", np.nan))


def goal_label(goal: Sequence[float]) -> str:
    """A goal as a log-key suffix: (16, 0) -> ``"16_0"``, (0, 27, 4.5) -> ``"0_27_4.5"``."""
    return "_".join(f"{float(v):g}" for v in goal)


class HierarchyEvalCallback(BaseCallback):
    """Every ``eval_freq`` calls, run ``n_eval_episodes`` deterministic episodes on ``eval_env`` and log
    the paper's criterion: success = ``info["is_success"]`` on the last step (distance < 5 for our envs).

    Logs ``eval/success_rate``, ``eval/mean_final_distance``, ``eval/mean_reward`` and writes
    ``evaluations.npz`` under ``log_path`` with, per evaluation: ``timesteps``, ``successes`` and
    ``final_distance`` (per episode), ``final_xy`` (episode's final achieved goal, first two dims) and
    ``subgoals_xy`` (absolute x, y of every high-level subgoal: state + subgoal on the first two
    subgoal dimensions; NaN-padded to the longest episode).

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
    :param seed: seed of the eval env (applied once, at the first evaluation's reset)
    :param resume: continue an existing ``evaluations.npz`` in ``log_path`` (evaluations past the model's
        current step, made after the checkpoint a run resumes from, are dropped)
    :param eval_goals: goals to evaluate on, each of the env's goal dimension (None: the env's own goals)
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
        verbose: int = 1,
    ) -> None:
        super().__init__(verbose)
        self.seed, self.resume = seed, resume
        self._next_eval = 0
        if eval_freq < 1 or n_eval_episodes < 1:
            raise ValueError(f"eval_freq and n_eval_episodes must be >= 1, got {eval_freq}, {n_eval_episodes}")
        self._eval_env_arg = eval_env
        self.eval_freq, self.n_eval_episodes = int(eval_freq), int(n_eval_episodes)
        self.log_path, self.deterministic = log_path, deterministic
        self.results: dict[str, list[Any]] = {k: [] for k in ("timesteps", "successes", "final_distance", "final_xy", "subgoals_xy", "returns")}
        self.eval_env: VecEnv | None = None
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
            env = DummyVecEnv([lambda: gym.make(env_id)])
        elif not isinstance(env, VecEnv):
            single = env
            env = DummyVecEnv([lambda: single])
        if env.num_envs != 1:
            raise ValueError(f"HierarchyEvalCallback needs a single eval env, got {env.num_envs}")
        self.eval_env = env
        if self.eval_goals is not None:
            goal_dim = env.observation_space["desired_goal"].shape[0]
            if self.eval_goals.shape[1] != goal_dim:
                raise ValueError(f"eval_goals have {self.eval_goals.shape[1]} dims, but the eval env's desired_goal has {goal_dim}")
        if self.seed is not None:  # reproducible evaluation episodes (goals, start noise)
            env.seed(self.seed)
        if self.log_path is not None:
            os.makedirs(self.log_path, exist_ok=True)
            if self.resume:
                self._load_results()
        # scheduled on env steps, not calls, so that a resumed run evaluates where the original would
        self._period = self.eval_freq * self.training_env.num_envs
        self._next_eval = (self.model.num_timesteps // self._period + 1) * self._period

    def _load_results(self) -> None:
        """Continue ``evaluations.npz`` of a resumed run: keep the evaluations up to the current step."""
        path = os.path.join(self.log_path, "evaluations.npz")
        if not os.path.exists(path):
            return
        data = np.load(path)
        keep = data["timesteps"] <= self.model.num_timesteps
        for key in self.results:
            self.results[key] = list(data[key][keep])

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self.evaluate()
            self._next_eval = (self.num_timesteps // self._period + 1) * self._period
        return True

    def _run_episode(self, obs: dict[str, np.ndarray]) -> tuple[tuple[bool, float, np.ndarray, np.ndarray, float], Any]:
        """One deterministic episode from ``obs``: ((success, final distance, final xy, subgoals xy,
        return), the next episode's first observation (the VecEnv resets by itself))."""
        env, model = self.eval_env, self.model
        hierarchical = hasattr(model, "subgoal_indices")  # flat SB3 models are evaluated too
        idx = np.asarray(model.subgoal_indices[:2]) if hierarchical else None
        state, start, ret, subgoals = None, np.ones(1, dtype=bool), 0.0, []
        while True:
            action, new_state = model.predict(obs, state=state, episode_start=start, deterministic=self.deterministic)
            if hierarchical and (new_state[1][0] - 1) % model.subgoal_freq == 0:  # the high level decided
                subgoals.append(obs["observation"][0, idx] + new_state[0][0, : len(idx)])
            state = new_state
            obs, reward, done, info = env.step(action)
            ret += float(reward[0])
            start = done
            if done[0]:
                success, dist = episode_outcome(info[0])
                final_xy = np.asarray(info[0]["terminal_observation"]["achieved_goal"][:2])
                return (success, dist, final_xy, np.asarray(subgoals).reshape(-1, 2), ret), obs

    def evaluate(self) -> float:
        """Run the evaluation now; returns the success rate."""
        runs = []
        if self.eval_goals is None:
            obs = self.eval_env.reset()
            for _ in range(self.n_eval_episodes):
                outcome, obs = self._run_episode(obs)
                runs.append(outcome)
        else:
            for goal in self.eval_goals:
                for _ in range(self.n_eval_episodes):  # reset options hold for one reset only
                    self.eval_env.set_options({"goal": goal.tolist()})
                    outcome, _ = self._run_episode(self.eval_env.reset())
                    runs.append(outcome)
        successes = np.array([r[0] for r in runs], dtype=bool)
        distances = np.array([r[1] for r in runs])
        longest = max(len(r[3]) for r in runs)
        subgoals = np.full((len(runs), longest, 2), np.nan)
        for i, r in enumerate(runs):
            subgoals[i, : len(r[3])] = r[3]
        rate = float(successes.mean())
        for key, value in (("timesteps", self.num_timesteps), ("successes", successes), ("final_distance", distances),
                           ("final_xy", np.stack([r[2] for r in runs])), ("subgoals_xy", subgoals),
                           ("returns", np.array([r[4] for r in runs]))):
            self.results[key].append(value)
        self.logger.record("eval/success_rate", rate)
        self.logger.record("eval/mean_final_distance", float(np.nanmean(distances)))
        self.logger.record("eval/mean_reward", float(np.mean([r[4] for r in runs])))
        if self.eval_goals is not None:
            n = self.n_eval_episodes
            for i, goal in enumerate(self.eval_goals):
                name = goal_label(goal)
                self.logger.record(f"eval/success_rate_{name}", float(successes[i * n : (i + 1) * n].mean()))
                self.logger.record(f"eval/mean_final_distance_{name}", float(np.nanmean(distances[i * n : (i + 1) * n])))
        self.logger.dump(self.num_timesteps)
        if self.verbose:
            print(f"eval at {self.num_timesteps} steps: success {rate:.2f}, final distance {np.nanmean(distances):.2f}")
        if self.log_path is not None:
            self._save()
        return rate

    def _save(self) -> None:
        longest = max(a.shape[1] for a in self.results["subgoals_xy"])
        episodes = self.n_eval_episodes * (1 if self.eval_goals is None else len(self.eval_goals))
        subgoals = np.full((len(self.results["subgoals_xy"]), episodes, longest, 2), np.nan)
        for i, a in enumerate(self.results["subgoals_xy"]):
            subgoals[i, :, : a.shape[1]] = a
        path = os.path.join(self.log_path, "evaluations.npz")
        tmp = path + ".tmp.npz"
        np.savez(
            tmp,
            timesteps=np.array(self.results["timesteps"]),
            successes=np.array(self.results["successes"]),
            final_distance=np.array(self.results["final_distance"]),
            final_xy=np.array(self.results["final_xy"]),
            subgoals_xy=subgoals,
            returns=np.array(self.results["returns"]),
            **({} if self.eval_goals is None else {"goals": self.eval_goals}),
        )
        os.replace(tmp, path)


class KLDivergenceCallback(BaseCallback):
    """Records the low-level KL between consecutive policy snapshots (the quantity SHIRO's theory needs
    small): ``kl/low`` (latest), ``kl/low_mean`` (running mean over the run) and ``kl/low_max``.

    The model measures the KL across one update on a fixed probe batch every ``interval`` low-level
    updates; ``interval`` and ``probe_size`` (None: keep the model's settings) are applied to it here.
    Under a low-level KL constraint (``low_kl_coef`` / ``low_kl_target``) it records instead the KL of every
    actor update on its batch, as the constraint measures it (the probe's is logged as ``train/low_kl_probe``).
    """

    def __init__(self, interval: int | None = None, probe_size: int | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        if interval is not None and interval < 1:
            raise ValueError(f"interval must be >= 1, got {interval}")
        if probe_size is not None and probe_size < 1:
            raise ValueError(f"probe_size must be >= 1, got {probe_size}")
        self.interval, self.probe_size = interval, probe_size
        self._seen, self._sum, self._count, self.max_kl = 0, 0.0, 0, 0.0

    def _init_callback(self) -> None:
        if not hasattr(self.model, "n_kl_measurements"):
            raise TypeError(f"KLDivergenceCallback needs a HierarchicalSAC model, got {type(self.model).__name__}")
        if self.interval is not None:
            self.model.kl_interval = self.interval
        if self.probe_size is not None:
            self.model.kl_probe_size = self.probe_size
            probe = self.model._kl_probe
            if probe is not None and len(probe) != self.probe_size:  # keep a restored probe of the right size
                self.model._kl_probe = None
        self._seen = self.model.n_kl_measurements

    def _on_step(self) -> bool:
        if self.model.n_kl_measurements != self._seen:
            kl = float(self.model.last_low_kl)
            self._seen = self.model.n_kl_measurements
            self._sum, self._count = self._sum + kl, self._count + 1
            self.max_kl = max(self.max_kl, kl)
            self.logger.record("kl/low", kl)
            self.logger.record("kl/low_mean", self._sum / self._count)
            self.logger.record("kl/low_max", self.max_kl)
        return True

    @property
    def mean_kl(self) -> float:
        return self._sum / self._count if self._count else float("nan")


class TemperatureCallback(BaseCallback):
    """Records each SAC level's temperature, target entropy and the policy's measured entropy (the
    mean of -log pi over the last update's batch): ``temperature/{high,low}``,
    ``temperature/{level}_target_entropy``, ``temperature/{level}_entropy``."""

    def _init_callback(self) -> None:
        if not hasattr(self.model, "last_train_stats"):
            raise TypeError(f"TemperatureCallback needs a HierarchicalSAC model, got {type(self.model).__name__}")

    def _on_step(self) -> bool:
        for level in ("high", "low"):
            learner = getattr(self.model.policy, level)
            if learner.temperature is None:
                continue
            self.logger.record(f"temperature/{level}", learner.temperature)
            self.logger.record(f"temperature/{level}_target_entropy", learner.target_entropy)
            entropy = self.model.last_train_stats.get(f"{level}_entropy")
            if entropy is not None:
                self.logger.record(f"temperature/{level}_entropy", entropy)
        return True
