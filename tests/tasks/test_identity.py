"""Backend identities for cache keys, the weights memo, and the up-front backend checks."""

from __future__ import annotations

import json
import os

import pytest

import tasks.identity as identity
from gen2real.config.schema import (
    AdapterConfig,
    AlignConfig,
    CollisionConfig,
    DepthConfig,
    EvaluateConfig,
    HandParseConfig,
    KlingConfig,
    ObjectParseConfig,
    ParseConfig,
    RetargetConfig,
    SceneConfig,
    VideoConfig,
)
from gen2real.errors import ConfigError, MissingResourceError
from tasks.identity import backend_identity, check_backend, weights_identity

KEYS = {"KLING_ACCESS_KEY": "ak", "KLING_SECRET_KEY": "sk"}


@pytest.fixture()
def memo(tmp_path):
    return tmp_path / "memo"


@pytest.fixture()
def model_dir(tmp_path):
    """A weights folder as transformers' save_pretrained writes it, with a nested file."""
    d = tmp_path / "model"
    (d / "sub").mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"model_type": "depth_anything", "depth_estimation_type": "relative"}))
    (d / "preprocessor_config.json").write_text("{}")
    (d / "model.safetensors").write_bytes(bytes(range(256)) * 64)
    (d / "sub" / "extra.bin").write_bytes(b"\x00" * 100)
    return d


@pytest.fixture()
def count_hashes(monkeypatch):
    """How many times a file's content was read and hashed."""
    calls: list = []
    real = identity.file_sha256

    def counted(path):
        calls.append(path)
        return real(path)

    monkeypatch.setattr(identity, "file_sha256", counted)
    return calls


def _flip_one_byte(path, at=10):
    data = bytearray(path.read_bytes())
    data[at] ^= 0x01
    st = path.stat()
    path.write_bytes(bytes(data))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))  # same size and mtime would fool only the memo, not this test
    return st


# -- weights identity ----------------------------------------------------------------------------
def test_a_one_byte_change_in_a_weights_file_changes_its_identity(tmp_path, memo):
    f = tmp_path / "weights.pt"
    f.write_bytes(b"a" * 1000)
    before = weights_identity(f, memo)
    data = bytearray(f.read_bytes())
    data[500] = ord("b")
    f.write_bytes(bytes(data))
    after = weights_identity(f, memo)
    assert before.startswith("sha256:") and after != before
    import hashlib

    assert after == "sha256:" + hashlib.sha256(bytes(data)).hexdigest()  # a file's identity is its content hash


def test_a_folder_identity_follows_its_files_not_their_mtimes(model_dir, memo):
    base = weights_identity(model_dir, memo)
    # touching every file (new mtimes, same content) keeps the identity
    for p in model_dir.rglob("*"):
        if p.is_file():
            os.utime(p, ns=(p.stat().st_atime_ns, p.stat().st_mtime_ns + 5_000_000_000))
    assert weights_identity(model_dir, memo) == base
    # a one-byte change in a nested file changes it
    data = bytearray((model_dir / "sub" / "extra.bin").read_bytes())
    data[3] = 7
    (model_dir / "sub" / "extra.bin").write_bytes(bytes(data))
    changed = weights_identity(model_dir, memo)
    assert changed != base
    # renaming a file changes it, although no content changed
    (model_dir / "sub" / "extra.bin").rename(model_dir / "sub" / "other.bin")
    renamed = weights_identity(model_dir, memo)
    assert renamed not in (base, changed)
    # adding a file changes it
    (model_dir / "tokenizer.json").write_text("{}")
    added = weights_identity(model_dir, memo)
    assert added not in (base, changed, renamed)
    # removing it again restores the identity before
    (model_dir / "tokenizer.json").unlink()
    assert weights_identity(model_dir, memo) == renamed


def test_a_folder_identity_does_not_depend_on_where_the_folder_is(model_dir, tmp_path, memo):
    import shutil

    copy = tmp_path / "elsewhere" / "model"
    shutil.copytree(model_dir, copy)
    assert weights_identity(copy, memo) == weights_identity(model_dir, memo)


