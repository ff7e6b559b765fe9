"""Store upkeep: ``gen2real du`` (sizes per type and object) and ``gen2real gc`` (what can go).

An artifact is **current** when today's code would make it: its manifest's stage version and code
digest (``provenance.code``, the digest of its task's import closure) are those of its stage's task
now. A cache record (``<home>/prefect/results/<key>``, the artifact reference Prefect stored under
the stage's cache key) can only be hit by a key today's code computes, so a record that points at a
current artifact is *live*; one that points at a superseded artifact never will be again.

``gc`` keeps:

* every current artifact (so every artifact a live cache record points to), and every artifact
  a cache record of another key than its own points to (a later run computed the same content,
  the store kept the first manifest, and that run's code may be today's);
* with ``keep_last`` N, the N newest superseded artifacts of each (type, stage, object, backend);
* with ``older_than_days`` D, every artifact younger than D days;
* every artifact a kept one descends from (its manifest's parents, transitively);
* an artifact of a stage it does not know (no task names it): kept, it cannot judge it.

Everything else goes, each with the cache records that point at it, records first: no record is
ever left pointing at a missing artifact (a rerun would take it for a hit), and an artifact whose
removal is cut off midway loses its manifest first, so it reads as absent, never as damaged.
Records that already point at a missing artifact are removed too (they are listed).
"""

from __future__ import annotations

import contextlib
import json
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from gen2real.store import ArtifactStore


@dataclass(frozen=True)
class Item:
    id: str
    type: str
    stage: str
    object: str | None
    backend: str | None
    created: datetime
    bytes: int
    parents: tuple[str, ...]
    current: bool | None  # None: a stage no task names
    cache_key: str | None = None


@dataclass
class Plan:
    delete: list[Item] = field(default_factory=list)
    keep: list[Item] = field(default_factory=list)
    why_kept: dict[str, str] = field(default_factory=dict)
    records: dict[str, list[Path]] = field(default_factory=dict)  # artifact id -> its cache records
    dangling: list[Path] = field(default_factory=list)  # records whose artifact is missing
    damaged: list[tuple[str, str]] = field(default_factory=list)

    @property
    def freed_bytes(self) -> int:
        return sum(i.bytes for i in self.delete)


def _created(value: str) -> datetime:
    t = datetime.fromisoformat(str(value))
    return t if t.tzinfo else t.replace(tzinfo=UTC)


def scan(store: ArtifactStore, current: Mapping[str, tuple[str, str]]) -> tuple[list[Item], list[tuple[str, str]]]:
    """Every artifact as an :class:`Item` (``current``: stage → (version, code digest) today), and
    the damaged ones as (id, error)."""
    items, damaged = [], []
    for m in store.iter_manifests():
        if isinstance(m, tuple):
            damaged.append((m[0], str(m[1])))
            continue
        now = current.get(m.stage)
        is_current = None if now is None else (str(m.stage_version), m.provenance.get("code")) == now
        items.append(Item(m.id, m.type, m.stage, m.provenance.get("object_id"), m.backend, _created(m.created_at),
                          sum(f.size for f in m.files.values()), tuple(m.parents.values()), is_current,
                          m.cache_key))  # fmt: skip
    return items, damaged


def cache_records(results: Path) -> dict[str, list[Path]]:
    """Artifact id → the cache records (Prefect result files) whose stored value names it."""
    out: dict[str, list[Path]] = defaultdict(list)
    if not results.is_dir():
        return out
    for path in results.iterdir():
        if not path.is_file() or path.name.startswith("."):
            continue
        try:
            text = json.loads(path.read_text()).get("result", "")
        except (OSError, ValueError, AttributeError):
            continue
        for artifact_id in set(_ids(text)):
            out[artifact_id].append(path)
    return out


def _ids(blob: Any) -> Iterable[str]:
    """The artifact ids in a record's serialized result (a reference, or a dict / list of them)."""
    doc = json.loads(blob) if isinstance(blob, str) else blob
    stack = [doc]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            if isinstance(x.get("id"), str) and isinstance(x.get("type"), str) and len(x["id"]) == 64:
                yield x["id"]
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)


def plan(items: list[Item], records: Mapping[str, list[Path]], keep_last: int | None = None,
         older_than_days: float | None = None, now: datetime | None = None) -> Plan:  # fmt: skip
    """What ``gc`` would delete and keep (see the module docstring)."""
    now = now or datetime.now(UTC)
    by_id = {i.id: i for i in items}
    why: dict[str, str] = {}
    for i in items:
        if i.current is None:
            why[i.id] = f"stage {i.stage} is no stage task's"
        elif i.current:
            why[i.id] = "current"
        elif any(r.name != i.cache_key for r in records.get(i.id, [])):
            # a later run's key led to the same content (early cut-off): that run's code may be today's
            why[i.id] = "a cache record of a later run points to it"
        elif older_than_days is not None and (now - i.created).total_seconds() < older_than_days * 86400:
            why[i.id] = f"younger than {older_than_days:g} days"
    if keep_last:
        groups: dict[tuple, list[Item]] = defaultdict(list)
        for i in items:
            if i.current is False:
                groups[(i.type, i.stage, i.object, i.backend)].append(i)
        for g in groups.values():
            for i in sorted(g, key=lambda x: x.created, reverse=True)[:keep_last]:
                why.setdefault(i.id, f"among the {keep_last} newest of its kind")
    stack = list(why)
    while stack:  # what a kept artifact descends from stays
        for pid in by_id[stack.pop()].parents:
            if pid in by_id and pid not in why:
                why[pid] = "a kept artifact descends from it"
                stack.append(pid)
    out = Plan(why_kept=why)
    for i in items:
        (out.keep if i.id in why else out.delete).append(i)
    out.records = {i.id: list(records.get(i.id, [])) for i in out.delete}
    out.dangling = sorted({p for aid, ps in records.items() if aid not in by_id for p in ps})
    return out


def apply(store: ArtifactStore, p: Plan) -> int:
    """Delete what ``p`` says: each artifact's cache records, then its manifest, then its folder;
    the dangling records. Returns the artifacts deleted."""
    from gen2real.store.store import MANIFEST

    n = 0
    for path in p.dangling:
        path.unlink(missing_ok=True)
    for item in p.delete:
        for path in p.records.get(item.id, []):
            path.unlink(missing_ok=True)
        folder = store._dir(item.id)
        with contextlib.suppress(FileNotFoundError):
            store.fs.rm(f"{folder}/{MANIFEST}")
        store.fs.rm(folder, recursive=True)
        n += 1
    return n


def usage(items: list[Item]) -> dict[str, list[dict[str, Any]]]:
    """Bytes and counts per type and per object, largest first."""

    def table(key):
        acc: dict[str, list[int]] = defaultdict(lambda: [0, 0])
        for i in items:
            k = key(i) or "-"
            acc[k][0] += 1
            acc[k][1] += i.bytes
        return [{"name": k, "artifacts": c, "bytes": b} for k, (c, b) in sorted(acc.items(), key=lambda kv: -kv[1][1])]

    return {"type": table(lambda i: i.type), "object": table(lambda i: i.object)}
