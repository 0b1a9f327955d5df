"""The Python side of the wire codec refuses what the Rust side refuses at the codec level."""

import math

import cbor2
import numpy as np
import pytest

from fmimic_sim import protocol as p


def _request(pose_bytes: bytes) -> dict:
    return {
        "schema_version": p.SCHEMA_VERSION,
        "request_id": 3,
        "command": {
            "move_to": {
                "world_from_gripper": pose_bytes,
                "max_linear_speed_m_s": 0.2,
                "max_angular_speed_rad_s": 1.0,
            }
        },
    }


def test_pose_packing_round_trips():
    q = np.array([0.1, 0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    b = p.pack_pose([0.5, -0.1, 0.25], q)
    assert len(b) == p.POSE_BYTES
    t, q2 = p.unpack_pose(b)
    np.testing.assert_array_equal(t, [0.5, -0.1, 0.25])
    np.testing.assert_allclose(q2, q, atol=1e-15)
    msg = p.decode(p.encode(_request(b)))
    name, fields = p.variant(msg["command"])
    assert name == "move_to"
    assert fields["world_from_gripper"] == b


def test_unit_variants_are_strings():
    assert p.variant("observe") == ("observe", None)
    with pytest.raises(p.ProtocolError):
        p.variant({"a": 1, "b": 2})


@pytest.mark.parametrize(
    "data",
    [b"", b"\xff\xff", b"not cbor at all", cbor2.dumps([1, 2, 3]), cbor2.dumps({"schema_version": 2})],
)
def test_garbage_and_wrong_version_are_refused(data):
    with pytest.raises(p.ProtocolError):
        p.decode(data)


def test_non_finite_values_are_refused_with_the_field_path():
    bad_pose = p.pack_f64([0.0, math.nan, 0.0, 0.0, 0.0, 0.0, 1.0])
    with pytest.raises(p.ProtocolError, match="command.move_to.world_from_gripper"):
        p.decode(cbor2.dumps(_request(bad_pose)))
    msg = _request(p.pack_pose([0, 0, 0], [0, 0, 0, 1]))
    msg["command"]["move_to"]["max_linear_speed_m_s"] = math.inf
    with pytest.raises(p.ProtocolError, match="max_linear_speed_m_s"):
        p.decode(cbor2.dumps(msg))


def test_bad_pose_inputs_are_refused():
    with pytest.raises(p.ProtocolError):
        p.pack_pose([0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(p.ProtocolError):
        p.unpack_pose(b"\x00" * 55)


def test_oversized_input_is_refused_before_decoding():
    with pytest.raises(p.ProtocolError, match="exceeds"):
        p.decode(b"\x00" * (p.MAX_MESSAGE_BYTES + 1))


def test_keys_match_the_rust_builders():
    k = p.Keys()
    assert k.robot("r1", "command") == "fmimic/robot/r1/command"
    assert k.fleet_robot("r1") == "fmimic/fleet/r1"
    for bad in ["*", "a/b", "", ".."]:
        with pytest.raises(p.ProtocolError):
            k.robot(bad, "command")