def test_version_control_and_caches_in_a_folder_are_not_part_of_its_identity(model_dir, memo):
    base = weights_identity(model_dir, memo)
    (model_dir / ".git").mkdir()
    (model_dir / ".git" / "HEAD").write_text("ref: refs/heads/main")
    (model_dir / "__pycache__").mkdir()
    (model_dir / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"\x00")
    assert weights_identity(model_dir, memo) == base


def test_a_linked_file_counts_by_its_name_and_target_content(model_dir, tmp_path, memo):
    """As in a Hugging Face cache, whose snapshot files link to blobs."""
    blob = tmp_path / "blobs" / "abc"
    blob.parent.mkdir()
    blob.write_bytes(b"weights")
    (model_dir / "linked.bin").symlink_to(blob)
    linked = weights_identity(model_dir, memo)
    (model_dir / "linked.bin").unlink()
    (model_dir / "linked.bin").write_bytes(b"weights")
    assert weights_identity(model_dir, memo) == linked


def test_the_memo_hashes_each_file_once_until_it_changes(model_dir, memo, count_hashes):
    first = weights_identity(model_dir, memo)
    assert len(count_hashes) == 4  # every file once
    assert weights_identity(model_dir, memo) == first and len(count_hashes) == 4  # nothing read again
    assert len(list(memo.glob("*.json"))) == 4
    (model_dir / "preprocessor_config.json").write_text('{"size": 1}')  # another size: rehashed
    assert weights_identity(model_dir, memo) != first
    assert len(count_hashes) == 5 and count_hashes[-1].name == "preprocessor_config.json"


def test_the_memo_trusts_size_and_mtime_and_nothing_else(tmp_path, memo, count_hashes):
    """A changed mtime rehashes; an edit that keeps size and mtime (restored by hand) is what the
    memo cannot see: the documented limit of keying it by (path, size, mtime)."""
    f = tmp_path / "w.bin"
    f.write_bytes(b"x" * 64)
    a = weights_identity(f, memo)
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1))
    assert weights_identity(f, memo) == a and len(count_hashes) == 2
    _flip_one_byte(f)
    assert weights_identity(f, memo) == a  # same size, same mtime: the memo's answer
    assert weights_identity(f, tmp_path / "fresh-memo") != a  # read again, the content differs


def test_a_large_file_is_read_once(tmp_path, memo, count_hashes):
    big = tmp_path / "big.safetensors"
    with open(big, "wb") as f:
        f.truncate(64 << 20)  # 64 MiB (sparse)
    first = weights_identity(big, memo)
    for _ in range(5):
        assert weights_identity(big, memo) == first
    assert len(count_hashes) == 1


def test_a_damaged_or_unwritable_memo_only_costs_a_rehash(model_dir, tmp_path, count_hashes):
    memo = tmp_path / "memo"
    first = weights_identity(model_dir, memo)
    for entry in memo.glob("*.json"):
        entry.write_text("{not json")
    assert weights_identity(model_dir, memo) == first and len(count_hashes) == 8
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    assert weights_identity(model_dir, blocked / "memo") == first  # memo_dir cannot be created


def test_the_default_memo_lives_under_the_gen2real_home(tmp_path, monkeypatch, model_dir):
    monkeypatch.setenv("GEN2REAL_HOME", str(tmp_path / "home"))
    weights_identity(model_dir)
    assert len(list((tmp_path / "home" / "cache" / "weights-memo").glob("*.json"))) == 4


def test_a_missing_or_empty_weights_path_is_a_clear_error(tmp_path, memo):
    with pytest.raises(MissingResourceError, match=r"depth\.weights_path='/nowhere/model' do not exist"):
        weights_identity("/nowhere/model", memo, key="depth.weights_path")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MissingResourceError, match="holds no file"):
        weights_identity(tmp_path / "empty", memo)


