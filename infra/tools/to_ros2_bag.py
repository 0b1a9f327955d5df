"""Converts a demo recording (docs/FORMATS.md) into an MCAP laid out like `ros2 bag record -s
mcap` of a RealSense driver: sensor_msgs/msg/Image, CameraInfo, geometry_msgs/msg/PoseStamped
and TransformStamped in CDR (little-endian, written by hand below), schemas as `ros2msg`, topics
of the `realsense` channel map. Log times are receive times (header stamp + a few ms, colour
and depth in shuffled order, colour stamped by its own sensor 3 ms late), as a driver's bag has
them; the header stamps carry the original times.

usage: python to_ros2_bag.py IN.mcap OUT.mcap [--big-endian] [--compressed-color]
"""

from __future__ import annotations

import argparse
import io
import struct

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from PIL import Image as PilImage

COLOR = "/camera/camera/color/image_raw"
DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"
INFO = "/camera/camera/aligned_depth_to_color/camera_info"
CAMERA_POSE = "/camera_pose"
GRIPPER_POSE = "/gripper_pose"
COLOR_DELAY_NS = 3_000_000

HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
SCHEMAS = {
    "sensor_msgs/msg/Image": "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                             "uint8 is_bigendian\nuint32 step\nuint8[] data\n",
    "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "sensor_msgs/msg/CameraInfo": "std_msgs/Header header\nuint32 height\nuint32 width\n"
                                  "string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\n"
                                  "float64[12] p\nuint32 binning_x\nuint32 binning_y\n"
                                  "sensor_msgs/RegionOfInterest roi\n",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/msg/TransformStamped": "std_msgs/Header header\nstring child_frame_id\n"
                                          "geometry_msgs/Transform transform\n",
}


class Cdr:
    """A CDR writer: 4-byte encapsulation header, values aligned to their size after it."""

    def __init__(self, big_endian: bool = False):
        self.e = ">" if big_endian else "<"
        self.buf = bytearray(b"\x00\x00\x00\x00" if big_endian else b"\x00\x01\x00\x00")

    def align(self, n: int) -> None:
        while (len(self.buf) - 4) % n:
            self.buf.append(0)

    def put(self, fmt: str, v) -> None:
        size = struct.calcsize(fmt)
        self.align(size)
        self.buf += struct.pack(self.e + fmt, v)

    def string(self, s: str) -> None:
        b = s.encode() + b"\x00"
        self.put("I", len(b))
        self.buf += b

    def octets(self, b: bytes) -> None:
        self.put("I", len(b))
        self.buf += b

    def header(self, t_ns: int, frame_id: str) -> None:
        self.put("i", t_ns // 1_000_000_000)
        self.put("I", t_ns % 1_000_000_000)
        self.string(frame_id)

    def pose(self, p, q) -> None:
        for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w):
            self.put("d", v)


def image(m: RawImage, t_ns: int, big_endian: bool) -> bytes:
    c = Cdr(big_endian)
    c.header(t_ns, "camera_color_optical_frame")
    data = m.data
    if big_endian and m.encoding in ("16UC1", "mono16"):
        data = b"".join(data[i + 1:i + 2] + data[i:i + 1] for i in range(0, len(data), 2))
    for v in (m.height, m.width):
        c.put("I", v)
    c.string(m.encoding)
    c.put("B", 1 if big_endian and m.encoding in ("16UC1", "mono16") else 0)
    c.put("I", m.step)
    c.octets(data)
    return bytes(c.buf)


def compressed(m: RawImage, t_ns: int) -> bytes:
    buf = io.BytesIO()
    PilImage.frombytes("RGB", (m.width, m.height), m.data).save(buf, format="PNG")
    c = Cdr()
    c.header(t_ns, "camera_color_optical_frame")
    c.string("rgb8; png compressed rgb8")
    c.octets(buf.getvalue())
    return bytes(c.buf)


def camera_info(m: CameraCalibration, t_ns: int, big_endian: bool) -> bytes:
    c = Cdr(big_endian)
    c.header(t_ns, "camera_color_optical_frame")
    c.put("I", m.height)
    c.put("I", m.width)
    c.string(m.distortion_model)
    c.put("I", len(m.D))
    for v in m.D:
        c.put("d", v)
    for v in list(m.K) + list(m.R) + list(m.P):
        c.put("d", v)
    for _ in range(2 + 4):  # binning_x, binning_y, roi x/y offset, height, width
        c.put("I", 0)
    c.put("B", 0)  # roi.do_rectify
    return bytes(c.buf)


def pose_stamped(m: PoseInFrame, t_ns: int, transform: bool, big_endian: bool) -> bytes:
    c = Cdr(big_endian)
    c.header(t_ns, m.frame_id)
    if transform:
        c.string("camera")
    c.pose(m.pose.position, m.pose.orientation)
    return bytes(c.buf)


def convert(src: str, dst: str, big_endian: bool = False, compressed_color: bool = False) -> int:
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        w = Writer(f_out, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="fmimic to_ros2_bag")
        sid = {n: w.register_schema(n, "ros2msg", d.encode()) for n, d in SCHEMAS.items()}
        color_type = "sensor_msgs/msg/CompressedImage" if compressed_color else "sensor_msgs/msg/Image"
        color_topic = COLOR + "/compressed" if compressed_color else COLOR
        chans = {COLOR: (color_topic, color_type), DEPTH: (DEPTH, "sensor_msgs/msg/Image"),
                 INFO: (INFO, "sensor_msgs/msg/CameraInfo"),
                 CAMERA_POSE: (CAMERA_POSE, "geometry_msgs/msg/TransformStamped"),
                 GRIPPER_POSE: (GRIPPER_POSE, "geometry_msgs/msg/PoseStamped")}
        cid = {k: w.register_channel(t, "cdr", sid[s]) for k, (t, s) in chans.items()}
        out = []  # (log time, channel, payload)
        n = 0
        for _, channel, msg in make_reader(f_in).iter_messages():
            t = msg.log_time
            topic = channel.topic
            if topic == "/camera/color":
                m = RawImage.FromString(msg.data)
                stamp = t + COLOR_DELAY_NS
                payload = compressed(m, stamp) if compressed_color else image(m, stamp, big_endian)
                out.append((stamp + 2_000_000 + (n % 3) * 1_000_000, COLOR, payload))
            elif topic == "/camera/depth":
                out.append((t + 4_000_000, DEPTH, image(RawImage.FromString(msg.data), t, big_endian)))
            elif topic == "/camera/calibration":
                out.append((t + 4_500_000, INFO, camera_info(CameraCalibration.FromString(msg.data), t,
                                                             big_endian)))
            elif topic == "/camera/pose":
                out.append((t + 500_000, CAMERA_POSE,
                            pose_stamped(PoseInFrame.FromString(msg.data), t, True, big_endian)))
            elif topic == "/gripper/pose":
                out.append((t + 1_000_000, GRIPPER_POSE,
                            pose_stamped(PoseInFrame.FromString(msg.data), t, False, big_endian)))
            else:
                continue
            n += 1
        out.sort(key=lambda x: x[0])
        for seq, (log_time, key, payload) in enumerate(out):
            w.add_message(cid[key], log_time=log_time, data=payload, publish_time=log_time, sequence=seq)
        w.finish()
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--big-endian", action="store_true")
    ap.add_argument("--compressed-color", action="store_true")
    a = ap.parse_args()
    print(convert(a.src, a.dst, a.big_endian, a.compressed_color))


if __name__ == "__main__":
    main()
