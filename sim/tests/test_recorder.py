"""A recorded demo reads back with the mcap reader; channels carry the documented schemas."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from fmimic_sim import hand
from fmimic_sim.__main__ import main
from fmimic_sim.recorder import Options, record
from fmimic_sim.spatial import mat_from_quat

W, H, FPS = 64, 48, 4.0

PROTO = {
    "/camera/color": "foxglove.RawImage",
    "/camera/depth": "foxglove.RawImage",
    "/camera/mask": "foxglove.RawImage",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/camera/pose": "foxglove.PoseInFrame",
    "/gripper/pose": "foxglove.PoseInFrame",
}
JSON = {
    "/camera/mask_labels": "fmimic.MaskLabels",
    "/gripper/width": "fmimic.GripperWidth",
    "/gt/objects": "fmimic.GtObjects",
    "/gt/gripper": "fmimic.GtGripper",
    "/gt/contacts": "fmimic.GtContact",
}


def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        msgs = {}
        for schema, channel, message in reader.iter_messages():
            msgs.setdefault(channel.topic, []).append((schema, channel, message))
    return summary, meta, msgs


@pytest.fixture(scope="module")
def robot_demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "demo.mcap"
    result = record("stack_block", "seen", 2, str(path), Options(width=W, height=H, fps=FPS))
    return result, *_read(path)


def test_robot_demo_channels_and_schemas(robot_demo):
    result, summary, meta, msgs = robot_demo
    assert result["success"]
    for chunk in summary.chunk_indexes:
        assert chunk.compression == "zstd"
    topics = set(msgs)
    assert topics == set(PROTO) | set(JSON)
    for topic, name in PROTO.items():
        schema, channel, _ = msgs[topic][0]
        assert (schema.name, schema.encoding, channel.message_encoding) == (name, "protobuf", "protobuf"), topic
    for topic, name in JSON.items():
        schema, channel, _ = msgs[topic][0]
        assert (schema.name, schema.encoding, channel.message_encoding) == (name, "jsonschema", "json"), topic
        json.loads(schema.data)
    n = result["frames"]
    assert n == int(meta["fmimic"]["frames"]) and n > 10
    for topic in ("/camera/color", "/camera/depth", "/camera/mask", "/gripper/pose", "/gt/objects"):
        assert len(msgs[topic]) == n, topic
    assert len(msgs["/camera/pose"]) == 1  # static camera: one pose for the extrinsics
    times = [m.log_time for _, _, m in msgs["/camera/color"]]
    assert times == sorted(times) and times[0] == 0
    assert abs(times[1] - 1e9 / FPS) <= 1e7  # within one control period of the nominal frame time


def test_robot_demo_payloads_decode(robot_demo):
    result, summary, meta, msgs = robot_demo
    dec = DecoderFactory()

    def decode(topic, i=0):
        schema, channel, message = msgs[topic][i]
        return dec.decoder_for(channel.message_encoding, schema)(message.data)

    color, depth, mask = decode("/camera/color", 5), decode("/camera/depth", 5), decode("/camera/mask", 5)
    assert (color.encoding, color.width, color.height, color.step) == ("rgb8", W, H, 3 * W)
    assert len(color.data) == W * H * 3 and color.frame_id == "camera"
    assert (depth.encoding, depth.step) == ("16UC1", 2 * W)
    d = np.frombuffer(depth.data, "<u2").reshape(H, W)
    assert 300 < np.median(d[d > 0]) < 2000  # millimetres: the table is 0.5–1 m away
    labels = {int(k): v for k, v in json.loads(msgs["/camera/mask_labels"][0][2].data)["labels"].items()}
    assert labels[0] == "background" and "gripper" in labels.values() and "block" in labels.values()
    ids = set(np.unique(np.frombuffer(mask.data, "<u2")).tolist())
    assert ids <= set(labels) and {v: k for k, v in labels.items()}["table"] in ids
    calib = decode("/camera/calibration")
    assert (calib.width, calib.height, calib.frame_id) == (W, H, "camera")
    K = np.array(calib.K).reshape(3, 3)
    assert K[0, 2] == pytest.approx((W - 1) / 2) and K[0, 0] > 0
    # The gripper pose in the camera frame matches ground truth, and projects into the image.
    gp = decode("/gripper/pose", 5)
    assert gp.frame_id == "camera"
    gt = json.loads(msgs["/gt/gripper"][5][2].data)
    p = np.array([gp.pose.position.x, gp.pose.position.y, gp.pose.position.z])
    np.testing.assert_allclose(p, gt["camera_from_tcp"]["position"], atol=1e-6)
    uvw = K @ p
    assert 0 <= uvw[0] / uvw[2] < W and 0 <= uvw[1] / uvw[2] < H and p[2] > 0
    # Objects in the camera frame agree with world poses through the camera pose.
    cam = decode("/camera/pose")
    assert cam.frame_id == "world"
    q = cam.pose.orientation
    Rwc = mat_from_quat([q.w, q.x, q.y, q.z])
    twc = np.array([cam.pose.position.x, cam.pose.position.y, cam.pose.position.z])
    obj = json.loads(msgs["/gt/objects"][5][2].data)["objects"][1]
    pw = np.array(obj["world_from_object"]["position"])
    np.testing.assert_allclose(Rwc @ np.array(obj["camera_from_object"]["position"]) + twc, pw, atol=1e-6)
    events = [json.loads(m.data) for _, _, m in msgs["/gt/contacts"]]
    assert any(e["event"] == "begin" and {e["a"], e["b"]} == {"block", "gripper"} for e in events)


def test_metadata_describes_task_objects_and_gripper(robot_demo):
    result, summary, meta, msgs = robot_demo
    m = meta["fmimic"]
    assert m["task"] == "stack_block" and m["variant"] == "seen" and m["seed"] == "2"
    assert float(m["fps"]) == FPS and m["task_text"]
    objects = json.loads(m["objects"])
    names = [o["name"] for o in objects]
    assert names[0] == "table" and "block" in names and "base_block" in names
    block = objects[names.index("block")]
    assert block["pieces"][0]["type"] == "box" and block["joint"] == "free"
    assert json.loads(m["gripper"])["max_width_m"] == pytest.approx(0.08)
    assert json.loads(m["mask_labels"]) == json.loads(msgs["/camera/mask_labels"][0][2].data)["labels"]


def test_hand_and_moving_camera_demo(tmp_path):
    path = tmp_path / "hand.mcap"
    rc = main(["record", "--task", "reach_target", "--seed", "1", "--out", str(path), "--width", "32",
               "--height", "24", "--fps", "3", "--hand", "--moving-camera", "--color-format", "png",
               "--depth-format", "32FC1"])
    assert rc == 0
    summary, meta, msgs = _read(path)
    assert "/gripper/pose" not in msgs and "/hand/keypoints" in msgs
    n = int(meta["fmimic"]["frames"])
    assert len(msgs["/camera/pose"]) == n
    assert msgs["/camera/color"][0][0].name == "foxglove.CompressedImage"
    kp = json.loads(msgs["/hand/keypoints"][-1][2].data)
    pts = np.array(kp["points"])
    assert pts.shape == (21, 3) and kp["frame_id"] == "camera" and kp["names"] == list(hand.NAMES)
    gt = json.loads(msgs["/gt/gripper"][-1][2].data)
    mid = (pts[4] + pts[8]) / 2  # thumb and index tips straddle the grasp centre
    np.testing.assert_allclose(mid, gt["camera_from_tcp"]["position"], atol=1e-5)
    labels = json.loads(meta["fmimic"]["mask_labels"])
    assert "hand" in labels.values() and "gripper" not in labels.values()


def test_cli_rejects_bad_input(tmp_path, capsys):
    assert main(["record", "--task", "nope", "--out", str(tmp_path / "x.mcap")]) == 1
    assert "unknown task" in capsys.readouterr().err
    assert main(["record", "--task", "reach_target", "--seed", "-3", "--out", str(tmp_path / "x.mcap")]) == 1
    assert main(["record", "--task", "reach_target", "--variant", "odd", "--out", str(tmp_path / "x.mcap")]) == 1
    assert main(["record", "--task", "reach_target", "--width", "2", "--out", str(tmp_path / "x.mcap")]) == 1


def test_cli_lists_tasks_as_json(capsys):
    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {"name": "reach_target", "text": "reach the target", "variants": ["seen", "unseen"]} in rows
