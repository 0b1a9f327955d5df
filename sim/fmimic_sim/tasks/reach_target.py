"""Reach target: bring the grasp centre to a target marker.

seen: a flat disc (r 2.5 cm) on the table. unseen: a smaller disc (r 1.8 cm) on top of a
pedestal block of random height, plus a distractor disc of another colour.
Success: the TCP is within 2 cm (horizontally) of the target centre and 0–4 cm above it.
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, down

NAME = "reach_target"
TEXT = "reach the target"
VARIANTS = ("seen", "unseen")


def default_config() -> dict:
    return {"timestep": 0.004, "tolerance_m": 0.02}


def build(scene, rng, variant, cfg):
    seen = variant == "seen"
    r = 0.025 if seen else 0.018
    h = 0.0 if seen else float(rng.uniform(0.04, 0.09))
    pts = _parts.place(rng, [0.04, 0.04])
    cname, c = _parts.color(rng)
    if not seen:
        ped = scene.add_object("pedestal", pos=[pts[0][0], pts[0][1], 0], quat=_parts.quat_z(rng.uniform(0, np.pi)))
        sub(ped, "geom", name="pedestal", type="box", pos=[0, 0, h / 2], size=[0.035, 0.035, h / 2],
            rgba=_parts.color(rng, exclude=(cname,))[1])
        _, dc = _parts.color(rng, exclude=(cname,))
        dis = scene.add_object("distractor", pos=[pts[1][0], pts[1][1], 0])
        sub(dis, "geom", name="distractor", type="cylinder", pos=[0, 0, 0.002], size=[r, 0.002], rgba=dc,
            contype=0, conaffinity=0)
    tgt = scene.add_object("target", pos=[pts[0][0], pts[0][1], h])
    sub(tgt, "geom", name="target", type="cylinder", pos=[0, 0, 0.002], size=[r, 0.002], rgba=c,
        contype=0, conaffinity=0)
    sub(tgt, "site", name="target_centre", pos=[0, 0, 0.004], size=[0.003], rgba=[0, 0, 0, 0])


def success(model, data) -> bool:
    d = data.site("gripper_tcp").xpos - data.site("target_centre").xpos
    return bool(np.hypot(d[0], d[1]) < 0.02 and 0.0 <= d[2] <= 0.04)


def demonstrate(ep, rng):
    h = Human(rng)
    t = ep.site_pos("target_centre")
    yaw = float(np.arctan2(ep.target_rot[1, 0], ep.target_rot[0, 0])) + h.jitter(0.5)
    yield h.transit(1.5, t + [0, 0, 0.08], down(yaw), label="approach")
    yield h.fine(0.8, t + [h.jitter(0.005), h.jitter(0.005), 0.02 + h.jitter(0.005)], label="reach")
    yield h.fine(0.5, label="hold")
