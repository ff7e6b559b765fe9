"""The manifest every artifact carries, and the small reference tasks pass around.

An artifact is a folder ``<store>/<id[:2]>/<id>/`` with ``manifest.json`` and payload files.
The id is the SHA-256 of the payload content: of the sorted lines ``"<name> <sha256>\\n"``,
one per payload file (so it covers every byte of every payload file and their names, and
not the manifest, whose timings differ run to run).
"""

from __future__ import annotations

import hashlib
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

MANIFEST_VERSION = 1


class FileEntry(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size: int = Field(ge=0)
    media_type: str = "application/octet-stream"


class ArtifactRef(BaseModel):
    """What a task returns and Prefect caches: the id and type of one stored artifact."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    id: str = Field(pattern=r"^[0-9a-f]{64}$")
    type: str
    schema_version: int

    @property
    def short(self) -> str:
        return self.id[:12]


class Manifest(BaseModel):
    """``manifest.json``: what the artifact is, where it came from, what it measured."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    manifest_version: int = MANIFEST_VERSION
    id: str = Field(pattern=r"^[0-9a-f]{64}$")
    type: str
    schema_version: int
    stage: str
    stage_version: str
    backend: str
    config: dict[str, Any] = Field(default_factory=dict)
    parents: dict[str, str] = Field(default_factory=dict)
    """Role → parent artifact id, e.g. ``{"collision": "ab12..."}``."""
    seed: int | None = None
    cache_key: str | None = None
    created_at: str
    timings: dict[str, float] = Field(default_factory=dict)
    metrics: dict[str, Any] = Field(default_factory=dict)
    files: dict[str, FileEntry]
    provenance: dict[str, Any] = Field(default_factory=dict)

    @field_validator("manifest_version")
    @classmethod
    def _known_version(cls, v: int) -> int:
        if v != MANIFEST_VERSION:
            from artifacts_schema.errors import UnknownSchemaVersionError

            raise UnknownSchemaVersionError(
                f"manifest version {v} is not known; this build reads version {MANIFEST_VERSION}"
            )
        return v

    @property
    def ref(self) -> ArtifactRef:
        return ArtifactRef(id=self.id, type=self.type, schema_version=self.schema_version)


def payload_digest(files: dict[str, str]) -> str:
    """The artifact id: SHA-256 over sorted ``"<name> <sha256>\\n"`` lines (name → file hash)."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(f"{name} {files[name]}\n".encode())
    return h.hexdigest()
