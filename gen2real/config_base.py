"""The base of every configuration record (:mod:`gen2real.config.schema` and the records it
gathers from the stages' own packages, such as :mod:`gen2real.piom.configuration`)."""

from __future__ import annotations

import hashlib
import json

from pydantic import BaseModel, ConfigDict


class _Config(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    def canonical_json(self) -> str:
        """Key-sorted, whitespace-free JSON: the form that enters cache keys."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        """SHA-256 of :meth:`canonical_json`."""
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()


Range = tuple[float, float]
RGBA = tuple[float, float, float, float]
Friction = tuple[float, float, float]


def check_range(name: str, r: Range) -> None:
    if r[0] > r[1]:
        raise ValueError(f"{name}: lower bound {r[0]} exceeds upper bound {r[1]}")
