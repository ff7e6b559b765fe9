"""Content-keyed caching for stage tasks (DESIGN.md, "Artifacts, store and caching").

A stage run's key is the SHA-256 of (stage name, stage version, canonical stage config,
backend identity, parent artifact ids, seed, and the task's other plain inputs such as the
object id). The cached result is only the artifact reference. On a hit the policy checks the
artifact is still in the store and hashes to its id; if not, it drops the stale cache record
so the stage runs again (the artifact store itself is never touched by this).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prefect.cache_policies import CachePolicy
from prefect.context import TaskRunContext
from prefect.locking.filesystem import FileSystemLockManager
from prefect.logging import get_logger
from pydantic import BaseModel

from artifacts_schema import ArtifactRef

#: task inputs that say where things live, never what they are
LOCATION_INPUTS = frozenset({"runtime"})

logger = get_logger("gen2real.cache")


def _canonical(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


def backend_identity(config: Any) -> str:
    """``backend`` of a stage config plus the hash of any weights file it names."""
    backend = getattr(config, "backend", None) or getattr(config, "method", None) or "default"
    weights = getattr(config, "weights_path", None)
    if weights:
        h = hashlib.sha256()
        with open(weights, "rb") as f:
            while chunk := f.read(1 << 20):
                h.update(chunk)
        return f"{backend}@sha256:{h.hexdigest()}"
    return str(backend)


def stage_cache_key(stage: str, version: str, inputs: dict[str, Any]) -> str:
    """The cache key of one stage run from its task inputs (see module docstring)."""
    config = inputs.get("config")
    parents = {k: v.id for k, v in sorted(inputs.items()) if isinstance(v, ArtifactRef)}
    plain = {
        k: _canonical(v)
        for k, v in sorted(inputs.items())
        if k not in LOCATION_INPUTS and k not in ("config", "seed") and not isinstance(v, ArtifactRef)
    }
    material = {
        "stage": stage,
        "stage_version": version,
        "config": _canonical(config),
        "backend": backend_identity(config) if config is not None else "default",
        "parents": parents,
        "seed": inputs.get("seed"),
        "inputs": plain,
    }
    blob = json.dumps(material, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()


@dataclass
class StageCachePolicy(CachePolicy):
    """Cache key from content; a hit is honoured only if its artifact is intact."""

    stage: str = ""
    version: str = ""

    def compute_key(
        self,
        task_ctx: TaskRunContext,
        inputs: dict[str, Any],
        flow_parameters: dict[str, Any],
        **kwargs: Any,
    ) -> str | None:
        key = stage_cache_key(self.stage, self.version, inputs)
        runtime = inputs.get("runtime")
        if runtime is not None:
            self._drop_broken_record(key, runtime, task_ctx)
        return key

    @staticmethod
    def _record_path(key: str, runtime: Any, task_ctx: TaskRunContext | None) -> Path:
        from prefect.filesystems import LocalFileSystem

        storage = getattr(getattr(task_ctx, "result_store", None), "result_storage", None)
        if isinstance(storage, LocalFileSystem) and storage.basepath:
            return Path(storage.basepath).expanduser() / key
        return Path(runtime.home) / "prefect" / "results" / key

    def _drop_broken_record(self, key: str, runtime: Any, task_ctx: TaskRunContext | None = None) -> None:
        from prefect.results import ResultRecord

        record_path = self._record_path(key, runtime, task_ctx)
        if not record_path.exists():
            return
        broken: list[ArtifactRef] = []
        try:
            refs = artifact_refs(ResultRecord.deserialize(record_path.read_bytes()).result)
            store = runtime.store()
            broken = [r for r in refs if not store.is_intact(r.id)]
            intact = bool(refs) and not broken
        except Exception as exc:  # an unreadable record is as good as none
            logger.warning("cache record %s for stage %s is unreadable (%s); recomputing", key[:12], self.stage, exc)
            intact = False
        if not intact:
            logger.warning(
                "stage %s: cached artifact %s is missing or fails its hash check; recomputing",
                self.stage,
                ", ".join(r.id[:12] for r in broken) or "?",
            )
            record_path.unlink(missing_ok=True)


def artifact_refs(result: Any) -> list[ArtifactRef]:
    """The artifact references in a task result: one ref, or a mapping of role → ref."""
    if isinstance(result, ArtifactRef):
        return [result]
    if isinstance(result, dict) and "id" in result and "type" in result:
        return [ArtifactRef.model_validate(result)]
    if isinstance(result, dict):
        return [r for v in result.values() for r in artifact_refs(v)]
    raise TypeError(f"a stage result must be artifact references, not {type(result).__name__}")


class StaleAwareLockManager(FileSystemLockManager):
    """Prefect's file lock manager, plus: a lock whose holding process on this host is dead
    (a run killed with ``kill -9``) is stale and is removed instead of waited on forever.

    Prefect names a lock's holder by task-run id, so the lock file also records the
    holder's host and pid (written atomically next to Prefect's fields).
    """

    def __init__(self, lock_files_directory: Path) -> None:
        super().__init__(Path(lock_files_directory))

    def acquire_lock(
        self,
        key: str,
        holder: str,
        acquire_timeout: float | None = None,
        hold_timeout: float | None = None,
    ) -> bool:
        acquired = super().acquire_lock(key, holder, acquire_timeout, hold_timeout)
        if acquired:
            path = self._lock_path_for_key(key)
            info = json.loads(path.read_bytes())
            info.update(host=socket.gethostname(), pid=os.getpid())
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(info))
            os.replace(tmp, path)
            self._locks.pop(key, None)
        return acquired

    def is_locked(self, key: str, use_cache: bool = False) -> bool:
        path = self._lock_path_for_key(key)
        try:
            locked = super().is_locked(key, use_cache=use_cache)
        except ValueError:  # a lock file cut off between create and write (killed holder)
            try:
                age = time.time() - path.stat().st_mtime
            except FileNotFoundError:
                return False
            if age > 5.0:
                path.unlink(missing_ok=True)
                self._locks.pop(key, None)
                return False
            return True
        if not locked:
            return False
        try:
            info = json.loads(path.read_bytes())
        except (OSError, ValueError):
            return True
        pid, host = info.get("pid"), info.get("host")
        if isinstance(pid, int) and host == socket.gethostname() and not _alive(pid):
            logger.warning("removing stale cache lock %s of dead process %d", key[:12], pid)
            path.unlink(missing_ok=True)
            self._locks.pop(key, None)
            return False
        return True


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
