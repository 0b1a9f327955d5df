"""Pour cup to cup: pick up the cup holding the beads and pour them into the other cup.

seen: a source cup (inner r 2.5 cm, h 8 cm) holding 10 beads (spheres r 6 mm) and a target
cup (inner r 4.5 cm, h 6.5 cm). unseen: a taller, narrower source (r 2.3 cm, h 10 cm) with 12
beads and a wider, lower target (r 5.5 cm, h 5.5 cm), further apart. Cups are a bottom disc
and a ring of wall boxes (`_parts.cup`); both stand free on the table. Beads are smooth (condim 1:
frictionless against each other, the cups' friction against the cups), which keeps them cheap.
Success: at least 70% of the beads lie inside the target cup (within its inner radius,
between its bottom and its rim) and the target cup is upright.
Demonstrator: a side grasp (approach tilted 14–22° down, closing axis horizontal), lift, carry
the lip just inside the target's near wall with the cup's bottom above its rim, then tilt about
the approach's horizontal direction through the lip (the pads lock that rotation): quickly to
70–80°, slowly on to 105–125° so the beads trickle out, drain, tilt back.
"""

import numpy as np

from ..control import Segment
from ..mjcf import sub
from ..spatial import axis_angle
from . import _parts
from ._moves import Human

NAME = "pour_cup_to_cup"
TEXT = "pour the beads into the other cup"
VARIANTS = ("seen", "unseen")
THRESHOLD = 0.7
WALL = 0.004
BEAD_R = 0.006


def default_config() -> dict:
    return {"timestep": 0.004}


def _dims(variant):
    # source (inner r, h), beads, target (inner r, h), gap between the cups
    if variant == "seen":
        return (0.025, 0.08), 10, (0.045, 0.065), 0.06
    return (0.023, 0.10), 12, (0.055, 0.055), 0.09


def _bead_slots(r_in: float, n: int) -> np.ndarray:
    """Bead centres in the source cup's frame: hexagonal layers of 7 (centre + ring)."""
    ring = min(2.15 * BEAD_R, r_in - BEAD_R - 0.001)
    layer = [(0.0, 0.0)] + [(ring * np.cos(a), ring * np.sin(a)) for a in np.arange(6) * np.pi / 3]
    out = []
    for k in range(int(np.ceil(n / 7))):
        z = 0.006 + BEAD_R + 0.001 + k * 2.05 * BEAD_R
        rot = (k % 2) * np.pi / 6
        for x, y in layer:
            c, s = np.cos(rot), np.sin(rot)
            out.append((c * x - s * y, s * x + c * y, z))
    return np.array(out[:n])


def build(scene, rng, variant, cfg):
    (rs, hs), n, (rt, ht), gap = _dims(variant)
    pts = _parts.place(rng, [rs + WALL, rt + WALL], gap=gap)
    sname, sc = _parts.color(rng, exclude=("white",))
    tname, tc = _parts.color(rng, exclude=("white", sname))
    _parts.cup(scene, "source_cup", pts[0], float(rng.uniform(-np.pi, np.pi)), rs, hs, sc, wall=WALL, n=12,
               mass=0.1)
    _parts.cup(scene, "target_cup", pts[1], float(rng.uniform(-np.pi, np.pi)), rt, ht, tc, wall=WALL, n=16,
               mass=0.4)
    bead_c = _parts.rgba(np.array(_parts.PALETTE["white"]) * rng.uniform(0.9, 1.05))
    for i, (x, y, z) in enumerate(_bead_slots(rs, n)):
        j = rng.uniform(-0.0008, 0.0008, 2)
        b = scene.add_object(f"bead{i}", pos=[pts[0][0] + x + j[0], pts[0][1] + y + j[1], z])
        sub(b, "freejoint", name=f"bead{i}_free")
        sub(b, "geom", name=f"bead{i}", type="sphere", size=[BEAD_R], rgba=bead_c, mass=0.0015,
            condim=1, friction=[0.5, 0.005, 0.0001])


def _beads(model) -> list[int]:
    return [b for b in range(model.nbody) if model.body(b).name.startswith("bead")]


def inside(model, data) -> np.ndarray:
    """Per bead: inside the target cup (inner radius, bottom to rim)."""
    b = model.body("target_cup").id
    p, R = data.xpos[b], data.xmat[b].reshape(3, 3)
    h = (data.site("target_cup_top").xpos - p) @ R[:, 2]
    r_in = _parts.cylinder_dims(model, "target_cup_bottom")[0] - WALL
    loc = (data.xpos[_beads(model)] - p) @ R
    return (np.hypot(loc[:, 0], loc[:, 1]) < r_in) & (loc[:, 2] > 0) & (loc[:, 2] < h)


