"""The geometric boundary error (issue 15, item 1): a rigorous upper bound of the Hausdorff distance between the
image of the square's boundary and the input boundary, tight to within rel_gap, checked against shapely."""

from __future__ import annotations


import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st

import thbcad
from thbcad import THBSpace, THBSpline, quality
from thbcad.errors import BoundaryError
from thbcad.geometry.square import side_points
from thbcad.quality_boundary import boundary_distance

from fixtures_path import gismo_file


def star(seed: int, n: int, amplitude: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    th = np.sort(rng.uniform(0, 2 * np.pi, n))
    th = np.unique(np.round(th, 9))
    r = 1 + amplitude * rng.random(th.size)
    return np.c_[r * np.cos(th), r * np.sin(th)]


def map_samples(spline, per_side: int) -> np.ndarray:
    t = np.linspace(0, 1, per_side + 1)[:-1]
    return np.concatenate([spline.evaluate(side_points(k, t)) for k in range(4)])


def shapely_reference(spline, ring: np.ndarray, per_side: int, densify: float) -> tuple[float, float, float]:
    """shapely's (discrete, densified) Hausdorff distance h between the ring and the polyline P of the map's
    boundary samples; the slack of its densification (what it may miss of H(ring, P)); and the chord height of P
    (its largest distance from the map's boundary curve C at the middles of its segments). Since
    |H(ring, P) - H(ring, C)| <= H(P, C), h minus the chord height is below the true distance H(ring, C), and
    h plus both slacks above it."""
    s = map_samples(spline, per_side)
    h = shapely.hausdorff_distance(shapely.LinearRing(ring), shapely.LinearRing(s), densify=densify)
    seg = max(np.linalg.norm(np.diff(np.vstack([x, x[:1]]), axis=0), axis=1).max() for x in (ring, s))
    t = (np.arange(4 * per_side) + 0.5) / per_side
    mid = spline.evaluate(side_points(np.floor(t).astype(int) % 4, t % 1.0))
    chord = np.linalg.norm(mid - 0.5 * (s + np.roll(s, -1, axis=0)), axis=1).max()
    return float(h), float(densify * seg / 2), float(chord)


def check_against_shapely(spline, ring, per_side=300, densify=0.02, rel_gap=0.05):
    bd = boundary_distance(spline, ring, rel_gap=rel_gap)
    ref, slack, chord = shapely_reference(spline, ring, per_side, densify)
    assert bd.converged
    # a bound: never below shapely's distance to the map's sampled polyline less that polyline's chord height
    # (a star with 6 vertices, seed 6: shapely 8.666e-3 at 200 samples per side, 8.6311e-3 at 100,000, the
    # bound 8.6321e-3) ...
    assert bd.error_absolute >= (ref - chord) * (1 - 1e-9)
    # ... and tight
    assert bd.error_absolute <= ref * (1 + rel_gap) + slack + chord
    assert bd.lower_absolute <= bd.error_absolute
    assert bd.lower_absolute <= ref + slack + chord
    return bd, ref


def _star_case(seed: int, n: int, levels: int, per_side: int, densify: float) -> None:
    r = thbcad.parameterize(star(seed, n), method="linear", tol=1e-3, max_levels=levels)
    check_against_shapely(r.spline, r.boundary.points, per_side=per_side, densify=densify)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(5, 120))
@example(seed=6, n=6)  # shapely's distance to the sampled polyline above the true one (check_against_shapely)
def test_random_stars_against_shapely(seed, n):
    _star_case(seed, n, 3, 200, 0.05)


@pytest.mark.slow
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(5, 600))
def test_random_stars_against_shapely_dense(seed, n):
    _star_case(seed, n, 5, 600, 0.005)


def test_coastline_against_shapely():
    b = thbcad.domains.coastline(seed=3, depth=6)
    r = thbcad.parameterize(b, method="linear", tol=1e-3, max_levels=4)
    check_against_shapely(r.spline, b.points, per_side=300, densify=0.05)


def _bulge_map(c: float) -> THBSpline:
    """s(u, v) = (u, v + 4 c u (1 - u) (1 - v)) on one biquadratic element: its side v = 0 is the parabola
    y = 4 c u (1 - u), the other three sides are those of the unit square."""
    space = THBSpace(degree=(2, 2), elements=(1, 1))
    # tensor Bezier control points of a biquadratic: x = u (control 0, 1/2, 1), y = v + 4c u(1-u)(1-v)
    cu = np.array([0.0, 0.5, 1.0])
    bulge = np.array([0.0, 2 * c, 0.0])  # 4 c u (1 - u) in Bernstein form: (0, 2c, 0)
    cv = np.array([0.0, 0.5, 1.0])
    wv = np.array([1.0, 0.5, 0.0])  # 1 - v
    x = np.repeat(cu[:, None], 3, 1)
    y = cv[None, :] + bulge[:, None] * wv[None, :]
    coef = np.stack([x.ravel(), y.ravel()], 1)  # u index slowest, like the grid helper
    s = THBSpline(space, coef)
    uv = np.random.default_rng(0).random((50, 2))
    want = np.c_[uv[:, 0], uv[:, 1] + 4 * c * uv[:, 0] * (1 - uv[:, 0]) * (1 - uv[:, 1])]
    if not np.allclose(s.evaluate(uv), want, atol=1e-14):
        s = THBSpline(space, np.stack([x.T.ravel(), y.T.ravel()], 1))
        assert np.allclose(s.evaluate(uv), want, atol=1e-14)
    return s


