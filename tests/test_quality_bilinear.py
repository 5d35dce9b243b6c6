"""The closed-form quality report of bilinear maps (thbcad.quality_bilinear) against the general route
(thbcad.quality.assess), against independent formulas (corner sines by arctan2, shapely's Hausdorff distance),
and on maps that are not quite bilinear (a perturbed coefficient), where its bounds must stay bounds."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings, strategies as st

from thbcad import THBSpace, THBSpline
from thbcad.boundary.boundary import Boundary
from thbcad.errors import BoundaryError
from thbcad.quality import assess
from thbcad.quality_bilinear import assess_bilinear, assess_bilinear_many

SPACE = THBSpace(degree=(3, 3), elements=(4, 4))


@st.composite
def convex_quadrilaterals(draw):
    """A strictly convex quadrilateral (corner sines at least 0.02), at a random scale and offset, with its
    sides subdivided at random collinear points; returns (corners, boundary)."""
    while True:
        angles = np.sort(np.array(draw(st.lists(st.floats(0.0, 2 * np.pi), min_size=4, max_size=4))))
        radii = np.array(draw(st.lists(st.floats(0.3, 1.5), min_size=4, max_size=4)))
        corners = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
        edges = np.roll(corners, -1, axis=0) - corners
        nxt = np.roll(edges, -1, axis=0)
        lengths = np.linalg.norm(edges, axis=1) * np.linalg.norm(nxt, axis=1)
        if np.all(lengths > 0) and np.all((edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]) > 0.02 * lengths):
            break
        angles = np.linspace(0.3, 2 * np.pi, 4, endpoint=False) + draw(st.floats(0.0, 1.0))
        corners = np.column_stack([np.cos(angles), np.sin(angles)])
        break
    scale = 10.0 ** draw(st.floats(-3.0, 3.0))
    offset = np.array(draw(st.lists(st.floats(-1e4, 1e4), min_size=2, max_size=2)))
    corners = corners * scale + offset
    sides, starts = [], [0]
    for k in range(4):
        t = np.sort(np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=0, max_size=5))))
        side = corners[k] + np.concatenate([[0.0], t])[:, None] * (corners[(k + 1) % 4] - corners[k])
        sides.append(side)
        starts.append(starts[-1] + len(side))
    try:
        boundary = Boundary.from_points(np.vstack(sides), corners=starts[:4])
    except BoundaryError:  # corners that coincide in floating point far from the origin
        assume(False)
    return corners, boundary


def _corner_sines(corners: np.ndarray) -> np.ndarray:
    """sin of the interior angle at every corner, from the directions of its two sides (arctan2)."""
    to_next = np.roll(corners, -1, axis=0) - corners
    to_prev = np.roll(corners, 1, axis=0) - corners
    angle = np.arctan2(to_prev[:, 1], to_prev[:, 0]) - np.arctan2(to_next[:, 1], to_next[:, 0])
    return np.sin(np.mod(angle, 2 * np.pi))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(convex_quadrilaterals())
def test_closed_form_agrees_with_the_general_route(case):
    corners, boundary = case
    spline = THBSpline.bilinear(SPACE, boundary.corner_points)
    closed = assess_bilinear(spline, boundary)
    general = assess(spline, boundary.parameters, boundary.points, boundary=boundary)
    assert closed is not None and closed.certified_regular and general.certified_regular
    # the minimum scaled Jacobian is the smallest corner sine; the bound is within round-off of it, at or above
    # the general route's certified bound and at or below anything sampled
    sine = float(_corner_sines(corners).min())
    assert closed.min_scaled_jacobian == pytest.approx(sine, rel=1e-6, abs=1e-9)
    assert general.certified_min_scaled_jacobian - 1e-9 <= closed.certified_min_scaled_jacobian
    assert closed.certified_min_scaled_jacobian <= general.min_scaled_jacobian + 1e-12
    # far from the origin (offsets up to 1e7 times the size) the coefficients' rounding widens it by up to ~1e-6
    assert closed.certified_min_scaled_jacobian >= sine - 1e-5
    # the same Gauss rule gives the same area-weighted figures
    for name in ("mean_scaled_jacobian", "skewness"):
        assert getattr(closed, name) == pytest.approx(getattr(general, name), rel=1e-6, abs=1e-12)
    assert closed.orthogonality == pytest.approx(general.orthogonality, rel=1e-6, abs=1e-12 * general.orthogonality
                                                 + 1e-30)
    assert closed.min_det_j == pytest.approx(general.min_det_j, rel=1e-5)
    # the boundary is met up to rounding (of coordinates up to 1e7 times the size: ~1e-9 of it), the closed form's
    # bound above the general route's lower estimate
    assert closed.geometric_boundary_error < 1e-7 and closed.boundary_error < 1e-7
    assert closed.boundary_distance.lower_absolute <= general.geometric_boundary_error_absolute + 1e-15
    assert closed.geometric_boundary_error_absolute >= general.boundary_distance.lower_absolute - 1e-15


def test_bent_side_distance_is_shapelys_hausdorff():
    """A side bent away from the chord (points still in order along it): the bilinear map of the corners misses
    it by exactly the largest distance of a vertex from the chord, which is the Hausdorff distance shapely
    measures between the map's boundary and the polygon (densified)."""
    corners = np.array([[0.0, 0.0], [4.0, 0.0], [4.5, 3.0], [-0.5, 2.5]])
    bottom = np.array([[0.0, 0.0], [1.0, -0.05], [2.0, 0.12], [3.0, 0.03]])
    rest = np.array([corners[1], [4.25, 1.5], corners[2], [2.0, 2.75], corners[3], [-0.25, 1.25]])
    boundary = Boundary.from_points(np.vstack([bottom, rest]), corners=[0, 4, 6, 8])
    spline = THBSpline.bilinear(SPACE, boundary.corner_points)
    closed = assess_bilinear(spline, boundary)
    polygon = shapely.LineString(np.vstack([boundary.points, boundary.points[:1]]))
    image = shapely.LineString(np.vstack([corners, corners[:1]]))
    expected = shapely.hausdorff_distance(polygon, image, densify=0.001)
    assert closed.geometric_boundary_error_absolute == pytest.approx(0.12, abs=1e-12)
    assert closed.geometric_boundary_error_absolute == pytest.approx(expected, abs=1e-9)
    general = assess(spline, boundary.parameters, boundary.points, boundary=boundary)
    assert general.boundary_distance.lower_absolute - 1e-12 <= closed.geometric_boundary_error_absolute
    assert closed.geometric_boundary_error_absolute <= general.geometric_boundary_error_absolute + 1e-12


