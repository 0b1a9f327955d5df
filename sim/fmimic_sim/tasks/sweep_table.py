"""Sweep table: sweep the crumbs on the table into the marked dustpan area with a brush.

Layout in a sweep frame (origin c, sweep direction u at a random yaw, lateral v): the crumbs
lie in a patch s ∈ [-depth, 0], t ∈ [-w/2, w/2]; the dustpan area (a flat, visual-only mark)
spans s ∈ [gap, gap + d], t ∈ [-w/2 - ZONE_M, w/2 + ZONE_M].
seen: 5 small cubes (half sizes 7–9 mm) in a 10 cm wide patch, a brush with a 7 cm head.
unseen: 7 flat chips (half sizes 4–11 mm) in a 13 cm patch, a 9 cm brush, a deeper
dustpan area further away.
The brush is a grip-post tool (see `_tool`) whose 12 mm head ends in a 5 mm compliant bristle
pad with its own low friction (the pad rests on the table while sweeping).
Demonstrator: grasp the post, then strokes along u in overlapping lanes (pad put down behind the
crumbs, driven `press_m` below the table top, pushed into the area, lifted), then up to three
more strokes at crumbs still short of the area. Every stroke is planned from the brush's pose
in the grasp as measured just before it, so a tilt or slip in the fingers is corrected.
Success: at least 80% of the crumbs have their centre inside the dustpan area, on the table.
"""

import numpy as np

from ..control import Segment
from ..mjcf import sub
from ..spatial import inverse, pose_matrix, rot_z
from . import _parts, _tool
from ._moves import Human

NAME = "sweep_table"
TEXT = "sweep the crumbs into the dustpan area"
VARIANTS = ("seen", "unseen")
THRESHOLD = 0.8
BRISTLE_H = 0.005
ZONE_M = 0.03  # dustpan area margin beyond the patch, each side


def default_config() -> dict:
    # press_m: the pad's target depth below the table top while sweeping (its compliance absorbs it).
    return {"timestep": 0.004, "press_m": 0.002}


def _dims(variant):
    # count, patch depth, patch width, gap, dustpan depth, brush head half (long, narrow)
    if variant == "seen":
        return 5, 0.08, 0.10, 0.03, 0.08, (0.035, 0.012)
    return 7, 0.08, 0.13, 0.045, 0.09, (0.045, 0.011)


def _brush(scene, xy, yaw, head_half, c, mass=0.08):
    """The grip-post tool of `_tool.add_tool` with a head split into a block and a bristle pad."""
    b = scene.add_object("brush", pos=[xy[0], xy[1], 0.0005], quat=_parts.quat_z(yaw))
    sub(b, "freejoint", name="brush_free")
    block_h = _tool.HEAD_H - BRISTLE_H
    _parts.box(b, "brush_head", [0, 0, BRISTLE_H + block_h / 2], [head_half[0], head_half[1], block_h / 2], c,
               mass=mass * 0.4)
    # Soft, low-friction pad (priority: its friction wins over the table's).
    _parts.box(b, "brush_bristles", [0, 0, BRISTLE_H / 2], [head_half[0] - 0.001, head_half[1], BRISTLE_H / 2],
               [0.15, 0.12, 0.1, 1], mass=mass * 0.2, priority=1, friction=[0.25, 0.005, 0.0001],
               solref=[0.012, 1], solimp=[0.9, 0.98, 0.004])
    _parts.box(b, "brush_post", [0, 0, _tool.HEAD_H + _tool.POST_HALF[2]], _tool.POST_HALF, [0.25, 0.2, 0.15, 1],
               mass=mass * 0.4)
    sub(b, "site", name="brush_tip", pos=[0, 0, 0], size=[0.003], rgba=[0, 0, 0, 0])


