"""A user-style goal env that declares no subgoal space: a point on an open plane (for API tests)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class OpenPlaneGoalEnv(gym.Env):
    """Point mass moving up to 1 unit per step toward a goal on an open 20x20 plane; reward -distance."""

    metadata = {"render_modes": []}

    def __init__(self, max_steps: int = 50, render_mode: str | None = None) -> None:
        self.max_steps = max_steps
        box = spaces.Box(-10.0, 10.0, (2,), np.float64)
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(-np.inf, np.inf, (3,), np.float64), "achieved_goal": box, "desired_goal": box}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = render_mode

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "observation": np.array([*self.pos, 0.01 * self.t]),
            "achieved_goal": self.pos.copy(),
            "desired_goal": self.goal.copy(),
        }

    def compute_reward(self, achieved_goal, desired_goal, info):
        return -np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = np.zeros(2)
        self.goal = self.np_random.uniform(-8, 8, size=2)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.pos = np.clip(self.pos + np.clip(action, -1, 1), -10, 10)
        self.t += 1
        dist = float(np.linalg.norm(self.pos - self.goal))
        info = {"is_success": dist < 1.0, "distance": dist}
        return self._obs(), -dist, False, self.t >= self.max_steps, info
