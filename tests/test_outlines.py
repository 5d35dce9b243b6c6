"""Real outlines and polylines: long segments sampled along their length, the indirect method on polylines,
and the linear method's stall at kinks (a fixed functional weight) with its remedy (the level-scaled energy)."""

import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from thbcad import Boundary, parameterize
from thbcad.methods.functionals import functional_matrix, level_weights
from thbcad.splines.thb import THBSpace

from fixtures_path import outline

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks' helpers


def test_dense_samples_keep_the_vertices_and_split_long_segments():
    b = Boundary.from_points([[0, 0], [2, 0], [2, 1], [0, 1]])
    uv, xy = b.dense_samples(0.5)
    assert xy.shape == (12, 2)  # 4 + 2 + 4 + 2 pieces
    assert np.array_equal(xy[[0, 4, 6, 10]], b.points)
    assert np.array_equal(uv[[0, 4, 6, 10]], b.parameters)
    # chord-length parameters are linear along a segment: the added points keep them
    assert np.allclose(uv[:5, 0], [0, 0.25, 0.5, 0.75, 1.0]) and np.allclose(uv[:5, 1], 0)
    assert np.allclose(uv[10:, 1], [1.0, 0.5]) and np.allclose(uv[10:, 0], 0)
    assert b.dense_samples(10.0)[1] is b.points


@pytest.mark.filterwarnings("ignore:reflex corner")  # corners spread by index, forced: the samples are the point
@settings(max_examples=25, deadline=None)
@given(st.integers(5, 60), st.integers(0, 2**31 - 1), st.floats(0.01, 0.3))
def test_dense_samples_lie_on_the_polyline_in_order(n, seed, gap):
    rng = np.random.default_rng(seed)
    angles = (np.arange(n) + rng.uniform(0, 0.8, n)) * 2 * np.pi / n  # a star: every gap below pi
    radius = rng.uniform(0.5, 1.5, angles.size)
    pts = np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
    b = Boundary.from_points(pts, corners=np.linspace(0, angles.size, 4, endpoint=False).astype(int), force=True)
    uv, xy = b.dense_samples(gap)
    ring = shapely.LinearRing(b.points)
    assert float(shapely.distance(shapely.points(xy), ring).max()) < 1e-12
    steps = np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), axis=1)
    assert steps.max() <= gap * (1 + 1e-12)
    r = np.where(uv[:, 1] == 0, uv[:, 0], np.where(uv[:, 0] == 1, 1 + uv[:, 1],
                                                   np.where(uv[:, 1] == 1, 3 - uv[:, 0], 4 - uv[:, 1])))
    assert np.all(np.diff(r) > 0)  # parameters run once around the square, counter-clockwise


def test_level_weights_scale_the_thin_plate_energy_by_cell_size():
    space = THBSpace((3, 3), (4, 4)).refine([(0, 0, 0), (0, 1, 0)])
    w = level_weights(space)
    levels = space.leaf_cells()[:, 0]
    assert np.array_equal(w, 0.25 ** levels)
    assert np.array_equal(level_weights(space, "length"), np.ones(levels.size))
    plain = functional_matrix(space)
    assert abs(functional_matrix(space, cell_weights=np.ones(levels.size)) - plain).max() < 1e-12 * abs(plain).max()
    assert abs(functional_matrix(space, cell_weights=w) - plain).max() > 1e-3 * abs(plain).max()


def test_indirect_method_takes_a_polyline_with_long_segments():
    """A polyline whose vertices cluster on one side: the BEM's uniform panels on the others held no vertex
    (refused with exit 2 before); its long segments are now sampled along their length."""
    t = np.linspace(0, 1, 40, endpoint=False)
    cluster = np.column_stack([t, 0.05 * t * (1 - t)])
    pts = np.vstack([cluster, [[1, 0], [1, 1], [0, 1]]])
    r = parameterize(pts, method="indirect", tol=1e-3, corners=[0, 40, 41, 42])
    assert r.quality.boundary_error <= 1e-3 and r.quality.certified_regular


@pytest.mark.slow
def test_fixed_energy_weight_stalls_at_kinks_and_the_scaled_one_converges():
    """colorado (501 vertices, kinks at almost every one): with the paper's fixed lambda the fit error stalls
    above 1e-5 however deep the levels; weighing the energy by 4^-level it meets 1e-5."""
    points, corners = outline("colorado")
    fixed = parameterize(points, method="linear", tol=1e-5, corners=corners)
    errors = [h.fit_error for h in fixed.history]
    assert fixed.stopped_by in ("max_levels", "stalled") and min(errors) > 5e-5
    assert errors[-1] > 0.9 * errors[-4]  # the last three levels gained less than 10 %
    scaled = parameterize(points, method="linear", tol=1e-5, corners=corners, scaled_energy=True)
    assert scaled.stopped_by == "tolerance" and scaled.history[-1].fit_error <= 1e-5


