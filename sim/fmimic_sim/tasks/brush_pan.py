"""Brush pan: brush the bottom of a pan (the sauce-spread skill on a pan with a handle): a
spiral inside the pan, its radius kept clear of the wall (and so of the handle).

seen: a pan of inner radius 9 cm, walls 3.5 cm. unseen: a 10.5 cm pan with a longer handle.
Coverage: marker points on a 1.5 cm grid on the pan's bottom within (inner radius − 3 cm);
`observe` marks a point covered when the brush tip passes within 2.2 cm of it while the head is
within 6 mm of the bottom (the bristles' reach; the scripted brush skims 2 mm above it).
Success: at least 85% of the markers are covered.
"""

import numpy as np

from ..mjcf import sub
from . import _parts, _tool
from ._moves import Human

NAME = "brush_pan"
TEXT = "brush the pan"
VARIANTS = ("seen", "unseen")
NUSERDATA = 160
SPACING = 0.015
REACH = 0.022
THRESHOLD = 0.85
WALL = 0.005
BOTTOM = 0.006


def default_config() -> dict:
    return {"timestep": 0.004}


def _dims(variant):
    return (0.09, 0.035, 0.07) if variant == "seen" else (0.105, 0.035, 0.1)  # inner r, wall h, handle len


def build(scene, rng, variant, cfg):
    r, wh, hl = _dims(variant)
    pts = _parts.place(rng, [r + 0.01, 0.05], gap=0.04)
    away = pts[0] - pts[1]
    hyaw = float(np.arctan2(away[1], away[0]) + rng.uniform(-0.7, 0.7))
    _, c = _parts.color(rng, exclude=("white",))
    pan = scene.add_object("pan", pos=[pts[0][0], pts[0][1], 0], quat=_parts.quat_z(hyaw))
    sub(pan, "geom", name="pan_bottom", type="cylinder", pos=[0, 0, BOTTOM / 2], size=[r + WALL, BOTTOM / 2], rgba=c)
    _parts.ring(pan, "pan", r, BOTTOM, wh, WALL, 20, c)
    _parts.box(pan, "pan_handle", [r + WALL + hl / 2, 0, wh - 0.008], [hl / 2, 0.012, 0.006], [0.12, 0.12, 0.12, 1])
    sub(pan, "site", name="pan_floor", pos=[0, 0, BOTTOM], size=[0.003], rgba=[0, 0, 0, 0])
    head = (0.016, 0.012) if variant == "seen" else (0.014, 0.014)
    _tool.add_tool(scene, "brush", pts[1], float(rng.uniform(-np.pi, np.pi)), head, _parts.color(rng)[1])


def _markers(model, data):
    r = _parts.cylinder_dims(model, "pan_bottom")[0] - WALL
    c = data.site("pan_floor").xpos
    return _tool.grid_markers(r - 0.03, SPACING) + c[:2], c[2]


def observe(model, data):
    m, z = _markers(model, data)
    _tool.mark_covered(data, m, data.site("brush_tip").xpos, z, REACH)


def coverage(model, data) -> float:
    m, _ = _markers(model, data)
    return float(np.mean(data.userdata[: len(m)] > 0.5))


def success(model, data) -> bool:
    return coverage(model, data) >= THRESHOLD


def demonstrate(ep, rng):
    h = Human(rng, noise_m=0.004)
    yield from _tool.pick_tool(h, ep, "brush", rng)
    floor = ep.site_pos("pan_floor")
    r = _parts.cylinder_dims(ep.model, "pan_bottom")[0] - WALL
    centre = floor[:2] + rng.uniform(-0.003, 0.003, 2)
    turns = float(rng.uniform(3.5, 5.0))
    # Keep the head (half-diagonal ≈ 2 cm) clear of the wall.
    yield from _tool.spiral_moves(h, ep, rng, "brush", centre, floor[2], r - 0.032, turns, seconds=4.0 + turns)