def build(scene, rng, variant, cfg):
    n, depth, w, gap, zd, head = _dims(variant)
    yaw = float(rng.uniform(-np.pi, np.pi))
    u = np.array([np.cos(yaw), np.sin(yaw)])
    v = np.array([-u[1], u[0]])
    s_lo, s_hi = -depth - 0.05, gap + zd  # from the stroke start behind the patch to the far edge
    half_t = w / 2 + ZONE_M
    radius = float(np.hypot((s_hi - s_lo) / 2, half_t))
    pts = _parts.place(rng, [radius, 0.05], gap=0.02)
    c = pts[0] - u * (s_lo + s_hi) / 2  # sweep-frame origin
    frame = scene.add_object("dustpan_area", pos=[c[0], c[1], 0], quat=_parts.quat_z(yaw))
    mark = _parts.rgba(np.array(_parts.PALETTE["grey"]) * rng.uniform(0.6, 0.8))
    _parts.box(frame, "dustpan_area", [gap + zd / 2, 0, 0.0005], [zd / 2, half_t, 0.0005], mark,
               contype=0, conaffinity=0)
    sub(frame, "site", name="dustpan_area", pos=[gap + zd / 2, 0, 0], size=[zd / 2, half_t, 0.001], type="box",
        rgba=[0, 0, 0, 0])
    # Crumbs: rejection-sampled in the patch, at least 2.6 cm apart.
    crumbs: list[np.ndarray] = []
    while len(crumbs) < n:
        p = np.array([rng.uniform(-depth + 0.01, -0.01), rng.uniform(-w / 2 + 0.01, w / 2 - 0.01)])
        if all(np.linalg.norm(p - q) > 0.026 for q in crumbs):
            crumbs.append(p)
    for i, (s, t) in enumerate(crumbs):
        if variant == "seen":
            half = np.full(3, rng.uniform(0.007, 0.009))
        else:  # flat chips of varied outline
            half = np.array([rng.uniform(0.006, 0.011), rng.uniform(0.005, 0.008), rng.uniform(0.004, 0.006)])
        xy = c + s * u + t * v
        body = scene.add_object(f"crumb{i}", pos=[xy[0], xy[1], half[2]], quat=_parts.quat_z(rng.uniform(0, np.pi)))
        sub(body, "freejoint", name=f"crumb{i}_free")
        _parts.box(body, f"crumb{i}", [0, 0, 0], half, _parts.color(rng, exclude=("grey",))[1], mass=0.006)
    _brush(scene, pts[1], float(rng.uniform(-np.pi, np.pi)), head, _parts.color(rng, exclude=("grey",))[1])


def _crumbs(model) -> list[int]:
    return [b for b in range(model.nbody) if model.body(b).name.startswith("crumb")]


def _zone(model, data):
    """Dustpan area: world centre, rotation, half extents (x along u, y along v)."""
    s = model.site("dustpan_area").id
    return data.site_xpos[s].copy(), data.site_xmat[s].reshape(3, 3).copy(), model.site_size[s][:2].copy()


def inside(model, data) -> np.ndarray:
    c, R, half = _zone(model, data)
    ids = _crumbs(model)
    loc = (data.xpos[ids] - c) @ R
    return (np.abs(loc[:, 0]) <= half[0]) & (np.abs(loc[:, 1]) <= half[1]) & (data.xpos[ids][:, 2] < 0.03)


def success(model, data) -> bool:
    return bool(np.mean(inside(model, data)) >= THRESHOLD)


# --- demonstrator ---------------------------------------------------------------------------------

def _tool_from_tcp(ep) -> np.ndarray:
    """The TCP in the brush's frame, measured (closes the loop on how the brush sits in the grasp)."""
    p, R = ep.body_pose("brush")
    t, Rt = ep.tcp()
    return inverse(pose_matrix(p, R)) @ pose_matrix(t, Rt)


def _tcp_for(tool_tcp, tip, yaw):
    T = pose_matrix(tip, rot_z(yaw)) @ tool_tcp
    return T[:3, 3], T[:3, :3]


