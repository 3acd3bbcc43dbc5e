"""Khepera IV position control, with and without obstacles (Quiroga et al., Appl. Sci. 2022)."""

from rovernav.envs.position.env import (
    SEQUENCE_BEARINGS_DEG,
    TEST_BEARINGS_DEG,
    TEST_MAX_STEPS,
    PositionEnv,
    PositionParams,
    PositionState,
)
from rovernav.envs.position.layout import (
    DEFAULT_LAYOUT,
    Layout,
    LayoutError,
    PositionConfigError,
    check_scene,
    layout_scene,
)

__all__ = [
    "DEFAULT_LAYOUT",
    "SEQUENCE_BEARINGS_DEG",
    "TEST_BEARINGS_DEG",
    "TEST_MAX_STEPS",
    "Layout",
    "LayoutError",
    "PositionConfigError",
    "PositionEnv",
    "PositionParams",
    "PositionState",
    "check_scene",
    "layout_scene",
]
