from sb3_shiro.hsac.hsac import DEFAULT_VARIANT, VARIANTS, HierarchicalSAC
from sb3_shiro.hsac.policies import GoalMlpPolicy, MultiInputPolicy

__all__ = ["DEFAULT_VARIANT", "VARIANTS", "GoalMlpPolicy", "HierarchicalSAC", "MultiInputPolicy"]
