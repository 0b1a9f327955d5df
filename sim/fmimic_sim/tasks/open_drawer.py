"""Open drawer: grasp the drawer's bar handle and pull the drawer out.

The cabinet (fixed) faces +x of its frame, yawed from a set of viable angles towards the
camera; the drawer slides along the cabinet's x on a prismatic joint (range 16 cm).
seen: a 24 cm wide, 12 cm tall cabinet with a thin bar handle. unseen: a 30 cm wide, 15 cm tall
cabinet with a thicker, wider-standing handle.
Success: the drawer is open by more than 10 cm.
"""

import numpy as np

from ..mjcf import sub
from . import _parts
from ._moves import Human, closing_yaw, down

NAME = "open_drawer"
TEXT = "open the drawer"
VARIANTS = ("seen", "unseen")
YAWS = np.radians([-30, -20, -10, 0, 10, 20, 30])
TRAVEL = 0.16


def default_config() -> dict:
    return {"timestep": 0.002}


def _dims(variant):
    # depth, width, height, handle standoff, handle half-thickness
    return (0.2, 0.24, 0.12, 0.04, 0.006) if variant == "seen" else (0.22, 0.30, 0.15, 0.045, 0.008)


def build(scene, rng, variant, cfg):
    D, W, H, standoff, ht = _dims(variant)
    x = float(rng.uniform(-0.12, 0.0))
    y = float(rng.uniform(-0.12, 0.12))
    yaw = _parts.yaw_from(rng, YAWS)
    cname, cc = _parts.color(rng)
    _, dc = _parts.color(rng, exclude=(cname,))
    t = 0.01
    cab = scene.add_object("cabinet", pos=[x, y, 0], quat=_parts.quat_z(yaw))
    _parts.box(cab, "cabinet_bottom", [-D / 2, 0, t / 2], [D / 2, W / 2, t / 2], cc)
    for s in (-1, 1):
        _parts.box(cab, f"cabinet_side{s + 1}", [-D / 2, s * (W / 2 - t / 2), H / 2], [D / 2, t / 2, H / 2], cc)
    _parts.box(cab, "cabinet_back", [-D + t / 2, 0, H / 2], [t / 2, W / 2, H / 2], cc)
    dr = scene.add_object("drawer", parent=cab, pos=[0, 0, t])
    sub(dr, "joint", name="drawer_slide", type="slide", axis=[1, 0, 0], range=[0, TRAVEL], damping=4,
        frictionloss=0.5, armature=0.05)
    iw = W / 2 - t - 0.004
    dh = H - t - 0.02
    _parts.box(dr, "drawer_front", [0.006, 0, (H - t) / 2], [0.006, W / 2 - 0.002, (H - t) / 2 - 0.001], dc, mass=0.2)
    _parts.box(dr, "drawer_bottom", [-(D - 0.03) / 2, 0, 0.004], [(D - 0.03) / 2, iw, 0.004], dc, mass=0.1)
    for s in (-1, 1):
        _parts.box(dr, f"drawer_side{s + 1}", [-(D - 0.03) / 2, s * (iw - 0.004), dh / 2], [(D - 0.03) / 2, 0.004, dh / 2],
                   dc, mass=0.05)
    _parts.box(dr, "drawer_back", [-(D - 0.03), 0, dh / 2], [0.004, iw, dh / 2], dc, mass=0.05)
    hz = H - t - 0.015
    hx = 0.012 + standoff
    hc = [0.75, 0.75, 0.78, 1]
    _parts.box(dr, "drawer_handle", [hx, 0, hz], [ht, 0.055, ht], hc, mass=0.02)
    for s in (-1, 1):
        _parts.box(dr, f"drawer_standoff{s + 1}", [(0.012 + hx) / 2, s * 0.05, hz], [(hx - 0.012) / 2, 0.005, 0.005],
                   hc, mass=0.01)
    sub(dr, "site", name="drawer_handle", pos=[hx, 0, hz], size=[0.004], rgba=[0, 0, 0, 0])
    scene.exclude("cabinet", "drawer")


def success(model, data) -> bool:
    return bool(data.joint("drawer_slide").qpos[0] > 0.10)


def demonstrate(ep, rng):
    h = Human(rng)
    _, R = ep.body_pose("cabinet")
    out = R[:, 0]
    handle = ep.site_pos("drawer_handle")
    along = R[:, 1] * float(rng.uniform(-0.025, 0.025))  # grasp location along the bar
    g = handle + along
    Rg = down(closing_yaw(out[:2], 0.0))
    yield h.transit(1.3, g + [0, 0, 0.1], Rg, 0.03, label="approach")
    yield h.fine(0.7, g, label="descend")
    yield h.fine(0.4, width=0.0, label="close")
    pull = float(rng.uniform(0.13, 0.15))
    yield h.fine(1.4, g + out * pull, label="pull")
    yield h.fine(0.3, width=0.03, label="release")
    yield h.fine(0.6, g + out * pull + [0, 0, 0.1], label="retreat")
