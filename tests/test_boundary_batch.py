"""Many boundaries at once (thbcad.boundary.batch) and what is computed on them together: the convex
quadrilaterals, their bilinear maps, the working coordinates' scale; each against the same computation made
one boundary at a time."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from thbcad import THBSpline
from thbcad.boundary import Boundary
from thbcad.boundary.batch import BoundaryBatch, ring_neighbours, segment_cumsum
from thbcad.geometry.local import LocalCoordinates, power_of_two_scale
from thbcad.methods.quadrilateral import bilinear_maps, convex_quadrilateral, convex_quadrilaterals, level0_space


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.lists(st.integers(1, 9), min_size=1, max_size=30), st.integers(0, 2**32 - 1))
def test_segment_cumsum_is_the_cumsum_of_every_segment_alone(sizes, seed):
    values = np.random.default_rng(seed).normal(size=sum(sizes)) * 10.0 ** np.random.default_rng(seed).uniform(
        -8, 8, size=sum(sizes))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    got = segment_cumsum(values, starts)
    for s, n in zip(starts, sizes):
        assert np.array_equal(got[s:s + n], np.cumsum(values[s:s + n]))  # bit for bit


def test_ring_neighbours_close_every_ring_on_itself():
    previous, following = ring_neighbours(np.array([0, 3, 4]), 8)
    assert previous.tolist() == [2, 0, 1, 3, 7, 4, 5, 6]
    assert following.tolist() == [1, 2, 0, 3, 5, 6, 7, 4]


def _boundaries(seed: int) -> list:
    """Quadrilaterals with sides subdivided at random, some with a side bent (not straight) or a corner made
    reflex, at random scales and offsets."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(40):
        corners = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) + rng.uniform(-0.2, 0.2, (4, 2))
        if i % 7 == 3:
            corners[2] = [0.3, 0.3]  # a dart: the corner at 3 reflex, convex_quadrilateral refuses it
        corners = corners * 10.0 ** rng.uniform(-3, 3) + rng.uniform(-1e3, 1e3, 2)
        sides, starts = [], [0]
        for k in range(4):
            t = np.sort(rng.uniform(0.05, 0.95, rng.integers(0, 6)))
            side = corners[k] + np.concatenate([[0.0], t])[:, None] * (corners[(k + 1) % 4] - corners[k])
            if i % 5 == 1 and k == 2 and len(side) > 1:
                side[1:] += 1e-3 * np.linalg.norm(corners[1] - corners[0])  # bent
            sides.append(side)
            starts.append(starts[-1] + len(side))
        out.append(Boundary.from_points(np.vstack(sides), corners=starts[:4], force=True))
    return out


def test_convex_quadrilaterals_of_a_batch_are_those_of_every_boundary_alone():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the darts' reflex corners, accepted with force
        boundaries = _boundaries(1)
    together = convex_quadrilaterals(BoundaryBatch.of(boundaries))
    alone = [convex_quadrilateral(b) is not None for b in boundaries]
    assert together.tolist() == alone
    assert 0 < sum(alone) < len(alone)  # both kinds are there
    # an independent check of a refused one: a dart has a corner whose turn is clockwise
    for b, ok in zip(boundaries, alone):
        c = b.corner_points
        e = np.roll(c, -1, axis=0) - c
        turns = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        if np.any(turns <= 0):
            assert not ok


def test_bilinear_maps_of_a_batch_are_each_boundary_s_bilinear_map():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        boundaries = [b for b in _boundaries(2) if convex_quadrilateral(b) is not None]
    maps = bilinear_maps(BoundaryBatch.of(boundaries), (3, 3), (4, 4))
    space = level0_space((3, 3), (4, 4))
    uv = np.random.default_rng(3).uniform(size=(50, 2))
    for b, m in zip(boundaries, maps):
        assert m.space is space
        size = np.abs(b.points).max()
        np.testing.assert_allclose(m.evaluate(uv), THBSpline.bilinear(space, b.corner_points).evaluate(uv),
                                   rtol=0, atol=1e-13 * size)
        np.testing.assert_allclose(m.coefficients[[0, 6, -1, -7]], b.corner_points, rtol=0, atol=1e-13 * size)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(1e-300, 1e300))
def test_power_of_two_scale_is_the_nearest_power_of_two_in_ratio(diagonal):
    scale = float(power_of_two_scale(diagonal))
    assert math.frexp(scale)[0] == 0.5  # a power of two
    assert 1 / math.sqrt(2) <= diagonal / scale < math.sqrt(2) * (1 + 1e-15)
    mantissa, exponent = math.frexp(diagonal)  # one number at a time, with math
    assert scale == math.ldexp(1.0, exponent if mantissa >= math.sqrt(0.5) else exponent - 1)
    assert LocalCoordinates.of(np.array([[0.0, 0.0], [3.0, 4.0]]) * 1e-3).scale == float(power_of_two_scale(5e-3))