def _sweep_yaw(ep, u) -> float:
    """Brush yaw whose head's narrow axis (y) is along ±u, the one nearest the brush's present yaw."""
    _, R = ep.body_pose("brush")
    now = np.arctan2(R[1, 0], R[0, 0])
    a = np.arctan2(u[1], u[0]) - np.pi / 2
    cands = [a + k * np.pi for k in range(-3, 4)]
    return float(min(cands, key=lambda x: abs(x - now)))


def _stroke(h, ep, c, u, v, t, s0, s1, yaw):
    """Put the pad down behind the crumbs at lateral offset t, push along u to s1, lift."""
    tool_tcp = _tool_from_tcp(ep)
    press = float(ep.config["press_m"])
    start = np.append(c + s0 * u + t * v, -press)
    end = np.append(c + s1 * u + (t + h.jitter(0.006)) * v, -press)
    p, R = _tcp_for(tool_tcp, start + [0, 0, 0.04], yaw)
    yield h.transit(0.9, p, R, label="carry")
    p, R = _tcp_for(tool_tcp, start + [0, 0, 0.006], yaw)
    yield h.fine(0.4, p, R, label="lower")
    p, R = _tcp_for(tool_tcp, start, yaw)
    yield h.fine(0.3, p, R, label="touch")
    bow = h.jitter(0.006)

    def path(s):
        a = s * s * (3 - 2 * s)
        tip = start + (end - start) * a
        tip[:2] += v * bow * np.sin(np.pi * s)
        return _tcp_for(tool_tcp, tip, yaw)

    yield Segment(h.t(0.25 * (s1 - s0) / 0.05 + 0.6), path=path, label="stroke")
    p, R = _tcp_for(tool_tcp, end + [0, 0, 0.05], yaw)
    yield h.fine(0.5, p, R, label="lift")


def demonstrate(ep, rng):
    h = Human(rng, noise_m=0.004)
    yield from _tool.pick_tool(h, ep, "brush", rng)
    yield h.fine(0.3, label="settle")
    zc, R, half = _zone(ep.model, ep.data)
    u, v = R[:2, 0], R[:2, 1]
    c = zc[:2] - u * half[0]  # near edge of the dustpan area, on its centre line
    head = ep.model.geom_size[ep.model.geom("brush_head").id][:2]
    yaw = _sweep_yaw(ep, u)
    end_s = half[0] * float(rng.uniform(0.7, 1.0))  # the pad's centre stops inside the area
    ids = _crumbs(ep.model)

    def crumbs_local():
        p = ep.data.xpos[ids][:, :2] - c
        return p @ u, p @ v

    s, t = crumbs_local()
    lo, hi = t.min(), t.max()
    # Lanes: as many as the head covers with overlap (a person may add one more).
    lanes = int(np.ceil((hi - lo + 0.02) / (1.5 * head[0]))) + int(rng.random() < 0.3)
    order = np.linspace(lo, hi, max(lanes, 1)) if lanes > 1 else np.array([(lo + hi) / 2])
    if rng.random() < 0.5:
        order = order[::-1]
    for lane in order:
        s0 = s.min() - 0.012 - head[1] - 0.015 + h.jitter(0.004)
        yield from _stroke(h, ep, c, u, v, float(lane + h.jitter(0.004)), s0, end_s, yaw)
    # Look again: sweep each crumb still short of the area (at most three more strokes).
    for _ in range(3):
        s, t = crumbs_local()
        left = np.flatnonzero((s < 0.0) & (np.abs(t) < half[1]))
        if len(left) == 0:
            break
        k = left[np.argmin(s[left])]
        lane = t[k] + h.jitter(0.004)
        near = left[np.abs(t[left] - lane) < head[0] - 0.01]
        s0 = s[near].min() - 0.012 - head[1] - 0.015
        yield from _stroke(h, ep, c, u, v, float(lane), s0, end_s, yaw)
    yield h.fine(0.4, label="hold")
