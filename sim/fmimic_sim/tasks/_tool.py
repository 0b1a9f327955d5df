"""Hand tools with a vertical grip post (spreading brush, pan brush, table brush), coverage
bookkeeping for trajectory tasks, and the spiral move."""

from __future__ import annotations

import numpy as np

from ..control import Segment
from ..mjcf import sub
from . import _parts
from ._moves import closing_yaw, down, pick

POST_HALF = (0.008, 0.008, 0.04)
HEAD_H = 0.012


def add_tool(scene, name: str, xy, yaw: float, head_half_xy, c, mass: float = 0.08):
    """A tool standing on its head: head box (bottom at the body origin) + grip post above it."""
    b = scene.add_object(name, pos=[xy[0], xy[1], 0.0005], quat=_parts.quat_z(yaw))
    sub(b, "freejoint", name=f"{name}_free")
    _parts.box(b, f"{name}_head", [0, 0, HEAD_H / 2], [head_half_xy[0], head_half_xy[1], HEAD_H / 2], c,
               mass=mass * 0.6, friction=[0.1, 0.005, 0.0001])
    _parts.box(b, f"{name}_post", [0, 0, HEAD_H + POST_HALF[2]], POST_HALF, [0.25, 0.2, 0.15, 1], mass=mass * 0.4)
    sub(b, "site", name=f"{name}_tip", pos=[0, 0, 0], size=[0.003], rgba=[0, 0, 0, 0])
    return b


def pick_tool(h, ep, name: str, rng):
    """Grasps the post; the head's long axis ends up along the gripper's x."""
    p, R = ep.body_pose(name)
    yaw = closing_yaw(R[:2, 1], 0.0)
    # The palm (3.5 cm above the TCP) must clear the post top: grasp 2.6–3.2 cm below it.
    grasp_z = HEAD_H + 2 * POST_HALF[2] - float(rng.uniform(0.026, 0.032))
    yield from pick(h, p[:2], grasp_z, yaw, open_w=0.046, close_w=0.0, lift_h=0.1)


def tip_offset(ep, name: str) -> np.ndarray:
    """TCP minus tool tip, world frame (the tool hangs below the grasp)."""
    return ep.tcp()[0] - ep.site_pos(f"{name}_tip")


def spiral(centre, r_max: float, turns: float, z: float, R, phase: float, offset: np.ndarray, r0: float = 0.0):
    """Archimedean spiral s ∈ [0, 1] from r0 to r_max at tip height z; returns a path for Segment."""

    def path(s):
        r = r0 + (r_max - r0) * s
        a = phase + 2 * np.pi * turns * s
        tip = np.array([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), z])
        return tip + offset, R

    return path


def grid_markers(radius: float, spacing: float) -> np.ndarray:
    """Marker points (x, y) on a square grid inside a disc of the given radius."""
    n = int(np.floor(radius / spacing))
    g = np.arange(-n, n + 1) * spacing
    X, Y = np.meshgrid(g, g)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    return pts[np.hypot(pts[:, 0], pts[:, 1]) <= radius]


def mark_covered(data, markers_world: np.ndarray, tip: np.ndarray, surface_z: float, reach: float,
                 height: float = 0.006) -> None:
    """Sets userdata[i] = 1 for markers within `reach` of the tip while it touches the surface."""
    if tip[2] > surface_z + height:
        return
    d = np.hypot(markers_world[:, 0] - tip[0], markers_world[:, 1] - tip[1])
    data.userdata[: len(markers_world)][d < reach] = 1.0


def spiral_moves(h, ep, rng, tool: str, centre, surface_z: float, r_max: float, turns: float, seconds: float):
    off = tip_offset(ep, tool)
    _, Rt = ep.tcp()
    phase = float(rng.uniform(0, 2 * np.pi))
    start = np.array([centre[0], centre[1], surface_z]) + off
    yield h.transit(1.3, start + [0, 0, 0.05], label="carry")
    yield h.fine(0.5, start + [0, 0, 0.002], label="touch")
    yield Segment(h.t(seconds), path=spiral(centre, r_max, turns, surface_z + 0.002, Rt, phase, off), label="spiral")
    end = ep.target_pos
    yield h.fine(0.5, end + [0, 0, 0.06], label="lift")
