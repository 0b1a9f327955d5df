"""Put fruit on plate: pick a fruit and put it on a plate.

seen: an orange (sphere r 2.8 cm) and a plate (r 9 cm). unseen: a lemon-shaped capsule
(r 2 cm, length 8 cm) lying on the table and a smaller plate (r 7.5 cm), plus a distractor.
Success: the fruit rests on the plate (centre within the plate's inner radius, below the plate
top + fruit size + 1 cm) and the gripper no longer touches it.
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, closing_yaw, pick

NAME = "put_fruit_on_plate"
TEXT = "put the fruit on the plate"
VARIANTS = ("seen", "unseen")
PLATE_H = 0.008


def default_config() -> dict:
    return {"timestep": 0.002}


def _dims(variant):
    # plate radius, fruit radius, capsule half-length (0: sphere)
    return (0.09, 0.028, 0.0) if variant == "seen" else (0.075, 0.02, 0.04)


def build(scene, rng, variant, cfg):
    pr, fr, hl = _dims(variant)
    radii = [pr + 0.01, fr + hl + 0.01] + ([0.03] if variant == "unseen" else [])
    pts = _parts.place(rng, radii, gap=0.05)
    plate = scene.add_object("plate", pos=[pts[0][0], pts[0][1], 0])
    sub(plate, "freejoint", name="plate_free")
    pname, pc = _parts.color(rng, exclude=("orange", "yellow"))
    sub(plate, "geom", name="plate", type="cylinder", pos=[0, 0, PLATE_H / 2], size=[pr, PLATE_H / 2], rgba=pc, mass=0.4)
    _parts.ring(plate, "plate_rim", pr - 0.006, PLATE_H, PLATE_H + 0.008, 0.006, 16, pc, mass=0.01)
    fruit_color = _parts.PALETTE["orange" if variant == "seen" else "yellow"]
    c = _parts.rgba(np.clip(np.array(fruit_color) * rng.uniform(0.85, 1.05), 0, 1))
    yaw = float(rng.uniform(-np.pi, np.pi))
    fruit = scene.add_object("fruit", pos=[pts[1][0], pts[1][1], fr], quat=_parts.quat_z(yaw))
    sub(fruit, "freejoint", name="fruit_free")
    if hl == 0:
        sub(fruit, "geom", name="fruit", type="sphere", size=[fr], rgba=c, mass=0.1, condim=6,
            friction=[1.0, 0.01, 0.001])
    else:
        sub(fruit, "geom", name="fruit", type="capsule", size=[fr, hl], quat=[0.7071068, 0, 0.7071068, 0],
            rgba=c, mass=0.1, condim=6, friction=[1.0, 0.01, 0.001])
    if variant == "unseen":
        d = scene.add_object("distractor", pos=[pts[2][0], pts[2][1], 0.025])
        sub(d, "freejoint", name="distractor_free")
        sub(d, "geom", name="distractor", type="cylinder", size=[0.025, 0.025], rgba=_parts.color(rng)[1], mass=0.1)


def success(model, data) -> bool:
    f = data.body("fruit").xpos
    p = data.body("plate").xpos
    fr = model.geom_size[model.geom("fruit").id][0]
    pr = _parts.cylinder_dims(model, "plate")[0]
    inside = np.hypot(*(f[:2] - p[:2])) < pr - 0.01
    resting = f[2] < p[2] + PLATE_H + 2 * fr + 0.01
    return bool(inside and resting and not _parts.gripper_touches(model, data, "fruit"))


def demonstrate(ep, rng):
    h = Human(rng)
    pr, fr, hl = _dims(ep.variant)
    p, R = ep.body_pose("fruit")
    if hl > 0:
        # The capsule lies along its body x axis: close across it, along a random spot of it.
        yaw = closing_yaw(np.array([-R[1, 0], R[0, 0]]), 0.0)
        p = p + R[:, 0] * float(rng.uniform(-0.4, 0.4)) * hl
    else:
        yaw = float(rng.uniform(-np.pi / 2, np.pi / 2))
    grasp_z = fr + float(rng.uniform(-0.004, 0.004))
    yield from pick(h, p[:2], grasp_z, yaw, open_w=2 * fr + 0.03, close_w=2 * fr - 0.02, lift_h=0.12)
    plate = ep.body_pose("plate")[0]
    tcp, _ = ep.tcp()
    offset = tcp - ep.body_pose("fruit")[0]
    spot = plate[:2] + rng.uniform(-1, 1, 2) * (pr - fr - hl - 0.02) * 0.35
    goal = np.array([spot[0], spot[1], plate[2] + PLATE_H + fr + 0.004]) + offset
    yield h.transit(1.2, goal + [0, 0, 0.06], label="carry")
    yield h.fine(0.6, goal, label="lower")
    yield h.fine(0.4, width=2 * fr + 0.03, label="release")
    yield h.fine(0.6, goal + [0, 0, 0.1], label="retreat")
