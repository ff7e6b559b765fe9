"""Test session setup: temporary homes for Gen2Real and Prefect, one Prefect harness.

Environment variables are set before Prefect is imported anywhere.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

_SESSION_DIR = Path(tempfile.mkdtemp(prefix="gen2real-tests-"))
os.environ["PREFECT_HOME"] = str(_SESSION_DIR / "prefect-home")
os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
os.environ["PREFECT_UI_ENABLED"] = "false"
os.environ["GEN2REAL_HOME"] = str(_SESSION_DIR / "gen2real-home")
os.environ.setdefault("MUJOCO_GL", "egl")
# open3d's RANSAC (global registration) differs from run to run when OpenMP runs it on several
# threads, whatever the seed (isl-org/Open3D#7475): one thread makes the perception tests repeatable
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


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
