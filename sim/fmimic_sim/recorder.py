"""Demo recorder: runs a task's scripted demonstrator and writes an MCAP file.

The channel layout is the contract documented in docs/FORMATS.md ("Demo recording (MCAP)").
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass

import mujoco
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set
from PIL import Image

from . import hand, registry, robot
from .control import hold, run
from .episode import Episode, reset
from .render import Camera
from .spatial import inverse, mat_from_quat, quat_from_mat

FORMAT_VERSION = 1
GEOM_TYPES = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule", int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder", int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}
JOINT_TYPES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}


@dataclass
class Options:
    width: int = 640
    height: int = 480
    fps: float = 30.0
    hand: bool = False
    moving_camera: bool = False
    color_format: str = "raw"  # raw | png | jpeg
    depth_format: str = "16UC1"  # 16UC1 (mm) | 32FC1 (m)
    min_seconds: float = 0.0  # hold after the demo until the recording is at least this long
    # Robustness: zero-mean Gaussian depth noise (σ, mm) on every valid depth pixel, and the
    # objects half occluded in this fraction of frames (seeded by `perturb_seed`; the
    # episode's seed when None). The ground truth (/gt/…) is never perturbed.
    depth_noise_mm: float = 0.0
    occlude: float = 0.0
    occlude_objects: tuple[str, ...] = ()  # which objects an occluder covers; () = all but the table
    perturb_seed: int | None = None

    def check(self) -> None:
        if self.width < 8 or self.height < 8 or self.width > 4096 or self.height > 4096:
            raise ValueError(f"image size {self.width}×{self.height} out of range 8..4096")
        if not 0 < self.fps <= 120:
            raise ValueError(f"fps {self.fps} out of range (0, 120]")
        if self.color_format not in ("raw", "png", "jpeg"):
            raise ValueError(f"color format {self.color_format!r}: use raw, png or jpeg")
        if self.depth_format not in ("16UC1", "32FC1"):
            raise ValueError(f"depth format {self.depth_format!r}: use 16UC1 or 32FC1")
        if not (np.isfinite(self.depth_noise_mm) and 0.0 <= self.depth_noise_mm <= 100.0):
            raise ValueError(f"depth noise {self.depth_noise_mm} mm out of range [0, 100]")
        if not (np.isfinite(self.occlude) and 0.0 <= self.occlude <= 1.0):
            raise ValueError(f"occluded fraction {self.occlude} out of range [0, 1]")


# --- perturbations --------------------------------------------------------------------------------

#: How far in front of the occluded surface the occluder stands, metres.
OCCLUDER_GAP_M = 0.05


def half_occlude(depth: np.ndarray, mask: np.ndarray, label: int, rng: np.random.Generator) -> int:
    """Covers half of the pixels of mask `label` with an occluder: the pixels on one side of a
    random line through the mask's centroid become background (mask 0) at a depth
    `OCCLUDER_GAP_M` nearer than the surface they hide. In place; returns the pixels covered."""
    v, u = np.nonzero(mask == label)
    if len(u) == 0:
        return 0
    angle = rng.uniform(0.0, 2.0 * np.pi)
    side = (u - u.mean()) * np.cos(angle) + (v - v.mean()) * np.sin(angle)
    # The median splits the pixels in two halves whatever the mask's shape.
    covered = side > np.median(side)
    cu, cv = u[covered], v[covered]
    mask[cv, cu] = 0
    valid = depth[cv, cu] > 0
    depth[cv[valid], cu[valid]] = np.maximum(depth[cv[valid], cu[valid]] - OCCLUDER_GAP_M, 0.01)
    return int(covered.sum())


def add_depth_noise(depth: np.ndarray, sigma_m: float, rng: np.random.Generator) -> None:
    """Zero-mean Gaussian noise of σ `sigma_m` on the valid (non-zero) pixels, in place."""
    valid = depth > 0
    noisy = depth[valid] + rng.normal(0.0, sigma_m, size=int(valid.sum()))
    depth[valid] = np.maximum(noisy, 1e-3).astype(depth.dtype)


# --- entity maps ----------------------------------------------------------------------------------

def entity_of_body(model, objects: list[str]) -> list[str]:
    """Name of the object (or `gripper`) each body belongs to; '' for the world/background."""
    names = []
    gripper = model.body("gripper").id
    for b in range(model.nbody):
        p, name = b, ""
        while p != 0:
            n = model.body(p).name
            if n in objects:
                name = n
                break
            if p == gripper:
                name = "gripper"
                break
            p = model.body_parentid[p]
        names.append(name)
    return names


def mask_labels(objects: list[str], hand_mode: bool) -> dict[int, str]:
    labels = {0: "background"}
    for i, n in enumerate(objects):
        labels[i + 1] = n
    labels[len(objects) + 1] = "hand" if hand_mode else "gripper"
    return labels


# --- descriptions ---------------------------------------------------------------------------------

def _pose_json(T: np.ndarray) -> dict:
    return {"position": [float(x) for x in T[:3, 3]], "orientation": [float(x) for x in quat_from_mat(T[:3, :3])]}


def describe_objects(model, objects: list[str], labels: dict[int, str]) -> list[dict]:
    """Each object's shape in its own (body) frame: convex pieces or primitives."""
    ids = {v: k for k, v in labels.items()}
    out = []
    for name in objects:
        b = model.body(name).id
        pieces = []
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b:
                continue
            t = GEOM_TYPES.get(int(model.geom_type[g]), "other")
            piece = {
                "type": t,
                "size": [float(x) for x in model.geom_size[g]],
                "pos": [float(x) for x in model.geom_pos[g]],
                "quat": [float(x) for x in model.geom_quat[g]],
                "rgba": [float(x) for x in model.geom_rgba[g]],
                "collides": bool(model.geom_contype[g] or model.geom_conaffinity[g]),
            }
            if t == "mesh":
                m = model.geom_dataid[g]
                va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
                fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
                piece["vertices"] = model.mesh_vert[va:va + vn].astype(float).round(7).tolist()
                piece["faces"] = model.mesh_face[fa:fa + fn].astype(int).tolist()
            pieces.append(piece)
        jnts = [JOINT_TYPES[int(model.jnt_type[j])] for j in range(model.njnt) if model.jnt_bodyid[j] == b]
        parent = model.body(model.body_parentid[b]).name if model.body_parentid[b] != 0 else ""
        out.append({"name": name, "mask_id": ids[name], "joint": jnts[0] if jnts else "fixed",
                    "parent": parent if parent in objects else "", "pieces": pieces})
    return out


