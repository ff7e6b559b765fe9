"""Typed, validated configuration: the schema's defaults, profiles and dotted-key overrides."""

from gen2real.config.describe import ConfigEntry, config_entries, config_models, format_value, render_config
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
    "ConfigEntry",
    "Gen2RealConfig",
    "SceneConfig",
    "StoreConfig",
    "apply_overrides",
    "config_entries",
    "config_models",
    "format_value",
    "load_config",
    "render_config",
]
