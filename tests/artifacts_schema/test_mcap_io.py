"""MCAP I/O: bit-exact round trips, schemas on every channel, and damaged files refused."""

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from artifacts_schema import (
    CorruptMcapError,
    McapReader,
    McapWriter,
    NonFiniteValueError,
    SchemaError,
)
from artifacts_schema import foxglove as fx
from artifacts_schema.mcap_io import decode_ndarray, encode_ndarray, json_schema

pytestmark = pytest.mark.smoke


def _extreme_float64(rng, n=2000):
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    specials = [
        5e-324,
        -5e-324,
        2.2250738585072014e-308,
        1.7976931348623157e308,
        0.1,
        1 / 3,
        -0.0,
        0.0,
    ]
    return np.concatenate([x, specials])


def test_float64_arrays_round_trip_bit_exactly(tmp_path: Path):
    rng = np.random.default_rng(1)
    arrays = [_extreme_float64(rng).reshape(-1, 2), rng.standard_normal((7, 21, 3))]
    path = tmp_path / "a.mcap"
    with McapWriter(path) as w:
        for i, a in enumerate(arrays):
            w.add_json("/arrays", "gen2real.NDArray", encode_ndarray(f"a{i}", a), i)
    with McapReader(path) as r:
        back = [decode_ndarray(m.value) for m in r.messages(["/arrays"])]
    for a, b in zip(arrays, back, strict=True):
        assert b.dtype == np.float64 and b.shape == a.shape
        assert a.tobytes() == b.tobytes()  # bit-exact, including -0.0 and subnormals


def test_images_round_trip_exactly(tmp_path: Path):
    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    depth = rng.uniform(0.1, 3.0, (48, 64)).astype(np.float32)
    path = tmp_path / "img.mcap"
    with McapWriter(path) as w:
        w.add_protobuf("/rgb", fx.raw_image(rgb, "camera", 5, "rgb8"), 5)
        w.add_protobuf("/depth", fx.raw_image(depth, "camera", 5, "32FC1"), 5)
    with McapReader(path) as r:
        assert np.array_equal(fx.decode_raw_image(r.one("/rgb").value), rgb)
        d = fx.decode_raw_image(r.one("/depth").value)
        assert d.dtype == np.float32 and d.tobytes() == depth.tobytes()


def test_nan_never_enters_json(tmp_path: Path):
    with McapWriter(tmp_path / "n.mcap") as w:
        with pytest.raises(NonFiniteValueError, match=r"\$\.data"):
            w.add_json(
                "/x",
                "gen2real.NDArray",
                {"name": "x", "dtype": "float64", "shape": [1], "data": [float("nan")]},
                0,
            )
        # the NDArray encoder marks non-finite entries invalid instead
        msg = encode_ndarray("x", np.array([1.0, np.nan, np.inf]))
        assert msg["valid"] == [True, False, False]
        w.add_json("/x", "gen2real.NDArray", msg, 0)
    raw = (tmp_path / "n.mcap").read_bytes()
    assert b"NaN" not in raw and b"Infinity" not in raw
    with McapReader(tmp_path / "n.mcap") as r:
        back = decode_ndarray(r.one("/x").value)
    assert back[0] == 1.0 and np.isnan(back[1:]).all()


def test_schema_is_enforced_on_write(tmp_path: Path):
    with McapWriter(tmp_path / "s.mcap") as w, pytest.raises(SchemaError, match="shape"):
        w.add_json("/x", "gen2real.NDArray", {"name": "x", "dtype": "float64", "data": []}, 0)
    with pytest.raises(SchemaError, match="no JSON Schema named"):
        json_schema("gen2real.Nope")


def test_file_is_indexed_chunked_and_every_channel_has_a_schema(tmp_path: Path):
    path = tmp_path / "c.mcap"
    with McapWriter(path) as w:
        w.add_protobuf("/tf", fx.frame_transforms([("world", "object", np.eye(4))], 0), 0)
        w.add_json("/a", "gen2real.NDArray", encode_ndarray("a", np.zeros(3)), 0)
        w.add_metadata("provenance", {"stage": "test", "seed": 3})
        w.add_attachment("config.json", b"{}")
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        assert all(ch.schema_id != 0 for ch in summary.channels.values())
        encodings = {summary.schemas[ch.schema_id].encoding for ch in summary.channels.values()}
        assert encodings == {"protobuf", "jsonschema"}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert json.loads(meta["provenance"]["seed"]) == 3
        assert [a.name for a in reader.iter_attachments()] == ["config.json"]


def _good_file(tmp_path: Path) -> Path:
    path = tmp_path / "good.mcap"
    rng = np.random.default_rng(0)
    with McapWriter(path, chunk_size=64 * 1024) as w:
        for i in range(20):
            w.add_protobuf(
                "/rgb",
                fx.raw_image(rng.integers(0, 256, (32, 32, 3), dtype=np.uint8), "c", i, "rgb8"),
                i,
            )
    return path


def _read_all(path: Path) -> None:
    with McapReader(path) as r:
        for _ in r.messages():
            pass


def test_truncated_file_is_refused(tmp_path: Path):
    good = _good_file(tmp_path)
    data = good.read_bytes()
    for cut in (len(data) // 2, len(data) - 10, 20, 0):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(CorruptMcapError, match=str(bad.name)):
            _read_all(bad)


def test_flipped_chunk_byte_fails_the_crc(tmp_path: Path):
    good = _good_file(tmp_path)
    data = bytearray(good.read_bytes())
    data[len(data) // 3] ^= 0xFF
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptMcapError):
        _read_all(bad)


def test_garbage_and_missing_files_are_refused(tmp_path: Path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(CorruptMcapError, match=r"junk\.mcap"):
        McapReader(junk)
    with pytest.raises(CorruptMcapError, match="cannot open"):
        McapReader(tmp_path / "absent.mcap")


def test_writer_killed_by_an_exception_leaves_an_unreadable_file(tmp_path: Path):
    path = tmp_path / "half.mcap"
    with pytest.raises(RuntimeError), McapWriter(path) as w:
        w.add_json("/a", "gen2real.NDArray", encode_ndarray("a", np.zeros(3)), 0)
        raise RuntimeError("stage crashed")
    with pytest.raises(CorruptMcapError, match="truncated"):
        McapReader(path)


def test_frame_transforms_round_trip():
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, -1.2, 2.0]).as_matrix()
    T[:3, 3] = [0.1, -0.2, 0.3]
    back = fx.decode_frame_transforms(fx.frame_transforms([("world", "object", T)], 0))
    assert np.allclose(back[("world", "object")], T, atol=1e-12)
    assert struct.calcsize("d") == 8