def test_layout_of_an_outline_with_a_straight_border_on_its_hull():
    """pennsylvania simplified to 300 vertices (``bench_outlines.py --vertices 300``) keeps a long, nearly straight
    southern border on its convex hull, subdivided into exactly collinear samples by the layout: the Delaunay
    triangulation used to give flat triangles of three of them and the split was refused after eight rounds.
    Its layout now tiles the outline."""
    from benchmarks.bench_outlines import resampled
    from thbcad.layout import Region, split_region

    points, _ = outline("pennsylvania")
    ring = resampled(points, 300)
    layout = split_region(Region.from_rings(ring))
    area = sum(shapely.Polygon(p.ring()[0]).area for p in layout.patches)
    assert area == pytest.approx(shapely.Polygon(ring).area, rel=1e-9)
    assert all(p.area > 0 for p in layout.patches)


def _patch_corner_angles(layout) -> np.ndarray:
    """(patches, 4) interior angles in degrees at every patch corner, from the sides' first and last segments."""
    out = []
    for patch in layout.patches:
        for k in range(4):
            back = patch.sides[k - 1].points[-2] - patch.sides[k].points[0]
            ahead = patch.sides[k].points[1] - patch.sides[k].points[0]
            out.append(np.degrees(np.arctan2(ahead[0] * back[1] - ahead[1] * back[0], ahead @ back)) % 360.0)
    return np.array(out).reshape(-1, 4)


@pytest.mark.parametrize("name", ["colorado", "slovakia"])
def test_layout_of_an_outline_keeps_its_triangles_and_patch_corners_away_from_zero(name):
    """An outline simplified as auto simplifies it at tol 1e-4. colorado's notches, steps of a few units'
    thousandths beside borders hundreds of units long, left the hand-made Delaunay refinement (within its budget
    of new vertices) 162 of 260 triangles below 20 degrees, down to 0.8, and patch corners of 0.8 degrees (min
    scaled Jacobian 0.014 at 1e-4, 0.0004 at 1e-5). slovakia had an arc halved at a sample beside its end (a
    179-degree patch corner at the centroid: 0.018). Triangle's refinement, its points on chords made arc
    bisections, and arcs halved near their middle: every triangle at least MIN_TRIANGLE_DEG (neither outline has
    a smaller angle), every patch corner between 25 and 165 degrees, and the patches tile the region."""
    from thbcad.layout import Region, simplified, split_region
    from thbcad.layout.triangulation import MIN_TRIANGLE_DEG

    points, _ = outline(name)
    region = Region.from_rings(points)
    layout = split_region(simplified(region, 0.25 * 1e-4 * region.diagonal).region)
    assert layout.triangulation.angles().min() >= MIN_TRIANGLE_DEG - 1e-6
    corners = _patch_corner_angles(layout)
    assert corners.min() > 25.0 and corners.max() < 165.0
    area = sum(shapely.Polygon(p.ring()[0]).area for p in layout.patches)
    assert area == pytest.approx(layout.region.polygon().area, rel=1e-9)


@pytest.mark.slow
def test_colorado_split_at_1e5_is_fit_for_analysis():
    """auto on colorado at tol 1e-5 (about 7 s): certified within the tolerance, and its minimum scaled Jacobian
    above 0.25 (0.0004 with the hand-made triangulation: a patch corner of 0.02 degrees)."""
    points, _ = outline("colorado")
    r = parameterize(points, tol=1e-5)
    assert r.is_multipatch and r.certified_regular and r.tolerance_met
    assert r.min_scaled_jacobian > 0.25


def _simplified_colorado() -> np.ndarray:
    """colorado simplified by shapely to 33 vertices (2e-4 of its diagonal): long segments between kinks."""
    points, _ = outline("colorado")
    diagonal = float(np.hypot(*np.ptp(points, axis=0)))
    return np.asarray(shapely.Polygon(points).simplify(2e-4 * diagonal).exterior.coords)[:-1]


