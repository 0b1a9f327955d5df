"""Convex decompositions of peg shapes and hole plates."""

import numpy as np
import pytest

from fmimic_sim import geometry2d as g2


def _inside_union(pieces, pts):
    u = np.zeros(len(pts), bool)
    for p in pieces:
        d = np.roll(p, -1, 0) - p
        c = d[:, 0][None] * (pts[:, 1][:, None] - p[:, 1][None]) - d[:, 1][None] * (pts[:, 0][:, None] - p[:, 0][None])
        u |= np.all(c >= 0, 1)
    return u


@pytest.mark.parametrize("name", list(g2.SHAPES))
def test_plate_is_square_minus_grown_peg(name):
    pieces = g2.shape(name)
    grown = [g2.offset(p, 0.0005) for p in pieces]
    traps = g2.plate_trapezoids(grown, 0.045)
    for t in traps:
        assert g2.area(t) > 0 and g2.is_convex_ccw(t)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.045, 0.045, size=(4000, 2))
    in_hole = _inside_union(grown, pts)
    in_plate = _inside_union(traps, pts)
    # Every sample is in exactly one of hole / plate, up to samples on shared boundaries.
    assert np.mean(in_hole == in_plate) < 0.003
    # Densely about the hole, where the plate is cut finest: no part of the plate is missing
    # (a star's plate once lacked a 3.4 × 16 mm wedge beside its hole: 1 % of these samples)
    # but slivers under the 0.2 mm cut size (0.05 %, 1.2 mm² of this 5 × 5 cm window).
    near = rng.uniform(-0.025, 0.025, size=(40000, 2))
    neither = ~_inside_union(grown, near) & ~_inside_union(traps, near)
    assert neither.sum() <= 20, f"{neither.sum()} samples in neither hole nor plate"
    # The peg fits: every peg point is in the hole, with the clearance to spare.
    peg_pts = np.vstack([p for p in pieces])
    assert _inside_union(grown, peg_pts * 0.999).all()


def test_offset_grows_a_square_by_the_clearance():
    sq = g2.rect(-1, -1, 1, 1)
    np.testing.assert_allclose(g2.offset(sq, 0.1), g2.rect(-1.1, -1.1, 1.1, 1.1))


def test_seen_and_unseen_shapes_are_the_papers():
    assert set(g2.SEEN_SHAPES) == {"rectangle", "round", "oval", "hexagon", "arch", "star", "square_circle"}
    assert set(g2.UNSEEN_SHAPES) == {"triangle", "pear", "heart", "pentagon", "double_square", "triple_prong"}
