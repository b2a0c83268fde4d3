"""Reads a mission's MCAP log, including one cut short by a killed run; needs nothing but the file.

    from dronevla_cli.record.reader import read_log
    log = read_log("logs/mission.mcap")
    print(log.metadata["prompt"], log.truncated, log.error, log.topics())
    for t, state in log.json("/mission/state"):
        ...

JSON messages are decoded into dicts, protobuf messages (poses, ...) into dicts of their fields using
the schema stored in the file, and images are kept as `ImageMessage` (bytes + format) and decoded
only when asked. See `recorder.py` for the encodings.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from dronevla_cli.record.topics import VIEWS

# Kept in step with recorder.py; duplicated so that reading a log never imports foxglove or cv2.
METADATA_NAME = "dronevla.mission"
META_TOPIC = "/meta"
DEPTH_ENCODING = "depth_mm_u16"  # format 2: foxglove.RawImage 16UC1
LABELS_ENCODING = "labels_u16"
DEPTH_ENCODINGS = (DEPTH_ENCODING, "depth_mm_u16_png")  # format 1 logs: 16-bit PNG in a CompressedImage
LABELS_ENCODINGS = (LABELS_ENCODING, "labels_u16_png")
_MAGIC = b"\x89MCAP0\r\n"
_UNFINISHED = 2**64 - 1


def time_key(t: float) -> int:
    """A time to the microsecond: how log tools match a frame's messages (log times are nanosecond
    integers, times inside messages floats, so the same instant is not always the same float)."""
    return int(round(t * 1e6))


class LogError(Exception):
    """The file cannot be read as an MCAP log at all (missing, empty, not MCAP)."""


@dataclass(frozen=True)
class ChannelInfo:
    """What the file says about a topic's channel."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True, eq=False)