def test_a_single_patch_of_a_polyline_is_judged_by_its_geometric_error():
    """A polyline's single patch meets the tolerance when its geometric (Hausdorff) error does, and is fitted
    along its segments to get there: colorado simplified to 33 vertices, tol 2.2e-4. Fitted at its vertices
    alone (the method on the boundary as given), the map passes them within the tolerance and bulges out by
    0.30 of the diagonal between them; the result is fitted along the segments (refitted once), its geometric
    error within the tolerance, confirmed against shapely's Hausdorff distance of the densified rings."""
    from thbcad.methods.options import FitOptions, MethodSettings
    from thbcad.methods.registry import linear
    from thbcad.quality import assess
    from test_polygon_properties import _hausdorff

    tol = 2.2e-4
    points = _simplified_colorado()
    assert len(points) == 33
    boundary = Boundary.from_points(points)
    at_vertices = linear(boundary, MethodSettings(fit=FitOptions(tol=tol)))
    q = assess(at_vertices.spline, boundary, tol=tol)
    assert q.boundary_error <= tol and q.geometric_boundary_error > 100 * tol  # what "met" meant before
    r = parameterize(points, method="linear", tol=tol, split=False)
    q = r.quality
    assert r.tolerance_met and r.report()["boundary_error"] == q.geometric_boundary_error <= tol
    assert r.details["refits"] == 1
    # the image sampled densely: its chords cut the rounded kinks (2000 a side put it 2.2e-4 off a vertex)
    t = np.linspace(0.0, 1.0, 40001)[:-1]
    o, z = np.ones_like(t), np.zeros_like(t)
    uv = np.vstack([np.c_[t, z], np.c_[o, t], np.c_[1 - t, o], np.c_[z, 1 - t]])
    image = shapely.LinearRing(r.spline.evaluate(uv))
    diagonal = boundary.diagonal
    ring = shapely.segmentize(shapely.LinearRing(points), diagonal / 4000.0)
    seen = _hausdorff(image, ring) / diagonal  # shapely's discrete Hausdorff distance, by an STRtree
    assert seen <= q.geometric_boundary_error * (1 + 1e-9) + 1e-6 and seen > 0.5 * q.geometric_boundary_error


@pytest.mark.parametrize("n", [50, 200, 800])
def test_samples_deviation_of_a_circle_is_its_sagitta_with_a_margin(n):
    """n samples of the unit circle, four of them corners: the estimate of the circle's distance from the
    samples' chords lies between the true sagitta 1 - cos(pi / n) and twice it."""
    from thbcad.boundary import samples_deviation

    t = 2 * np.pi * np.arange(n) / n
    deviation = samples_deviation(np.column_stack([np.cos(t), np.sin(t)]), [0, n // 4, n // 2, 3 * n // 4])
    sagitta = 1 - np.cos(np.pi / n)
    assert sagitta <= deviation <= 2 * sagitta


def test_points_of_a_smooth_curve_as_the_polyline_or_as_its_samples():
    """The wiggly rectangle's 200 samples at tol 1e-4, one linear patch: as the polyline through them (the
    default) the smooth map misses it by the chords' sagitta between the points, 4.7e-4 (not met); as samples
    of a curve (``samples_of_curves``) the same residual meets the tolerance, the sagitta allowed."""
    from thbcad import domains

    points = domains.wiggly_rectangle(n=200).points
    polyline = parameterize(points, method="linear", tol=1e-4, split=False)
    samples = parameterize(points, method="linear", tol=1e-4, split=False, samples_of_curves=True)
    assert not polyline.tolerance_met and polyline.quality.geometric_boundary_error > 4 * 1e-4
    assert samples.tolerance_met and samples.quality.boundary_error <= 1e-4 and samples.boundary.sampled_curves
    assert samples.boundary.sampling_deviation > 1e-4 * samples.boundary.diagonal
    # the summary's verdict names the figure each is judged by
    assert polyline.tolerance_verdict.startswith("NOT met: boundary error ")
    assert samples.quality.geometric_boundary_error > 1e-4  # the samples' sagitta: met by the residual
    assert samples.tolerance_verdict.startswith("met by the fit residual ")


def test_colorado_auto_above_gmsh_at_its_boundary_accuracy():
    """colorado, the one outline where a peer is regular (gmsh's transfinite mesh: min SJ 0.921, its boundary
    4.4e-4 of the diagonal from the polygon; BENCHMARKS.md), with the fixture's corners as gmsh has them: auto's
    linear map with C0 kink lines folds, so auto tries the linear map without them (the notches rounded within
    the tolerance) at SMOOTH_LAMBDA, certified, and the quality stage lifts its certified minimum scaled
    Jacobian above gmsh's sampled one, its geometric error within 4.4e-4; the kink-lines map is listed, folded."""
    from thbcad.methods.registry import SMOOTH_LAMBDA

    points, corners = outline("colorado")
    r = parameterize(points, tol=4.4e-4, corners=corners)
    assert r.ok and r.method == "linear" and r.quality.geometric_boundary_error <= 4.4e-4
    assert r.quality.certified_min_scaled_jacobian > 0.921 and r.details["improvement"]["accepted"]
    assert r.lam == SMOOTH_LAMBDA and not r.details["kink_lines"]["enabled"]
    kinked, smooth = r.details["tried"][:2]
    assert "variant" not in kinked and not kinked["certified_regular"]
    assert smooth["variant"].startswith("without kink lines") and smooth["certified_regular"]


def test_a_triangle_of_samples_of_curves_is_split():
    """Three points said to sample curves: no four-sided boundary to estimate their deviation from, so auto
    splits them as curves with none allowed (as it splits the same points as a polyline), not exit 2."""
    result = parameterize([[0.0, 0.0], [1.0, 0.0], [0.5, 1.0]], samples_of_curves=True)
    assert result.is_multipatch and result.ok and not result.layout.region.polyline