def test_an_unreadable_weights_file_is_a_clear_error(model_dir, memo, monkeypatch):
    def denied(path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(identity, "file_sha256", denied)  # as for a user without read access (tests run as root)
    with pytest.raises(MissingResourceError, match=r"weights '.*model' cannot be read .*make them readable"):
        weights_identity(model_dir, memo)


# -- backend identity ----------------------------------------------------------------------------
def test_the_network_depth_identity_follows_its_model(model_dir, memo):
    cfg = DepthConfig(backend="network", weights_path=str(model_dir))
    a = backend_identity("depth", cfg, memo)
    assert a == {"backend": "network", "weights": weights_identity(model_dir, memo)}
    _flip_one_byte(model_dir / "model.safetensors", at=1000)
    os.utime(model_dir / "model.safetensors")  # a real write moves the mtime
    assert backend_identity("depth", cfg, memo) != a
    assert backend_identity("depth", DepthConfig(), memo) == {"backend": "mono-sim"}
    # the offline backend ignores a weights path it does not read
    assert backend_identity("depth", DepthConfig(weights_path="/nowhere"), memo) == {"backend": "mono-sim"}
    json.dumps(a)


def test_the_network_depth_identity_without_weights_says_what_to_set(memo):
    with pytest.raises(MissingResourceError, match=r"depth\.weights_path"):
        backend_identity("depth", DepthConfig(backend="network"), memo)
    with pytest.raises(MissingResourceError, match=r"depth\.weights_path='/nowhere'"):
        backend_identity("depth", DepthConfig(backend="network", weights_path="/nowhere"), memo)


def _hamer(**adapter) -> ParseConfig:
    return ParseConfig(hand=HandParseConfig(backend="hamer", hamer=AdapterConfig(**adapter)))


def _foundationpose(**adapter) -> ParseConfig:
    return ParseConfig(object=ObjectParseConfig(backend="foundationpose", foundationpose=AdapterConfig(**adapter)))


def test_the_parse_identity_names_each_backend_and_its_service_or_weights(model_dir, tmp_path, memo):
    assert backend_identity("parse", ParseConfig(), memo) == {
        "hand": {"backend": "fit"},
        "object": {"backend": "register"},
    }
    service = backend_identity("parse", _hamer(service_url="http://localhost:8000/"), memo)
    assert service["hand"] == {"backend": "hamer", "service_url": "http://localhost:8000"}
    assert service == backend_identity("parse", _hamer(service_url="http://localhost:8000"), memo)  # one spelling
    other = backend_identity("parse", _hamer(service_url="http://gpu-box:8000"), memo)
    weights = backend_identity("parse", _hamer(weights_path=str(model_dir)), memo)
    assert weights["hand"] == {"backend": "hamer", "weights": weights_identity(model_dir, memo)}
    assert len({json.dumps(x, sort_keys=True) for x in (service, other, weights)}) == 3
    (model_dir / "_DATA").mkdir()
    (model_dir / "_DATA" / "hamer.ckpt").write_bytes(b"new checkpoint")
    assert backend_identity("parse", _hamer(weights_path=str(model_dir)), memo) != weights
    # the service wins over the weights when both are set (as in the adapter), so the weights do not count
    both = backend_identity("parse", _hamer(service_url="http://localhost:8000", weights_path="/nowhere"), memo)
    assert both == service


def test_the_foundationpose_identity_follows_its_service_or_weights(model_dir, memo):
    a = backend_identity("parse", _foundationpose(service_url="http://localhost:9000"), memo)
    assert a["object"] == {"backend": "foundationpose", "service_url": "http://localhost:9000"}
    assert a["hand"] == {"backend": "fit"}
    b = backend_identity("parse", _foundationpose(service_url="http://localhost:9001"), memo)
    w = backend_identity("parse", _foundationpose(weights_path=str(model_dir)), memo)
    assert a != b and w["object"]["weights"] == weights_identity(model_dir, memo)
    (model_dir / "weights.pth").write_bytes(b"\x01")
    assert backend_identity("parse", _foundationpose(weights_path=str(model_dir)), memo) != w
    with pytest.raises(MissingResourceError, match=r"parse\.object\.foundationpose\.service_url"):
        backend_identity("parse", _foundationpose(), memo)


def test_the_kling_identity_follows_its_model_mode_duration_and_endpoint():
    base = backend_identity("video", VideoConfig(backend="kling"))
    assert base == {"backend": "kling", "model_name": "kling-v2-1", "mode": "std", "duration": "5",
                    "api_base": "https://api-singapore.klingai.com"}  # fmt: skip
    for change in ({"model_name": "kling-v2-5-turbo"}, {"mode": "pro"}, {"duration": "10"},
                   {"api_base": "https://api.klingai.com"}):  # fmt: skip
        assert backend_identity("video", VideoConfig(backend="kling", kling=KlingConfig(**change))) != base, change
    # polling does not change what is generated
    assert backend_identity("video", VideoConfig(backend="kling", kling=KlingConfig(poll_interval=1.0))) == base
    assert backend_identity("video", VideoConfig()) == {"backend": "synthetic"}


def test_the_other_stages_are_identified_by_their_backend_or_method():
    assert backend_identity("scene", SceneConfig()) == {"backend": "mujoco"}
    assert backend_identity("collision", CollisionConfig(method="convex_hull")) == {"method": "convex_hull"}
    assert backend_identity("retarget", RetargetConfig(method="copy")) == {"method": "copy"}
    assert backend_identity("align", AlignConfig()) == {}
    assert backend_identity("evaluate", EvaluateConfig()) == {}


def test_any_other_config_that_names_weights_carries_their_identity(tmp_path, memo):
    from pydantic import BaseModel

    class TrainedModelConfig(BaseModel):  # e.g. a stage that reads a trained model
        backend: str = "trained"
        weights_path: str | None = None

    w = tmp_path / "model.pt"
    w.write_bytes(b"weights v1")
    a = backend_identity("piom", TrainedModelConfig(weights_path=str(w)), memo)
    assert a == {"backend": "trained", "weights": weights_identity(w, memo)}
    w.write_bytes(b"weights v2")
    assert backend_identity("piom", TrainedModelConfig(weights_path=str(w)), memo) != a
    assert backend_identity("piom", TrainedModelConfig(), memo) == {"backend": "trained"}
    with pytest.raises(MissingResourceError, match=r"piom\.weights_path='/nowhere'"):
        backend_identity("piom", TrainedModelConfig(weights_path="/nowhere"), memo)
    check_backend("piom", TrainedModelConfig(weights_path=str(w)))
    check_backend("piom", TrainedModelConfig())
    with pytest.raises(MissingResourceError, match=r"piom\.weights_path='/nowhere' does not exist"):
        check_backend("piom", TrainedModelConfig(weights_path="/nowhere"))


# -- up-front checks -----------------------------------------------------------------------------
def test_the_offline_defaults_need_nothing():
    for stage, cfg in (("depth", DepthConfig()), ("parse", ParseConfig()), ("video", VideoConfig()),
                       ("scene", SceneConfig()), ("retarget", RetargetConfig())):  # fmt: skip
        check_backend(stage, cfg, environ={})


def test_check_depth_network(model_dir, tmp_path):
    check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir)), environ={})
    with pytest.raises(MissingResourceError, match=r"^depth\.backend=network needs depth\.weights_path"):
        check_backend("depth", DepthConfig(backend="network"))
    with pytest.raises(MissingResourceError, match=r"depth\.weights_path='/nowhere' does not exist"):
        check_backend("depth", DepthConfig(backend="network", weights_path="/nowhere"))
    with pytest.raises(ConfigError, match=r"depth\.weights_path=.* is a file, not a folder"):
        check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir / "model.safetensors")))
    (model_dir / "model.safetensors").rename(model_dir / "model.npz")
    with pytest.raises(MissingResourceError, match=r"no weights file \(\*\.safetensors or \*\.bin\)"):
        check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir)))
    (model_dir / "config.json").write_text("{broken")
    with pytest.raises(MissingResourceError, match=r"config\.json is not valid JSON"):
        check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir)))
    (model_dir / "config.json").unlink()
    with pytest.raises(MissingResourceError, match=r"config\.json is missing.*save_pretrained"):
        check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir)))


