"""What every stage task shares: read its parents, open its draft, store and publish.

A stage task is a plain function decorated with :func:`stage_task`::

    @stage_task("scene", SCENE_STAGE_VERSION)
    def scene_task(object_id: str, collision: ArtifactRef, config: SceneConfig, seed: int, runtime: Runtime):
        run = current_run()
        asset = run.read(collision, CollisionAssetRecord)
        ...
        with run.draft("Scene", backend=config.backend, metrics=result.metrics) as draft:
            run.write(draft, result.record)
            return run.put(draft, "one line for the UI").ref

The decorator binds the call's arguments once, computes the stage's cache key with the task's own
:class:`~tasks.caching.StageCachePolicy` (the key Prefect caches under), and makes a
:class:`StageRun` current while the body runs, so a draft's stage, version, cache key, config,
parents and seed come from the run, never from a hand-written copy. It works the same under Prefect
and through ``task.fn(...)`` in tests.
"""

from __future__ import annotations

import contextvars
import functools
import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from prefect import Task, task
from pydantic import BaseModel

from artifacts_schema import ArtifactRef, current_version
from artifacts_schema.registry import payload_file, record_type
from gen2real import __version__
from gen2real.store import ArtifactDraft, ArtifactStore, StoredArtifact
from tasks.caching import LOCATION_INPUTS, StageCachePolicy, code_digest
from tasks.ui import Progress, artifact_key, publish

R = TypeVar("R")
_CURRENT: contextvars.ContextVar[StageRun | None] = contextvars.ContextVar("gen2real_stage_run", default=None)


@dataclass
class StageRun:
    """One running stage: its name, version, cache key and bound inputs.

    Attributes:
        stage: the stage name.
        version: the stage's hand-kept version.
        key: the cache key this run is made under (the manifest records it).
        code: the digest of the stage's code.
        inputs: the task's bound arguments by name.
    """

    stage: str
    version: str
    key: str
    code: str
    inputs: dict[str, Any]
    started: float = field(default_factory=time.perf_counter)

    @property
    def runtime(self):
        return self.inputs["runtime"]

    @functools.cached_property
    def store(self) -> ArtifactStore:
        return self.runtime.store()

    @property
    def subject(self) -> str:
        """What the UI names this run's artifacts after (the object id)."""
        return str(self.inputs.get("object_id") or self.stage)

    @property
    def seed(self) -> int | None:
        return self.inputs.get("seed")

    @property
    def parents(self) -> dict[str, str]:
        """Role → id of every artifact input (the role is the task's parameter name)."""
        return {k: v.id for k, v in self.inputs.items() if isinstance(v, ArtifactRef)}

    @property
    def config(self) -> dict[str, Any]:
        """The stage's config as the manifest records it: ``config`` itself, or, for a task that
        takes several config sections, ``{parameter: section}``."""
        configs = {k: v for k, v in self.inputs.items() if isinstance(v, BaseModel) and k not in LOCATION_INPUTS}
        if list(configs) == ["config"]:
            return configs["config"].model_dump(mode="json")
        return {k: v.model_dump(mode="json") for k, v in configs.items()}

    def read(self, ref: ArtifactRef, record_cls: type[R]) -> R:
        """A parent's record (verified against its hash)."""
        return self.store.read(ref, record_cls)

    def progress(self, *what: str, description: str) -> Progress:
        """A Prefect progress artifact for this run (silent outside a run)."""
        return Progress(artifact_key(self.stage, self.subject, *what, "progress"), description)

    def draft(
        self,
        artifact_type: str,
        backend: str,
        metrics: dict[str, Any] | None = None,
        parents: dict[str, str] | None = None,
        provenance: dict[str, Any] | None = None,
    ) -> ArtifactDraft:
        """A draft of one output, filled from this run; ``parents`` adds to (or, per role,
        replaces) the run's artifact inputs, ``provenance`` to the object id and code digest."""
        return ArtifactDraft(
            type=artifact_type,
            schema_version=current_version(artifact_type),
            stage=self.stage,
            stage_version=self.version,
            backend=backend,
            config=self.config,
            parents={**self.parents, **(parents or {})},
            seed=self.seed,
            cache_key=self.key,
            metrics=dict(metrics or {}),
            provenance={
                "gen2real": __version__,
                "object_id": self.inputs.get("object_id"),
                "code": self.code,
                **(provenance or {}),
            },
        )

    def write(self, draft: ArtifactDraft, record: Any, **kwargs: Any) -> None:
        """Write ``record`` as the draft's record file (its MCAP, with the draft's provenance)."""
        artifact_type = record_type(type(record))
        if artifact_type != draft.type:
            raise TypeError(f"a {draft.type} draft cannot hold a {type(record).__name__}")
        record.write_mcap(draft.path(payload_file(artifact_type)), draft.provenance_fields(), draft.config, **kwargs)

    def put(
        self, draft: ArtifactDraft, summary: str = "", name: str | None = None, subject: str | None = None
    ) -> StoredArtifact:
        """Store the draft (its total time recorded) and publish it in the UI under ``name``
        (default: the stage) and ``subject`` (default: the object id)."""
        draft.timings.setdefault("total", time.perf_counter() - self.started)
        stored = self.store.put(draft)
        publish(name or self.stage, subject or self.subject, stored, summary)
        return stored


def current_run() -> StageRun:
    """The stage run of the task body being executed."""
    run = _CURRENT.get()
    if run is None:
        raise RuntimeError("current_run() is only available inside a @stage_task body")
    return run


def stage_task(stage: str, version: str, name: str | None = None) -> Callable[[Callable[..., Any]], Task]:
    """Make ``fn`` the Prefect task of ``stage``: its cache policy keys on the stage, ``version``,
    the code of ``fn``'s module (its import closure in the project) and its inputs; the body runs
    with its :class:`StageRun` current."""

    def decorate(fn: Callable[..., Any]) -> Task:
        policy = StageCachePolicy(stage=stage, version=version, module=fn.__module__)
        signature = inspect.signature(fn)

        @functools.wraps(fn)
        def body(*args: Any, **kwargs: Any) -> Any:
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            inputs = dict(bound.arguments)
            run = StageRun(stage, version, policy.key(inputs), code_digest(policy.module), inputs)
            token = _CURRENT.set(run)
            try:
                return fn(*args, **kwargs)
            finally:
                _CURRENT.reset(token)

        # pickled by reference, as the task's ``.fn`` (its module's name is the task): a task run
        # that fans out (tasks/fanout.py) sends its context, this task included, to Dask workers
        body.__qualname__ = f"{fn.__qualname__}.fn"
        return task(name=name or stage.replace("_", "-"), cache_policy=policy, persist_result=True)(body)

    return decorate
