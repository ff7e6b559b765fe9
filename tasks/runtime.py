"""Where a run keeps its things, and how tasks are bound to it.

The runtime is passed to every task but never enters a cache key: it says *where*
results live and *where* a stage's pieces run (``fanout``), not *what* they are.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from prefect import Task
from prefect.filesystems import LocalFileSystem
from pydantic import BaseModel, ConfigDict

from gen2real.config.schema import FanoutConfig
from gen2real.home import Home
from gen2real.store import ArtifactStore
from tasks.caching import StageCachePolicy
from tasks.locking import StaleAwareLockManager


class Runtime(BaseModel):
    """The home folder and the artifact store URL of one run, and where its stages fan out."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    home: str
    store_url: str
    fanout: FanoutConfig = FanoutConfig()

    @classmethod
    def create(cls, home: Home, store_root: str | None = None, fanout: FanoutConfig | None = None) -> Runtime:
        home.ensure()
        return cls(home=str(home.root), store_url=home.store_url(store_root), fanout=fanout or FanoutConfig())

    @property
    def paths(self) -> Home:
        return Home(Path(self.home))

    def store(self) -> ArtifactStore:
        return ArtifactStore(self.store_url, cache_dir=self.paths.root / "cache")


def result_storage(runtime: Runtime) -> LocalFileSystem:
    """A saved ``LocalFileSystem`` block for ``<home>/prefect/results`` (Prefect needs result
    storage persisted server-side to pass it to a task; the block is named after the path)."""
    path = str(runtime.paths.results)
    name = "gen2real-results-" + hashlib.sha256(path.encode()).hexdigest()[:12]
    try:
        block = LocalFileSystem.load(name)
        if block.basepath == path:
            return block
    except ValueError:  # not saved yet on this Prefect server
        pass
    LocalFileSystem(basepath=path).save(name, overwrite=True)
    return LocalFileSystem.load(name)


def bind(task: Task, runtime: Runtime, storage: LocalFileSystem | None = None) -> Task:
    """``task`` with results persisted under the home and SERIALIZABLE cache isolation.

    Two runs of the same cache key at once: one computes, the other waits on the file lock
    and then finds the committed record (state ``Cached``).
    """
    policy = task.cache_policy
    if not isinstance(policy, StageCachePolicy):
        raise TypeError(f"task {task.name} must use a StageCachePolicy, not {policy!r}")
    paths = runtime.paths
    return task.with_options(
        result_storage=storage if storage is not None else result_storage(runtime),
        persist_result=True,
        result_serializer="json",
        cache_policy=policy.configure(
            isolation_level="SERIALIZABLE",
            lock_manager=StaleAwareLockManager(paths.locks),
        ),
    )
