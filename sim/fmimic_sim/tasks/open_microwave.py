"""Open microwave: open the microwave's door (hinged on its left edge, control panel on the
right) by pulling its handle. Yaw from [-π/2, π/2]-style viable set facing the workspace front.

seen: a 34 × 24 × 19 cm microwave. unseen: a smaller 28 × 22 × 16 cm one with a thicker handle.
Success: the door is open by more than 50°.
"""

import numpy as np

from . import _hinged, _parts
from ._moves import Human

NAME = "open_microwave"
TEXT = "open the microwave"
VARIANTS = ("seen", "unseen")
YAWS = np.radians([-35, -20, 0, 20, 35])


def default_config() -> dict:
    return {"timestep": 0.002}


def build(scene, rng, variant, cfg):
    W, D, H, bar = (0.34, 0.24, 0.19, 0.006) if variant == "seen" else (0.28, 0.22, 0.16, 0.008)
    shade = float(rng.uniform(0.1, 0.9))
    body = [shade, shade, shade * 0.95, 1]
    door = [0.15 + 0.2 * shade, 0.15 + 0.2 * shade, 0.17 + 0.2 * shade, 1]
    xy = [float(rng.uniform(-0.12, 0.0)), float(rng.uniform(-0.08, 0.08))]
    _hinged.build(scene, rng, "microwave", "microwave_door", W, D, H, hinge_side=1, door_w=W * 0.72,
                  yaw=_parts.yaw_from(rng, YAWS), xy=xy, body_color=body, door_color=door, bar_half=bar, window=True)


def success(model, data) -> bool:
    return bool(data.joint("microwave_door_hinge").qpos[0] > np.radians(50.0))


def demonstrate(ep, rng):
    yield from _hinged.open_moves(Human(rng), ep, rng, "microwave", "microwave_door", np.radians(rng.uniform(70, 80)))
