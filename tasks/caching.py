"""Content-keyed caching for stage tasks (DESIGN.md, "Artifacts, store and caching").

A stage run's key is the SHA-256 of (stage name, stage version, the digest of the source of the
project modules the stage runs, canonical stage config, backend identity, parent artifact ids,
seed, and the task's other plain inputs such as the object id). The cached result is only the
artifact reference. On a hit the policy checks the artifact is still in the store and hashes to
its id; if not, it drops the stale cache record so the stage runs again (the artifact store
itself is never touched by this).

Early cut-off: the key is not part of an artifact's payload, so a stage recomputed under a new
key (its code changed) that makes the same content stores the same id, and the stages after it
keep their keys and stay cached.
"""

from __future__ import annotations

import ast
import hashlib
import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from prefect.cache_policies import CachePolicy
from prefect.context import TaskRunContext
from prefect.logging import get_logger
from pydantic import BaseModel

from artifacts_schema import ArtifactRef
from tasks.identity import backend_identity

#: task inputs that say where things live, never what they are
LOCATION_INPUTS = frozenset({"runtime"})
#: the top-level packages whose source enters a stage's code digest
PROJECT_PACKAGES = ("gen2real", "tasks", "artifacts_schema")
#: modules whose source never enters a digest (nor is followed): the configuration's declarations,
#: whose *values* a stage receives and keys on (its config input), and the progress display. With
#: the schema in every closure, adding one setting to any stage re-keyed every stored artifact.
KEY_EXEMPT_MODULES = frozenset(
    {
        "gen2real.config",
        "gen2real.config.describe",
        "gen2real.config.loader",
        "gen2real.config.schema",
        "gen2real.config_base",
        "gen2real.piom.configuration",
        "tasks.ui",
    }
)

logger = get_logger("gen2real.cache")


def _canonical(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


# -- the stage's code ----------------------------------------------------------------------------
def read_source(path: Path) -> bytes:
    """A module's source bytes (the one place the digest reads files; tests patch it)."""
    return path.read_bytes()


#: the folder holding the project's packages
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _module_file(name: str) -> Path | None:
    """The source file of project module ``name`` (a package's ``__init__.py``), or None when
    ``name`` is no module (``from pkg import Class`` names a class). Found without importing."""
    base = PROJECT_ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imports(name: str, path: Path, source: bytes) -> set[str]:
    """Project modules ``name`` imports anywhere in its source (function bodies included), with
    the packages above each (importing ``a.b.c`` runs ``a/__init__`` and ``a/b/__init__``)."""
    tree = ast.parse(source, filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)  # `from pkg import module`
    out = set()
    for mod in found:
        if mod.split(".")[0] not in PROJECT_PACKAGES:
            continue
        parts = mod.split(".")
        out.update(".".join(parts[: i + 1]) for i in range(len(parts)))
    return out


@cache
def code_closure(module: str) -> tuple[tuple[str, str], ...]:
    """``(module, sha256 of its source)`` for ``module`` and every project module it imports,
    transitively, sorted by name. Names that are not modules (``from pkg import Class``) drop out,
    and so do :data:`KEY_EXEMPT_MODULES` (with what only they import)."""
    seen: dict[str, str] = {}
    todo = [module]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = None if name in KEY_EXEMPT_MODULES and name != module else _module_file(name)
        if path is None:
            seen[name] = ""
            continue
        source = read_source(path)
        seen[name] = hashlib.sha256(source).hexdigest()
        todo.extend(_imports(name, path, source) - seen.keys())
    return tuple(sorted((k, v) for k, v in seen.items() if v))


def code_digest(module: str) -> str:
    """One digest of :func:`code_closure` (what a stage's key depends on)."""
    h = hashlib.sha256()
    for name, digest in code_closure(module):
        h.update(f"{name} {digest}\n".encode())
    return h.hexdigest()


# -- the key ---------------------------------------------------------------------------------------
def stage_cache_key(stage: str, version: str, inputs: dict[str, Any], code: str | None = None) -> str:
    """The cache key of one stage run from its task inputs (see module docstring).

    Args:
        stage: the stage name (selects how its ``config`` input's backend is identified).
        version: the stage's hand-kept version string.
        inputs: the task's bound arguments by name.
        code: the digest of the stage's code (:func:`code_digest` of its task module).
    """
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
        "code": code,
        "config": _canonical(config),
        "backend": backend_identity(stage, config) if config is not None else None,
        "parents": parents,
        "seed": inputs.get("seed"),
        "inputs": plain,
    }
    blob = json.dumps(material, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()


@dataclass
class StageCachePolicy(CachePolicy):
    """Cache key from content and code; a hit is honoured only if its artifact is intact.

    Attributes:
        stage: the stage name.
        version: the stage's hand-kept version.
        module: the task's module, whose import closure inside the project is the stage's code.
    """

    stage: str = ""
    version: str = ""
    module: str = ""

    def key(self, inputs: dict[str, Any]) -> str:
        """The key of a run with these bound task inputs."""
        return stage_cache_key(self.stage, self.version, inputs, code_digest(self.module) if self.module else None)

    def compute_key(
        self,
        task_ctx: TaskRunContext,
        inputs: dict[str, Any],
        flow_parameters: dict[str, Any],
        **kwargs: Any,
    ) -> str | None:
        key = self.key(inputs)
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