# --- schemas --------------------------------------------------------------------------------------

def _json_schema(title: str, properties: dict, required: list[str]) -> bytes:
    return json.dumps({"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
                       "type": "object", "properties": properties, "required": required}).encode()


_POSE = {"type": "object", "properties": {"position": {"type": "array", "items": {"type": "number"}},
                                          "orientation": {"type": "array", "items": {"type": "number"},
                                                          "description": "quaternion w x y z"}}}
JSON_SCHEMAS = {
    "fmimic.GripperWidth": _json_schema("fmimic.GripperWidth", {
        "timestamp_ns": {"type": "integer"}, "width_m": {"type": "number"}}, ["timestamp_ns", "width_m"]),
    "fmimic.MaskLabels": _json_schema("fmimic.MaskLabels", {
        "labels": {"type": "object", "additionalProperties": {"type": "string"},
                   "description": "mask id (decimal string) → entity name"}}, ["labels"]),
    "fmimic.HandKeypoints": _json_schema("fmimic.HandKeypoints", {
        "timestamp_ns": {"type": "integer"}, "frame_id": {"type": "string", "const": "camera"},
        "names": {"type": "array", "items": {"type": "string"}},
        "points": {"type": "array", "items": {"type": "array", "items": {"type": "number"}},
                   "minItems": 21, "maxItems": 21}}, ["timestamp_ns", "frame_id", "points"]),
    "fmimic.GtObjects": _json_schema("fmimic.GtObjects", {
        "timestamp_ns": {"type": "integer"}, "frame_index": {"type": "integer"},
        "objects": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "mask_id": {"type": "integer"},
            "world_from_object": _POSE, "camera_from_object": _POSE,
            "visible_px": {"type": "integer", "description": "pixels of the object in the unperturbed mask"}}}}},
        ["timestamp_ns", "frame_index", "objects"]),
    "fmimic.GtGripper": _json_schema("fmimic.GtGripper", {
        "timestamp_ns": {"type": "integer"}, "frame_index": {"type": "integer"},
        "world_from_tcp": _POSE, "camera_from_tcp": _POSE, "width_m": {"type": "number"},
        "visible_px": {"type": "integer", "description": "pixels of the gripper (or hand) in the unperturbed mask"},
        "finger_opening_m": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2,
                             "description": "left (+y) and right (−y) finger off the closing axis"},
        "finger_touch_n": {"type": "array", "items": {"type": "number"}},
        "wrist_force_n": {"type": "array", "items": {"type": "number"}},
        "wrist_torque_nm": {"type": "array", "items": {"type": "number"}}},
        ["timestamp_ns", "frame_index", "world_from_tcp", "camera_from_tcp", "width_m"]),
    "fmimic.GtContact": _json_schema("fmimic.GtContact", {
        "timestamp_ns": {"type": "integer"}, "event": {"enum": ["begin", "end"]},
        "frame_index": {"type": "integer"}, "a": {"type": "string"}, "b": {"type": "string"}},
        ["timestamp_ns", "event", "frame_index", "a", "b"]),
}


