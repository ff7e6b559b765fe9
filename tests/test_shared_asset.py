"""A test that needs a third-party file from the shared folder skips, naming the file and where to get
it, where that folder (or the file) is absent; GEN2REAL_SHARED_DIR moves the folder."""

import pytest

from tests.conftest import REPO, shared_asset, shared_dir

pytestmark = pytest.mark.smoke

URDF = "inspire_hand/inspire_hand_right.urdf"


def test_the_shared_folder_defaults_to_the_one_beside_the_checkout(monkeypatch):
    monkeypatch.delenv("GEN2REAL_SHARED_DIR", raising=False)
    assert shared_dir() == REPO.parent / "shared"


def test_an_absent_file_skips_naming_it_and_its_source(tmp_path, monkeypatch):
    monkeypatch.setenv("GEN2REAL_SHARED_DIR", str(tmp_path))  # an empty folder: a fresh clone's view
    with pytest.raises(pytest.skip.Exception) as skipped:
        shared_asset(URDF)
    message = str(skipped.value)
    assert f"assets/{URDF}" in message and str(tmp_path) in message
    assert "github.com/dexsuite/dex-urdf" in message and "GEN2REAL_SHARED_DIR" in message
    with pytest.raises(pytest.skip.Exception, match=r"assets/not/listed\.bin.*ASSETS\.md"):
        shared_asset("not/listed.bin")


def test_a_present_file_is_returned(tmp_path, monkeypatch):
    (tmp_path / "assets" / "inspire_hand").mkdir(parents=True)
    (tmp_path / "assets" / URDF).write_text("<robot/>")
    monkeypatch.setenv("GEN2REAL_SHARED_DIR", str(tmp_path))
    assert shared_asset(URDF) == tmp_path.resolve() / "assets" / URDF
    (tmp_path / "assets" / "folder").mkdir()
    with pytest.raises(pytest.skip.Exception):  # a folder is not the file
        shared_asset("folder")