def test_check_depth_network_needs_transformers(model_dir, monkeypatch):
    monkeypatch.setattr(identity, "_has_module", lambda name: name != "transformers")
    with pytest.raises(MissingResourceError, match=r"pip install 'gen2real\[network\]'"):
        check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir)))


def test_check_depth_network_unreadable_folder(model_dir, monkeypatch):
    monkeypatch.setattr(identity.os, "access", lambda path, mode: False)  # as for another user (tests run as root)
    with pytest.raises(MissingResourceError, match=r"depth\.weights_path=.* is not readable by this user"):
        check_backend("depth", DepthConfig(backend="network", weights_path=str(model_dir)))


@pytest.mark.parametrize("url", ["localhost:8000", "ftp://host/x", "http://", "http://host:99999", "not a url"])
def test_check_parse_service_urls_must_be_http_with_a_host(url):
    with pytest.raises(ConfigError, match=r"parse\.hand\.hamer\.service_url=.*http"):
        check_backend("parse", _hamer(service_url=url))
    with pytest.raises(ConfigError, match=r"parse\.object\.foundationpose\.service_url"):
        check_backend("parse", _foundationpose(service_url=url))


def test_check_parse_services_and_weights(model_dir, monkeypatch):
    check_backend("parse", _hamer(service_url="http://localhost:8000"))
    check_backend("parse", _foundationpose(service_url="https://gpu-box.lan:8443/fp/"))
    with pytest.raises(
        MissingResourceError, match=r"^parse backend hamer needs parse\.hand\.hamer\.service_url .*weights_path"
    ):
        check_backend("parse", _hamer())
    with pytest.raises(MissingResourceError, match=r"parse\.object\.foundationpose\.service_url .*neither is set"):
        check_backend("parse", _foundationpose())
    with pytest.raises(ConfigError, match=r"FoundationPose runs only on CUDA.*set parse\.object\.foundationpose"):
        check_backend("parse", _foundationpose(weights_path=str(model_dir)))
    with pytest.raises(MissingResourceError, match=r"parse\.hand\.hamer\.weights_path='/nowhere' does not exist"):
        check_backend("parse", _hamer(weights_path="/nowhere"))
    with pytest.raises(MissingResourceError, match=r"hamer\.ckpt is missing; run HaMeR's fetch_demo_data\.sh"):
        check_backend("parse", _hamer(weights_path=str(model_dir)))
    ckpt = model_dir / identity.HAMER_CHECKPOINT
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"ckpt")
    monkeypatch.setattr(identity, "_has_module", lambda name: False)
    with pytest.raises(MissingResourceError, match=r"needs the `hamer` package"):
        check_backend("parse", _hamer(weights_path=str(model_dir)))
    monkeypatch.setattr(identity, "_has_module", lambda name: True)
    check_backend("parse", _hamer(weights_path=str(model_dir)))


def test_check_kling_needs_both_keys_and_a_good_endpoint():
    cfg = VideoConfig(backend="kling")
    check_backend("video", cfg, environ=KEYS)
    with pytest.raises(MissingResourceError, match="set KLING_ACCESS_KEY and KLING_SECRET_KEY"):
        check_backend("video", cfg, environ={})
    with pytest.raises(MissingResourceError, match=r"set KLING_SECRET_KEY .*video\.backend=synthetic"):
        check_backend("video", cfg, environ={"KLING_ACCESS_KEY": "ak", "KLING_SECRET_KEY": ""})
    with pytest.raises(ConfigError, match=r"video\.kling\.api_base='api\.klingai\.com'"):
        check_backend("video", VideoConfig(backend="kling", kling=KlingConfig(api_base="api.klingai.com")), KEYS)
