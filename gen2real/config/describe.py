"""The resolved configuration as rows of (dotted key, value, description), for ``gen2real config``.

Every value is written the way ``--set key=value`` reads it back (YAML flow style), so a printed
row can be pasted into an override unchanged.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, get_args

import yaml
from pydantic import BaseModel

from gen2real.config.schema import Gen2RealConfig


@dataclass(frozen=True)
class ConfigEntry:
    """One key of a resolved configuration.

    Attributes:
        key: dotted path, as ``--set`` takes it (``scene.camera.width``).
        value: the JSON-able value (``None`` for a section).
        description: the field's description in the schema.
        section: True for a nested config (its keys follow), False for a settable value.
    """

    key: str
    value: Any
    description: str
    section: bool = False


def config_models(root: type[BaseModel] = Gen2RealConfig) -> list[type[BaseModel]]:
    """Every config model class reachable from ``root`` through its fields (``root`` first),
    including the item types of tuples of models (``scene.props``)."""
    seen: list[type[BaseModel]] = []

    def visit(model: type[BaseModel]) -> None:
        if model in seen:
            return
        seen.append(model)
        for field in model.model_fields.values():
            stack = [field.annotation]
            while stack:
                ann = stack.pop()
                if isinstance(ann, type) and issubclass(ann, BaseModel):
                    visit(ann)
                else:
                    stack.extend(get_args(ann))

    visit(root)
    return seen


def config_entries(cfg: BaseModel, prefix: str = "") -> list[ConfigEntry]:
    """The rows of ``cfg``: in each model its values first, then each nested section (its own
    row, then its keys), in the schema's field order.

    Args:
        cfg: a validated config model, e.g. :func:`~gen2real.config.load_config`'s result.
        prefix: dotted path of ``cfg`` inside the whole config (empty at the top).
    """
    dumped = cfg.model_dump(mode="json")
    values, sections = [], []
    for name, field in type(cfg).model_fields.items():
        key = f"{prefix}{name}"
        description = field.description or ""
        child = getattr(cfg, name)
        if isinstance(child, BaseModel):
            sections.append(ConfigEntry(key, None, description, section=True))
            sections.extend(config_entries(child, f"{key}."))
        else:
            values.append(ConfigEntry(key, dumped[name], description))
    return values + sections


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
        text = repr(value)
        mantissa, _, exponent = text.partition("e")
        if exponent and "." not in mantissa:  # YAML 1.1 reads 1e-05 as a string, 1.0e-05 as a float
            text = f"{mantissa}.0e{exponent}"
        return text
    text = str(value)
    try:
        plain = yaml.safe_load(text) == text and text.strip() == text and not any(c in text for c in ",[]{}#")
    except yaml.YAMLError:
        plain = False
    return text if plain else json.dumps(text)


def format_value(value: Any) -> str:
    """``value`` (JSON-able) in YAML flow style, as ``--set key=<this>`` reads it back."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_scalar(k)}: {format_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return _scalar(value)


def render_config(cfg: BaseModel, value_width: int = 24) -> str:
    """``cfg`` as text: a ``[section]`` line with its description before each section's keys,
    then one line per key: dotted key, value, description (columns aligned; a value wider than
    ``value_width`` characters pushes its description right)."""
    entries = config_entries(cfg)
    key_width = max(len(e.key) for e in entries)
    lines = []
    for e in entries:
        if e.section:
            lines.extend(["", f"[{e.key}]  {e.description}"])
        else:
            lines.append(f"{e.key:<{key_width}}  {format_value(e.value):<{value_width}}  {e.description}".rstrip())
    return "\n".join(lines).lstrip("\n") + "\n"
