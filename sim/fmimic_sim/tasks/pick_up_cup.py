"""Pick up cup: grasp a cup around its wall and lift it.

seen: a cup (r 3.0 cm, h 9 cm). unseen: a taller, narrower mug (r 2.5 cm, h 11 cm) with a
handle, next to a distractor block. Cups stand upright at random positions and yaws.
Success: the cup's bottom is more than 5 cm above the table and the cup is upright (tilt < 30°).
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, closing_yaw, pick

NAME = "pick_up_cup"
TEXT = "pick up the cup"
VARIANTS = ("seen", "unseen")


def default_config() -> dict:
    return {"timestep": 0.002}


def build(scene, rng, variant, cfg):
    seen = variant == "seen"
    radius, height = (0.030, 0.09) if seen else (0.025, 0.11)
    pts = _parts.place(rng, [radius + 0.05, 0.05])
    _, c = _parts.color(rng)
    yaw = float(rng.uniform(-np.pi, np.pi))
    _parts.cup(scene, "cup", pts[0], yaw, radius, height, c, handle=not seen)
    if not seen:
        blk = scene.add_object("block", pos=[pts[1][0], pts[1][1], 0.025], quat=_parts.quat_z(rng.uniform(0, 1.5)))
        sub(blk, "freejoint", name="block_free")
        sub(blk, "geom", name="block", type="box", size=[0.025] * 3, rgba=_parts.color(rng)[1], mass=0.1)


def success(model, data) -> bool:
    b = model.body("cup").id
    up = data.xmat[b].reshape(3, 3)[:, 2]
    return bool(data.xpos[b][2] > 0.05 and up[2] > np.cos(np.radians(30)))


def demonstrate(ep, rng):
    h = Human(rng)
    pos, R = ep.body_pose("cup")
    height = ep.site_pos("cup_top")[2] - pos[2]
    radius = 0.030 if ep.variant == "seen" else 0.025
    # Close across the cup, perpendicular to the handle when there is one.
    handle_dir = R[:2, 0]
    across = np.array([-handle_dir[1], handle_dir[0]]) if ep.variant == "unseen" else rng.normal(size=2)
    yaw = closing_yaw(across / np.linalg.norm(across), 0.0)
    grasp_z = height * float(rng.uniform(0.55, 0.7))
    yield from pick(h, pos[:2], grasp_z, yaw, open_w=2 * radius + 0.018, close_w=2 * radius - 0.02,
                    lift_h=0.15)
    yield h.fine(0.5, label="hold")
