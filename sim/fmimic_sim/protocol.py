"""The fmimic wire protocol, Python side: CBOR messages as the Rust crate `fmimic-shared` writes.

Messages are CBOR maps with field names as keys. Enums are externally tagged in snake_case: a
unit variant is a string (``"observe"``), a variant with fields a one-entry map
(``{"move_to": {...}}``). Poses are 56-byte strings of seven little-endian float64
``[x, y, z, qx, qy, qz, qw]``; numeric arrays are byte strings of little-endian float64.
Every message carries ``schema_version``.

`decode` refuses what the Rust side refuses at this level — oversized input, bad CBOR, a wrong
schema version, NaN or infinite numbers — raising `ProtocolError` with the field path.
Type-specific checks (ranges, names) are done by the service that handles the message.
"""

from __future__ import annotations

import math
import re
from typing import Any

import cbor2
import numpy as np

SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 16 * 1024 * 1024
DEFAULT_PREFIX = "fmimic"
POSE_BYTES = 56

# Fields that hold one pose, or an array of poses (7·n float64), by name in every message type.
POSE_FIELDS = frozenset(
    {
        "world_from_gripper",
        "world_from_object",
        "object_from_bbox",
        "object_from_keypoint",
        "master_keypoint_from_slave_keypoint",
        "object_from_region",
        "region_from_grasp",
        "pose",
    }
)
# Fields that hold a packed float64 array that is not a pose.
PACKED_FIELDS = frozenset({"gripper_width_m", "vertices"})

_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")


class ProtocolError(ValueError):
    """A message that cannot be accepted; the text names the field and what was wrong."""


def encode(message: dict[str, Any]) -> bytes:
    """CBOR bytes of a message (a dict as `decode` returns it)."""
    data = cbor2.dumps(message)
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message of {len(data)} bytes exceeds {MAX_MESSAGE_BYTES}")
    return data


