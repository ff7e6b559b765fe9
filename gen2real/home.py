"""The Gen2Real home folder: the artifact store, Prefect's home, results and locks.

``GEN2REAL_HOME`` (default ``~/.gen2real``) holds::

    store/            content-addressed artifacts (unless config ``store.root`` points elsewhere)
    prefect/          PREFECT_HOME for runs started by the ``gen2real`` command
    prefect/results/  Prefect's persisted task results (artifact references only)
    locks/            cache-key lock files (SERIALIZABLE isolation)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Home:
    root: Path

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> Home:
        env = os.environ if environ is None else environ
        return cls(Path(env.get("GEN2REAL_HOME", "~/.gen2real")).expanduser().resolve())

    @property
    def store(self) -> Path:
        return self.root / "store"

    @property
    def prefect(self) -> Path:
        return self.root / "prefect"

    @property
    def results(self) -> Path:
        return self.root / "prefect" / "results"

    @property
    def locks(self) -> Path:
        return self.root / "locks"

    def store_url(self, configured: str | None) -> str:
        """The store root: the configured fsspec URL, or the local ``store/`` folder."""
        return configured if configured else str(self.store)

    def ensure(self) -> Home:
        for p in (self.store, self.results, self.locks):
            p.mkdir(parents=True, exist_ok=True)
        return self
