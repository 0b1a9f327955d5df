"""Peg insertion: pick a shaped peg and insert it into the matching hole of a board.

Shapes (geometry2d.SHAPES): seen — rectangle, round, oval, hexagon, arch, star, square_circle;
unseen — triangle, pear, heart, pentagon, double_square, triple_prong. The shape is chosen by
the seed (config `shape` forces one). The peg is its shape's convex pieces extruded 3 cm, with
a 2 × 1.6 × 3 cm grip block on top. The board (9 × 9 × 2.5 cm, fixed) is the square minus the
hole, the peg outline grown by `clearance_m` (default 0.5 mm per side, ~1 mm in total), cut
into convex trapezoid prisms. The board's yaw comes from a set of viable angles.
Success: the peg's bottom is at least 1.5 cm below the board's top and its centre within 3 mm
of the hole's centre (only possible when it is really in the hole).
"""

import numpy as np

from .. import geometry2d as g2
from ..mjcf import sub
from . import _parts
from ._moves import Human, closing_yaw, down, pick

NAME = "peg_insertion"
TEXT = "insert the peg into the hole"
VARIANTS = ("seen", "unseen")
BOARD_HALF = 0.045
BOARD_H = 0.025
SHAFT_H = 0.03
GRIP_HALF = (0.010, 0.008, 0.015)
YAWS = np.radians([-45, -30, -15, 0, 15, 30, 45])


def default_config() -> dict:
    return {"timestep": 0.002, "clearance_m": 0.0005, "shape": ""}


def shape_for(seed_rng, variant, cfg) -> str:
    shapes = g2.SEEN_SHAPES if variant == "seen" else g2.UNSEEN_SHAPES
    if cfg["shape"]:
        if cfg["shape"] not in g2.SHAPES:
            raise ValueError(f"unknown peg shape {cfg['shape']!r}; shapes: {', '.join(g2.SHAPES)}")
        return cfg["shape"]
    return shapes[int(seed_rng.integers(len(shapes)))]


def build(scene, rng, variant, cfg):
    name = shape_for(rng, variant, cfg)
    pieces = g2.shape(name)
    pts = _parts.place(rng, [0.07, 0.04], gap=0.06)
    bname, bc = _parts.color(rng)
    _, pc = _parts.color(rng, exclude=(bname,))
    board = scene.add_object("board", pos=[pts[0][0], pts[0][1], 0], quat=_parts.quat_z(_parts.yaw_from(rng, YAWS)))
    grown = [g2.offset(p, float(cfg["clearance_m"])) for p in pieces]
    for i, t in enumerate(g2.plate_trapezoids(grown, BOARD_HALF)):
        mesh = scene.add_convex_mesh(g2.prism(t, 0.0, BOARD_H))
        sub(board, "geom", name=f"board_piece{i}", type="mesh", mesh=mesh, rgba=bc)
    sub(board, "site", name="board_hole", pos=[0, 0, BOARD_H], size=[0.003], rgba=[0, 0, 0, 0])
    peg = scene.add_object("peg", pos=[pts[1][0], pts[1][1], 0.0005], quat=_parts.quat_z(rng.uniform(-np.pi, np.pi)))
    sub(peg, "freejoint", name="peg_free")
    for i, p in enumerate(pieces):
        mesh = scene.add_convex_mesh(g2.prism(p, 0.0, SHAFT_H))
        sub(peg, "geom", name=f"peg_piece{i}", type="mesh", mesh=mesh, rgba=pc, density=600)
    _parts.box(peg, "peg_grip", [0, 0, SHAFT_H + GRIP_HALF[2]], GRIP_HALF, pc, density=600)
    sub(peg, "site", name="peg_grip", pos=[0, 0, SHAFT_H + GRIP_HALF[2]], size=[0.003], rgba=[0, 0, 0, 0])


def success(model, data) -> bool:
    peg = data.body("peg")
    hole = data.site("board_hole").xpos
    deep = peg.xpos[2] < hole[2] - 0.015
    centred = np.hypot(*(peg.xpos[:2] - hole[:2])) < 0.003
    return bool(deep and centred)


def _peg_from_tcp(ep) -> np.ndarray:
    p, R = ep.body_pose("peg")
    t, Rt = ep.tcp()
    T = np.eye(4)
    T[:3, :3] = R.T @ Rt
    T[:3, 3] = R.T @ (t - p)
    return T


def _tcp_for_peg(ep, peg_from_tcp, z_bottom: float) -> tuple[np.ndarray, np.ndarray]:
    """TCP pose that puts the peg's frame on the hole axis, bottom at z, yaw of the board."""
    hp, hR = ep.body_pose("board")
    hole = ep.site_pos("board_hole")
    pR, _ = ep.body_pose("peg")[1], None
    # Peg yaw: the board's, plus the whole turns nearest the peg's present yaw.
    pyaw = np.arctan2(pR[1, 0], pR[0, 0])
    byaw = np.arctan2(hR[1, 0], hR[0, 0])
    yaw = byaw + 2 * np.pi * np.round((pyaw - byaw) / (2 * np.pi))
    c, s = np.cos(yaw), np.sin(yaw)
    Rw = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    world_from_peg = np.eye(4)
    world_from_peg[:3, :3], world_from_peg[:3, 3] = Rw, [hole[0], hole[1], z_bottom]
    T = world_from_peg @ peg_from_tcp
    return T[:3, 3], T[:3, :3]


def demonstrate(ep, rng):
    h = Human(rng, noise_m=0.005)
    grip = ep.site_pos("peg_grip")
    _, R = ep.body_pose("peg")
    yaw = closing_yaw(R[:2, 1], 0.0)
    grasp_z = grip[2] + float(rng.uniform(-0.004, 0.004))
    yield from pick(h, grip[:2], grasp_z, yaw, open_w=2 * GRIP_HALF[1] + 0.03, close_w=2 * GRIP_HALF[1] - 0.012,
                    lift_h=0.1)
    top = ep.site_pos("board_hole")[2]
    peg_from_tcp = _peg_from_tcp(ep)
    p, Rt = _tcp_for_peg(ep, peg_from_tcp, top + 0.04)
    yield h.transit(1.4, p, Rt, label="carry")
    # Closed loop: re-measure the peg in the grasp and the residual error, twice.
    for _ in range(2):
        yield h.fine(0.4, label="settle")
        peg_from_tcp = _peg_from_tcp(ep)
        p, Rt = _tcp_for_peg(ep, peg_from_tcp, top + 0.01)
        yield h.fine(0.6, p, Rt, label="align")
    for z in (top - 0.005, top - 0.02, 0.001):
        peg_from_tcp = _peg_from_tcp(ep)
        p, Rt = _tcp_for_peg(ep, peg_from_tcp, z)
        yield h.fine(0.6, p, Rt, label="insert")
    yield h.fine(0.3, width=2 * GRIP_HALF[1] + 0.03, label="release")
    t, _ = ep.tcp()
    yield h.fine(0.6, t + [0, 0, 0.1], label="retreat")