def decode(data: bytes, expect_version: bool = True) -> dict[str, Any]:
    """The message of CBOR bytes, checked for size, version and finite numbers."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"expected bytes, got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message of {len(data)} bytes exceeds {MAX_MESSAGE_BYTES}")
    try:
        message = cbor2.loads(bytes(data))
    except Exception as e:  # cbor2 raises several types for malformed input
        raise ProtocolError(f"undecodable CBOR ({e})") from None
    if not isinstance(message, dict):
        raise ProtocolError(f"a message is a map, got {type(message).__name__}")
    if expect_version:
        version = message.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ProtocolError(f"schema_version {version!r}, this side speaks {SCHEMA_VERSION}")
    _check_finite(message, "")
    return message


def _check_finite(value: Any, path: str) -> None:
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ProtocolError(f"{path or 'value'}: non-finite value")
    elif isinstance(value, dict):
        for k, v in value.items():
            key = str(k)
            field = f"{path}.{key}" if path else key
            if key in POSE_FIELDS or key in PACKED_FIELDS:
                if isinstance(v, (bytes, bytearray)):
                    arr = unpack_f64(v, field)
                    if not np.all(np.isfinite(arr)):
                        raise ProtocolError(f"{field}: non-finite value")
                    continue
            _check_finite(v, field)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{path}[{i}]")


def pack_f64(values: Any) -> bytes:
    """Little-endian float64 bytes of an array-like."""
    return np.ascontiguousarray(np.asarray(values, dtype="<f8").ravel()).tobytes()


def unpack_f64(data: bytes, field: str = "array") -> np.ndarray:
    """The float64 array of little-endian bytes."""
    if len(data) % 8:
        raise ProtocolError(f"{field}: packed array of {len(data)} bytes is not a multiple of 8")
    return np.frombuffer(bytes(data), dtype="<f8").copy()


def pack_pose(translation: Any, quat_xyzw: Any) -> bytes:
    """A pose as 56 bytes; the quaternion is normalised."""
    t = np.asarray(translation, dtype=float).reshape(3)
    q = np.asarray(quat_xyzw, dtype=float).reshape(4)
    n = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(t)) and math.isfinite(n) and n > 1e-12):
        raise ProtocolError("pose: non-finite translation or zero quaternion")
    if abs(n - 1.0) > 1e-9:
        q = q / n
    return pack_f64(np.concatenate([t, q]))


def unpack_pose(data: bytes, field: str = "pose") -> tuple[np.ndarray, np.ndarray]:
    """(translation[3], quaternion_xyzw[4]) of a packed pose."""
    if len(data) != POSE_BYTES:
        raise ProtocolError(f"{field}: a pose is {POSE_BYTES} bytes, got {len(data)}")
    a = unpack_f64(data, field)
    if not np.all(np.isfinite(a)):
        raise ProtocolError(f"{field}: non-finite value")
    return a[:3], a[3:]


def unpack_poses(data: bytes, field: str = "poses") -> np.ndarray:
    """An (n, 7) array of packed poses."""
    a = unpack_f64(data, field)
    if a.size % 7:
        raise ProtocolError(f"{field}: a pose array has 7·n values, got {a.size}")
    return a.reshape(-1, 7)


def variant(value: Any) -> tuple[str, Any]:
    """(name, fields) of an externally tagged enum value: ``"observe"`` → ("observe", None)."""
    if isinstance(value, str):
        return value, None
    if isinstance(value, dict) and len(value) == 1:
        ((name, fields),) = value.items()
        return str(name), fields
    raise ProtocolError(f"expected an enum value (a string or a one-entry map), got {value!r:.80}")


def check_name(field: str, name: Any) -> str:
    """A name that is one key segment: 1–128 bytes of [A-Za-z0-9_.-], not '.' or '..'."""
    if not isinstance(name, str) or not _NAME.match(name) or name in (".", ".."):
        raise ProtocolError(f"{field}: {name!r:.80} is not a name (use A-Z a-z 0-9 _ - .)")
    return name


class Keys:
    """Key expressions, as `fmimic_shared::protocol::Keys` builds them."""

    def __init__(self, prefix: str = DEFAULT_PREFIX):
        for segment in prefix.split("/"):
            check_name("key prefix", segment)
        self.prefix = prefix

    def robot(self, robot: str, op: str) -> str:
        return f"{self.prefix}/robot/{check_name('robot', robot)}/{check_name('op', op)}"

    def sim(self, worker: str, op: str) -> str:
        return f"{self.prefix}/sim/{check_name('worker', worker)}/{check_name('op', op)}"

    def fleet_robot(self, robot: str) -> str:
        return f"{self.prefix}/fleet/{check_name('robot', robot)}"


def _reencode_value(value: Any, key: str | None = None) -> Any:
    """Unpacks and repacks every pose and packed array through numpy (interop check)."""
    if key in POSE_FIELDS and isinstance(value, (bytes, bytearray)):
        if len(value) == POSE_BYTES:
            t, q = unpack_pose(value, key)
            return pack_f64(np.concatenate([t, q]))
        return pack_f64(unpack_poses(value, key))
    if key in PACKED_FIELDS and isinstance(value, (bytes, bytearray)):
        return pack_f64(unpack_f64(value, key))
    if isinstance(value, dict):
        return {k: _reencode_value(v, str(k)) for k, v in value.items()}
    if isinstance(value, list):
        return [_reencode_value(v, key) for v in value]
    return value


def roundtrip_dir(directory: str) -> int:
    """Decodes every ``*.cbor`` in a directory, repacks its arrays, writes ``*.py.cbor``."""
    import pathlib

    count = 0
    for path in sorted(pathlib.Path(directory).glob("*.cbor")):
        if path.name.endswith(".py.cbor"):
            continue
        message = decode(path.read_bytes())
        out = path.with_name(path.stem + ".py.cbor")
        out.write_bytes(encode(_reencode_value(message)))
        count += 1
    return count


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 3 or sys.argv[1] != "roundtrip":
        print("usage: python -m fmimic_sim.protocol roundtrip DIR", file=sys.stderr)
        sys.exit(2)
    try:
        n = roundtrip_dir(sys.argv[2])
    except ProtocolError as e:
        print(f"protocol error: {e}", file=sys.stderr)
        sys.exit(1)
    print(f"round-tripped {n} messages")
