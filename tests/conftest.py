"""Test session setup: temporary homes for Gen2Real and Prefect, one Prefect harness.

Environment variables are set before Prefect is imported anywhere.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

_SESSION_DIR = Path(tempfile.mkdtemp(prefix="gen2real-tests-"))
# every temporary file of the session (ours, SB3's, the store's drafts, pytest's tmp_path, the spawned
# workers': they inherit TMPDIR) goes under the session folder, removed when the session passes
(_SESSION_DIR / "tmp").mkdir()
os.environ["TMPDIR"] = str(_SESSION_DIR / "tmp")
tempfile.tempdir = str(_SESSION_DIR / "tmp")
os.environ["PREFECT_HOME"] = str(_SESSION_DIR / "prefect-home")
os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
os.environ["PREFECT_UI_ENABLED"] = "false"
os.environ["GEN2REAL_HOME"] = str(_SESSION_DIR / "gen2real-home")
os.environ.setdefault("MUJOCO_GL", "egl")
# one OpenMP thread: torch's reductions (the hand fit's) then add in one order on any machine, so the
# perception tests' figures do not depend on its core count (open3d runs on one thread anyway:
# gen2real/open3d_serial.py)
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

# Third-party files the repository does not ship (ASSETS.md beside DESIGN.md says what each is): where
# each comes from, for the skip message of a checkout that lacks them. Keys are relative to <shared>/assets.
SHARED_ASSET_SOURCES = {
    "inspire_hand/inspire_hand_right.urdf": "the dex-urdf Inspire hand (MIT): the folder robots/hands/inspire_hand of "
    "https://github.com/dexsuite/dex-urdf, copied to <shared>/assets/inspire_hand",
}


def shared_dir() -> Path:
    """The workspace's shared folder (DESIGN.md, ASSETS.md, ``assets/``): ``$GEN2REAL_SHARED_DIR``, or
    ``shared`` beside the checkout (``../shared`` from the repository root). Read at each call."""
    env = os.environ.get("GEN2REAL_SHARED_DIR")
    return Path(env).expanduser().resolve() if env else REPO.parent / "shared"


def shared_asset(relpath: str) -> Path:
    """The path of the third-party file ``<shared>/assets/<relpath>``; skips the calling test, naming the
    file and how to get it, where the file is absent (a clone outside this workspace has no shared folder).

    Call it inside the test (or a fixture), not at import time, so that only the tests that need
    the file skip."""
    root = shared_dir()
    path = root / "assets" / relpath
    if path.is_file():
        return path
    source = SHARED_ASSET_SOURCES.get(relpath, "see ASSETS.md in the shared folder")
    pytest.skip(
        f"needs the third-party file assets/{relpath}, absent under {root}: get {source}, and point "
        "GEN2REAL_SHARED_DIR at the folder holding assets/ (default: ../shared beside the checkout)"
    )


SHARED = shared_dir()  # compat: tests call shared_asset(relpath), which skips where the file is absent


_PASSED = []


def _remove_session_dir() -> None:
    if _PASSED:
        shutil.rmtree(_SESSION_DIR, ignore_errors=True)


# at exit, after the Prefect harness's own clean-up of its folder inside ours (atexit runs the
# last registered first, and the harness registers when it starts, after this)
atexit.register(_remove_session_dir)


def pytest_sessionfinish(session, exitstatus):
    """A passing session leaves nothing in the temp dir; a failing one keeps its folder to look into."""
    if exitstatus == 0:
        _PASSED.append(True)


@pytest.fixture(scope="session")
def session_dir() -> Path:
    return _SESSION_DIR


@pytest.fixture(scope="session")
def prefect_harness():
    """One Prefect test server for the whole session (starting one takes ~12 s)."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield


@pytest.fixture()
def home(tmp_path, monkeypatch):
    """A fresh GEN2REAL_HOME for one test."""
    from gen2real.home import Home

    monkeypatch.setenv("GEN2REAL_HOME", str(tmp_path / "home"))
    return Home.from_env().ensure()


@pytest.fixture(scope="session")
def quick_config():
    from gen2real.config import load_config

    return load_config("quick")


@pytest.fixture(scope="session")
def catalog():
    from gen2real.objects import ObjectCatalog

    return ObjectCatalog()


@pytest.fixture(scope="session")
def mug_collision(quick_config, catalog):
    """The mug's CollisionAsset record at the quick profile (coacd, ~6 s, once a session)."""
    from gen2real.objects.collision import build_collision_asset

    record, metrics = build_collision_asset(catalog.get("025_mug"), quick_config.collision)
    return record, metrics