class ImageMessage:
    """An image as recorded: `format` is "jpeg" or "png" (CompressedImage), or "raw" (RawImage 16UC1,
    `width` x `height`, rows `step` bytes apart); decode with `decode()`.

    For depth topics (`is_depth`) the pixels are uint16 millimetres and `decimate` says which pixels
    of the camera image were kept (every `decimate`-th).
    """

    data: bytes
    format: str
    frame_id: str
    stamp_ns: int
    encoding: str = ""
    depth_scale_m: float = 0.001
    decimate: int = 1
    width: int = 0
    height: int = 0
    step: int = 0

    @property
    def is_depth(self) -> bool:
        return self.encoding in DEPTH_ENCODINGS

    @property
    def is_labels(self) -> bool:
        return self.encoding in LABELS_ENCODINGS

    def u16(self) -> np.ndarray:
        """The (H, W) uint16 pixels of a depth (mm) or label image, as stored (RawImage or 16-bit PNG)."""
        if self.format != "raw":
            import cv2

            img = cv2.imdecode(np.frombuffer(self.data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
            if img is None or img.dtype != np.uint16 or img.ndim != 2:
                raise ValueError(f"not a 16-bit single-channel {self.format} image")
            return img
        buf = np.frombuffer(self.data, dtype=np.uint8)
        rows = buf[: self.height * self.step].reshape(self.height, self.step)
        return rows[:, : 2 * self.width].copy().view("<u2")

    def decode(self) -> np.ndarray:
        """RGB (H, W, 3) uint8 for colour images; float32 metres (0 = no return) for depth; int32 labels."""
        import cv2  # only replay that shows images pays for importing OpenCV

        if self.format == "raw" and (self.is_labels or self.is_depth):  # format 2: RawImage 16UC1
            raw = self.u16()
            return raw.astype(np.int32) if self.is_labels else (raw * self.depth_scale_m).astype(np.float32)
        buf = np.frombuffer(self.data, dtype=np.uint8)
        if self.is_labels:
            labels = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
            if labels is None or labels.ndim != 2:
                raise ValueError(f"label image is not a single-channel {self.format}")
            return labels.astype(np.int32)
        if self.is_depth:
            mm = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
            if mm is None or mm.dtype != np.uint16 or mm.ndim != 2:
                raise ValueError(f"depth image is not a 16-bit single-channel {self.format}")
            # Through float64 so that e.g. 1234 mm gives float32(1.234) exactly, not 1.2340001.
            return (mm * self.depth_scale_m).astype(np.float32)
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"cannot decode {len(self.data)} bytes of {self.format!r} image data")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


@dataclass
class MissionLog:
    """Everything readable from one mission log; `t` is mission time in seconds.

    `truncated` is True when the file has no footer (the run was killed or the file cut); `error`
    then says where and why reading stopped. Messages of every complete chunk before that are kept.
    """

    path: Path
    metadata: dict[str, Any]
    messages: dict[str, list[tuple[float, Any]]]
    channels: dict[str, ChannelInfo]
    truncated: bool
    error: str | None
    start_epoch_ns: int
    mcap_metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    gaps: dict[str, int] = field(default_factory=dict)  # topic -> messages dropped as unreadable (shapes.py)

    def topics(self) -> list[str]:
        """Topics with at least one message, sorted."""
        return sorted(t for t, msgs in self.messages.items() if msgs)

    def json(self, topic: str) -> list[tuple[float, dict[str, Any]]]:
        """(t, message) of a JSON or protobuf topic."""
        msgs = self._get(topic)
        if msgs and isinstance(msgs[0][1], ImageMessage):
            raise TypeError(f"{topic} holds images; use images({topic!r})")
        return msgs

    def images(self, topic: str) -> list[tuple[float, ImageMessage]]:
        """(t, image) of an image or depth topic."""
        msgs = self._get(topic)
        if msgs and not isinstance(msgs[0][1], ImageMessage):
            raise TypeError(f"{topic} does not hold images")
        return msgs

    def poses(self, topic: str) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(t, p_world, q_wxyz) of a `foxglove.PoseInFrame` topic."""
        out = []
        for t, m in self.json(topic):
            p, q = m["pose"]["position"], m["pose"]["orientation"]
            out.append((t, np.array([p["x"], p["y"], p["z"]]), np.array([q["w"], q["x"], q["y"], q["z"]])))
        return out

    def _get(self, topic: str) -> list[tuple[float, Any]]:
        if topic not in self.messages:
            raise KeyError(f"{self.path}: no topic {topic!r}; topics: {', '.join(self.topics()) or 'none'}")
        return self.messages[topic]


def read_log(path: str | Path, decode_views: bool = False) -> MissionLog:
    """Reads every complete record of an MCAP mission log; a truncated file is read up to its cut.

    The topics only Foxglove shows (`topics.VIEWS`: /tf, /scene, ...) are kept as raw bytes unless
    `decode_views`: decoding them in pure Python would take most of the time of reading a log.

    Raises LogError when the file is missing, empty or not MCAP.
    """
    path = Path(path)
    try:
        f = path.open("rb")
    except OSError as e:
        raise LogError(f"{path}: cannot open mission log: {e.strerror or e}") from e
    with f:
        head = f.read(len(_MAGIC))
        if not head:
            raise LogError(f"{path}: empty file, not an MCAP log")
        if head != _MAGIC[: len(head)]:
            raise LogError(f"{path}: not an MCAP file (starts with {head!r}, expected MCAP magic)")
        if len(head) < len(_MAGIC):
            raise LogError(f"{path}: file is {len(head)} bytes, shorter than the MCAP magic")
        f.seek(0)
        return _read(path, StreamReader(f, validate_crcs=True).records, decode_views)


def _read(path: Path, records: Iterator[Any], decode_views: bool = False) -> MissionLog:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Any] = {}
    raw: dict[str, list[tuple[int, Any]]] = {}
    mcap_metadata: dict[str, dict[str, str]] = {}
    footer = False
    error: str | None = None
    n_messages = 0
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except Exception as e:  # anything the mcap reader raises here is about the file's bytes
            error = f"reading stopped after {n_messages} messages: {_why(e)}"
            break
        if isinstance(record, Message):
            n_messages += 1
            ch = channels.get(record.channel_id)
            if ch is None:
                continue  # no channel record before it: not a log we can interpret
            dec = decoders.get(record.channel_id)
            if dec is None:
                skip = ch.topic in VIEWS and not decode_views
                dec = decoders[record.channel_id] = bytes if skip else _decoder(ch, schemas.get(ch.schema_id))
            raw.setdefault(ch.topic, []).append((record.log_time, dec(record.data)))
        elif isinstance(record, Channel):
            channels[record.id] = record
            raw.setdefault(record.topic, [])
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Metadata):
            mcap_metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Footer):
            footer = True
    truncated = not footer
    if truncated and error is None:
        error = f"file ends after {n_messages} messages without an MCAP footer"

    metadata = _mission_metadata(mcap_metadata, raw)
    start = metadata.get("start_epoch_ns")
    if not isinstance(start, int):
        times = [lt for msgs in raw.values() for lt, _ in msgs[:1]]
        start = min(times) if times else 0
    messages = {topic: [((lt - start) / 1e9, m) for lt, m in msgs] for topic, msgs in raw.items()}
    infos = {}
    for ch in channels.values():
        s = schemas.get(ch.schema_id)
        infos[ch.topic] = ChannelInfo(
            ch.topic, ch.message_encoding, s.name if s else "", s.encoding if s else "", dict(ch.metadata)
        )
    return MissionLog(path, metadata, messages, infos, truncated, error, start, mcap_metadata)


def _why(e: Exception) -> str:
    if isinstance(e, RecordLengthLimitExceeded) and str(_UNFINISHED) in str(e):
        # The writer leaves this placeholder length until a chunk is finished.
        return "the file ends in an unfinished chunk (the recording was killed or cut off)"
    if isinstance(e, EndOfFile):
        return "the file ends in the middle of a record (the recording was killed or cut off)"
    return f"{type(e).__name__}: {e}"


def _mission_metadata(
    mcap_metadata: dict[str, dict[str, str]], raw: dict[str, list[tuple[int, Any]]]
) -> dict:
    rec = mcap_metadata.get(METADATA_NAME)
    if rec and "metadata_json" in rec:
        try:
            meta = json.loads(rec["metadata_json"])
        except ValueError:
            meta = None
        if isinstance(meta, dict):  # anything else is not ours: fall back to the /meta message
            return meta
    meta = raw.get(META_TOPIC)
    if meta and isinstance(meta[0][1], dict):
        return meta[0][1]
    return dict(rec) if rec else {}


def _decoder(ch: Channel, schema: Schema | None) -> Any:
    """A function bytes -> decoded message for the channel; raw bytes where the encoding is unknown."""
    if ch.message_encoding == "json":
        return _decode_json
    if ch.message_encoding == "protobuf" and schema is not None and schema.encoding == "protobuf":
        try:
            types = _descriptor_types(schema.data)
        except (ValueError, IndexError, struct.error):
            return bytes
        if schema.name not in types:
            return bytes
        if schema.name in ("foxglove.CompressedImage", "foxglove.RawImage"):
            return _image_decoder(ch, types, schema.name)
        name = schema.name

        def decode(data: bytes) -> Any:
            try:
                return _decode_proto(data, name, types)
            except (ValueError, IndexError, struct.error):
                return bytes(data)

        return decode
    return bytes


def _decode_json(data: bytes) -> Any:
    try:
        return json.loads(data)
    except ValueError:
        return bytes(data)  # kept, not dropped: a reader can still show it


def _image_decoder(ch: Channel, types: dict[str, dict[int, _Field]], name: str) -> Any:
    meta = ch.metadata
    encoding = meta.get("dronevla.encoding", "")
    scale = float(meta.get("depth_scale_m", "0.001"))
    decimate = int(meta.get("decimate", "1"))

    def decode(data: bytes) -> Any:
        try:
            m = _decode_proto(data, name, types)
        except (ValueError, IndexError, struct.error):
            return bytes(data)
        ts = m["timestamp"]
        stamp_ns = int(ts["seconds"]) * 1_000_000_000 + int(ts["nanos"])
        if name == "foxglove.RawImage":
            if m["encoding"] != "16UC1":
                return bytes(data)  # no raw colour images are logged
            return ImageMessage(m["data"], "raw", m["frame_id"], stamp_ns, encoding, scale, decimate,
                                int(m["width"]), int(m["height"]), int(m["step"]))  # fmt: skip
        return ImageMessage(m["data"], m["format"], m["frame_id"], stamp_ns, encoding, scale, decimate)

    return decode


# --- A minimal protobuf decoder driven by the FileDescriptorSet stored as the MCAP schema: the
# --- foxglove messages in our logs are protobuf, and google.protobuf is not a dependency.


@dataclass(frozen=True)
class _Field:
    name: str
    type: int  # FieldDescriptorProto.Type
    repeated: bool
    type_name: str  # fully qualified message type, for type 11


_T_DOUBLE, _T_FLOAT, _T_INT64, _T_UINT64, _T_INT32, _T_FIXED64, _T_FIXED32, _T_BOOL = range(1, 9)
_T_STRING, _T_GROUP, _T_MESSAGE, _T_BYTES, _T_UINT32, _T_ENUM = range(9, 15)
_T_SFIXED32, _T_SFIXED64, _T_SINT32, _T_SINT64 = range(15, 19)
_FIXED = {
    _T_DOUBLE: "<d",
    _T_FLOAT: "<f",
    _T_FIXED64: "<Q",
    _T_FIXED32: "<I",
    _T_SFIXED32: "<i",
    _T_SFIXED64: "<q",
}


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, i
        shift += 7
        if shift > 63:
            raise ValueError("malformed varint")


def _wire(buf: bytes) -> Iterator[tuple[int, int, Any]]:
    """(field number, wire type, value) of each field: ints for varint and fixed, bytes for length."""
    i, n = 0, len(buf)
    while i < n:
        key, i = _varint(buf, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(buf, i)
        elif wt == 1:
            v, i = buf[i : i + 8], i + 8
        elif wt == 2:
            length, i = _varint(buf, i)
            v, i = buf[i : i + length], i + length
        elif wt == 5:
            v, i = buf[i : i + 4], i + 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wt}")
        if i > n:
            raise ValueError("protobuf field runs past the end of the message")
        yield num, wt, v


def _descriptor_types(fds: bytes) -> dict[str, dict[int, _Field]]:
    """Message types of a FileDescriptorSet: full name -> field number -> field."""
    types: dict[str, dict[int, _Field]] = {}

    def message(buf: bytes, prefix: str) -> None:
        name, fields, nested = "", {}, []
        for num, _, v in _wire(buf):
            if num == 1:  # DescriptorProto.name
                name = v.decode()
            elif num == 2:  # DescriptorProto.field
                f = {n: val for n, _, val in _wire(v)}
                fields[f[3]] = _Field(
                    f[1].decode(), f.get(5, 0), f.get(4) == 3, f.get(6, b"").decode().lstrip(".")
                )
            elif num == 3:  # DescriptorProto.nested_type
                nested.append(v)
        full = f"{prefix}.{name}" if prefix else name
        types[full] = fields
        for n in nested:
            message(n, full)

    for num, _, file in _wire(fds):
        if num != 1:  # FileDescriptorSet.file
            continue
        parts = list(_wire(file))
        package = next((v.decode() for n, _, v in parts if n == 2), "")
        for n, _, v in parts:
            if n == 4:  # FileDescriptorProto.message_type
                message(v, package)
    return types


def _scalar(ftype: int, wt: int, v: Any) -> Any:
    if ftype in _FIXED:
        return struct.unpack(_FIXED[ftype], v)[0]
    if ftype == _T_BOOL:
        return bool(v)
    if ftype in (_T_SINT32, _T_SINT64):
        return (v >> 1) ^ -(v & 1)
    if ftype in (_T_INT32, _T_INT64, _T_ENUM) and v >= 1 << 63:
        return v - (1 << 64)
    if ftype == _T_STRING:
        return bytes(v).decode()
    if ftype == _T_BYTES:
        return bytes(v)
    return v


def _default(f: _Field, types: dict[str, dict[int, _Field]]) -> Any:
    if f.repeated:
        return []
    if f.type == _T_MESSAGE:
        return _decode_proto(b"", f.type_name, types)
    if f.type == _T_STRING:
        return ""
    if f.type == _T_BYTES:
        return b""
    if f.type == _T_BOOL:
        return False
    return 0.0 if f.type in (_T_DOUBLE, _T_FLOAT) else 0


def _decode_proto(buf: bytes, type_name: str, types: dict[str, dict[int, _Field]]) -> dict[str, Any]:
    """Decodes a message into {field name: value}, proto3 defaults filled in for absent fields."""
    fields = types[type_name]
    out: dict[str, Any] = {}
    for num, wt, v in _wire(buf):
        f = fields.get(num)
        if f is None:
            continue
        if f.type == _T_MESSAGE:
            value: Any = _decode_proto(v, f.type_name, types)
        elif wt == 2 and f.type not in (_T_STRING, _T_BYTES):  # packed repeated scalars
            value = _unpack_packed(f.type, v)
            out.setdefault(f.name, []).extend(value)
            continue
        else:
            value = _scalar(f.type, wt, v)
        if f.repeated:
            out.setdefault(f.name, []).append(value)
        else:
            out[f.name] = value
    for f in fields.values():
        if f.name not in out:
            out[f.name] = _default(f, types)
    return out


def _unpack_packed(ftype: int, buf: bytes) -> list[Any]:
    if ftype in _FIXED:
        fmt = _FIXED[ftype]
        return [x[0] for x in struct.iter_unpack(fmt, buf)]
    values, i = [], 0
    while i < len(buf):
        v, i = _varint(buf, i)
        values.append(_scalar(ftype, 0, v))
    return values