class McapDemoWriter:
    """Channels and schemas of a demo recording; one method per message kind."""

    def __init__(self, stream, opts: Options):
        self.w = Writer(stream, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        self.w.start(profile="", library="fmimic_sim")
        self.opts = opts
        proto = {}
        for cls in (RawImage, CompressedImage, CameraCalibration, PoseInFrame):
            proto[cls] = self.w.register_schema(cls.DESCRIPTOR.full_name, "protobuf",
                                                build_file_descriptor_set(cls).SerializeToString())
        js = {n: self.w.register_schema(n, "jsonschema", d) for n, d in JSON_SCHEMAS.items()}
        color_cls = RawImage if opts.color_format == "raw" else CompressedImage
        chans = {
            "/camera/color": ("protobuf", proto[color_cls]),
            "/camera/depth": ("protobuf", proto[RawImage]),
            "/camera/mask": ("protobuf", proto[RawImage]),
            "/camera/calibration": ("protobuf", proto[CameraCalibration]),
            "/camera/pose": ("protobuf", proto[PoseInFrame]),
            "/camera/mask_labels": ("json", js["fmimic.MaskLabels"]),
            "/gt/objects": ("json", js["fmimic.GtObjects"]),
            "/gt/gripper": ("json", js["fmimic.GtGripper"]),
            "/gt/contacts": ("json", js["fmimic.GtContact"]),
        }
        if opts.hand:
            chans["/hand/keypoints"] = ("json", js["fmimic.HandKeypoints"])
        else:
            chans["/gripper/pose"] = ("protobuf", proto[PoseInFrame])
            chans["/gripper/width"] = ("json", js["fmimic.GripperWidth"])
        self.channel = {t: self.w.register_channel(t, enc, sid) for t, (enc, sid) in chans.items()}
        self.seq = {t: 0 for t in chans}

    def put(self, topic: str, t_ns: int, payload: bytes) -> None:
        self.w.add_message(self.channel[topic], log_time=t_ns, data=payload, publish_time=t_ns,
                           sequence=self.seq[topic])
        self.seq[topic] += 1

    def put_json(self, topic: str, t_ns: int, obj: dict) -> None:
        self.put(topic, t_ns, json.dumps(obj, separators=(",", ":")).encode())

    @staticmethod
    def _stamp(msg, t_ns: int) -> None:
        msg.timestamp.seconds = t_ns // 1_000_000_000
        msg.timestamp.nanos = t_ns % 1_000_000_000

    def raw_image(self, topic: str, t_ns: int, img: np.ndarray, encoding: str) -> None:
        msg = RawImage(frame_id="camera", width=img.shape[1], height=img.shape[0], encoding=encoding,
                       step=img.shape[1] * img.itemsize * (img.shape[2] if img.ndim == 3 else 1),
                       data=np.ascontiguousarray(img).astype(img.dtype.newbyteorder("<"), copy=False).tobytes())
        self._stamp(msg, t_ns)
        self.put(topic, t_ns, msg.SerializeToString())

    def compressed_image(self, topic: str, t_ns: int, img: np.ndarray, fmt: str) -> None:
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG" if fmt == "png" else "JPEG",
                                  **({"compress_level": 1} if fmt == "png" else {"quality": 90}))
        msg = CompressedImage(frame_id="camera", format=fmt, data=buf.getvalue())
        self._stamp(msg, t_ns)
        self.put(topic, t_ns, msg.SerializeToString())

    def calibration(self, t_ns: int, K: np.ndarray, width: int, height: int) -> None:
        P = np.zeros((3, 4))
        P[:, :3] = K
        msg = CameraCalibration(frame_id="camera", width=width, height=height, distortion_model="plumb_bob",
                                D=[0.0] * 5, K=K.ravel().tolist(), R=np.eye(3).ravel().tolist(), P=P.ravel().tolist())
        self._stamp(msg, t_ns)
        self.put("/camera/calibration", t_ns, msg.SerializeToString())

    def pose(self, topic: str, t_ns: int, frame_id: str, T: np.ndarray) -> None:
        msg = PoseInFrame(frame_id=frame_id)
        self._stamp(msg, t_ns)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in T[:3, 3])
        q = quat_from_mat(T[:3, :3])
        msg.pose.orientation.w, msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z = (
            float(v) for v in q)
        self.put(topic, t_ns, msg.SerializeToString())

    def finish(self, metadata: dict[str, str]) -> None:
        self.w.add_metadata("fmimic", metadata)
        self.w.finish()


