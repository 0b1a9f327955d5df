"""Robot bridge: serves one simulated robot over Zenoh under ``<prefix>/robot/<robot>/``.

- ``command`` (queryable): a `RobotRequest` (see docs/PROTOCOL.md) → a `RobotReply` echoing
  its ``request_id``. Commands: reset(task, variant, seed); observe (object poses with
  perception noise, default σ = 5 mm / 2°, and an optional per-episode bias; gripper state;
  forces); move_to a pose within speed
  limits; move_until_contact with a force threshold; set_gripper; query_success; object_boxes
  (each object's bounding box in its body frame, from its geoms: the sim's stand-in for a box
  fitted to the object's segmented point cloud).
- ``state`` (publication): a `RobotState` after every command.

Every bad request — undecodable bytes, a wrong version, an unknown task, a negative seed, a pose
outside the workspace, a command before any reset — gets an error reply (``{"error": {...}}``)
and the bridge keeps serving. Queries are handled one at a time on the bridge's main thread,
so the simulation never runs inside a Zenoh callback.

    python -m fmimic_sim.bridge --robot r1 [--listen tcp/127.0.0.1:7447] [--connect ...]

With ``--stdio`` the same handlers serve one client over the process's own pipes instead of
Zenoh: frames of a u32 little-endian length then that many bytes of CBOR, a `RobotRequest`
on stdin answered by a `RobotReply` on stdout, in order; logs go to stderr; end of stdin ends
the bridge. A frame longer than the protocol's largest message is answered with an error and
the connection closed (the stream cannot be resynchronised).

    python -m fmimic_sim.bridge --robot r1 --stdio

Perception: every reply's object poses carry fresh zero-mean noise (``--noise-mm``,
``--noise-deg``: σ per axis of the translation and of the rotation vector) and, with
``--bias-mm B --bias-deg D``, one error per object per episode that does not average away:
drawn at reset from the episode seed, a translation of length exactly B along a uniformly
random direction and a rotation of exactly D about a uniformly random axis. Both are in the
world frame, and both rotations turn the object about its own origin: perceived position =
true + bias + noise, perceived rotation = R(noise) · R(bias) · R(true).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import zenoh

from . import protocol as p
from . import reset as sim_reset
from . import robot
from .episode import TABLE_HALF, Episode
from .errors import SimError

log = logging.getLogger("fmimic_sim.bridge")

# The reachable workspace of the gripper's grasp centre (world frame, metres): above the table.
WORKSPACE_MIN = np.array([-TABLE_HALF[0], -TABLE_HALF[1], 0.0])
WORKSPACE_MAX = np.array([TABLE_HALF[0], TABLE_HALF[1], 0.6])
# A move counts as reached within these tolerances of the commanded pose.
REACHED_M = 0.005
REACHED_RAD = math.radians(3.0)
# Longest single motion the bridge simulates, seconds of sim time.
MAX_MOTION_S = 30.0
# Largest perception noise σ and bias the flags take: beyond them no object is where it is seen.
PERCEPTION_MAX_MM = 100.0
PERCEPTION_MAX_DEG = 90.0


class RequestError(Exception):
    """A request the bridge refuses; `code` is one of the protocol's ErrorCode names."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


# Seeds of the per-reply noise and of the per-episode bias, each with the episode seed: separate
# streams, so the noise draws are the same whether or not a bias is on.
NOISE_STREAM = 0x0B5E
BIAS_STREAM = 0xB1A5


@dataclass
class BridgeConfig:
    robot: str
    prefix: str = p.DEFAULT_PREFIX
    noise_translation_m: float = 0.005
    noise_rotation_rad: float = math.radians(2.0)
    # One error per object per episode, of exactly this size (see the module's docstring).
    bias_translation_m: float = 0.0
    bias_rotation_rad: float = 0.0


def quat_xyzw(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return np.array([q[1], q[2], q[3], q[0]])


def rot_of_xyzw(q: np.ndarray) -> np.ndarray:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.array([q[3], q[0], q[1], q[2]], dtype=float))
    return R.reshape(3, 3)


