"""Scene pieces shared by tasks: colours, placement, and objects built from convex pieces."""

from __future__ import annotations

import numpy as np

from ..mjcf import Scene, rgba, sub

PALETTE = {
    "red": (0.85, 0.15, 0.12), "green": (0.2, 0.7, 0.25), "blue": (0.15, 0.3, 0.85),
    "yellow": (0.95, 0.8, 0.15), "orange": (0.95, 0.5, 0.1), "purple": (0.55, 0.25, 0.7),
    "cyan": (0.1, 0.75, 0.8), "white": (0.92, 0.92, 0.9), "pink": (0.95, 0.5, 0.65),
    "brown": (0.5, 0.32, 0.2), "grey": (0.55, 0.55, 0.58),
}

# Workspace on the table (x towards the camera, y to the left of the camera view), metres.
WORKSPACE_X = (-0.2, 0.2)
WORKSPACE_Y = (-0.25, 0.25)


def color(rng: np.random.Generator, exclude: tuple[str, ...] = ()) -> tuple[str, list[float]]:
    """A random palette colour with a little brightness jitter: (name, rgba)."""
    names = [n for n in PALETTE if n not in exclude]
    name = names[int(rng.integers(len(names)))]
    c = np.clip(np.array(PALETTE[name]) * rng.uniform(0.85, 1.1), 0, 1)
    return name, rgba(c)


def place(rng: np.random.Generator, radii: list[float], gap: float = 0.03,
          x=WORKSPACE_X, y=WORKSPACE_Y, tries: int = 2000) -> list[np.ndarray]:
    """Non-overlapping xy positions for discs of the given radii inside the region."""
    for _ in range(tries):
        out: list[np.ndarray] = []
        for r in radii:
            for _ in range(200):
                p = np.array([rng.uniform(x[0] + r, x[1] - r), rng.uniform(y[0] + r, y[1] - r)])
                if all(np.linalg.norm(p - q) >= r + rq + gap for q, rq in zip(out, radii)):
                    out.append(p)
                    break
            else:
                break
        if len(out) == len(radii):
            return out
    raise RuntimeError(f"cannot place discs of radii {radii} in x {x}, y {y}")


def yaw_from(rng: np.random.Generator, angles) -> float:
    """One of a set of viable yaw angles (radians)."""
    return float(angles[int(rng.integers(len(angles)))])


def quat_z(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def ring(parent, name: str, radius: float, z0: float, z1: float, wall: float, n: int, c,
         mass: float | None = None, **geom) -> None:
    """A cylindrical wall (inner radius `radius`) made of n boxes, from z0 to z1."""
    half_len = (radius + wall) * np.tan(np.pi / n) * 1.02
    for i in range(n):
        a = 2 * np.pi * i / n
        r = radius + wall / 2
        sub(parent, "geom", name=f"{name}_wall{i}", type="box",
            pos=[r * np.cos(a), r * np.sin(a), (z0 + z1) / 2], quat=quat_z(a),
            size=[wall / 2, half_len, (z1 - z0) / 2], rgba=c, mass=mass, **geom)


def cup(scene: Scene, name: str, xy, yaw: float, radius: float, height: float, c,
        wall: float = 0.004, n: int = 12, handle: bool = False, mass: float = 0.12, free: bool = True):
    """An open cup: bottom disc + a ring of wall boxes (+ optional handle), origin at the bottom."""
    body = scene.add_object(name, pos=[xy[0], xy[1], 0.0], quat=quat_z(yaw))
    if free:
        sub(body, "freejoint", name=f"{name}_free")
    n_pieces = n + 1 + (2 if handle else 0)
    m = mass / n_pieces
    sub(body, "geom", name=f"{name}_bottom", type="cylinder", pos=[0, 0, 0.003],
        size=[radius + wall, 0.003], rgba=c, mass=m)
    ring(body, name, radius, 0.006, height, wall, n, c, mass=m)
    if handle:
        sub(body, "geom", name=f"{name}_handle_bar", type="box",
            pos=[radius + wall + 0.022, 0, height * 0.55], size=[0.004, 0.006, height * 0.28], rgba=c, mass=m)
        sub(body, "geom", name=f"{name}_handle_arm", type="box",
            pos=[radius + wall + 0.011, 0, height * 0.55], size=[0.011, 0.006, 0.004], rgba=c, mass=m)
    sub(body, "site", name=f"{name}_top", pos=[0, 0, height], size=[0.004], rgba=[0, 0, 0, 0])
    return body


def gripper_touches(model, data, body: str) -> bool:
    """Whether any gripper geom is in contact with the named body."""
    b = model.body(body).id
    g = model.body("gripper").id
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        for x, y in ((b1, b2), (b2, b1)):
            if x == b and model.body_rootid[y] == g:
                return True
    return False


def box(parent, name: str, pos, half, c, **attrs):
    return sub(parent, "geom", name=name, type="box", pos=pos, size=half, rgba=c, **attrs)


def cylinder_dims(model, geom_name: str) -> tuple[float, float]:
    """(radius, half height) of a geom built as a cylinder, whether it stayed a cylinder or was
    compiled as its convex prism (`Scene._cylinders_to_prisms`). MuJoCo stores mesh vertices in
    the mesh's inertial frame, so the prism's axis is found as the one along which every vertex
    sits at ±half height."""
    import mujoco

    g = model.geom(geom_name).id
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return float(model.geom_size[g][0]), float(model.geom_size[g][1])
    mesh = model.geom_dataid[g]
    adr, n = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    v = np.asarray(model.mesh_vert[adr : adr + n], dtype=float)
    for k in range(3):
        a = np.abs(v[:, k])
        if a.max() - a.min() < 1e-6 * max(a.max(), 1e-9):
            others = np.delete(v, k, axis=1)
            return float(np.linalg.norm(others, axis=1).max()), float(a.max())
    raise ValueError(f"geom {geom_name!r} is neither a cylinder nor a cylinder's prism")
