"""Planar shapes as unions of convex polygons, and convex decompositions for extrusion.

A peg is the union of its convex pieces, each extruded into a convex prism. A hole plate is
the square [-S, S]² minus the (clearance-offset) peg: `plate_trapezoids` slices it into
vertical strips at every vertex and edge-crossing abscissa of the pieces; inside a strip every
piece boundary is a straight line, so the free space between them is a union of convex
trapezoids, each extruded into a convex prism (MJX collides only convex meshes).
"""

from __future__ import annotations

import numpy as np

Polygon = np.ndarray  # (n, 2), counter-clockwise, convex


def regular(n: int, r: float, phase: float = 0.0, centre=(0.0, 0.0)) -> Polygon:
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.column_stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)])


def ellipse(rx: float, ry: float, n: int = 24, centre=(0.0, 0.0)) -> Polygon:
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([centre[0] + rx * np.cos(a), centre[1] + ry * np.sin(a)])


def rect(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def is_convex_ccw(p: Polygon) -> bool:
    d = np.roll(p, -1, axis=0) - p
    cross = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    return bool(np.all(cross > -1e-12))


def offset(p: Polygon, c: float) -> Polygon:
    """Convex polygon grown by c: every edge pushed outward by c (mitred corners)."""
    n = len(p)
    lines = []
    for i in range(n):
        a, b = p[i], p[(i + 1) % n]
        d = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([d[1], -d[0]])  # outward for a CCW polygon
        lines.append((a + nrm * c, d))
    out = []
    for i in range(n):
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        A = np.column_stack([d1, -d2])
        t = np.linalg.solve(A, p2 - p1)
        out.append(p1 + d1 * t[0])
    return np.array(out)


def _span_at(p: Polygon, x: float) -> tuple[float, float] | None:
    """(y_low, y_high) where the vertical line at x crosses convex polygon p, or None."""
    ys = []
    n = len(p)
    for i in range(n):
        a, b = p[i], p[(i + 1) % n]
        if (a[0] - x) * (b[0] - x) <= 0 and a[0] != b[0]:
            t = (x - a[0]) / (b[0] - a[0])
            ys.append(a[1] + t * (b[1] - a[1]))
    if len(ys) < 2:
        return None
    return min(ys), max(ys)


def _crossings(pieces: list[Polygon]) -> list[float]:
    xs = []
    edges = [(p[i], p[(i + 1) % len(p)], k) for k, p in enumerate(pieces) for i in range(len(p))]
    for i in range(len(edges)):
        a, b, ka = edges[i]
        for j in range(i + 1, len(edges)):
            c, d, kb = edges[j]
            if ka == kb:
                continue
            A = np.column_stack([b - a, c - d])
            if abs(np.linalg.det(A)) < 1e-14:
                continue
            s, t = np.linalg.solve(A, c - a)
            if 0 <= s <= 1 and 0 <= t <= 1:
                xs.append(float(a[0] + s * (b[0] - a[0])))
    return xs


def plate_trapezoids(pieces: list[Polygon], half: float, min_size: float = 2e-4) -> list[Polygon]:
    """Convex pieces of the square [-half, half]² minus the union of convex `pieces`."""
    xs = [-half, half] + [float(v[0]) for p in pieces for v in p] + _crossings(pieces)
    xs = sorted(x for x in xs if -half <= x <= half)
    cuts = [xs[0]]
    for x in xs[1:]:
        if x - cuts[-1] > min_size:
            cuts.append(x)
    cuts[-1] = half
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        eps = (b - a) * 1e-3
        spans = []
        for p in pieces:
            # Inside the strip each boundary is linear in x: fit it from two samples.
            xs_s = [a + eps, (a + b) / 2, b - eps]
            samples = [(x, _span_at(p, x)) for x in xs_s]
            samples = [(x, sp) for x, sp in samples if sp is not None]
            if len(samples) < 2 or _span_at(p, (a + b) / 2) is None:
                continue
            (x0, s0), (x1, s1) = samples[0], samples[-1]

            def ends(y0, y1):
                slope = (y1 - y0) / (x1 - x0)
                return y0 + slope * (a - x0), y0 + slope * (b - x0)

            lo = ends(s0[0], s1[0])
            hi = ends(s0[1], s1[1])
            spans.append((lo, hi))
        # Merge intervals at the strip's middle (no crossings inside a strip).
        spans.sort(key=lambda s: s[0][0] + s[0][1])
        merged: list[list] = []
        for lo, hi in spans:
            if merged and (lo[0] + lo[1]) / 2 <= (merged[-1][1][0] + merged[-1][1][1]) / 2:
                if hi[0] + hi[1] > merged[-1][1][0] + merged[-1][1][1]:
                    merged[-1][1] = hi
            else:
                merged.append([lo, hi])
        bottom = (-half, -half)
        for lo, hi in merged + [[(half, half), None]]:
            piece = _material_between(a, b, bottom, lo, min_size)
            if piece is not None:
                out.append(piece)
            if hi is not None:
                bottom = hi
    return out


def _material_between(a: float, b: float, bottom, top, min_size: float) -> Polygon | None:
    """The material of the strip a ≤ x ≤ b between the line `bottom` and the line `top` (each
    its (y at a, y at b)), where `top` is above it: a trapezoid, or a triangle where the two
    lines cross inside the strip (a crossing closer than `min_size` to a cut is no cut of its
    own, and the gap closes there; dropping the strip took the material on its open side with
    it, 3.4 mm by 16 mm beside a star's hole). None when no part is `min_size` thick."""
    ga, gb = top[0] - bottom[0], top[1] - bottom[1]
    if max(ga, gb) <= min_size:
        return None
    if min(ga, gb) > -1e-9:
        return np.array([[a, bottom[0]], [b, bottom[1]], [b, top[1]], [a, top[0]]])
    x0 = a + (b - a) * ga / (ga - gb)
    y0 = bottom[0] + (bottom[1] - bottom[0]) * (x0 - a) / (b - a)
    if ga > 0:
        return np.array([[a, bottom[0]], [x0, y0], [a, top[0]]])
    return np.array([[x0, y0], [b, bottom[1]], [b, top[1]]])


def prism(poly: Polygon, z0: float, z1: float) -> np.ndarray:
    """Vertices of the convex prism over a convex polygon."""
    n = len(poly)
    return np.vstack([np.column_stack([poly, np.full(n, z0)]), np.column_stack([poly, np.full(n, z1)])])


def area(p: Polygon) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# --- peg outlines (metres), each a union of convex CCW pieces ------------------------------------

def _arch() -> list[Polygon]:
    w, h, r = 0.018, 0.024, 0.008  # half width, height, notch radius; centred in y
    y0 = -h / 2
    pieces = [rect(-w, y0, -r, h / 2), rect(r, y0, w, h / 2)]
    a = np.linspace(np.pi, 0, 7)
    arc = np.column_stack([r * np.cos(a), y0 + r * np.sin(a)])
    for p, q in zip(arc[:-1], arc[1:]):
        pieces.append(np.array([p, q, [q[0], h / 2], [p[0], h / 2]]))
    return pieces


def _star() -> list[Polygon]:
    ro, ri = 0.019, 0.0085
    outer = regular(5, ro, np.pi / 2)
    inner = regular(5, ri, np.pi / 2 + np.pi / 5)
    tris = []
    for i in range(5):
        a, b = inner[(i - 1) % 5], inner[i]
        tri = np.array([a, outer[i], b])
        if area(tri) < 0:
            tri = tri[::-1]
        tris.append(tri)
    return [inner] + tris


SHAPES = {
    "rectangle": lambda: [rect(-0.018, -0.012, 0.018, 0.012)],
    "round": lambda: [regular(24, 0.015)],
    "oval": lambda: [ellipse(0.019, 0.012)],
    "hexagon": lambda: [regular(6, 0.016)],
    "arch": _arch,
    "star": _star,
    "square_circle": lambda: [rect(-0.012, -0.012, 0.012, 0.012), regular(20, 0.01, centre=(0.012, 0.0))],
    "triangle": lambda: [regular(3, 0.018, np.pi / 2)],
    "pear": lambda: [regular(20, 0.012, centre=(0, -0.005)), regular(16, 0.0078, centre=(0, 0.0105))],
    "heart": lambda: [regular(16, 0.0075, centre=(-0.006, 0.0035)), regular(16, 0.0075, centre=(0.006, 0.0035)),
                      np.array([[-0.013, 0.0015], [0.0, -0.0145], [0.013, 0.0015]])],
    "pentagon": lambda: [regular(5, 0.017, np.pi / 2)],
    "double_square": lambda: [rect(-0.016, -0.016, 0.004, 0.004), rect(-0.004, -0.004, 0.016, 0.016)],
    "triple_prong": lambda: [rect(-0.017, -0.014, 0.017, -0.005), rect(-0.017, -0.005, -0.01, 0.013),
                             rect(-0.0035, -0.005, 0.0035, 0.013), rect(0.01, -0.005, 0.017, 0.013)],
}
SEEN_SHAPES = ("rectangle", "round", "oval", "hexagon", "arch", "star", "square_circle")
UNSEEN_SHAPES = ("triangle", "pear", "heart", "pentagon", "double_square", "triple_prong")


def shape(name: str) -> list[Polygon]:
    pieces = [np.asarray(p, dtype=float) for p in SHAPES[name]()]
    for p in pieces:
        if not is_convex_ccw(p):
            raise ValueError(f"shape {name}: a piece is not convex and counter-clockwise")
    return pieces