def rot_exp(w: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, w / (np.linalg.norm(w) or 1.0), float(np.linalg.norm(w)))
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def slerp_rot(Ra: np.ndarray, Rb: np.ndarray, s: float) -> np.ndarray:
    qa, qb = np.empty(4), np.empty(4)
    mujoco.mju_mat2Quat(qa, Ra.ravel())
    mujoco.mju_mat2Quat(qb, Rb.ravel())
    if np.dot(qa, qb) < 0:
        qb = -qb
    theta = math.acos(min(1.0, float(np.dot(qa, qb))))
    if theta < 1e-9:
        q = qa
    else:
        q = (math.sin((1 - s) * theta) * qa + math.sin(s * theta) * qb) / math.sin(theta)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q / np.linalg.norm(q))
    return R.reshape(3, 3)


def unit_vector(rng: np.random.Generator) -> np.ndarray:
    """A direction uniformly distributed on the unit sphere (an isotropic normal, normalised)."""
    while True:
        v = rng.normal(0.0, 1.0, 3)
        n = float(np.linalg.norm(v))
        if n > 1e-12:
            return v / n


def draw_bias(config: BridgeConfig, seed: int, objects: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each object's bias for the episode of `seed`: (world translation, world rotation about
    the object's origin), of length exactly `bias_translation_m` and angle exactly
    `bias_rotation_rad`. Drawn in the order of `objects`, from the bias stream alone."""
    rng = np.random.default_rng([seed, BIAS_STREAM])
    bias = {}
    for name in objects:
        direction, axis = unit_vector(rng), unit_vector(rng)
        bias[name] = (config.bias_translation_m * direction, rot_exp(config.bias_rotation_rad * axis))
    return bias


# Points on a cylinder's cap circles: their bounds are within 0.2 % of its radius of the exact ones.
_RING = 64


def _geom_points(model, g: int) -> np.ndarray:
    """Points in the geom's frame whose bounds, in any frame, are the geom's (or just enclose it)."""
    t = int(model.geom_type[g])
    size = model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        return _geom_mesh(model, g)[0]
    if t == G.mjGEOM_CYLINDER:
        a = np.linspace(0.0, 2.0 * math.pi, _RING, endpoint=False)
        ring = np.stack([size[0] * np.cos(a), size[0] * np.sin(a)], axis=1)
        return np.concatenate([np.column_stack([ring, np.full(_RING, z)]) for z in (-size[1], size[1])])
    if t in (G.mjGEOM_SPHERE, G.mjGEOM_CAPSULE):
        # A sphere's bounds in any frame are its centre ± r: centres stand in, widened by the caller.
        h = size[1] if t == G.mjGEOM_CAPSULE else 0.0
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]])
    if t in (G.mjGEOM_BOX, G.mjGEOM_ELLIPSOID):
        centre, half = np.zeros(3), size[:3]
    else:
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    return centre + np.array([[sx * half[0], sy * half[1], sz * half[2]]
                              for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def _object_geoms(model, name: str) -> list[int]:
    """The geoms of object `name`'s own body that model it: the colliding ones (all if none
    collides), a plane left out."""
    b = model.body(name).id
    geoms = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] == b and int(model.geom_type[g]) != mujoco.mjtGeom.mjGEOM_PLANE]
    return [g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]] or geoms


def object_box(model, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(edge lengths, centre) of the axis-aligned box in the body frame of object `name`
    around its own geoms: the colliding ones (all if none collides), as learning models an
    object; a plane is left out."""
    geoms = _object_geoms(model, name)
    if not geoms:
        raise SimError(f"object {name}: no geometry to bound")
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    G = mujoco.mjtGeom
    for g in geoms:
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        pts = _geom_points(model, g) @ R.reshape(3, 3).T + model.geom_pos[g]
        r = model.geom_size[g][0] if int(model.geom_type[g]) in (G.mjGEOM_SPHERE, G.mjGEOM_CAPSULE) else 0.0
        lo = np.minimum(lo, pts.min(axis=0) - r)
        hi = np.maximum(hi, pts.max(axis=0) + r)
    return hi - lo, (lo + hi) / 2.0


