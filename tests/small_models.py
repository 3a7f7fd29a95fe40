"""Small hierarchies the tests build again and again: a toy one on the open plane (``toy_model``) and a point-maze
one with (16, 16) nets (``small_point_model``), each seeded, with any keyword overridden."""

from __future__ import annotations

from stable_baselines3.common.env_util import make_vec_env
from toy_env import OpenPlaneGoalEnv

from sb3_shiro.hsac import HierarchicalSAC

POINT = "ShiroPointMaze-v0"
#: The open plane declares no subgoal space: its x, y within +-5.
TOY_KW = dict(subgoal_indices=[0, 1], subgoal_limits=[5, 5])


def point_env(seed: int = 0):
    """The point maze in a one-env VecEnv, seeded."""
    return make_vec_env(POINT, n_envs=1, seed=seed)


def toy_model(env=None, **kw) -> HierarchicalSAC:
    """A hierarchy of 8-unit nets on ``env`` (default: a 20-step open plane, which SB3 wraps), c = 4, learning from
    step 20."""
    opts = dict(
        TOY_KW,
        learning_starts=20,
        batch_size=16,
        buffer_size=500,
        subgoal_freq=4,
        kl_probe_size=16,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    opts.update(kw)
    return HierarchicalSAC("GoalMlp", env if env is not None else OpenPlaneGoalEnv(max_steps=20), **opts)


def small_point_model(variant: str = "shiro-bl-learned", env=None, **kw) -> HierarchicalSAC:
    """A ``variant`` hierarchy of (16, 16) nets on ``env`` (default: ``point_env()``), learning from step 100, the
    KL measured every 3 low-level updates."""
    opts = dict(
        variant=variant,
        learning_starts=100,
        batch_size=32,
        buffer_size=5000,
        kl_interval=3,
        kl_probe_size=16,
        policy_kwargs=dict(net_arch=[16, 16]),
        seed=0,
    )
    opts.update(kw)
    return HierarchicalSAC("GoalMlp", env if env is not None else point_env(), **opts)
