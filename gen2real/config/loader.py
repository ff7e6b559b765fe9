"""Start from the schema's defaults, overlay a profile, apply dotted-key overrides, validate.

Order (later wins): the defaults in :mod:`gen2real.config.schema` (the one place they live) →
``configs/profiles/<profile>.yaml`` → ``--set a.b=v``.
Every failure is a :class:`~gen2real.errors.ConfigError` that names the offending key.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError

from gen2real.config.schema import Gen2RealConfig
from gen2real.errors import ConfigError

CONFIG_DIR = Path(os.environ.get("GEN2REAL_CONFIG_DIR", Path(__file__).resolve().parents[2] / "configs"))
PROFILES = ("quick", "default", "paper")


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except FileNotFoundError as exc:
        raise ConfigError(f"config file not found: {path}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping at its top, not {type(data).__name__}")
    return data


def _model_at(path: list[str]) -> type[BaseModel] | None:
    """The config model class reached by following ``path`` field names, or None."""
    model: type[BaseModel] = Gen2RealConfig
    for name in path:
        field = model.model_fields.get(name)
        if field is None:
            return None
        ann = field.annotation
        candidates = [ann, *get_args(ann)] if get_origin(ann) is not None else [ann]
        nxt = next((c for c in candidates if isinstance(c, type) and issubclass(c, BaseModel)), None)
        if nxt is None:
            return None
        model = nxt
    return model


def _unknown_key_message(path: list[str]) -> str:
    dotted = ".".join(path)
    parent = _model_at(path[:-1])
    known = sorted(parent.model_fields) if parent is not None else []
    where = ".".join(path[:-1]) or "the top level"
    return f"unknown config key '{dotted}'; the keys under {where} are: {', '.join(known)}"


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` strings; values are parsed as YAML (``0.02``, ``[1, 2]``, ``true``).

    Raises:
        ConfigError: malformed override, or a key that does not exist in the schema.
    """
    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key.sub=value")
        key, raw = item.split("=", 1)
        path = [p for p in key.strip().split(".") if p]
        if not path:
            raise ConfigError(f"override {item!r} has an empty key")
        # Check the path against the schema so a typo fails here, naming the key.
        for depth in range(1, len(path) + 1):
            parent = _model_at(path[: depth - 1])
            if parent is None or path[depth - 1] not in parent.model_fields:
                raise ConfigError(_unknown_key_message(path[:depth]))
        try:
            value = yaml.safe_load(raw) if raw.strip() else None
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {key}: value {raw!r} is not valid YAML ({exc})") from exc
        node = out
        for name in path[:-1]:
            child = node.get(name)
            if not isinstance(child, dict):
                child = {}
                node[name] = child
            node = child
        node[path[-1]] = value
    return out


def validate_config(data: Mapping[str, Any]) -> Gen2RealConfig:
    """Validate a plain mapping into a :class:`Gen2RealConfig`, naming the first bad key."""
    try:
        return Gen2RealConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = [str(p) for p in err["loc"]]
            if err["type"] == "extra_forbidden":
                problems.append(_unknown_key_message(loc))
            else:
                dotted = ".".join(loc) or "<root>"
                problems.append(f"config key '{dotted}': {err['msg']} (got {err.get('input')!r})")
        raise ConfigError("invalid configuration: " + "; ".join(problems)) from None


def load_config(
    profile: str = "default",
    overrides: Iterable[str] = (),
    config_dir: Path | None = None,
) -> Gen2RealConfig:
    """Overlay ``profile`` on the schema's defaults, apply ``overrides``, validate.

    Args:
        profile: one of :data:`PROFILES` (or any file in ``configs/profiles/``).
        overrides: dotted-key assignments such as ``"scene.camera.width=640"``.
        config_dir: folder holding ``profiles/`` (default: the repo's ``configs/``).
    """
    root = Path(config_dir) if config_dir is not None else CONFIG_DIR
    profile_path = root / "profiles" / f"{profile}.yaml"
    if not profile_path.exists():
        known = sorted(p.stem for p in (root / "profiles").glob("*.yaml"))
        raise ConfigError(f"unknown profile {profile!r}; known profiles: {', '.join(known)}")
    # Keys a profile leaves out keep the schema's defaults (validation fills them in).
    data = _read_yaml(profile_path)
    data = apply_overrides(data, overrides)
    return validate_config(data)
