"""The one MCAP writer and reader every stage uses.

Files are indexed, zstd-chunked, with CRCs on the chunks and the data section. Foxglove
well-known schemas are written as protobuf; streams with no well-known schema are JSON
messages whose JSON Schema lives in ``artifacts_schema/jsonschema/``. JSON never holds NaN
or Inf (a :class:`NonFiniteValueError` says which field), and float64 values round-trip
bit-exactly (Python writes the shortest repr that parses back to the same double).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

from artifacts_schema.errors import CorruptMcapError, NonFiniteValueError, SchemaError

JSON_SCHEMA_DIR = Path(__file__).parent / "jsonschema"
PROFILE = "gen2real"
LIBRARY = "gen2real-mcap/1"


@cache
def json_schema(name: str) -> dict[str, Any]:
    """The JSON Schema of custom channel ``name`` (e.g. ``gen2real.SceneInfo``)."""
    path = JSON_SCHEMA_DIR / f"{name}.json"
    if not path.exists():
        known = sorted(p.stem for p in JSON_SCHEMA_DIR.glob("*.json"))
        raise SchemaError(f"no JSON Schema named {name!r}; known: {', '.join(known)}")
    return json.loads(path.read_text())


def to_jsonable(obj: Any, where: str = "$") -> Any:
    """Plain JSON types from numpy-bearing data; refuses NaN/Inf, naming the field."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, f"{where}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and not np.all(np.isfinite(obj)):
            bad = np.argwhere(~np.isfinite(obj))[0].tolist()
            raise NonFiniteValueError(f"non-finite value at {where}{bad}: mark it invalid instead")
        return obj.tolist()
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        if not math.isfinite(v):
            raise NonFiniteValueError(f"non-finite value {v} at {where}: mark it invalid instead")
        return v
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def _validate(name: str, obj: Any) -> None:
    try:
        import jsonschema
    except ImportError:  # validation is a development aid; the layout is still enforced by readers
        return
    try:
        jsonschema.validate(obj, json_schema(name))
    except jsonschema.ValidationError as exc:
        path = ".".join(str(p) for p in exc.absolute_path) or "$"
        raise SchemaError(f"message for {name} does not match its schema at {path}: {exc.message}") from None


