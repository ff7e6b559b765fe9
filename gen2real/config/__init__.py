"""Typed, validated configuration: YAML files, profiles and dotted-key overrides."""

from gen2real.config.loader import CONFIG_DIR, PROFILES, apply_overrides, load_config
from gen2real.config.schema import (
    CameraConfig,
    CollisionConfig,
    Gen2RealConfig,
    SceneConfig,
    StoreConfig,
)

__all__ = [
    "CONFIG_DIR",
    "PROFILES",
    "CameraConfig",
    "CollisionConfig",
    "Gen2RealConfig",
    "SceneConfig",
    "StoreConfig",
    "apply_overrides",
    "load_config",
]
