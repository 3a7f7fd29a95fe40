"""SB3's rollout hooks for a hierarchy (``HierarchyRollouts``, a base of ``HierarchicalSAC``): the per-env subgoal
state, a new subgoal where a period starts, the low level's action, its transition with the intrinsic reward, and the
high level's segments, closed where they end or where the envs restart.

Every ``subgoal_freq`` env steps the high level reads (observation, desired_goal) and emits a subgoal in the
(relative) subgoal space; between decisions the subgoal follows h(s, g, s') = s + g - s' (``subgoal_transition``)
on the subgoal dimensions; the low level reads (observation, subgoal) and is rewarded
``-low_reward_scale * ||s + g - s'||``.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch as th

from sb3_shiro.common.env_checks import check_vec_observation
from sb3_shiro.hsac.buffers import LowLevelBuffer, check_env_step, check_intrinsic_reward
from sb3_shiro.hsac.segments import SegmentTracker
from sb3_shiro.hsac.subgoal_space import subgoal_transition


class HierarchyRollouts:
    """``_sample_action`` and ``_store_transition`` of SB3's rollout loop, with the per-env hierarchical state they
    keep (``_segments``), for an ``OffPolicyAlgorithm`` whose policy is a ``GoalMlpPolicy``."""

    def _reset_rollout_state(self) -> None:
        """Per-env hierarchical state: current subgoal and the open high-level segment."""
        goal_dim, k = self.observation_space["desired_goal"].shape[0], self.policy.subgoal_box.dim
        self._segments = SegmentTracker(
            self.n_envs, self.policy.state_dim, goal_dim, k, self.action_space.shape[0], self.subgoal_freq
        )

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """New subgoals where a period starts, then the low level's action (random during warm-up)."""
        obs = np.asarray(self._last_obs["observation"], dtype=np.float32)
        goal = np.asarray(self._last_obs["desired_goal"], dtype=np.float32)
        state = self.policy.state_rows(obs, self._last_obs.get("achieved_goal"))
        sub = self.policy.subgoal_box.values(self._last_obs).astype(np.float32, copy=False)
        warm_up = self.num_timesteps < learning_starts
        if self._subgoal_watch is not None:
            self._watch_subgoal_dims(warm_up, sub)
        segments = self._segments
        decide = segments.due
        if decide.any():
            if segments.chosen.any():  # chosen where the last segment ended (``low_next_subgoal="new"``)
                new = segments.next_subgoal[decide]
                draw = ~segments.chosen[decide]
                if draw.any():
                    new[draw] = self._new_subgoals(decide & ~segments.chosen, state, goal, warm_up)
                segments.chosen[decide] = False
            else:
                new = self._new_subgoals(decide, state, goal, warm_up)
            segments.start(decide, new, goal[decide])
        low_input = self.policy.low_input_rows(obs, segments.subgoal)
        if warm_up:
            scaled = np.random.uniform(-1.0, 1.0, size=(n_envs, self.action_space.shape[0])).astype(np.float32)
        else:
            with th.no_grad():
                x = th.as_tensor(low_input, device=self.device)
                scaled = self.policy.low.act(x, deterministic=False).cpu().numpy()
        segments.last_low_input, segments.last_state, segments.last_values = low_input, state, sub
        return self.policy.unscale_actions(scaled), scaled

    def _new_subgoals(self, envs: np.ndarray, state: np.ndarray, goal: np.ndarray, warm_up: bool) -> np.ndarray:
        """Subgoals for the envs of the mask ``envs``: uniform in the subgoal box during warm-up, else the high
        level's, with its exploration."""
        if warm_up:
            return self.np_random_subgoals(int(envs.sum()))
        with th.no_grad():
            o, g = (th.as_tensor(rows[envs], device=self.device) for rows in (state, goal))
            return self.policy.choose_subgoal(o, g, deterministic=False).cpu().numpy()

    def subgoal_values(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Current values of the subgoal dims (``observation[subgoal_key][..., subgoal_indices]``): a subgoal
        ``g`` from ``high_policy`` or ``predict``'s state targets ``subgoal_values(obs) + g``."""
        if not isinstance(observation, dict) or self.subgoal_key not in observation:
            raise ValueError(f"subgoal_values needs a dict observation with a {self.subgoal_key!r} key")
        return self.policy.subgoal_box.values(observation)

    def _watch_subgoal_dims(self, warm_up: bool, sub: np.ndarray) -> None:
        """Feed the warm-up's subgoal values to the dimension check; at its end, warn (once) about dims that
        look like no position, and stop watching."""
        if warm_up:
            self._subgoal_watch.add(sub, self._last_obs.get("achieved_goal"))
            return
        message = self._subgoal_watch.report()
        self._subgoal_watch = None
        if message:
            warnings.warn(message, UserWarning, stacklevel=2)

    def np_random_subgoals(self, n: int) -> np.ndarray:
        """Uniform random subgoals in the subgoal box (warm-up exploration)."""
        return self.policy.subgoal_box.sample(n)

    def _store_transition(
        self,
        replay_buffer: LowLevelBuffer,
        buffer_action: np.ndarray,
        new_obs: dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Low-level transition for every env; close the high-level segments that end here."""
        check_vec_observation(new_obs, self.observation_space, self.env)
        check_env_step(new_obs, reward, self.num_timesteps)
        next_obs = np.array(new_obs["observation"], dtype=np.float32)
        next_goal = np.array(new_obs["desired_goal"], dtype=np.float32)
        terminated = np.zeros(len(dones), dtype=np.float32)
        for i in np.flatnonzero(dones):
            terminal = infos[i]["terminal_observation"]
            check_env_step({key: np.asarray(value)[None] for key, value in terminal.items()}, None, self.num_timesteps)
            next_obs[i] = terminal["observation"]
            next_goal[i] = terminal["desired_goal"]
            terminated[i] = 0.0 if infos[i].get("TimeLimit.truncated", False) else 1.0
        next_rows = {"observation": next_obs}
        if self.subgoal_key != "observation":
            next_rows[self.subgoal_key] = next_key = np.array(new_obs[self.subgoal_key], dtype=np.float32)
            for i in np.flatnonzero(dones):
                next_key[i] = infos[i]["terminal_observation"][self.subgoal_key]
        next_sub = self.policy.subgoal_box.values(next_rows)
        segments = self._segments
        next_subgoal = subgoal_transition(segments.last_values, segments.subgoal, next_sub)
        dist = np.linalg.norm(next_subgoal, axis=1)
        check_intrinsic_reward(dist, next_obs, self.num_timesteps)
        self._subgoal_stats.add_distances(dist)
        stored_subgoal = next_subgoal
        if self.low_next_subgoal == "new":
            stored_subgoal = self._choose_next_subgoals(new_obs, next_subgoal, dones)
        replay_buffer.add(
            segments.last_low_input,
            buffer_action,
            -self.low_reward_scale * dist,
            self.policy.low_input_rows(next_obs, stored_subgoal),
            terminated,
        )

        close = segments.record(segments.last_state, buffer_action, reward, dones)
        if close.any():
            self._subgoal_stats.add_progress(segments.start_subgoal[close], next_subgoal[close])
            next_state = self.policy.state_rows(next_obs, next_rows.get("achieved_goal"))
            segments.close(
                close, next_state[close], next_goal[close], terminated[close], self.high_replay_buffer, self.high_reward_scale
            )
        segments.subgoal = next_subgoal.astype(np.float32)
        self._last_obs = new_obs
        self._last_original_obs = new_obs

    def _choose_next_subgoals(self, new_obs: dict[str, np.ndarray], next_subgoal: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """``low_next_subgoal="new"``: where this step ends a segment but not the episode, choose the next
        segment's subgoal now, from the new observation (``_sample_action`` starts the segment with it), and
        return the subgoals of the stored next inputs: those, elsewhere h(s, g, s')."""
        segments = self._segments
        ends = (segments.length + 1 >= self.subgoal_freq) & ~np.asarray(dones, dtype=bool)
        if not ends.any():
            return next_subgoal
        obs = np.asarray(new_obs["observation"], dtype=np.float32)
        state = self.policy.state_rows(obs, new_obs.get("achieved_goal"))
        goal = np.asarray(new_obs["desired_goal"], dtype=np.float32)
        segments.next_subgoal[ends] = self._new_subgoals(ends, state, goal, self.num_timesteps < self.learning_starts)
        segments.chosen[ends] = True
        return np.where(ends[:, None], segments.next_subgoal, next_subgoal)

    def restart_episodes(self, env_seed: int) -> None:
        """Store the open segments as truncated ones, reseed and reset the training env, and start every env's
        hierarchy afresh: where a run starts or resumes from a checkpoint."""
        self.flush_open_segments()
        env = self.get_env()
        env.seed(env_seed)
        self._last_obs = env.reset()
        check_env_step(self._last_obs, None, self.num_timesteps, "from reset() ")
        self._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
        self._reset_rollout_state()

    def flush_open_segments(self) -> int:
        """Store every open high-level segment as a truncated (bootstrapped) one ending at the current
        observation, before the envs are reset mid-episode; returns how many were stored."""
        open_ = self._segments.open
        n = int(open_.sum())
        if n:
            obs = np.asarray(self._last_obs["observation"], dtype=np.float32)
            next_goal = np.asarray(self._last_obs["desired_goal"], dtype=np.float32)[open_]
            self._segments.close(
                open_,
                self.policy.state_rows(obs, self._last_obs.get("achieved_goal"))[open_],
                next_goal,
                np.zeros(n, np.float32),
                self.high_replay_buffer,
                self.high_reward_scale,
            )
        return n