class McapWriter:
    """Write one MCAP file. Use as a context manager; ``finish`` writes the summary/index.

    Args:
        output: path or binary stream.
        chunk_size: bytes per zstd chunk.
    """

    def __init__(self, output: str | Path | IO[bytes], chunk_size: int = 4 * 1024 * 1024):
        self._own = not hasattr(output, "write")
        self._stream = open(output, "wb") if self._own else output  # noqa: SIM115
        self._writer = Writer(
            self._stream,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._validated: set[str] = set()
        self._finished = False

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        key = (name, encoding)
        if key not in self._schemas:
            self._schemas[key] = self._writer.register_schema(name=name, encoding=encoding, data=data)
        return self._schemas[key]

    def _channel_id(self, topic: str, schema_name: str, encoding: str, schema_data: bytes) -> int:
        if topic in self._channels:
            cid, existing = self._channels[topic]
            if existing != schema_name:
                raise SchemaError(f"topic {topic} already carries {existing}, not {schema_name}")
            return cid
        sid = self._schema_id(schema_name, "protobuf" if encoding == "protobuf" else "jsonschema", schema_data)
        cid = self._writer.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
        self._channels[topic] = (cid, schema_name)
        return cid

    def add_protobuf(self, topic: str, message: Any, t_ns: int) -> None:
        """A Foxglove (or any protobuf) message; its schema is registered on first use."""
        name = message.DESCRIPTOR.full_name
        new = topic not in self._channels
        fds = build_file_descriptor_set(type(message)).SerializeToString() if new else b""
        cid = self._channel_id(topic, name, "protobuf", fds)
        self._writer.add_message(cid, log_time=int(t_ns), publish_time=int(t_ns), data=message.SerializeToString())

    def add_json(self, topic: str, schema_name: str, obj: Any, t_ns: int) -> None:
        """A JSON message on a custom channel whose schema is ``jsonschema/<schema_name>.json``."""
        plain = to_jsonable(obj)
        if schema_name not in self._validated:
            _validate(schema_name, plain)
            self._validated.add(schema_name)
        schema = json.dumps(json_schema(schema_name), sort_keys=True).encode()
        cid = self._channel_id(topic, schema_name, "json", schema)
        data = json.dumps(plain, allow_nan=False, separators=(",", ":")).encode()
        self._writer.add_message(cid, log_time=int(t_ns), publish_time=int(t_ns), data=data)

    def add_metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record; values are stored as strings (non-strings as JSON)."""
        as_str = {
            k: v if isinstance(v, str) else json.dumps(to_jsonable(v), allow_nan=False, sort_keys=True)
            for k, v in values.items()
        }
        self._writer.add_metadata(name, as_str)

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/json") -> None:
        # Times are fixed so identical content gives an identical file (and artifact id).
        self._writer.add_attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data)

    def finish(self) -> None:
        if not self._finished:
            self._writer.finish()
            self._finished = True
            if self._own:
                self._stream.close()

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.finish()
        elif self._own:  # leave a file that is visibly unfinished (no summary): readers refuse it
            self._stream.close()


@dataclass(frozen=True)
class Message:
    topic: str
    schema: str
    log_time_ns: int
    value: Any
    """Decoded protobuf message, or the parsed JSON object."""


class McapReader:
    """Read a gen2real MCAP file; any damage is a :class:`CorruptMcapError` naming the file."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self._stream = open(self.path, "rb")  # noqa: SIM115
        except OSError as exc:
            raise CorruptMcapError(f"cannot open MCAP file {self.path}: {exc}") from exc
        try:
            self._reader = SeekingReader(self._stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
            self._summary = self._reader.get_summary()
        except (McapError, ValueError, EOFError, OSError, KeyError, IndexError) as exc:
            self.close()
            raise CorruptMcapError(
                f"{self.path} is not a readable MCAP file (truncated, unfinished or damaged): "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        if self._summary is None:
            self.close()
            raise CorruptMcapError(
                f"{self.path} has no summary section: it is truncated or was not finished (was the writer killed?)"
            )

    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> McapReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def topics(self) -> dict[str, str]:
        """Topic → schema name, for every channel."""
        s = self._summary
        return {ch.topic: s.schemas[ch.schema_id].name for ch in s.channels.values()}

    def schemas(self) -> dict[str, str]:
        """Topic → schema encoding (``protobuf`` or ``jsonschema``)."""
        s = self._summary
        return {ch.topic: s.schemas[ch.schema_id].encoding for ch in s.channels.values() if ch.schema_id}

    def message_count(self) -> int:
        st = self._summary.statistics
        return int(st.message_count) if st is not None else sum(1 for _ in self.messages())

    def messages(self, topics: list[str] | None = None) -> Iterator[Message]:
        """Decoded messages in log-time order (CRCs checked as chunks are read)."""
        try:
            for schema, channel, msg in self._reader.iter_messages(topics=topics, log_time_order=True):
                if channel.message_encoding == "json":
                    value = json.loads(msg.data)
                else:
                    value = self._decode(schema, channel, msg)
                yield Message(channel.topic, schema.name if schema else "", msg.log_time, value)
        except (McapError, ValueError, EOFError, OSError) as exc:
            raise CorruptMcapError(f"{self.path}: damaged data: {type(exc).__name__}: {exc}") from exc

    _decoders: dict[int, Any]

    def _decode(self, schema, channel, msg) -> Any:
        if not hasattr(self, "_decoders"):
            self._decoders = {}
        dec = self._decoders.get(channel.id)
        if dec is None:
            dec = DecoderFactory().decoder_for(channel.message_encoding, schema)
            if dec is None:
                raise CorruptMcapError(f"{self.path}: no decoder for {channel.message_encoding} on {channel.topic}")
            self._decoders[channel.id] = dec
        return dec(msg.data)

    def one(self, topic: str) -> Message:
        """The single message on ``topic`` (an error if absent)."""
        for m in self.messages([topic]):
            return m
        raise SchemaError(f"{self.path}: no message on {topic}")

    def metadata(self) -> dict[str, dict[str, str]]:
        try:
            return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
        except (McapError, ValueError, EOFError, OSError) as exc:
            raise CorruptMcapError(f"{self.path}: damaged metadata: {exc}") from exc

    def attachments(self) -> dict[str, bytes]:
        try:
            return {a.name: bytes(a.data) for a in self._reader.iter_attachments()}
        except (McapError, ValueError, EOFError, OSError) as exc:
            raise CorruptMcapError(f"{self.path}: damaged attachment: {exc}") from exc


_NDARRAY_DTYPES = {"float64", "float32", "int64", "int32", "uint8", "bool"}


def encode_ndarray(name: str, array: np.ndarray) -> dict[str, Any]:
    """A ``gen2real.NDArray`` message; non-finite entries become 0 with ``valid`` false."""
    arr = np.asarray(array)
    if arr.dtype.name not in _NDARRAY_DTYPES:
        raise SchemaError(f"NDArray {name}: dtype {arr.dtype} not supported ({sorted(_NDARRAY_DTYPES)})")
    msg: dict[str, Any] = {"name": name, "dtype": arr.dtype.name, "shape": list(arr.shape)}
    flat = arr.ravel()
    if arr.dtype.kind == "f":
        valid = np.isfinite(flat)
        if not valid.all():
            flat = np.where(valid, flat, 0).astype(arr.dtype)
            msg["valid"] = valid.tolist()
    msg["data"] = flat.tolist()
    return msg


def decode_ndarray(msg: dict[str, Any]) -> np.ndarray:
    """The array of a ``gen2real.NDArray`` message; invalid entries come back as NaN."""
    dtype = msg["dtype"]
    if dtype not in _NDARRAY_DTYPES:
        raise SchemaError(f"NDArray {msg.get('name')}: unknown dtype {dtype}")
    arr = np.asarray(msg["data"], dtype=dtype).reshape(msg["shape"])
    if "valid" in msg:
        valid = np.asarray(msg["valid"], dtype=bool).reshape(msg["shape"])
        arr = np.where(valid, arr, np.nan)
    return arr