@settings(max_examples=25, deadline=None, derandomize=True)
@given(convex_quadrilaterals(), st.integers(0, 48), st.floats(-2.0, 2.0), st.floats(-6.0, -2.0))
def test_bounds_hold_for_a_perturbed_map(case, index, direction, size):
    """A coefficient moved by up to 1e-2 of the quadrilateral's size: the map is no longer bilinear; the closed
    form accounts for the offset (or declines), so its certified bound never exceeds a sampled minimum and its
    geometric error never falls below the general route's lower estimate."""
    corners, boundary = case
    spline = THBSpline.bilinear(SPACE, boundary.corner_points)
    coef = spline.coefficients.copy()
    extent = float(np.ptp(corners, axis=0).max())
    coef[index] += extent * 10.0 ** size * np.array([np.cos(direction), np.sin(direction)])
    moved = THBSpline(SPACE, coef)
    closed = assess_bilinear(moved, boundary)
    general = assess(moved, boundary.parameters, boundary.points, boundary=boundary)
    if closed is None:
        return
    assert general.regular
    assert closed.certified_min_scaled_jacobian <= general.min_scaled_jacobian + 1e-12
    assert closed.geometric_boundary_error_absolute >= general.boundary_distance.lower_absolute * (1 - 1e-9)
    assert closed.boundary_error_absolute >= general.boundary_error_absolute * (1 - 1e-9)