class Recorder:
    """Renders and writes one frame every 1/fps s of simulated time (called per control step)."""

    def __init__(self, ep: Episode, stream, opts: Options):
        self.ep, self.opts = ep, opts
        m = ep.model
        self.body_entity = entity_of_body(m, ep.objects)
        self.labels = mask_labels(ep.objects, opts.hand)
        ids = {v: k for k, v in self.labels.items()}
        ids["gripper"] = ids["hand" if opts.hand else "gripper"]
        self.geom_entity = [self.body_entity[m.geom_bodyid[g]] for g in range(m.ngeom)]
        mask_of_geom = np.array([ids.get(e, 0) for e in self.geom_entity], dtype=np.uint16)
        self.camera = Camera(m, opts.width, opts.height, mask_of_geom)
        self.cam0_pos = m.cam_pos[self.camera.cam_id].copy()
        self.cam0_R = mat_from_quat(m.cam_quat[self.camera.cam_id]) @ np.diag([1.0, -1.0, -1.0])
        self.out = McapDemoWriter(stream, opts)
        self.frame = 0
        self.next_t = 0.0
        self.contacts: set[tuple[str, str]] = set()
        self.t_ns = 0
        seed = ep.seed if opts.perturb_seed is None else opts.perturb_seed
        self.perturb_rng = np.random.default_rng([int(seed), 0x0CC1])
        unknown = sorted(set(opts.occlude_objects) - set(ep.objects))
        if unknown:
            raise ValueError(f"--occlude-objects: no object {', '.join(unknown)} in {ep.task.NAME} "
                             f"(objects: {', '.join(ep.objects)})")
        # By default every object but the table (the support of every scene).
        self.occluded_ids = [ids[n] for n in (opts.occlude_objects or [n for n in ep.objects if n != "table"])]
        self.occluded_frames: list[int] = []

    def _move_camera(self, data) -> None:
        """An orbit around the workspace centre: ±25° azimuth and ±8 cm height over ~8 s."""
        t = data.time
        az = np.radians(25) * np.sin(2 * np.pi * t / 8.0)
        c, s = np.cos(az), np.sin(az)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        pos = Rz @ self.cam0_pos + [0, 0, 0.08 * np.sin(2 * np.pi * t / 5.0)]
        target = np.array([0.0, 0.0, 0.0])
        f = target - pos
        f /= np.linalg.norm(f)
        x = np.cross(f, [0, 0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(f, x)  # optical y points down
        self.camera.set_world_from_camera(data, pos, np.column_stack([x, y, f]))

    def __call__(self, ep: Episode) -> None:
        if ep.data.time + 1e-9 < self.next_t:
            return
        self.write_frame()
        self.frame += 1
        self.next_t = self.frame / self.opts.fps

    def write_frame(self) -> None:
        ep, d, o, out = self.ep, self.ep.data, self.opts, self.out
        t_ns = int(round(d.time * 1e9))
        self.t_ns = t_ns
        if o.moving_camera:
            self._move_camera(d)
        rgb, depth, mask = self.camera.render(d)
        # What the camera sees of each entity, before any perturbation (ground truth).
        visible_px = np.bincount(mask.ravel(), minlength=max(self.labels) + 1)
        self._perturb(depth, mask)
        world_from_camera = self.camera.world_from_camera(d)
        camera_from_world = inverse(world_from_camera)
        if self.frame == 0:
            out.put_json("/camera/mask_labels", t_ns, {"labels": {str(k): v for k, v in self.labels.items()}})
        if self.frame == 0 or o.moving_camera:
            out.pose("/camera/pose", t_ns, "world", world_from_camera)
        out.calibration(t_ns, self.camera.K, o.width, o.height)
        if o.color_format == "raw":
            out.raw_image("/camera/color", t_ns, rgb, "rgb8")
        else:
            out.compressed_image("/camera/color", t_ns, rgb, o.color_format)
        if o.depth_format == "16UC1":
            out.raw_image("/camera/depth", t_ns, np.clip(np.round(depth * 1000), 0, 65535).astype(np.uint16), "16UC1")
        else:
            out.raw_image("/camera/depth", t_ns, depth.astype(np.float32), "32FC1")
        out.raw_image("/camera/mask", t_ns, mask, "16UC1")
        pos, R = ep.tcp()
        world_from_tcp = np.eye(4)
        world_from_tcp[:3, :3], world_from_tcp[:3, 3] = R, pos
        camera_from_tcp = camera_from_world @ world_from_tcp
        w = robot.width(d, ep.gripper)
        if o.hand:
            pts = hand.keypoints(camera_from_tcp, w)
            out.put_json("/hand/keypoints", t_ns, {"timestamp_ns": t_ns, "frame_id": "camera",
                                                   "names": list(hand.NAMES), "points": pts.round(6).tolist()})
        else:
            out.pose("/gripper/pose", t_ns, "camera", camera_from_tcp)
            out.put_json("/gripper/width", t_ns, {"timestamp_ns": t_ns, "width_m": w})
        objs = []
        for i, name in enumerate(ep.objects):
            p, Rb = ep.body_pose(name)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = Rb, p
            objs.append({"name": name, "mask_id": i + 1, "world_from_object": _pose_json(T),
                         "camera_from_object": _pose_json(camera_from_world @ T),
                         "visible_px": int(visible_px[i + 1])})
        out.put_json("/gt/objects", t_ns, {"timestamp_ns": t_ns, "frame_index": self.frame, "objects": objs})
        g = ep.gripper
        out.put_json("/gt/gripper", t_ns, {
            "timestamp_ns": t_ns, "frame_index": self.frame,
            "world_from_tcp": _pose_json(world_from_tcp), "camera_from_tcp": _pose_json(camera_from_tcp),
            "width_m": w, "visible_px": int(visible_px[max(self.labels)]),
            "finger_opening_m": list(robot.finger_openings(d, g)),
            "finger_touch_n": [float(d.sensordata[a]) for a in g.touch_adr],
            "wrist_force_n": d.sensordata[g.force_adr:g.force_adr + 3].tolist(),
            "wrist_torque_nm": d.sensordata[g.torque_adr:g.torque_adr + 3].tolist()})
        self._contacts(t_ns)

    def _perturb(self, depth: np.ndarray, mask: np.ndarray) -> None:
        """Occluders and depth noise (Options), drawn from the recorder's own seeded stream."""
        o, rng = self.opts, self.perturb_rng
        if o.occlude > 0.0 and rng.uniform() < o.occlude:
            for label in self.occluded_ids:
                half_occlude(depth, mask, label, rng)
            self.occluded_frames.append(self.frame)
        if o.depth_noise_mm > 0.0:
            add_depth_noise(depth, o.depth_noise_mm * 1e-3, rng)

    def _contacts(self, t_ns: int) -> None:
        d, m = self.ep.data, self.ep.model
        now: set[tuple[str, str]] = set()
        for i in range(d.ncon):
            c = d.contact[i]
            a, b = self.geom_entity[c.geom1] or "background", self.geom_entity[c.geom2] or "background"
            if a != b:
                now.add(tuple(sorted((a, b))))
        for ev, pairs in (("end", sorted(self.contacts - now)), ("begin", sorted(now - self.contacts))):
            for a, b in pairs:
                self.out.put_json("/gt/contacts", t_ns, {"timestamp_ns": t_ns, "event": ev,
                                                         "frame_index": self.frame, "a": a, "b": b})
        self.contacts = now

    def finish(self, succeeded: bool) -> dict[str, str]:
        for a, b in sorted(self.contacts):
            self.out.put_json("/gt/contacts", self.t_ns, {"timestamp_ns": self.t_ns, "event": "end",
                                                          "frame_index": self.frame - 1, "a": a, "b": b})
        ep, o = self.ep, self.opts
        meta = {
            "format_version": str(FORMAT_VERSION),
            "task": ep.task.NAME,
            "task_text": ep.task.TEXT,
            "variant": ep.variant,
            "seed": str(ep.seed),
            "fps": repr(float(o.fps)),
            "frames": str(self.frame),
            "width": str(o.width),
            "height": str(o.height),
            "demonstrator": "hand" if o.hand else "robot",
            "moving_camera": json.dumps(o.moving_camera),
            "success": json.dumps(bool(succeeded)),
            "mask_labels": json.dumps({str(k): v for k, v in self.labels.items()}),
            "objects": json.dumps(describe_objects(ep.model, ep.objects, self.labels)),
            "gripper": json.dumps(robot.geometry_description()),
            "config": json.dumps(ep.config),
            "perturbation": json.dumps({"depth_noise_mm": o.depth_noise_mm, "occlude": o.occlude,
                                        "occluded_frames": self.occluded_frames}),
        }
        self.out.finish(meta)
        self.camera.close()
        return meta


def record(task: str, variant: str, seed: int, out_path: str, opts: Options | None = None) -> dict:
    """Runs the demonstrator for (task, variant, seed) and writes the MCAP demo to out_path."""
    opts = opts or Options()
    opts.check()
    ep = reset(registry.get(task), seed, variant)
    with open(out_path, "wb") as f:
        rec = Recorder(ep, f, opts)
        rec(ep)  # frame 0: the initial state at t = 0
        run(ep, ep.task.demonstrate(ep, ep.demo_rng), on_control=rec)
        if ep.data.time < opts.min_seconds:
            hold(ep, opts.min_seconds - ep.data.time + 1e-6, on_control=rec)
        ok = ep.success()
        meta = rec.finish(ok)
    return {"task": task, "variant": variant, "seed": seed, "frames": int(meta["frames"]),
            "sim_seconds": float(ep.data.time), "success": ok, "path": out_path,
            "occluded_frames": len(rec.occluded_frames)}
