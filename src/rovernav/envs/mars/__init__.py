"""Grid Mars scenes with dense irregular obstacles (Zhou et al., Aerospace 2024)."""

from rovernav.envs.mars.env import MarsEnv, MarsParams, MarsState, SceneBank
from rovernav.envs.mars.generator import SceneConfigError

__all__ = ["MarsEnv", "MarsParams", "MarsState", "SceneBank", "SceneConfigError"]
