"""Free-form instruction → grasp strategy, from the object parts and strategies in
``configs/grasps.yaml`` (data, not code).

Rules, not a language model: an instruction is scored against each strategy's cue words
and phrases (its part's words) and its grasp type's cues; the best strictly-unique score
wins. An instruction with no part cue but a grasping verb or the object's name takes the
object's default strategy. One that fits nothing is a :class:`StrategyError` listing the
object's strategies.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from gen2real.errors import ConfigError, Gen2RealError


class StrategyError(Gen2RealError, ValueError):
    """An instruction that fits none of the object's grasp strategies (or several equally)."""


@dataclass(frozen=True)
class PartRegion:
    """A named region of the object, a box in the object frame or the whole object."""

    name: str
    box_min: tuple[float, float, float] | None = None
    box_max: tuple[float, float, float] | None = None
    outer_only: bool = False
    """Only the outside counts (e.g. a mug's body: not its inner wall), judged by surface
    normals pointing away from the part's vertical axis."""

    @property
    def whole(self) -> bool:
        return self.box_min is None

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which object-frame points (N, 3) lie in the part."""
        if self.whole:
            return np.ones(len(points), dtype=bool)
        return np.all((points >= self.box_min) & (points <= self.box_max), axis=1)

    def surface_mask(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(N,) bool: which surface samples (points, outward normals) belong to the part."""
        inside = self.contains(points)
        if not self.outer_only or not inside.any():
            return inside
        centre = points[inside].mean(axis=0)
        radial = points[:, :2] - centre[:2]
        return inside & ((radial * normals[:, :2]).sum(axis=1) > 0.0)


@dataclass(frozen=True)
class GraspStrategy:
    """How to grasp: which part, from which direction (object frame), with which fingers."""

    object_id: str
    name: str
    part: PartRegion
    approach: tuple[float, float, float]
    """Unit direction the hand moves in as it closes in (object frame)."""
    grasp_type: str
    fingers: tuple[str, ...]
    cues: tuple[str, ...]
    default: bool = False

    def as_dict(self) -> dict:
        """Everything that defines the strategy, as plain JSON (it enters the video stage's cache key)."""
        return {
            "object_id": self.object_id,
            "name": self.name,
            "part": self.part.name,
            "part_box_min": list(self.part.box_min) if self.part.box_min else None,
            "part_box_max": list(self.part.box_max) if self.part.box_max else None,
            "part_outer_only": self.part.outer_only,
            "approach": list(self.approach),
            "grasp_type": self.grasp_type,
            "fingers": list(self.fingers),
            "cues": list(self.cues),
            "default": self.default,
        }

    @classmethod
    def from_dict(cls, d: dict) -> GraspStrategy:
        box_min, box_max = d.get("part_box_min"), d.get("part_box_max")
        part = PartRegion(d["part"], tuple(box_min) if box_min else None, tuple(box_max) if box_max else None,
                          bool(d.get("part_outer_only", False)))  # fmt: skip
        return cls(d["object_id"], d["name"], part, tuple(d["approach"]), d["grasp_type"], tuple(d["fingers"]),
                   tuple(d.get("cues", ())), bool(d.get("default", False)))  # fmt: skip


def _normalize(text: str) -> list[str]:
    words = re.findall(r"[a-z]+", text.lower().replace("'s", ""))
    out = []
    for w in words:  # crude stemming: handles → handle, grabbing → grab
        for suffix in ("ing", "es", "s"):
            if len(w) > 4 and w.endswith(suffix):
                w = w[: -len(suffix)]
                break
        out.append(w)
    return out


def _has(tokens: list[str], cue: str) -> bool:
    cue_tokens = _normalize(cue)
    n = len(cue_tokens)
    return n > 0 and any(tokens[i : i + n] == cue_tokens for i in range(len(tokens) - n + 1))


class StrategyBook:
    """All parts and strategies, loaded from a YAML file (default ``configs/grasps.yaml``)."""

    def __init__(self, path: Path | None = None):
        from gen2real.config.loader import CONFIG_DIR

        self.path = Path(path) if path else CONFIG_DIR / "grasps.yaml"
        try:
            data = yaml.safe_load(self.path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read grasp strategies {self.path}: {exc}") from exc
        self._types = data["grasp_types"]
        self._verbs = tuple(data.get("verbs", ()))
        self._default = data["default"]
        self._objects = data.get("objects", {}) or {}

    def strategies(self, object_id: str) -> list[GraspStrategy]:
        """Every strategy of ``object_id`` (the defaults if it has no entry)."""
        entry = self._objects.get(object_id, self._default)
        parts = {}
        for name, spec in entry["parts"].items():
            if spec.get("whole"):
                parts[name] = PartRegion(name)
            else:
                parts[name] = PartRegion(
                    name, tuple(spec["box"]["min"]), tuple(spec["box"]["max"]), bool(spec.get("outer_only", False))
                )
        out = []
        for name, s in entry["strategies"].items():
            if s["part"] not in parts:
                raise ConfigError(f"{self.path}: {object_id}.{name} names unknown part {s['part']!r}")
            if s["grasp_type"] not in self._types:
                raise ConfigError(f"{self.path}: {object_id}.{name} names unknown grasp type {s['grasp_type']!r}")
            a = np.asarray(s["approach"], dtype=float)
            a = a / np.linalg.norm(a)
            out.append(
                GraspStrategy(
                    object_id=object_id,
                    name=name,
                    part=parts[s["part"]],
                    approach=tuple(float(x) for x in a),
                    grasp_type=s["grasp_type"],
                    fingers=tuple(self._types[s["grasp_type"]]["fingers"]),
                    cues=tuple(s.get("cues", ())),
                    default=bool(s.get("default", False)),
                )
            )
        return out

    def choose(self, object_id: str, instruction: str | None, object_name: str = "") -> GraspStrategy:
        """The strategy an instruction asks for (see the module docstring for the rules)."""
        strategies = self.strategies(object_id)
        default = next((s for s in strategies if s.default), strategies[0])
        if instruction is None or not instruction.strip():
            return default
        tokens = _normalize(instruction)
        scores = []
        for s in strategies:
            score = sum(1.0 + 0.5 * (len(c.split()) - 1) for c in s.cues if _has(tokens, c))
            score += 0.5 * sum(1 for c in self._types[s.grasp_type].get("cues", ()) if _has(tokens, c))
            scores.append(score)
        best = max(scores)
        if best > 0:
            winners = [s for s, sc in zip(strategies, scores, strict=True) if sc == best]
            if len(winners) == 1:
                return winners[0]
            raise StrategyError(
                f"instruction {instruction!r} fits several strategies of {object_id} equally "
                f"({', '.join(w.name for w in winners)}); say which part: {self._listing(strategies)}"
            )
        names = set(_normalize(object_name)) | set(_normalize(object_id.split("_", 1)[-1].replace("_", " ")))
        if any(_has(tokens, v) for v in self._verbs) or names & set(tokens):
            return default
        raise StrategyError(
            f"instruction {instruction!r} fits no grasp strategy of {object_id}; "
            f"its strategies are: {self._listing(strategies)}"
        )

    @staticmethod
    def _listing(strategies: list[GraspStrategy]) -> str:
        return "; ".join(
            f"{s.name} ({s.grasp_type} on the {s.part.name}, e.g. '{s.cues[0] if s.cues else s.part.name}')"
            for s in strategies
        )
