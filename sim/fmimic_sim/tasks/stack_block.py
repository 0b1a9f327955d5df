"""Stack block: put the small block on top of the large one.

seen: a 4 cm cube onto a 6 cm cube. unseen: a 3 × 5 × 3 cm cuboid onto a 7 cm wide, 4 cm tall
slab, with a distractor cube. Yaws from a set of viable angles, colours random.
Success: the top block rests on the base block (centre within the base's top face, height
matching within 1 cm), upright, and the gripper no longer touches it.
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, closing_yaw, down, pick

NAME = "stack_block"
TEXT = "stack the small block on the large block"
VARIANTS = ("seen", "unseen")
YAWS = np.radians([-60, -40, -20, 0, 20, 40, 60])


def default_config() -> dict:
    return {"timestep": 0.002}


def _sizes(variant):
    if variant == "seen":
        return np.array([0.02, 0.02, 0.02]), np.array([0.03, 0.03, 0.03])
    return np.array([0.015, 0.025, 0.015]), np.array([0.035, 0.035, 0.02])


def build(scene, rng, variant, cfg):
    top_half, base_half = _sizes(variant)
    radii = [0.04, 0.055] + ([0.03] if variant == "unseen" else [])
    pts = _parts.place(rng, radii, gap=0.04)
    tname, tc = _parts.color(rng)
    _, bc = _parts.color(rng, exclude=(tname,))
    for name, half, p, c in (("block", top_half, pts[0], tc), ("base_block", base_half, pts[1], bc)):
        b = scene.add_object(name, pos=[p[0], p[1], half[2]], quat=_parts.quat_z(_parts.yaw_from(rng, YAWS)))
        sub(b, "freejoint", name=f"{name}_free")
        _parts.box(b, name, [0, 0, 0], half, c, mass=0.08 if name == "block" else 0.4)
    if variant == "unseen":
        d = scene.add_object("distractor", pos=[pts[2][0], pts[2][1], 0.02], quat=_parts.quat_z(rng.uniform(0, 1)))
        sub(d, "freejoint", name="distractor_free")
        _parts.box(d, "distractor", [0, 0, 0], [0.02, 0.02, 0.02], _parts.color(rng, exclude=(tname,))[1], mass=0.1)


def success(model, data) -> bool:
    top_id, base_id = model.body("block").id, model.body("base_block").id
    th = model.geom_size[model.geom("block").id]
    bh = model.geom_size[model.geom("base_block").id]
    d_world = data.xpos[top_id] - data.xpos[base_id]
    Rb = data.xmat[base_id].reshape(3, 3)
    d = Rb.T @ d_world
    on_face = abs(d[0]) < bh[0] and abs(d[1]) < bh[1]
    height_ok = abs(d[2] - (bh[2] + th[2])) < 0.01
    upright = data.xmat[top_id].reshape(3, 3)[2, 2] > 0.95
    return bool(on_face and height_ok and upright and not _parts.gripper_touches(model, data, "block"))


def demonstrate(ep, rng):
    h = Human(rng)
    top_half, base_half = _sizes(ep.variant)
    p, R = ep.body_pose("block")
    # Close across the block's narrower horizontal side.
    axis = R[:2, 0] if top_half[0] <= top_half[1] else R[:2, 1]
    yaw = closing_yaw(axis, 0.0)
    w = 2 * min(top_half[0], top_half[1])
    grasp_z = p[2] + top_half[2] * float(rng.uniform(-0.2, 0.4))
    yield from pick(h, p[:2], grasp_z, yaw, open_w=w + 0.03, close_w=w - 0.015, lift_h=0.1 + base_half[2] * 2)
    bp, bR = ep.body_pose("base_block")
    # The block's centre sits grasp_dz below/above the TCP; keep that offset when placing.
    tcp, _ = ep.tcp()
    bz = ep.body_pose("block")[0]
    offset = tcp - bz
    goal = bp + [0, 0, base_half[2] + top_half[2] + 0.003] + offset
    goal[:2] = bp[:2] + offset[:2] + rng.uniform(-0.004, 0.004, 2)
    yield h.transit(1.2, goal + [0, 0, 0.06], label="carry")
    yield h.fine(0.7, goal, label="lower")
    yield h.fine(0.4, width=w + 0.03, label="release")
    yield h.fine(0.6, goal + [0, 0, 0.1], label="retreat")
