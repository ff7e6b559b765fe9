"""The artifact store: ``<root>/<id[:2]>/<id>/`` with ``manifest.json`` and payload files.

* The id is the SHA-256 of the payload content (see :func:`artifacts_schema.payload_digest`).
* Writes are atomic. On a local root the finished folder is renamed into place in one
  ``rename``; on an object store (no rename there) payload files go first and
  ``manifest.json`` last, and a folder without a manifest counts as absent.
* Reads verify: every payload file must hash to its manifest entry and the entries to the id.
* Nothing stored is ever overwritten. If a payload is put whose id is already stored but the
  stored copy fails verification (tampered, half-deleted), the damaged copy is moved to
  ``<root>/.quarantine/`` (kept for inspection) and the fresh one takes its place.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import tempfile
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

import fsspec
from fsspec.implementations.local import LocalFileSystem
from pydantic import ValidationError

from artifacts_schema import ArtifactRef, FileEntry, Manifest, payload_digest
from artifacts_schema.errors import SchemaError
from artifacts_schema.registry import check_version, payload_file, record_type
from gen2real.errors import ArtifactNotFoundError, IntegrityError, StoreError

MANIFEST = "manifest.json"
R = TypeVar("R")
_CHUNK = 1 << 20


def sha256_file(path: str | Path, fs: fsspec.AbstractFileSystem | None = None) -> str:
    """SHA-256 of a file's bytes, streamed."""
    h = hashlib.sha256()
    opener = fs.open if fs is not None else open
    with opener(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


_MEDIA = {
    ".mcap": "application/x-mcap",
    ".json": "application/json",
    ".png": "image/png",
    ".zip": "application/zip",
    ".pt": "application/x-pytorch",
    ".parquet": "application/vnd.apache.parquet",
}


@dataclass
class ArtifactDraft:
    """An artifact being written: payload files go in :attr:`folder`, then ``store.put``.

    Use as a context manager; the local staging folder is removed on exit either way.
    """

    type: str
    schema_version: int
    stage: str
    stage_version: str
    backend: str
    config: dict[str, Any] = field(default_factory=dict)
    parents: dict[str, str] = field(default_factory=dict)
    seed: int | None = None
    cache_key: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    folder: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="gen2real-draft-")))

    def __post_init__(self) -> None:
        check_version(self.type, self.schema_version)

    def path(self, name: str) -> Path:
        """Where to write payload file ``name`` (a plain file name, no folders)."""
        if "/" in name or name in ("", ".", "..", MANIFEST):
            raise StoreError(f"invalid payload file name {name!r}")
        return self.folder / name

    def provenance_fields(self) -> dict[str, Any]:
        """What goes into MCAP metadata: everything that determines the payload.

        Not the cache key: it covers the code's digest, and a recomputation after a code change
        that gives the same content must give the same payload, hence the same id (early
        cut-off: the stages after it stay cached). The key is in the manifest.
        """
        return {
            "stage": self.stage,
            "stage_version": self.stage_version,
            "backend": self.backend,
            "seed": self.seed,
            "parents": self.parents,
        }

    def discard(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> ArtifactDraft:
        return self

    def __exit__(self, *exc) -> None:
        self.discard()


@dataclass(frozen=True)
class StoredArtifact:
    """A verified artifact: its manifest and local paths to its payload files."""

    manifest: Manifest
    store: ArtifactStore

    @property
    def id(self) -> str:
        return self.manifest.id

    @property
    def ref(self) -> ArtifactRef:
        return self.manifest.ref

    def path(self, name: str) -> Path:
        """A local path to payload file ``name`` (downloaded and re-verified if the root is remote)."""
        if name not in self.manifest.files:
            raise StoreError(f"artifact {self.id[:12]} has no file {name!r}; it has {sorted(self.manifest.files)}")
        return self.store.local_path(self.id, name, self.manifest.files[name].sha256)

    @property
    def uri(self) -> str:
        return self.store.uri(self.id)


class ArtifactStore:
    """A content-addressed artifact store.

    Args:
        root: fsspec URL or local path (``memory://g2r``, ``s3://bucket/g2r``, ``/data/store``).
        cache_dir: where payloads of a remote root are downloaded (default: a temp folder).
    """

    def __init__(self, root: str | Path, cache_dir: str | Path | None = None):
        self.url = str(root)
        self.fs, self.root = fsspec.core.url_to_fs(self.url)
        self.local = isinstance(self.fs, LocalFileSystem)
        if self.local:
            self.root = os.path.abspath(self.root)
        self.fs.makedirs(self.root, exist_ok=True)
        self._cache_dir = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "gen2real-store-cache"

    # -- paths -------------------------------------------------------------------------------
    def _dir(self, artifact_id: str) -> str:
        return f"{self.root}/{artifact_id[:2]}/{artifact_id}"

    def uri(self, artifact_id: str) -> str:
        d = self._dir(artifact_id)
        return Path(d).as_uri() if self.local else self.fs.unstrip_protocol(d)

    def local_path(self, artifact_id: str, name: str, sha256: str | None = None) -> Path:
        src = f"{self._dir(artifact_id)}/{name}"
        if self.local:
            return Path(src)
        dst = self._cache_dir / artifact_id / name
        if not dst.exists() or (sha256 and sha256_file(dst) != sha256):
            dst.parent.mkdir(parents=True, exist_ok=True)
            tmp = dst.with_suffix(dst.suffix + f".{uuid.uuid4().hex}.part")
            self.fs.get(src, str(tmp))
            os.replace(tmp, dst)
        if sha256 and sha256_file(dst) != sha256:
            raise IntegrityError(f"artifact {artifact_id[:12]}: downloaded {name} does not match its hash")
        return dst

    # -- writing -----------------------------------------------------------------------------
    def put(self, draft: ArtifactDraft) -> StoredArtifact:
        """Hash, manifest and commit a draft atomically; returns the stored artifact.

        Idempotent: the same payload gives the same id, and an intact stored copy is kept.
        """
        names = sorted(p.name for p in draft.folder.iterdir() if p.is_file())
        if not names:
            raise StoreError(f"{draft.type} draft has no payload files")
        if MANIFEST in names:
            raise StoreError("a payload file may not be called manifest.json")
        entries = {
            n: FileEntry(
                sha256=sha256_file(draft.folder / n),
                size=(draft.folder / n).stat().st_size,
                media_type=_MEDIA.get(Path(n).suffix, "application/octet-stream"),
            )
            for n in names
        }
        artifact_id = payload_digest({n: e.sha256 for n, e in entries.items()})
        manifest = Manifest(
            id=artifact_id,
            type=draft.type,
            schema_version=draft.schema_version,
            stage=draft.stage,
            stage_version=draft.stage_version,
            backend=draft.backend,
            config=draft.config,
            parents=draft.parents,
            seed=draft.seed,
            cache_key=draft.cache_key,
            created_at=datetime.now(UTC).isoformat(timespec="milliseconds"),
            timings=draft.timings,
            metrics=draft.metrics,
            files=entries,
            provenance={"host": socket.gethostname(), **draft.provenance},
        )
        final = self._dir(artifact_id)
        if self.fs.exists(f"{final}/{MANIFEST}"):
            try:
                return self.get(artifact_id)  # already stored and intact: keep it
            except (IntegrityError, SchemaError):
                self._quarantine(artifact_id)
        elif self.fs.exists(final):
            self._quarantine(artifact_id)  # a folder without manifest: an interrupted remote write
        (draft.folder / MANIFEST).write_text(manifest.model_dump_json(indent=2))
        if self.local:
            self._commit_local(draft.folder, final)
        else:
            self._commit_remote(draft.folder, final, names)
        return self.get(artifact_id)

    def _commit_local(self, folder: Path, final: str) -> None:
        staging_root = Path(self.root) / ".staging"
        staging_root.mkdir(parents=True, exist_ok=True)
        staging = staging_root / uuid.uuid4().hex
        try:
            shutil.copytree(folder, staging)  # same filesystem as the store: rename below is atomic
            for p in staging.iterdir():  # durable before it becomes visible
                with open(p, "rb") as f:
                    os.fsync(f.fileno())
            Path(final).parent.mkdir(parents=True, exist_ok=True)
            os.rename(staging, final)
        except OSError:
            # Someone committed the same id meanwhile: theirs is identical content.
            shutil.rmtree(staging, ignore_errors=True)
            if not Path(final, MANIFEST).exists():
                raise
        except BaseException:  # Ctrl-C mid-copy: nothing half-written stays behind
            shutil.rmtree(staging, ignore_errors=True)
            raise

    def _commit_remote(self, folder: Path, final: str, names: list[str]) -> None:
        self.fs.makedirs(final, exist_ok=True)
        for n in names:
            self.fs.put_file(str(folder / n), f"{final}/{n}")
        self.fs.put_file(str(folder / MANIFEST), f"{final}/{MANIFEST}")  # the commit marker

    def _quarantine(self, artifact_id: str) -> None:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%f")
        dst = f"{self.root}/.quarantine/{artifact_id}.{stamp}"
        self.fs.makedirs(f"{self.root}/.quarantine", exist_ok=True)
        if self.local:
            os.rename(self._dir(artifact_id), dst)
        else:
            self.fs.mv(self._dir(artifact_id), dst, recursive=True)

    # -- reading -----------------------------------------------------------------------------
    def resolve(self, prefix: str) -> str:
        """The full id for an id or unique id prefix (at least 4 hex characters)."""
        prefix = prefix.strip().lower()
        if len(prefix) == 64 and self.fs.exists(f"{self._dir(prefix)}/{MANIFEST}"):
            return prefix
        if len(prefix) < 4 or any(c not in "0123456789abcdef" for c in prefix):
            raise ArtifactNotFoundError(f"no artifact {prefix!r}: give an id or a prefix of at least 4 hex digits")
        bucket = f"{self.root}/{prefix[:2]}"
        matches = []
        if self.fs.exists(bucket):
            matches = [p.rsplit("/", 1)[-1] for p in self.fs.ls(bucket, detail=False)]
            matches = [m for m in matches if m.startswith(prefix)]
        if not matches:
            raise ArtifactNotFoundError(f"no artifact with id {prefix!r} in store {self.url}")
        if len(matches) > 1:
            raise ArtifactNotFoundError(f"id prefix {prefix!r} is ambiguous: {', '.join(m[:12] for m in matches)}")
        return matches[0]

    def exists(self, artifact_id: str) -> bool:
        return self.fs.exists(f"{self._dir(artifact_id)}/{MANIFEST}")

    def manifest(self, artifact_id: str) -> Manifest:
        """The manifest, schema-checked but without hashing the payload."""
        path = f"{self._dir(artifact_id)}/{MANIFEST}"
        try:
            with self.fs.open(path, "rb") as f:
                raw = f.read()
        except FileNotFoundError:
            raise ArtifactNotFoundError(f"no artifact {artifact_id[:12]} in store {self.url}") from None
        try:
            data = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise IntegrityError(f"artifact {artifact_id[:12]}: manifest.json is not valid JSON ({exc})") from None
        try:
            manifest = Manifest.model_validate(data)
        except ValidationError as exc:
            raise IntegrityError(f"artifact {artifact_id[:12]}: manifest.json is malformed: {exc}") from None
        if manifest.id != artifact_id:
            raise IntegrityError(f"artifact {artifact_id[:12]}: its manifest names id {manifest.id[:12]}")
        check_version(manifest.type, manifest.schema_version)
        return manifest

    def verify(self, artifact_id: str) -> Manifest:
        """Check every payload file against the manifest and the id; raise :class:`IntegrityError`."""
        manifest = self.manifest(artifact_id)
        folder = self._dir(artifact_id)
        present = {p.rsplit("/", 1)[-1] for p in self.fs.ls(folder, detail=False)} - {MANIFEST}
        missing = sorted(set(manifest.files) - present)
        extra = sorted(present - set(manifest.files))
        if missing or extra:
            raise IntegrityError(
                f"artifact {artifact_id[:12]}: files changed "
                f"(missing: {missing or 'none'}, unexpected: {extra or 'none'})"
            )
        actual = {}
        for name, entry in manifest.files.items():
            actual[name] = sha256_file(f"{folder}/{name}", self.fs)
            if actual[name] != entry.sha256:
                raise IntegrityError(
                    f"artifact {artifact_id[:12]}: {name} does not match its hash (tampered or damaged)"
                )
        if payload_digest(actual) != artifact_id:
            raise IntegrityError(f"artifact {artifact_id[:12]}: payload does not hash to its id")
        return manifest

    def get(self, artifact_id: str, verify: bool = True) -> StoredArtifact:
        """A stored artifact by id or prefix, verified unless ``verify=False``."""
        full = self.resolve(artifact_id)
        manifest = self.verify(full) if verify else self.manifest(full)
        return StoredArtifact(manifest=manifest, store=self)

    def read(self, ref: ArtifactRef | str, record_cls: type[R]) -> R:
        """The record of artifact ``ref`` (a ref or an id), read from its payload file.

        Raises:
            StoreError: the artifact holds another type than ``record_cls``.
        """
        artifact_type = record_type(record_cls)
        art = self.get(ref.id if isinstance(ref, ArtifactRef) else ref)
        if art.manifest.type != artifact_type:
            raise StoreError(
                f"artifact {art.id[:12]} is a {art.manifest.type}, not a {artifact_type} ({record_cls.__name__})"
            )
        return record_cls.read_mcap(art.path(payload_file(artifact_type)))

    def is_intact(self, artifact_id: str) -> bool:
        try:
            self.verify(artifact_id)
        except (StoreError, SchemaError):
            return False
        return True

    def iter_manifests(self) -> Iterator[Manifest | tuple[str, Exception]]:
        """Every committed artifact's manifest (or ``(id, error)`` for a damaged one)."""
        for path in sorted(self.fs.glob(f"{self.root}/??/*/{MANIFEST}")):
            artifact_id = path.rsplit("/", 2)[-2]
            try:
                yield self.manifest(artifact_id)
            except (StoreError, SchemaError) as exc:
                yield (artifact_id, exc)

    def lineage(self, artifact_id: str) -> dict[str, Any]:
        """``{"id", "type", "stage", "parents": {role: <lineage>}}``, recursively."""
        m = self.manifest(self.resolve(artifact_id))
        parents = {}
        for role, pid in m.parents.items():
            try:
                parents[role] = self.lineage(pid)
            except ArtifactNotFoundError:
                parents[role] = {"id": pid, "missing": True}
        return {"id": m.id, "type": m.type, "stage": m.stage, "parents": parents}