def test_declines_what_it_cannot_assess():
    """A refined (two-level) space, a map folded at a corner: None (the caller takes the general route)."""
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    boundary = Boundary.from_points(corners, corners=[0, 1, 2, 3])
    refined = THBSpline.bilinear(SPACE.refine([(0, 0, 0)]), corners)
    assert assess_bilinear(refined, boundary) is None
    folded = np.array([[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]])  # a reflex corner at (0.2, 0.2)
    with pytest.warns(UserWarning, match="reflex corner"):
        forced = Boundary.from_points(folded, corners=[0, 1, 2, 3], force=True)
    assert assess_bilinear(THBSpline.bilinear(SPACE, folded), forced) is None


def _report_fields(report):
    """The figures of a report, and of its certificate, samples, distance and scaled-Jacobian bound."""
    d = {k: v for k, v in report.to_dict().items() if isinstance(v, (bool, int, float))}
    geo, bound = report.boundary_distance, report.scaled_jacobian_bound
    return {**d, "distance": (geo.error_absolute, geo.lower_absolute, geo.diagonal, geo.input_pieces,
                              *geo.worst_parameter),
            "bound": (bound.value, bound.sampled, *bound.worst_cell, *bound.cell_bounds),
            "samples": (report.samples.min_det_j, report.samples.max_det_j, *report.samples.argmin),
            "threshold": tuple(report.certificate.threshold)}


@settings(max_examples=10, deadline=None, derandomize=True)
@given(st.lists(convex_quadrilaterals(), min_size=2, max_size=12), st.integers(0, 11))
def test_many_patches_at_once_give_each_patch_its_own_report(quads, declined_at):
    """assess_bilinear_many over patches with different point counts, scales and offsets, a patch it declines
    (a refined space) and one of a second space among them: patch by patch the report of assess_bilinear of
    that patch alone (figure by figure, to round-off), None exactly where that is None."""
    splines = [THBSpline.bilinear(SPACE, corners) for corners, _ in quads]
    boundaries = [b for _, b in quads]
    k = declined_at % (len(quads) - 1)
    splines[k] = THBSpline.bilinear(SPACE.refine([(0, 0, 0)]), quads[k][0])
    other = THBSpace(degree=(2, 2), elements=(3, 2))
    splines[-1] = THBSpline.bilinear(other, quads[-1][0])
    together = assess_bilinear_many(splines, boundaries)
    for i, (spline, boundary, report) in enumerate(zip(splines, boundaries, together)):
        alone = assess_bilinear(spline, boundary)
        if i == k:
            assert report is None and alone is None
            continue
        assert (report is None) == (alone is None)
        if report is None:
            continue
        a, b = _report_fields(report), _report_fields(alone)
        assert a.keys() == b.keys()
        for key in a:
            x, y = np.asarray(a[key], dtype=float), np.asarray(b[key], dtype=float)
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-14 * (1 + np.abs(y).max(initial=0)), err_msg=key)


@pytest.mark.parametrize("k", [1, 2, 4])
def test_separated_power_sum_equals_the_double_sum(k):
    """sum_j sum_i wa_j wc_i (a_j . c_i)^k by single sums (the binomial theorem) against the double sum."""
    from thbcad.quality_bilinear import _separated_power_sum

    rng = np.random.default_rng(k)
    a, c = rng.normal(size=(7, 5, 2)), rng.normal(size=(7, 6, 2))
    wa, wc = rng.random(5), rng.random(6)
    direct = np.einsum("j,i,bji->b", wa, wc, np.einsum("bjd,bid->bji", a, c) ** k)
    np.testing.assert_allclose(_separated_power_sum(wa, a, wc, c, k), direct, rtol=1e-12, atol=1e-12)
