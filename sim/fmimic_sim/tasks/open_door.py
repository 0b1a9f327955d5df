"""Open door: open a cabinet door (hinged on its right edge) by pulling its handle.

seen: a 26 cm wide, 22 cm tall cabinet. unseen: a 32 cm wide, 26 cm tall cabinet with a thicker
handle standing further off the door. Cabinet yaw from a set of viable angles facing the camera.
Success: the door is open by more than 45°.
"""

import numpy as np

from . import _hinged, _parts
from ._moves import Human

NAME = "open_door"
TEXT = "open the door"
VARIANTS = ("seen", "unseen")
YAWS = np.radians([-30, -15, 0, 15, 30])


def default_config() -> dict:
    return {"timestep": 0.002}


def build(scene, rng, variant, cfg):
    W, D, H, standoff, bar = (0.26, 0.2, 0.22, 0.04, 0.006) if variant == "seen" else (0.32, 0.22, 0.26, 0.045, 0.008)
    cname, cc = _parts.color(rng)
    _, dc = _parts.color(rng, exclude=(cname,))
    xy = [float(rng.uniform(-0.12, 0.0)), float(rng.uniform(-0.08, 0.08))]
    _hinged.build(scene, rng, "cabinet", "door", W, D, H, hinge_side=-1, door_w=W, yaw=_parts.yaw_from(rng, YAWS),
                  xy=xy, body_color=cc, door_color=dc, standoff=standoff, bar_half=bar)


def success(model, data) -> bool:
    return bool(data.joint("door_hinge").qpos[0] > np.radians(45.0))


def demonstrate(ep, rng):
    yield from _hinged.open_moves(Human(rng), ep, rng, "cabinet", "door", np.radians(rng.uniform(65, 75)))
