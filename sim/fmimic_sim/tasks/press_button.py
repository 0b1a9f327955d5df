"""Press button: push a spring-loaded button down with the closed fingers.

seen: a round button (r 2 cm) on a low base. unseen: a square button (1.5 cm) on a taller base,
with a second, distractor base nearby. The plunger travels 12 mm on a spring; the task's
`observe` hook latches `userdata[0]` = 1 once the plunger has gone down 8 mm (a click).
Success: the latch is set.
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, down

NAME = "press_button"
TEXT = "press the button"
VARIANTS = ("seen", "unseen")
NUSERDATA = 1
TRAVEL = 0.012
CLICK = 0.008


def default_config() -> dict:
    return {"timestep": 0.004}


def build(scene, rng, variant, cfg):
    seen = variant == "seen"
    base_h = 0.03 if seen else float(rng.uniform(0.05, 0.07))
    pts = _parts.place(rng, [0.06, 0.06])
    bname, bc = _parts.color(rng, exclude=("red",))
    _, cc = _parts.color(rng, exclude=(bname,))
    yaw = _parts.yaw_from(rng, np.linspace(-np.pi / 4, np.pi / 4, 7))
    base = scene.add_object("button_base", pos=[pts[0][0], pts[0][1], 0], quat=_parts.quat_z(yaw))
    _parts.box(base, "button_base", [0, 0, base_h / 2], [0.045, 0.045, base_h / 2], bc)
    cap = scene.add_object("button", parent=base, pos=[0, 0, base_h])
    sub(cap, "joint", name="button_press", type="slide", axis=[0, 0, 1], range=[-TRAVEL, 0],
        stiffness=300, springref=0, damping=2)
    if seen:
        sub(cap, "geom", name="button", type="cylinder", pos=[0, 0, 0.01], size=[0.02, 0.01], rgba=cc, mass=0.02)
    else:
        _parts.box(cap, "button", [0, 0, 0.01], [0.015, 0.015, 0.01], cc, mass=0.02)
        dis = scene.add_object("distractor", pos=[pts[1][0], pts[1][1], 0])
        _parts.box(dis, "distractor", [0, 0, 0.02], [0.04, 0.04, 0.02], _parts.color(rng)[1])
    scene.exclude("button_base", "button")
    sub(cap, "site", name="button_top", pos=[0, 0, 0.02], size=[0.003], rgba=[0, 0, 0, 0])


def observe(model, data):
    if data.joint("button_press").qpos[0] < -CLICK:
        data.userdata[0] = 1.0


def success(model, data) -> bool:
    return bool(data.userdata[0] > 0.5)


def demonstrate(ep, rng):
    from .. import robot

    h = Human(rng)
    top = ep.site_pos("button_top")
    yaw = float(np.arctan2(ep.target_rot[1, 0], ep.target_rot[0, 0])) + h.jitter(0.4)
    R = down(yaw)
    xy = top[:2] + rng.uniform(-0.004, 0.004, 2)
    # Fingertips lie FINGER_TIP past the TCP: aim them 4 mm below the click depth.
    press_z = top[2] + robot.FINGER_TIP - CLICK - 0.004
    yield h.transit(1.3, [xy[0], xy[1], top[2] + 0.08], R, 0.0, label="approach")
    yield h.fine(0.6, [xy[0], xy[1], top[2] - robot.FINGER_TIP + 0.01], label="descend")
    yield h.fine(0.5, [xy[0], xy[1], press_z], label="press")
    yield h.fine(0.3, label="hold")
    yield h.fine(0.6, [xy[0], xy[1], top[2] + 0.08], label="release")
