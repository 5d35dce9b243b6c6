"""Properties of the default path (``auto``, split into patches where one patch is not certified) on random
simple polygons of the kinds real outlines are made of: stars with uneven angles, a cluster of tiny edges beside
a long one, near-collinear runs (issue 15, item 5).

For every drawn polygon: no exception (a valid simple polygon is never refused), every patch that claims
``certified_regular`` has a positive det J at a dense grid by finite differences of the map's values (not the
derivative code the certificate uses), and every patch's geometric boundary error is not below the Hausdorff
distance that shapely (GEOS) defines between the densely sampled image of the square's boundary and the patch's
polyline (a lower estimate of the true distance, up to the chords' sag of the dense sampling; computed here by
nearest-segment queries, the same figure as ``shapely.hausdorff_distance``), and so is the
face's error against the input polygon itself (its rings are simplified within a share of the tolerance before
the split, :mod:`thbcad.layout.simplify`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from thbcad import parameterize
from thbcad.geometry.square import side_points

#: points per side of the square where the map's boundary image is sampled for shapely
SIDE_SAMPLES = 400
#: finite-difference step (parameter units) and grid of the independent det J check
FD_STEP = 1e-6
FD_GRID = 61


@st.composite
def polygons(draw, max_vertices: int) -> np.ndarray:
    """A simple polygon, counter-clockwise or not: a star with uneven angles (star-shaped about the origin,
    so simple), then optionally a cluster of tiny edges at one end of a long edge and a near-collinear run
    along another (both stay within 1e-3 of their edge, far inside the star's clearance)."""
    n = draw(st.integers(3, max(3, max_vertices // 2)))
    gaps = np.asarray(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    t = 2 * np.pi * np.cumsum(gaps) / gaps.sum()
    r = np.asarray(draw(st.lists(st.floats(0.4, 1.0), min_size=n, max_size=n)))
    pts = [np.array([ri * np.cos(ti), ri * np.sin(ti)]) for ri, ti in zip(r, t)]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    out = []
    cluster_at = draw(st.integers(0, n - 1)) if draw(st.booleans()) else -1
    run_at = draw(st.integers(0, n - 1)) if draw(st.booleans()) else -1
    room = max(0, max_vertices - n)
    for k in range(n):
        a, b = pts[k], pts[(k + 1) % n]
        out.append(a)
        d = b - a
        normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        if k == cluster_at and room:  # edges of 1e-5 .. 1e-3 of the edge's length next to the long rest
            m = int(rng.integers(1, min(room, 40) + 1))
            s = np.sort(rng.uniform(1e-5, 1e-3, m))
            out.extend(a + si * d + rng.uniform(-1, 1) * 1e-4 * si * np.linalg.norm(d) * normal for si in s)
            room -= m
        elif k == run_at and room:  # a near-collinear run: kinks of about 1e-5 rad
            m = int(rng.integers(1, min(room, 40) + 1))
            s = np.sort(rng.uniform(0.05, 0.95, m))
            out.extend(a + si * d + (-1) ** j * 1e-5 * np.linalg.norm(d) * normal for j, si in enumerate(s))
            room -= m
    poly = np.array(out)
    return poly[::-1] if draw(st.booleans()) else poly


def _boundary_image(spline) -> np.ndarray:
    t = np.linspace(0.0, 1.0, SIDE_SAMPLES, endpoint=False)
    return np.vstack([spline.evaluate(side_points(k, t)) for k in range(4)])


def _fd_det(spline) -> np.ndarray:
    """det J by forward differences of the map's values at a grid inside the square."""
    g = np.linspace(0.002, 0.998 - FD_STEP, FD_GRID)
    uv = np.column_stack([np.repeat(g, g.size), np.tile(g, g.size)])
    s0 = spline.evaluate(uv)
    su = (spline.evaluate(uv + [FD_STEP, 0.0]) - s0) / FD_STEP
    sv = (spline.evaluate(uv + [0.0, FD_STEP]) - s0) / FD_STEP
    return su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]


def _segments(geometry):
    """The segments of every line of a (multi-)line geometry, as an array of two-point LineStrings."""
    import shapely

    out = []
    for line in shapely.get_parts(geometry):
        c = shapely.get_coordinates(line)
        out.append(shapely.linestrings(np.stack([c[:-1], c[1:]], axis=1)))
    return np.concatenate(out)


def _hausdorff(a, b) -> float:
    """The discrete Hausdorff distance GEOS computes (``shapely.hausdorff_distance``: the largest distance of a
    vertex of either geometry from the other geometry), by nearest-segment queries of an STRtree (n log m
    instead of GEOS's n m: the rings here have thousands of vertices)."""
    import shapely

    def directed(x, y) -> float:
        _, dist = shapely.STRtree(_segments(y)).query_nearest(shapely.points(shapely.get_coordinates(x)),
                                                               return_distance=True, all_matches=False)
        return float(dist.max())

    return max(directed(a, b), directed(b, a))


def _check(points: np.ndarray) -> None:
    import shapely

    result = parameterize(points, tol=1e-3, max_levels=6)
    for patch in result.patches:
        q = patch.quality
        if q.certified_regular:
            det = _fd_det(patch.spline)
            assert det.min() > -1e-5 * np.abs(det).mean(), f"certified, yet det J {det.min():.3g} by differences"
        ring = np.asarray(patch.boundary.points)
        diag = float(np.linalg.norm(ring.max(axis=0) - ring.min(axis=0)))
        # GEOS measures from the vertices of each ring to the other ring: both sampled at most diag / 2000 apart
        image = shapely.LinearRing(_boundary_image(patch.spline))
        polyline = shapely.segmentize(shapely.LinearRing(ring), diag / 2000.0)
        seen = _hausdorff(image, polyline)
        bound = q.geometric_boundary_error * diag
        assert seen <= bound * (1 + 1e-9) + 1e-6 * diag, f"geometric error {bound:.3g} below shapely's {seen:.3g}"
    if getattr(result, "is_multipatch", False):
        _check_face_against_input(result, points)


def _check_face_against_input(result, points: np.ndarray) -> None:
    """The face's geometric error (patches against their sides, plus the simplification of the rings before
    the split) is not below shapely's Hausdorff distance between the images of the boundary sides and the
    input polygon itself."""
    import shapely

    t = np.linspace(0.0, 1.0, SIDE_SAMPLES)
    sides = [result.patches[i].spline.evaluate(side_points(k, t)) for i, k in result.layout.boundary_sides()]
    image = shapely.MultiLineString(sides)
    diag = result.diagonal
    polygon = shapely.segmentize(shapely.LinearRing(points), diag / 4000.0)
    seen = _hausdorff(image, polygon)  # the samples of the sides are the image's vertices
    bound = result.geometric_boundary_error * diag
    assert seen <= bound * (1 + 1e-9) + 1e-6 * diag, f"face's geometric error {bound:.3g} below shapely's {seen:.3g}"


@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(polygons(max_vertices=60))
def test_random_polygons_quick(points):
    _check(points)


@pytest.mark.slow
@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(polygons(max_vertices=150))
def test_random_polygons_long(points):
    _check(points)


def test_nearest_segment_hausdorff_is_shapelys():
    """The helper that replaces ``shapely.hausdorff_distance`` for speed gives its figure: rings and multi-line
    geometries of random walks."""
    import shapely

    rng = np.random.default_rng(3)
    for _ in range(5):
        ring = shapely.LinearRing(rng.normal(size=(200, 2)).cumsum(axis=0))
        lines = shapely.MultiLineString([rng.normal(size=(40, 2)).cumsum(axis=0) for _ in range(3)])
        assert _hausdorff(ring, lines) == pytest.approx(shapely.hausdorff_distance(ring, lines), rel=1e-12)


@pytest.mark.slow
@settings(max_examples=2, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**16))
def test_coastlines_of_4096_vertices(seed):
    """The issue's upper size: seeded fractal coastlines of 4,096 vertices (``thbcad.domains.coastline``, depth
    10, kinks at every vertex), default path at 1e-3: certified within the tolerance (split), the face's
    geometric error not below shapely's distance to the input polygon, and det J positive by finite differences
    on 40 patches drawn at random (all of them would take minutes)."""
    from thbcad import domains

    points = domains.coastline(seed=seed, roughness=0.5, depth=10).points
    assert len(points) == 4096
    result = parameterize(points, tol=1e-3)
    assert result.ok and result.certified_regular
    _check_face_against_input(result, points)
    rng = np.random.default_rng(seed)
    for i in rng.choice(len(result.patches), size=min(40, len(result.patches)), replace=False):
        det = _fd_det(result.patches[int(i)].spline)
        assert det.min() > -1e-5 * np.abs(det).mean(), f"patch {i}: certified, yet det J {det.min():.3g}"
