"""A box with a door on a vertical hinge (cabinet door, microwave), and the demonstrator move
that opens it: grasp the bar handle near the door's top free edge, then pull it along the arc
about the hinge while yawing with the door."""

from __future__ import annotations

import numpy as np

from ..control import Segment
from ..mjcf import sub
from . import _parts
from ._moves import closing_yaw, down

T = 0.01  # wall thickness


def build(scene, rng, name: str, door: str, W: float, D: float, H: float, hinge_side: int,
          door_w: float, yaw: float, xy, body_color, door_color, standoff: float = 0.04,
          bar_half: float = 0.006, window: bool = False):
    """Box (fixed) facing +x with a door over its front; hinge at y = hinge_side·W/2.

    The door opens outwards; its joint's positive direction opens it (range 0..1.9 rad).
    """
    box = scene.add_object(name, pos=[xy[0], xy[1], 0], quat=_parts.quat_z(yaw))
    _parts.box(box, f"{name}_bottom", [-D / 2, 0, T / 2], [D / 2, W / 2, T / 2], body_color)
    _parts.box(box, f"{name}_top", [-D / 2, 0, H - T / 2], [D / 2, W / 2, T / 2], body_color)
    for s in (-1, 1):
        _parts.box(box, f"{name}_side{s + 1}", [-D / 2, s * (W / 2 - T / 2), H / 2], [D / 2, T / 2, H / 2], body_color)
    _parts.box(box, f"{name}_back", [-D + T / 2, 0, H / 2], [T / 2, W / 2, H / 2], body_color)
    hy = hinge_side * W / 2
    if door_w < W - 1e-6:  # a control panel beside the door (microwave)
        pw = W - door_w
        _parts.box(box, f"{name}_panel", [0.006, -hinge_side * (W / 2 - pw / 2), H / 2], [0.006, pw / 2, H / 2],
                   [0.2, 0.2, 0.22, 1])
    d = scene.add_object(door, parent=box, pos=[0.0, hy, 0])
    sub(d, "joint", name=f"{door}_hinge", type="hinge", axis=[0, 0, hinge_side], range=[0, 1.9], damping=0.3,
        frictionloss=0.05, armature=0.01)
    yc = -hinge_side * door_w / 2  # door centre relative to the hinge
    _parts.box(d, f"{door}_panel", [0.006 + 0.001, yc, H / 2], [0.006, door_w / 2 - 0.002, H / 2 - 0.002], door_color,
               mass=0.4)
    if window:
        sub(d, "geom", name=f"{door}_window", type="box", pos=[0.0135, yc * 1.05, H / 2],
            size=[0.0005, door_w / 2 * 0.65, H / 2 * 0.6], rgba=[0.1, 0.12, 0.15, 1], contype=0, conaffinity=0, mass=0)
    hz = H - 0.02
    hx = 0.013 + standoff
    hyl = -hinge_side * (door_w - 0.07)  # handle near the free edge
    hc = [0.78, 0.78, 0.8, 1]
    _parts.box(d, f"{door}_handle", [hx, hyl, hz], [bar_half, 0.045, bar_half], hc, mass=0.02)
    for s in (-1, 1):
        _parts.box(d, f"{door}_standoff{s + 1}", [(0.013 + hx) / 2, hyl + s * 0.04, hz], [(hx - 0.013) / 2, 0.005, 0.005],
                   hc, mass=0.01)
    sub(d, "site", name=f"{door}_handle", pos=[hx, hyl, hz], size=[0.004], rgba=[0, 0, 0, 0])
    sub(d, "site", name=f"{door}_hinge_axis", pos=[0, 0, hz], size=[0.004], rgba=[0, 0, 0, 0])
    scene.exclude(name, door)


def open_moves(h, ep, rng, box: str, door: str, angle: float):
    """Grasp the handle, then pull it along the arc about the hinge by `angle` radians."""
    _, R = ep.body_pose(box)
    hinge_axis_sign = np.sign(ep.model.jnt_axis[ep.model.joint(f"{door}_hinge").id][2])
    handle = ep.site_pos(f"{door}_handle")
    pivot = ep.site_pos(f"{door}_hinge_axis")
    along = R[:, 1] * float(rng.uniform(-0.02, 0.02))
    g = handle + along
    R0 = down(closing_yaw(R[:2, 0], 0.0))
    yield h.transit(1.3, g + [0, 0, 0.1], R0, 0.03, label="approach")
    yield h.fine(0.7, g, label="descend")
    yield h.fine(0.4, width=0.0, label="close")
    r = g - pivot

    def arc(s):
        a = hinge_axis_sign * angle * (s * s * (3 - 2 * s))
        c, sn = np.cos(a), np.sin(a)
        Rz = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1.0]])
        return pivot + Rz @ r, Rz @ R0

    yield Segment(h.t(2.0), path=arc, label="pull_open")
    end, Rend = arc(1.0)
    yield h.fine(0.3, width=0.03, label="release")
    yield h.fine(0.6, end + [0, 0, 0.1], label="retreat")