def success(model, data) -> bool:
    up = data.xmat[model.body("target_cup").id].reshape(3, 3)[2, 2]
    return bool(up > np.cos(np.radians(20)) and np.mean(inside(model, data)) >= THRESHOLD)


# --- demonstrator ---------------------------------------------------------------------------------

def _rot(d, y):
    """TCP rotation with approach (z) d and closing axis (y) y."""
    z = d / np.linalg.norm(d)
    y = y - z * (y @ z)
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def demonstrate(ep, rng):
    h = Human(rng, noise_m=0.004)
    src, _ = ep.body_pose("source_cup")
    tgt, _ = ep.body_pose("target_cup")
    m = ep.model
    r_out = _parts.cylinder_dims(m, "source_cup_bottom")[0]
    h_src = ep.site_pos("source_cup_top")[2] - src[2]
    rt_out = _parts.cylinder_dims(m, "target_cup_bottom")[0]
    h_tgt = ep.site_pos("target_cup_top")[2] - tgt[2]
    g = (tgt - src)[:2] / np.linalg.norm((tgt - src)[:2])
    # Approach from the side, roughly across the line to the target, tilted down a little: the
    # pads then lock tilting about the approach's horizontal direction, the pouring axis.
    side = 1.0 if rng.random() < 0.5 else -1.0
    a_h = np.array([-g[1], g[0]]) * side
    c, s = np.cos(h.jitter(0.35)), np.sin(h.jitter(0.35))
    a_h = np.array([c * a_h[0] - s * a_h[1], s * a_h[0] + c * a_h[1]])
    phi = np.radians(float(rng.uniform(14, 22)))
    d = np.array([a_h[0] * np.cos(phi), a_h[1] * np.cos(phi), -np.sin(phi)])
    y = np.array([-a_h[1], a_h[0], 0.0])
    if y[:2] @ g < 0:
        y = -y  # the lip (the rim on the +y side) faces the target
    R = _rot(d, y)
    grasp = np.array([src[0], src[1], src[2] + h_src - 0.046]) - np.append(a_h, 0) * 0.006
    open_w = min(2 * r_out + 0.02, 0.08)
    yield h.transit(1.2, grasp - 0.09 * d + [0, 0, 0.03], R, open_w, label="approach")
    yield h.fine(0.5, grasp - 0.09 * d, R, open_w, label="align")
    yield h.fine(0.8, grasp, R, open_w, label="reach")
    yield h.fine(0.5, width=2 * r_out - 0.02, label="close")
    yield h.fine(0.2, label="squeeze")
    lift = grasp + [0, 0, h_tgt + 0.04]
    yield h.fine(0.8, lift, label="lift")

    def lip():
        top = ep.site_pos("source_cup_top")
        return top + y * r_out

    # Carry: the cup's bottom clear above the target's rim, its lip just inside the target's near
    # wall (the beads leave the lip rolling towards the far side); then correct once on the lip.
    rt_in = rt_out - WALL
    want = np.array([tgt[0], tgt[1], tgt[2] + h_tgt + h_src + float(rng.uniform(0.012, 0.02))])
    want[:2] -= y[:2] * (rt_in - float(rng.uniform(0.008, 0.014)))
    yield h.transit(1.3, ep.target_pos + (want - lip()), label="carry")
    yield h.fine(0.5, ep.target_pos + (want - lip()), label="adjust")
    p0, R0 = ep.target_pos.copy(), ep.target_rot.copy()
    pivot = lip()
    n = np.append(a_h, 0.0)
    if np.cross(n, [0, 0, 1]) @ y < 0:
        n = -n  # tip the cup's top towards the lip side
    start = np.radians(float(rng.uniform(70, 80)))  # quickly to where the beads start to move
    angle = np.radians(float(rng.uniform(105, 125)))  # then slowly on, so they trickle out

    def tilt(theta):
        def path(u):
            Q = axis_angle(n, theta(u))
            return pivot + Q @ (p0 - pivot), Q @ R0

        return path

    yield Segment(h.t(1.2), path=tilt(lambda u: start * u * u * (3 - 2 * u)), label="tilt")
    yield Segment(h.t(2.5), path=tilt(lambda u: start + (angle - start) * u * u * (3 - 2 * u)), label="pour")
    yield h.fine(0.8, label="drain")
    yield Segment(h.t(1.2), path=tilt(lambda u: angle * (1 - u * u * (3 - 2 * u))), label="untilt")
    yield h.fine(0.5, p0 + [0, 0, 0.03], label="raise")
