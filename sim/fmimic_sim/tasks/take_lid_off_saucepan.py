"""Take lid off saucepan: lift the lid by its knob and put it down on the table beside the pan.

seen: a pan of inner radius 8 cm with a round knob on the lid. unseen: a wider pan (r 9.5 cm)
whose lid has a bar handle. Pan handle direction random (pointing away from the free spot).
Success: the lid lies on the table (height < 3 cm) with its centre more than the pan's radius
+ 2 cm from the pan's centre, and the gripper no longer touches it.
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, closing_yaw, down, pick

NAME = "take_lid_off_saucepan"
TEXT = "take the lid off the saucepan"
VARIANTS = ("seen", "unseen")
WALL = 0.005


def default_config() -> dict:
    return {"timestep": 0.002}


def _dims(variant):
    return (0.08, 0.07) if variant == "seen" else (0.095, 0.06)  # inner radius, height


def build(scene, rng, variant, cfg):
    pr, ph = _dims(variant)
    pts = _parts.place(rng, [pr + 0.02, pr + 0.03], gap=0.03)
    away = pts[0] - pts[1]
    hyaw = float(np.arctan2(away[1], away[0]) + rng.uniform(-0.6, 0.6))
    pname, pc = _parts.color(rng, exclude=("white",))
    pan = scene.add_object("saucepan", pos=[pts[0][0], pts[0][1], 0], quat=_parts.quat_z(hyaw))
    sub(pan, "freejoint", name="saucepan_free")
    sub(pan, "geom", name="saucepan_bottom", type="cylinder", pos=[0, 0, 0.003], size=[pr + WALL, 0.003], rgba=pc, mass=1.0)
    _parts.ring(pan, "saucepan", pr, 0.006, ph, WALL, 16, pc, mass=0.05)
    _parts.box(pan, "saucepan_handle", [pr + WALL + 0.06, 0, ph - 0.01], [0.06, 0.012, 0.006], [0.15, 0.15, 0.15, 1], mass=0.1)
    _, lc = _parts.color(rng, exclude=(pname,))
    lid = scene.add_object("lid", pos=[pts[0][0], pts[0][1], ph + 0.003], quat=_parts.quat_z(rng.uniform(-np.pi, np.pi)))
    sub(lid, "freejoint", name="lid_free")
    sub(lid, "geom", name="lid", type="cylinder", size=[pr + WALL + 0.004, 0.003], rgba=lc, mass=0.15)
    kc = [0.12, 0.12, 0.12, 1]
    if variant == "seen":
        sub(lid, "geom", name="lid_knob", type="cylinder", pos=[0, 0, 0.018], size=[0.012, 0.015], rgba=kc, mass=0.02)
    else:
        _parts.box(lid, "lid_post", [0, 0, 0.008], [0.006, 0.006, 0.005], kc, mass=0.01)
        _parts.box(lid, "lid_knob", [0, 0, 0.022], [0.03, 0.008, 0.009], kc, mass=0.02)
    sub(lid, "site", name="lid_knob_top", pos=[0, 0, 0.033 if variant == "seen" else 0.031], size=[0.003], rgba=[0, 0, 0, 0])
    sub(scene.worldbody, "site", name="lid_drop", pos=[pts[1][0], pts[1][1], 0], size=[0.003], rgba=[0, 0, 0, 0])


def success(model, data) -> bool:
    lid = data.body("lid").xpos
    pan = data.body("saucepan").xpos
    pr = _parts.cylinder_dims(model, "saucepan_bottom")[0]
    return bool(np.hypot(*(lid[:2] - pan[:2])) > pr + 0.02 and lid[2] < 0.03
                and not _parts.gripper_touches(model, data, "lid"))


def demonstrate(ep, rng):
    h = Human(rng)
    top = ep.site_pos("lid_knob_top")
    _, R = ep.body_pose("lid")
    yaw = closing_yaw(R[:2, 1], 0.0) if ep.variant == "unseen" else float(rng.uniform(-1.5, 1.5))
    grasp_z = top[2] - 0.012
    w = 0.024 if ep.variant == "seen" else 0.016
    yield from pick(h, top[:2], grasp_z, yaw, open_w=w + 0.03, close_w=w - 0.015, lift_h=0.1)
    drop = ep.site_pos("lid_drop")
    tcp, Rt = ep.tcp()
    offset = tcp - ep.body_pose("lid")[0]
    goal = np.array([drop[0], drop[1], 0.003 + 0.004]) + offset
    yield h.transit(1.3, goal + [0, 0, 0.08], label="carry")
    yield h.fine(0.7, goal, label="lower")
    yield h.fine(0.4, width=w + 0.03, label="release")
    yield h.fine(0.6, goal + [0, 0, 0.1], label="retreat")
