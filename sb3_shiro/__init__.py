"""sb3-shiro: goal-conditioned hierarchical RL (HIRO, SHIRO) for Stable-Baselines3.

Importing the package registers its Gymnasium environments (``ShiroAntMaze-v0`` and friends).
"""

from sb3_shiro.callbacks import HierarchyCheckpointCallback, HierarchyEvalCallback
from sb3_shiro.envs import register_envs
from sb3_shiro.hsac import DEFAULT_VARIANT, VARIANTS, GoalMlpPolicy, HierarchicalSAC

__version__ = "0.1.0"

register_envs()

__all__ = [
    "DEFAULT_VARIANT",
    "VARIANTS",
    "GoalMlpPolicy",
    "HierarchicalSAC",
    "HierarchyCheckpointCallback",
    "HierarchyEvalCallback",
    "__version__",
    "register_envs",
]
