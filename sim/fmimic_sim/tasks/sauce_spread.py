"""Sauce spread: spread sauce over a pie with a brush, moving in a spiral from the centre out.

seen: a pie of radius 9 cm. unseen: a smaller tart (r 7 cm) with a taller crust and a different
brush. Coverage: marker points on a 1.5 cm grid within 80% of the pie's radius; the `observe`
hook marks a point covered (userdata[i] = 1) when the brush tip passes within 2.2 cm of it
while the brush head is within 6 mm of the pie top (the bristles' reach; the scripted
brush skims 2 mm above the surface).
Success: at least 85% of the markers are covered.
"""

import numpy as np

from ..mjcf import sub
from . import _parts, _tool
from ._moves import Human

NAME = "sauce_spread"
TEXT = "spread the sauce on the pie"
VARIANTS = ("seen", "unseen")
NUSERDATA = 128
SPACING = 0.015
REACH = 0.022
THRESHOLD = 0.85


def default_config() -> dict:
    return {"timestep": 0.004}


def _dims(variant):
    return (0.09, 0.012) if variant == "seen" else (0.07, 0.018)  # pie radius, half height


def build(scene, rng, variant, cfg):
    r, hh = _dims(variant)
    pts = _parts.place(rng, [r + 0.01, 0.05], gap=0.05)
    pie = scene.add_object("pie", pos=[pts[0][0], pts[0][1], 0])
    crust = _parts.rgba(np.array([0.85, 0.62, 0.3]) * rng.uniform(0.85, 1.05))
    sub(pie, "geom", name="pie", type="cylinder", pos=[0, 0, hh], size=[r, hh], rgba=crust)
    sub(pie, "site", name="pie_top", pos=[0, 0, 2 * hh], size=[0.003], rgba=[0, 0, 0, 0])
    head = (0.02, 0.014) if variant == "seen" else (0.016, 0.016)
    _tool.add_tool(scene, "brush", pts[1], float(rng.uniform(-np.pi, np.pi)), head, _parts.color(rng)[1])


def _markers(model, data):
    r = _parts.cylinder_dims(model, "pie")[0]
    local = _tool.grid_markers(0.8 * r, SPACING)
    c = data.site("pie_top").xpos
    return local + c[:2], c[2]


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
    top = ep.site_pos("pie_top")
    r = _parts.cylinder_dims(ep.model, "pie")[0]
    centre = top[:2] + rng.uniform(-0.004, 0.004, 2)
    turns = float(rng.uniform(3.0, 4.5))
    yield from _tool.spiral_moves(h, ep, rng, "brush", centre, top[2], 0.8 * r, turns, seconds=4.0 + turns)