def _uv_sphere(n_around: int = 16, n_up: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A unit sphere's vertices and triangles (poles plus rings)."""
    verts = [[0.0, 0.0, 1.0]]
    for i in range(1, n_up):
        th = math.pi * i / n_up
        for j in range(n_around):
            ph = 2 * math.pi * j / n_around
            verts.append([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
    verts.append([0.0, 0.0, -1.0])
    faces, last = [], len(verts) - 1
    ring = lambda i, j: 1 + (i - 1) * n_around + j % n_around  # noqa: E731
    for j in range(n_around):
        faces.append([0, ring(1, j), ring(1, j + 1)])
        faces.append([last, ring(n_up - 1, j + 1), ring(n_up - 1, j)])
        for i in range(1, n_up - 1):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)
            faces += [[a, d, c], [a, c, b]]
    return np.array(verts), np.array(faces)


def _geom_mesh(model, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The geom's surface as (vertices in the geom frame, triangles); `None` for a plane."""
    t = int(model.geom_type[g])
    size = model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
        fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
        return model.mesh_vert[va:va + vn].astype(float), model.mesh_face[fa:fa + fn].astype(int)
    if t == G.mjGEOM_BOX:
        v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * size[:3]
        f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
        return v, np.array(f)
    if t == G.mjGEOM_CYLINDER:
        a = np.linspace(0.0, 2.0 * math.pi, _RING, endpoint=False)
        ring = np.stack([size[0] * np.cos(a), size[0] * np.sin(a)], axis=1)
        v = np.concatenate([np.column_stack([ring, np.full(_RING, z)]) for z in (-size[1], size[1])]
                           + [np.array([[0, 0, -size[1]], [0, 0, size[1]]])])
        f = []
        for j in range(_RING):
            k = (j + 1) % _RING
            f += [[j, k, _RING + k], [j, _RING + k, _RING + j], [2 * _RING, k, j], [2 * _RING + 1, _RING + j, _RING + k]]
        return v, np.array(f)
    if t in (G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID):
        v, f = _uv_sphere()
        return v * (size[:3] if t == G.mjGEOM_ELLIPSOID else size[0]), f
    if t == G.mjGEOM_CAPSULE:
        v, f = _uv_sphere()
        v = v * size[0]
        v[:, 2] += np.where(v[:, 2] >= 0, size[1], -size[1])  # the hemispheres pulled apart
        return v, f
    return None


def object_model(model, name: str) -> dict:
    """The object's colliding geoms (all if none collides; a plane left out) as one triangle
    mesh in its body frame, as `ObjectMesh` — the model the robot's perception would track it
    with."""
    verts, faces = [], []
    for g in _object_geoms(model, name):
        piece = _geom_mesh(model, g)
        if piece is None:
            continue
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        v = piece[0] @ R.reshape(3, 3).T + model.geom_pos[g]
        faces.append(piece[1] + sum(len(x) for x in verts))
        verts.append(v)
    if not verts:
        raise SimError(f"object {name}: no geometry to model")
    return {"schema_version": 1, "vertices": p.pack_f64(np.concatenate(verts).ravel()),
            "triangles": np.concatenate(faces).astype(int).tolist()}


class RobotSim:
    """One simulated robot: the episode, its perception noise and bias, and the command handlers."""

    def __init__(self, config: BridgeConfig):
        self.config = config
        self.ep: Episode | None = None
        self.noise_rng = np.random.default_rng(0)
        # Per object of the episode: (world translation, world rotation) added to its pose.
        self.bias: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.boxes: list[dict] = []

    # --- commands -------------------------------------------------------------------------
    def handle(self, message: dict) -> dict:
        name, fields = p.variant(message.get("command"))
        handler = getattr(self, f"cmd_{name}", None)
        if handler is None:
            raise RequestError("bad_request", f"command: unknown command {name!r}")
        return handler(fields or {})

    def cmd_reset(self, f: dict) -> dict:
        task, variant, seed = f.get("task"), f.get("variant"), f.get("seed")
        if not isinstance(task, str):
            raise RequestError("bad_request", "command.reset.task: expected a task name")
        if variant not in ("seen", "unseen"):
            raise RequestError("bad_request", f"command.reset.variant: {variant!r} is not seen or unseen")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise RequestError("bad_request", f"command.reset.seed: {seed!r} is not a non-negative integer")
        try:
            self.ep = sim_reset(task, seed, variant)
        except SimError as e:
            code = "unknown_task" if "unknown task" in str(e) else "bad_request"
            raise RequestError(code, str(e)) from None
        self.noise_rng = np.random.default_rng([seed, NOISE_STREAM])
        self.bias = draw_bias(self.config, seed, list(self.ep.objects))
        self.boxes = []
        for name in self.ep.objects:
            size, centre = object_box(self.ep.model, name)
            self.boxes.append({"name": name, "bbox_size_m": [float(x) for x in size],
                               "object_from_bbox": p.pack_pose(centre, [0.0, 0.0, 0.0, 1.0]),
                               "model": object_model(self.ep.model, name)})
        return {"observation": self.observation()}

    def cmd_observe(self, _f: dict) -> dict:
        return {"observation": self.observation()}

    def cmd_object_boxes(self, _f: dict) -> dict:
        # Boxes are fixed per object; in the body frame, so perception noise and bias lie in the pose.
        self.episode()
        return {"object_boxes": {"objects": self.boxes}}

    def cmd_query_success(self, _f: dict) -> dict:
        return {"success": {"success": self.episode().success()}}

    def cmd_move_to(self, f: dict) -> dict:
        ep = self.episode()
        t, q = p.unpack_pose(_bytes(f, "world_from_gripper"), "command.move_to.world_from_gripper")
        v = _number(f, "max_linear_speed_m_s", 1e-6, 10.0)
        w = _number(f, "max_angular_speed_rad_s", 1e-6, 100.0)
        self._check_workspace(t, "command.move_to.world_from_gripper")
        goal_R = rot_of_xyzw(q)
        start_p, start_R = ep.target_pos.copy(), ep.target_rot.copy()
        duration = max(np.linalg.norm(t - start_p) / v, rot_angle(start_R, goal_R) / w, ep.control_dt)
        if duration > MAX_MOTION_S:
            raise RequestError("bad_request", f"command.move_to: motion of {duration:.1f} s exceeds {MAX_MOTION_S} s")
        n = int(math.ceil(duration / ep.control_dt))
        for k in range(1, n + 1):
            s = k / n
            ep.step(start_p + s * (t - start_p), slerp_rot(start_R, goal_R, s), ep.target_width)
        for _ in range(int(0.1 / ep.control_dt)):  # settle
            ep.step(t, goal_R, ep.target_width)
        pos, R = ep.tcp()
        reached = bool(np.linalg.norm(pos - t) <= REACHED_M and rot_angle(R, goal_R) <= REACHED_RAD)
        return self._motion(reached)

    def cmd_move_until_contact(self, f: dict) -> dict:
        ep = self.episode()
        d = f.get("direction_in_world")
        if not (isinstance(d, list) and len(d) == 3 and all(_is_number(x) for x in d)):
            raise RequestError("bad_request", "command.move_until_contact.direction_in_world: expected 3 numbers")
        d = np.array(d, dtype=float)
        if np.linalg.norm(d) < 1e-9:
            raise RequestError("bad_request", "command.move_until_contact.direction_in_world: zero direction")
        d /= np.linalg.norm(d)
        dist = _number(f, "max_distance_m", 0.0, 10.0)
        speed = _number(f, "speed_m_s", 1e-6, 10.0)
        threshold = _number(f, "force_threshold_n", 0.0, 1e4)
        start = ep.target_pos.copy()
        self._check_workspace(start + dist * d, "command.move_until_contact (end point)")
        if dist / speed > MAX_MOTION_S:
            raise RequestError("bad_request", f"command.move_until_contact: motion exceeds {MAX_MOTION_S} s")
        baseline = self._wrist_force()
        n = max(1, int(math.ceil(dist / speed / ep.control_dt)))
        touched = False
        for k in range(1, n + 1):
            ep.step(start + (k / n) * dist * d, ep.target_rot, ep.target_width)
            if np.linalg.norm(self._wrist_force() - baseline) > threshold:
                touched = True
                break
        # Stop where contact was felt: hold the present pose instead of pushing on.
        pos, _ = ep.tcp()
        for _ in range(int(0.05 / ep.control_dt)):
            ep.step(pos, ep.target_rot, ep.target_width)
        return self._motion(touched)

    def cmd_set_gripper(self, f: dict) -> dict:
        ep = self.episode()
        width = _number(f, "width_m", 0.0, 1.0)
        force = _number(f, "max_force_n", 0.0, 1e4)
        limit = min(force, robot.FINGER_FORCE)
        for a in ep.gripper.act[6:]:
            ep.model.actuator_forcerange[a] = (-limit, limit)
        target = min(width, robot.MAX_WIDTH)
        last = robot.width(ep.data, ep.gripper)
        for k in range(int(1.0 / ep.control_dt)):
            ep.step(ep.target_pos, ep.target_rot, target)
            now = robot.width(ep.data, ep.gripper)
            if k > 5 and abs(now - last) < 1e-5:
                break
            last = now
        return self._motion(abs(robot.width(ep.data, ep.gripper) - target) < 0.002)

    # --- state ----------------------------------------------------------------------------
    def episode(self) -> Episode:
        if self.ep is None:
            raise RequestError("not_reset", "no scene yet: send reset(task, variant, seed) first")
        return self.ep

    def _check_workspace(self, t: np.ndarray, field: str) -> None:
        if np.any(t < WORKSPACE_MIN) or np.any(t > WORKSPACE_MAX):
            raise RequestError(
                "out_of_workspace",
                f"{field}: position {np.round(t, 4).tolist()} outside the workspace "
                f"{WORKSPACE_MIN.tolist()} .. {WORKSPACE_MAX.tolist()}",
            )

    def _wrist_force(self) -> np.ndarray:
        ep = self.episode()
        a = ep.gripper.force_adr
        return ep.data.sensordata[a : a + 3].copy()

    def _in_contact(self) -> bool:
        ep = self.episode()
        m, d, bodies = ep.model, ep.data, ep.gripper.body_ids
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if (b1 in bodies) != (b2 in bodies):
                return True
        return False

    def _motion(self, reached: bool) -> dict:
        return {"motion": {"reached": reached, "in_contact": self._in_contact(), "observation": self.observation()}}

    def observation(self) -> dict:
        ep = self.episode()
        cfg = self.config
        objects = []
        for name in ep.objects:
            pos, R = ep.body_pose(name)
            # Skipped at zero so that an unbiased reply is bit for bit what it was without bias.
            if cfg.bias_translation_m > 0.0:
                pos = pos + self.bias[name][0]
            if cfg.bias_rotation_rad > 0.0:
                R = self.bias[name][1] @ R
            pos = pos + self.noise_rng.normal(0.0, cfg.noise_translation_m, 3)
            R = rot_exp(self.noise_rng.normal(0.0, cfg.noise_rotation_rad, 3)) @ R
            objects.append({"name": name, "world_from_object": p.pack_pose(pos, quat_xyzw(R))})
        pos, R = ep.tcp()
        d, g = ep.data, ep.gripper
        torque = d.sensordata[g.torque_adr : g.torque_adr + 3]
        return {
            "time_s": float(d.time),
            "objects": objects,
            "gripper": {
                "world_from_gripper": p.pack_pose(pos, quat_xyzw(R)),
                "width_m": float(np.clip(robot.width(d, g), 0.0, 1.0)),
                "finger_force_n": [float(d.sensordata[g.touch_adr[0]]), float(d.sensordata[g.touch_adr[1]])],
                "wrist_force_n": [float(x) for x in self._wrist_force()],
                "wrist_torque_nm": [float(x) for x in torque],
                "in_contact": self._in_contact(),
            },
        }


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _number(f: dict, key: str, lo: float, hi: float) -> float:
    x = f.get(key)
    if not _is_number(x):
        raise RequestError("bad_request", f"{key}: expected a finite number, got {x!r:.40}")
    if not lo <= x <= hi:
        raise RequestError("bad_request", f"{key}: {x} outside [{lo}, {hi}]")
    return float(x)


def _bytes(f: dict, key: str) -> bytes:
    x = f.get(key)
    if not isinstance(x, (bytes, bytearray)):
        raise RequestError("bad_request", f"{key}: expected a packed pose (56 bytes)")
    return bytes(x)


def reply_bytes(request_id: int, response: dict) -> bytes:
    return p.encode({"schema_version": p.SCHEMA_VERSION, "request_id": request_id, "response": response})


def handle_bytes(sim: RobotSim, data: bytes) -> bytes:
    """One request's bytes → one reply's bytes; never raises."""
    request_id = 0
    try:
        message = p.decode(data)
        rid = message.get("request_id")
        if isinstance(rid, int) and not isinstance(rid, bool) and 0 <= rid < 2**64:
            request_id = rid
        else:
            raise RequestError("bad_request", f"request_id: {rid!r:.40} is not an unsigned integer")
        return reply_bytes(request_id, sim.handle(message))
    except RequestError as e:
        return reply_bytes(request_id, {"error": {"code": e.code, "message": str(e)[:4000]}})
    except p.ProtocolError as e:
        return reply_bytes(request_id, {"error": {"code": "bad_request", "message": str(e)[:4000]}})
    except Exception as e:  # a bug must not take the bridge down; report it as a value
        log.exception("internal error handling a request")
        return reply_bytes(request_id, {"error": {"code": "internal", "message": f"{type(e).__name__}: {e}"[:4000]}})


def zenoh_config(listen: list[str], connect: list[str], mode: str = "peer", multicast: bool = False) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    return conf


def serve(config: BridgeConfig, conf: zenoh.Config, ready=None, stop=None) -> None:
    """Serves until `stop()` is true (or forever). Calls `ready()` once the queryable is up."""
    keys = p.Keys(config.prefix)
    sim = RobotSim(config)
    with zenoh.open(conf) as session:
        queryable = session.declare_queryable(keys.robot(config.robot, "command"))
        state = session.declare_publisher(keys.robot(config.robot, "state"))
        log.info("robot %s serving on %s", config.robot, keys.robot(config.robot, "command"))
        if ready:
            ready()
        while not (stop and stop()):
            query = queryable.try_recv()
            if query is None:
                time.sleep(0.0002)
                continue
            payload = query.payload.to_bytes() if query.payload is not None else b""
            out = handle_bytes(sim, payload)
            query.reply(query.key_expr, out)
            if sim.ep is not None:
                try:
                    state.put(p.encode({"schema_version": p.SCHEMA_VERSION, "robot": config.robot,
                                        "observation": sim.observation()}))
                except Exception:
                    log.exception("publishing state")


def _read_exact(stream, n: int) -> bytes | None:
    """`n` bytes from `stream`, or None at end of stream (a partial frame is an end too)."""
    buf = bytearray()
    while len(buf) < n:
        chunk = stream.read(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def serve_stdio(config: BridgeConfig, stdin=None, stdout=None) -> int:
    """Serves length-prefixed request frames from `stdin` until it ends; returns frames served."""
    stdin = stdin if stdin is not None else sys.stdin.buffer
    stdout = stdout if stdout is not None else sys.stdout.buffer
    sim = RobotSim(config)
    served = 0
    log.info("robot %s serving on stdio", config.robot)
    while True:
        header = _read_exact(stdin, 4)
        if header is None:
            break
        n = int.from_bytes(header, "little")
        if n > p.MAX_MESSAGE_BYTES:
            log.error("frame of %d bytes exceeds %d: closing", n, p.MAX_MESSAGE_BYTES)
            out = reply_bytes(0, {"error": {"code": "bad_request",
                                            "message": f"frame of {n} bytes exceeds {p.MAX_MESSAGE_BYTES}"}})
            stdout.write(len(out).to_bytes(4, "little") + out)
            stdout.flush()
            break
        payload = _read_exact(stdin, n)
        if payload is None:
            log.error("stdin ended inside a frame of %d bytes", n)
            break
        out = handle_bytes(sim, payload)
        stdout.write(len(out).to_bytes(4, "little") + out)
        stdout.flush()
        served += 1
    return served


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fmimic sim serve", description=__doc__.split("\n")[0])
    ap.add_argument("--robot", required=True, help="robot name (a key segment)")
    ap.add_argument("--prefix", default=p.DEFAULT_PREFIX)
    ap.add_argument("--listen", action="append", default=[], help="Zenoh endpoint to listen on (repeatable)")
    ap.add_argument("--connect", action="append", default=[], help="Zenoh endpoint to connect to (repeatable)")
    ap.add_argument("--mode", default="peer", choices=["peer", "client"])
    ap.add_argument("--multicast-scouting", action="store_true")
    ap.add_argument("--noise-mm", type=float, default=5.0, help="σ of perceived object positions, every reply")
    ap.add_argument("--noise-deg", type=float, default=2.0, help="σ of perceived object rotations, every reply")
    ap.add_argument("--bias-mm", type=float, default=0.0,
                    help="length of each object's position error, drawn once per episode")
    ap.add_argument("--bias-deg", type=float, default=0.0,
                    help="angle of each object's rotation error, drawn once per episode")
    ap.add_argument("--stdio", action="store_true",
                    help="serve length-prefixed CBOR frames on stdin/stdout instead of Zenoh")
    args = ap.parse_args(argv)
    try:
        p.check_name("--robot", args.robot)
        p.Keys(args.prefix)
    except p.ProtocolError as e:
        ap.error(str(e))
    for flag, value, hi in (("--noise-mm", args.noise_mm, PERCEPTION_MAX_MM),
                            ("--noise-deg", args.noise_deg, PERCEPTION_MAX_DEG),
                            ("--bias-mm", args.bias_mm, PERCEPTION_MAX_MM),
                            ("--bias-deg", args.bias_deg, PERCEPTION_MAX_DEG)):
        if not (math.isfinite(value) and 0 <= value <= hi):
            ap.error(f"{flag} {value}: expected a number in [0, {hi:g}]")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s",
                        stream=sys.stderr)
    config = BridgeConfig(args.robot, args.prefix,
                          noise_translation_m=args.noise_mm / 1000.0, noise_rotation_rad=math.radians(args.noise_deg),
                          bias_translation_m=args.bias_mm / 1000.0, bias_rotation_rad=math.radians(args.bias_deg))
    if args.stdio:
        serve_stdio(config)
        return 0
    conf = zenoh_config(args.listen, args.connect, args.mode, args.multicast_scouting)
    try:
        serve(config, conf, ready=lambda: print(f"ready {args.robot}", flush=True))
    except KeyboardInterrupt:
        pass
    except zenoh.ZError as e:  # an endpoint taken or malformed: say which, no traceback
        endpoints = ", ".join(args.listen + args.connect) or "defaults"
        print(f"fmimic sim serve: cannot open the Zenoh session ({endpoints}): {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
