"""CDR (de)serialisation of ROS messages as stored in a bag.

``serialize``/``deserialize`` go through rclpy (``serialize`` trims rmw's over-long buffers to
the exact CDR length); ``signal_block_info`` reads the fixed fields of a serialized
``nbvs_msgs/SignalBlock`` straight from its little-endian CDR bytes, without copying ``data``.
"""

from __future__ import annotations

import importlib
import re
import struct
from typing import Any, NamedTuple

from .errors import BagError
from .schema import action_part, split_type_name

# --------------------------------------------------------------------------- rclpy round trip


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (what rosidl_runtime_py's get_message returns)."""
    pkg, kind, name = split_type_name(type_name)
    part = action_part(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        if part is None:
            return getattr(module, name)
        # pkg.action exports only the action; its parts hang off it (FeedbackMessage: Impl).
        action = getattr(module, part[0])
        return getattr(action.Impl if part[1] == "FeedbackMessage" else action, part[1])
    except (ImportError, AttributeError):
        raise BagError(
            None,
            f"message type {type_name} is not installed",
            f"install/source the {pkg} interface package",
        ) from None


def deserialize(type_name: str, data: bytes) -> Any:
    """A ROS message object from its CDR bytes (rclpy.serialization)."""
    # rclpy only when asked: a ROS-free layer
    from rclpy.serialization import deserialize_message  # noqa: PLC0415

    cls = message_class(type_name)
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # noqa: BLE001 - rclpy raises bare RuntimeErrors/TypeErrors
        raise BagError(
            None,
            f"cannot deserialize a {type_name} message ({exc})",
            "the bag was recorded with a different definition of this type",
        ) from None


# --------------------------------------------------------------------------- CDR sizing

_PRIM_SIZE = {
    "boolean": 1,
    "octet": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "int64": 8,
    "uint64": 8,
    "double": 8,
}
_FIXED_ARRAY = re.compile(r"^(.*)\[(\d+)\]$")


def _cdr_field(typ: str, val: Any, pos: int) -> int:
    if typ.startswith("sequence<"):
        inner = typ[len("sequence<") : -1].split(",")[0].strip()
        pos += (-pos) % 4 + 4
        return _cdr_array(inner, val, pos) if len(val) else pos
    m = _FIXED_ARRAY.match(typ)
    if m:
        return _cdr_array(m.group(1), val, pos)
    if typ.startswith("string"):
        return pos + (-pos) % 4 + 4 + len(val.encode("utf-8")) + 1
    size = _PRIM_SIZE.get(typ)
    if size is not None:
        return pos + (-pos) % size + size
    if "/" in typ:
        return _cdr_message(val, pos)
    raise ValueError(typ)


def _cdr_array(inner: str, val: Any, pos: int) -> int:
    size = _PRIM_SIZE.get(inner)
    if size is not None:
        return pos + (-pos) % size + size * len(val)
    for item in val:
        pos = _cdr_field(inner, item, pos)
    return pos


def _cdr_message(msg: Any, pos: int) -> int:
    for name, typ in msg.get_fields_and_field_types().items():
        pos = _cdr_field(typ, getattr(msg, name), pos)
    return pos


def serialize(msg: Any) -> bytes:
    """CDR bytes of a ROS message, exactly as long as on the wire.

    ``rclpy.serialization.serialize_message`` returns rmw's *estimated* size, which for empty
    sequences of 8-byte types is longer than the data (e.g. an empty ``float64[]``); rosbags
    then refuses the message ("CDR message size mismatch").  This trims such buffers to the
    CDR length (rounded up to 4 bytes, as DDS delivers them); messages delivered by a ``raw``
    subscription are already exact.
    """
    # rclpy only when asked: a ROS-free layer
    from rclpy.serialization import serialize_message  # noqa: PLC0415

    raw: bytes = serialize_message(msg)
    try:
        body = _cdr_message(msg, 0)
    except (ValueError, AttributeError, TypeError):
        return raw
    size = 4 + body + (-body) % 4
    return raw[:size] if 4 < size < len(raw) else raw


# --------------------------------------------------------------------------- SignalBlock peek


class SignalBlockInfo(NamedTuple):
    """The fixed fields of a serialized ``nbvs_msgs/SignalBlock`` (data not copied)."""

    run_id: str
    signal: str
    unit: str
    surface: str
    first_sample_index: int
    record_start_index: int
    record_length: int
    sample_rate_hz: float
    block_index: int
    last: bool
    n_samples: int


def signal_block_info(data: bytes) -> SignalBlockInfo:
    """Parse a SignalBlock's fields from little-endian CDR without deserializing ``data``."""
    if len(data) < 4 or data[1] != 0x01:
        msg = deserialize("nbvs_msgs/msg/SignalBlock", data)
        return SignalBlockInfo(
            msg.run_id,
            msg.signal,
            msg.unit,
            msg.surface,
            msg.first_sample_index,
            msg.record_start_index,
            msg.record_length,
            msg.sample_rate_hz,
            msg.block_index,
            msg.last,
            len(msg.data),
        )
    buf = memoryview(data)[4:]
    pos = 8  # header.stamp (int32 sec, uint32 nanosec)

    def align(n: int) -> None:
        nonlocal pos
        pos += (-pos) % n

    def string() -> str:
        nonlocal pos
        align(4)
        (n,) = struct.unpack_from("<I", buf, pos)
        s = bytes(buf[pos + 4 : pos + 4 + max(n - 1, 0)]).decode("utf-8", "replace")
        pos += 4 + n
        return s

    try:
        string()  # header.frame_id
        run_id, signal, unit, surface = string(), string(), string(), string()
        align(8)
        first, rstart, rlen, rate = struct.unpack_from("<QQQd", buf, pos)
        pos += 32
        (block,) = struct.unpack_from("<I", buf, pos)
        last = bool(buf[pos + 4])
        pos += 5
        align(4)
        (n,) = struct.unpack_from("<I", buf, pos)
    except (struct.error, IndexError):
        raise BagError(
            None, "truncated SignalBlock message", "the bag is damaged; run `nbvs bag recover`"
        ) from None
    return SignalBlockInfo(run_id, signal, unit, surface, first, rstart, rlen, rate, block, last, n)
