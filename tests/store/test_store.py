"""The content-addressed store: ids, verification, atomic commits, quarantine, fsspec roots."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from artifacts_schema import payload_digest
from gen2real.errors import ArtifactNotFoundError, IntegrityError
from gen2real.store import ArtifactDraft, ArtifactStore, sha256_file

pytestmark = pytest.mark.smoke


def _draft(content: bytes = b"payload", **kw) -> ArtifactDraft:
    d = ArtifactDraft(type="Scene", schema_version=1, stage="scene", stage_version="1", backend="mujoco", **kw)
    d.path("scene.mcap").write_bytes(content)
    d.path("preview.png").write_bytes(b"png" + content)
    return d


def test_id_is_the_payload_digest(tmp_path: Path):
    store = ArtifactStore(tmp_path / "s")
    with _draft() as d:
        art = store.put(d)
    files = {n: sha256_file(art.path(n)) for n in ("scene.mcap", "preview.png")}
    assert art.id == payload_digest(files)
    assert Path(art.path("scene.mcap")).parent == tmp_path / "s" / art.id[:2] / art.id
    assert store.get(art.id[:8]).id == art.id  # prefix lookup


def test_put_is_idempotent_and_keeps_the_first_manifest(tmp_path: Path):
    store = ArtifactStore(tmp_path / "s")
    with _draft(metrics={"run": 1}) as d:
        a = store.put(d)
    with _draft(metrics={"run": 2}) as d:
        b = store.put(d)
    assert a.id == b.id and b.manifest.metrics == {"run": 1}


def test_parents_and_lineage(tmp_path: Path):
    store = ArtifactStore(tmp_path / "s")
    with _draft(b"parent") as d:
        parent = store.put(d)
    with _draft(b"child", parents={"collision": parent.id}) as d:
        child = store.put(d)
    lin = store.lineage(child.id)
    assert lin["parents"]["collision"]["id"] == parent.id


@pytest.mark.parametrize("damage", ["edit", "delete_file", "add_file", "manifest"])
def test_tampering_is_detected(tmp_path: Path, damage: str):
    store = ArtifactStore(tmp_path / "s")
    with _draft() as d:
        art = store.put(d)
    folder = Path(art.path("scene.mcap")).parent
    if damage == "edit":
        (folder / "scene.mcap").write_bytes(b"paylaod")
    elif damage == "delete_file":
        (folder / "preview.png").unlink()
    elif damage == "add_file":
        (folder / "extra.bin").write_bytes(b"x")
    else:
        (folder / "manifest.json").write_text("{not json")
    with pytest.raises(IntegrityError):
        store.get(art.id)
    assert not store.is_intact(art.id)


def test_damaged_copy_is_quarantined_not_lost_when_recomputed(tmp_path: Path):
    store = ArtifactStore(tmp_path / "s")
    with _draft() as d:
        art = store.put(d)
    (Path(art.path("scene.mcap"))).write_bytes(b"tampered")
    with _draft() as d:
        again = store.put(d)
    assert again.id == art.id and store.is_intact(art.id)
    quarantined = list((tmp_path / "s" / ".quarantine").iterdir())
    assert len(quarantined) == 1 and (quarantined[0] / "scene.mcap").read_bytes() == b"tampered"


def test_missing_and_ambiguous_ids(tmp_path: Path):
    store = ArtifactStore(tmp_path / "s")
    with pytest.raises(ArtifactNotFoundError, match="no artifact"):
        store.get("abcd1234")
    with pytest.raises(ArtifactNotFoundError, match="at least 4 hex"):
        store.get("zz")


def test_an_fsspec_memory_root_works():
    store = ArtifactStore("memory://gen2real-test-store")
    with _draft(b"in memory") as d:
        art = store.put(d)
    assert store.get(art.id).path("scene.mcap").read_bytes() == b"in memory"
    assert [m.id for m in store.iter_manifests()] == [art.id]
    assert art.uri.startswith("memory://")


_KILLED_WRITER = r"""
import sys, os
from gen2real.store import ArtifactDraft, ArtifactStore
store = ArtifactStore(sys.argv[1])
d = ArtifactDraft(type="Scene", schema_version=1, stage="scene", stage_version="1", backend="mujoco")
with open(d.path("scene.mcap"), "wb") as f:
    for _ in range(400):
        f.write(os.urandom(1 << 20))
print("ready", flush=True)
store.put(d)
"""


def test_a_writer_killed_mid_commit_leaves_no_artifact_and_loses_nothing(tmp_path: Path):
    root = tmp_path / "s"
    store = ArtifactStore(root)
    with _draft(b"precious") as d:
        keep = store.put(d)
    before = sha256_file(keep.path("scene.mcap"))
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(root)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    staging = root / ".staging"
    deadline = time.time() + 60
    while time.time() < deadline and not (staging.exists() and any(staging.iterdir())):
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert [m.id for m in store.iter_manifests()] == [keep.id]  # no half-written artifact visible
    assert sha256_file(keep.path("scene.mcap")) == before
    assert store.is_intact(keep.id)