@pytest.mark.parametrize("c", [0.3, 0.05, 1e-4, 1e-7])
def test_exact_bulge(c):
    # the input is the unit square (4 vertices); sup over the parabola of its distance to the square is c (at
    # u = 1/2, the nearest side being v = 0), and every point of the square is closer than c to the map's
    # boundary: H = c exactly
    s = _bulge_map(c)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    bd = boundary_distance(s, square)
    assert c * (1 - 1e-12) <= bd.error_absolute <= c * 1.05
    assert bd.lower_absolute <= c * (1 + 1e-12) and bd.lower_absolute >= c / 1.05
    assert bd.error == pytest.approx(bd.error_absolute / np.sqrt(2))
    assert abs(bd.worst_parameter[1]) < 1e-12 and abs(bd.worst_parameter[0] - 0.5) < 0.05
    above = bd.parameters_above(0.5 * bd.error)
    assert above.size and np.all(np.abs(above[:, 1]) < 1e-12) and np.all(np.abs(above[:, 0] - 0.5) < 0.5)
    # the map is its own boundary: zero (round-off) when the input is the map's own sides
    flat = _bulge_map(0.0)
    assert boundary_distance(flat, square).error_absolute < 1e-14


def test_star_from_the_issue_understatement():
    """A random 522-point star (the issue's): the residual at the samples understates the distance between the
    curves, so the report's ``boundary_error`` is the geometric figure, the residual is ``fit_residual``, and the
    tolerance is judged by the geometric figure (a polyline: :func:`thbcad.quality.tolerance_error`)."""
    ring = star(5, 522, amplitude=0.05)
    r = thbcad.parameterize(ring, method="linear", tol=1e-3, max_levels=6)
    bd = boundary_distance(r.spline, r.boundary)
    rep = quality.assess(r.spline, r.boundary)
    assert rep.geometric_boundary_error == pytest.approx(bd.error, rel=1e-12)
    assert rep.boundary_error < bd.lower / 2  # the residual is far below the true (lower bound of the) distance
    d = rep.to_dict()
    assert d["geometric_boundary_error"] == rep.geometric_boundary_error and d["boundary_error"] == rep.boundary_error
    assert r.quality.geometric_boundary_error >= bd.lower * (1 - 1e-9)
    report = r.report()
    assert report["boundary_error"] == r.quality.geometric_boundary_error
    assert report["fit_residual"] == r.quality.boundary_error < bd.lower
    assert not r.tolerance_met and not report["tolerance_met"] and bd.lower > 1e-3
    print(f"\nstar 522: fit residual {rep.boundary_error:.3g}, geometric {bd.lower:.3g} .. {bd.error:.3g}")


def test_curve_boundary_uses_exact_curves():
    b = thbcad.Boundary.from_file(gismo_file("paper-era/jigsaw01.xml"))
    assert b.curves is not None
    r = thbcad.parameterize(b, method="linear", tol=1e-3, max_levels=4)
    bd = boundary_distance(r.spline, b)
    assert bd.exact_curves and bd.converged
    # reference: dense samples of the exact curves against dense samples of the map
    t = np.linspace(0, 1, 1001)[:-1]
    ring = np.concatenate([c.evaluate(t) for c in b.curves])
    ref, slack, map_chord = shapely_reference(r.spline, ring, 300, 0.05)
    chord = max(np.linalg.norm(c.evaluate(t + 0.5 / 1000) - 0.5 * (c.evaluate(t) + c.evaluate(t + 1 / 1000)),
                               axis=1).max() for c in b.curves) + map_chord
    assert bd.error_absolute >= ref - chord - slack
    assert bd.error_absolute <= 1.05 * ref + slack + chord
    # with the exact curves assess reports the same figure
    rep = quality.assess(r.spline, b)
    assert rep.geometric_boundary_error == pytest.approx(bd.error, rel=1e-12)


def test_bad_input():
    s = _bulge_map(0.1)
    with pytest.raises(BoundaryError):
        boundary_distance(s, np.zeros((1, 2)))
    with pytest.raises(BoundaryError):
        boundary_distance(s, np.zeros((5, 2)))
    with pytest.raises(BoundaryError):
        boundary_distance(s, np.eye(2), box="round")
    with pytest.raises(BoundaryError):
        boundary_distance(s, np.eye(2), rel_gap=0.0)


def test_curves_the_map_reproduces():
    # the input is the exact side curves of the bulge map: the parametric bound (map side minus curve, in
    # Bezier form) gives round-off at once, where chords could only give their heights
    from thbcad.geometry.curves import BSplineCurve

    c = 0.2
    k2, k1 = [0, 0, 0, 1, 1, 1], [0, 0, 1, 1]
    curves = [BSplineCurve(2, k2, [[0, 0], [0.5, 2 * c], [1, 0]]), BSplineCurve(1, k1, [[1, 0], [1, 1]]),
              BSplineCurve(1, k1, [[1, 1], [0, 1]]), BSplineCurve(1, k1, [[0, 1], [0, 0]])]
    b = thbcad.Boundary.from_curves(curves)
    assert b.curves is not None
    bd = boundary_distance(_bulge_map(c), b)
    assert bd.exact_curves and bd.converged and bd.error_absolute < 1e-14
    # a slightly higher bulge: H is at most the height difference d at the apex, and close to it
    d = 1e-4
    bd2 = boundary_distance(_bulge_map(c + d), b)
    assert bd2.converged and bd2.error_absolute <= d * 1.05 and 0.9 * d < bd2.lower_absolute <= d * (1 + 1e-9)
    assert quality.assess(_bulge_map(c), b).geometric_boundary_error < 1e-14
