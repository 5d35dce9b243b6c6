"""A split face of sampled curves (CAD edges, G+Smo curves): its patches follow the curves between the samples.

A fit at the samples alone can meet them and swing out between them (a face of gmsh's as1-tu-203: a patch at a
hole, residual 2e-6, 3 % of its size off the samples' polyline, reported within the tolerance). The patch's
figure is now the larger of the residual and the geometric error against the samples' polyline less how far
that polyline may stray from the curves (``sampling_deviation``); a patch that swings out is fitted again with
points between the samples on a cubic Hermite interpolant of them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import thbcad
from thbcad.geometry.curves import BSplineCurve, chord_deviation, sample_parameters
from thbcad.geometry.square import side_parameter

AS1 = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples" / "api" / "as1-tu-203.stp"
need_as1 = pytest.mark.skipif(not AS1.is_file(), reason=f"gmsh's example STEP file is absent ({AS1})")


def _map_boundary_distances(result) -> list[float]:
    """Per patch, the largest distance (relative to the patch's diagonal) of its map's boundary, at 4 x 2,001
    points, from the patch's own boundary polyline (shapely): an independent dense check."""
    import shapely

    s = np.linspace(0.0, 1.0, 2001)
    uv = np.vstack([np.c_[s, 0 * s], np.c_[1 + 0 * s, s], np.c_[s[::-1], 1 + 0 * s], np.c_[0 * s, s[::-1]]])
    out = []
    for patch in result.patches:
        ring = shapely.LinearRing(patch.boundary.points)
        xy = patch.spline.evaluate(uv)
        out.append(float(shapely.distance(shapely.points(xy), ring).max()) / patch.boundary.diagonal)
    return out


@pytest.fixture(scope="module")
def as1_face():
    from thbcad.cad import read_faces

    return read_faces(str(AS1), "planar")[4].face  # a 20 x 15 plate with a hole of radius 5


def _edge_distance(result, face) -> float:
    """Largest distance of the patch sides on the face's boundary (2,001 points each) from the face's edges
    sampled at a chord tolerance of 1e-7 of the face size, relative to the face's diagonal."""
    import shapely

    from thbcad.cad import face_region
    from thbcad.geometry.square import side_points

    rings = face_region(face, tolerance=1e-7)[0].rings
    edges = shapely.MultiLineString([np.vstack([r, r[:1]]) for r in rings])
    s = np.linspace(0.0, 1.0, 2001)
    on_edges = [result.patches[i].spline.evaluate(side_points(k, s)) for i, k in result.layout.boundary_sides()]
    return float(shapely.distance(shapely.points(np.vstack(on_edges)), edges).max()) / result.diagonal


@pytest.mark.slow  # about 3 s with the STEP file's reading
@need_as1
def test_a_split_cad_face_follows_its_edges_between_the_samples(as1_face):
    """At tol 1e-4 the split face is sampled at a quarter of the tolerance (the region carries that chord
    tolerance); every patch's map stays within its tolerance plus that allowance of the samples' polyline,
    checked densely, and within the tolerance of the CAD edges themselves (before, sampled at 1e-3 and fitted
    at the samples only: 3.1e-2 of a patch's size off its samples, reported as met)."""
    from thbcad.cad.occ import face_size
    from thbcad.cad.sampling import split_sample_tolerance

    result = thbcad.parameterize(as1_face, tol=1e-4)
    deviation = result.layout.region.sampling_deviation
    assert deviation == pytest.approx(split_sample_tolerance(1e-4) * face_size(as1_face), rel=1e-12)
    assert split_sample_tolerance(1e-4) == 2.5e-5 and split_sample_tolerance(1.0) == 1e-3
    assert result.ok and len(result.patches) > 4
    for patch, distance in zip(result.patches, _map_boundary_distances(result)):
        assert distance <= 1.001 * (1e-4 * result.diagonal + deviation) / patch.boundary.diagonal
    assert _edge_distance(result, as1_face) <= 1e-4


def test_a_fit_that_swings_out_between_the_samples_misses_the_tolerance(monkeypatch):
    """A 20 x 15 plate with a hole of radius 5 sampled at 20 points (its samples' polyline up to the sagitta from
    the circle: the sampling deviation), tol 1e-4, one fit per patch at the samples alone (no refit, no points
    between the samples): patches at the hole swing out between the samples (dense check above the tolerance
    plus the allowance; at as1-tu-203's plate before Triangle's layout), and their figure says so: every patch
    that strays farther than its tolerance plus the allowance is marked as missing it, and the face too."""
    import thbcad.multipatch as multipatch
    from thbcad.layout import Region

    monkeypatch.setattr(multipatch, "_between_samples", lambda outline, gap, deviation: outline)
    monkeypatch.setattr(multipatch, "MAX_RESAMPLINGS", 0)
    corners = np.array([[-10.0, -7.5], [10.0, -7.5], [10.0, 7.5], [-10.0, 7.5]])
    s = np.linspace(0.0, 1.0, 9)[:-1, None]
    outer = np.vstack([a + s * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))])
    angle = np.linspace(0.0, 2 * np.pi, 20, endpoint=False)
    deviation = 5.0 * (1.0 - np.cos(np.pi / 20))
    region = Region.from_rings(outer, [np.c_[5.0 * np.cos(angle), 5.0 * np.sin(angle)]], polyline=False,
                               sampling_deviation=deviation)
    result = thbcad.parameterize(region, tol=1e-4, method="linear")
    distances = _map_boundary_distances(result)
    strays = [patch for patch, distance in zip(result.patches, distances)
              if distance > 1.001 * (1e-4 * result.diagonal + deviation) / patch.boundary.diagonal]
    assert strays, "the fit at the samples alone no longer swings out: this test lost its subject"
    assert not any(patch.tolerance_met for patch in strays)
    assert not result.tolerance_met


def test_points_between_samples_lie_on_the_curve_and_keep_the_samples():
    """_between_samples on a patch of a sparsely sampled circle (12 samples a quarter): the samples kept bit
    for bit with their parameters, the new points a third as far from the circle as the chords at most, each side's
    parameters increasing along it, and the corners where they were."""
    from thbcad.boundary import Boundary
    from thbcad.multipatch import _between_samples

    r = 5.0
    arc = np.linspace(0.0, np.pi / 2, 13)
    points = np.vstack([[0.0, 0.0], np.c_[r * np.cos(arc), r * np.sin(arc)]])  # a quarter disc
    outline = Boundary.from_points(points, corners=[0, 1, 7, 13])
    chord_sag = r * (1 - np.cos(np.pi / 48))
    dense = _between_samples(outline, gap=0.05, deviation=2 * chord_sag)
    assert len(dense.points) > 5 * len(outline.points)
    kept = np.flatnonzero((dense.points[:, None, :] == outline.points[None, :, :]).all(axis=2).any(axis=1))
    assert kept.size == outline.points.shape[0]
    assert np.array_equal(dense.parameters[kept], outline.parameters)
    assert np.array_equal(dense.points[dense.corners], outline.points[outline.corners])
    on_arc = np.arange(dense.corners[1], dense.corners[3] + 1)  # sides 1 and 2 (the two radii are straight)
    assert np.abs(np.hypot(*dense.points[on_arc].T) - r).max() < 0.35 * chord_sag  # PCHIP: 0.29
    corners = [*dense.corners.tolist(), len(dense.points)]
    for k in range(4):
        t = side_parameter(dense.parameters[corners[k]:corners[k + 1]], k)
        assert t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] < 1.0
    assert _between_samples(outline, gap=10.0, deviation=chord_sag) is outline  # no two samples that far apart
    # with no deviation allowed the points are the chords' (as a polyline's)
    flat = _between_samples(outline, gap=0.05, deviation=0.0)
    assert np.hypot(*flat.points[on_arc].T).max() <= r * (1 + 1e-15)


def test_chord_deviation_of_a_parabola_holds_its_largest_distance():
    """chord_deviation of a parabola (whose distance from a chord peaks at the parameter's midpoint, a probe):
    at least the largest distance over 1,001 points of every sampled span (brute force), at most its margin
    (5 %) above."""
    curve = BSplineCurve(2, [0, 0, 0, 1, 1, 1], [[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    estimate = chord_deviation([curve], samples_per_curve=8)
    t = sample_parameters(curve, 8, include_end=True)
    worst = 0.0
    for t0, t1 in zip(t[:-1], t[1:]):
        a, b = curve.evaluate([t0])[0], curve.evaluate([t1])[0]
        p = curve.evaluate(np.linspace(t0, t1, 1001))
        d = b - a
        worst = max(worst, float(np.abs((p - a) @ np.array([-d[1], d[0]])).max() / np.linalg.norm(d)))
    assert worst <= estimate <= 1.05 * worst * (1 + 1e-9)
    assert chord_deviation([curve], samples_per_curve=32) < estimate / 10  # ~ 1 / samples^2


@pytest.mark.slow  # about 4 s
def test_convert_samples_a_split_face_at_a_quarter_of_its_tolerance():
    """thbcad convert, no --sample-tol: a face with a hole, and one without that auto splits (a triangle: its
    single patch has a 180-degree corner, poor for analysis), are split from samples at a quarter of the tolerance (the
    patches' region says so), a face that stays one patch at the default 1e-3 (its boundary's points)."""
    import build123d as bd

    from thbcad.cad import face_boundary
    from thbcad.cad.occ import face_size
    from thbcad.cad.sampling import DEFAULT_TOLERANCE, split_sample_tolerance
    from thbcad.convert import ConvertOptions, _parameterize_face, _parameterize_holed_face

    options = ConvertOptions(tol=1e-4)
    assert options.sample_tolerance is None
    holed = (bd.Rectangle(20, 15) - bd.Circle(5)).faces()[0]
    triangle = bd.Face(bd.Wire.make_polygon([(0, 0), (4, 0), (1, 3)], close=True))
    for face, split in ((holed, _parameterize_holed_face(holed.wrapped, options, {}, {})),
                        (triangle, _parameterize_face(face_boundary(triangle.wrapped), options, {}, {}))):
        assert split.is_multipatch and split.ok
        assert split.layout.region.sampling_deviation == pytest.approx(
            split_sample_tolerance(1e-4) * face_size(face.wrapped), rel=1e-12)
    plate = bd.Rectangle(4, 3).faces()[0]
    single = _parameterize_face(face_boundary(plate.wrapped), options, {}, {})
    assert not getattr(single, "is_multipatch", False) and single.ok
    assert face_boundary(plate.wrapped).tolerance == pytest.approx(DEFAULT_TOLERANCE * face_size(plate.wrapped))


@settings(max_examples=25, deadline=None)
@given(a=st.floats(1.0, 5.0), b=st.floats(0.5, 3.0), n=st.integers(6, 40), seed=st.integers(0, 2**31 - 1))
def test_points_between_samples_of_an_ellipse_stay_near_it(a, b, n, seed):
    """A quarter ellipse (its centre and n + 1 samples of its arc at irregular angles, the corners the centre,
    the arc's ends and one sample between): _between_samples with the samples' own chord sagitta as the
    allowed deviation inserts points (the samples kept with their parameters) that lie within that sagitta of
    the samples' polyline and within twice it of the ellipse (measured against 200,000 of its points, a k-d
    tree)."""
    import shapely
    from scipy.spatial import cKDTree

    from thbcad.boundary import Boundary
    from thbcad.multipatch import _between_samples

    rng = np.random.default_rng(seed)
    angles = np.clip((np.arange(n + 1) + rng.uniform(-0.4, 0.4, n + 1)) * (np.pi / 2) / n, 0.0, np.pi / 2)
    angles[0], angles[-1] = 0.0, np.pi / 2
    arc = np.c_[a * np.cos(angles), b * np.sin(angles)]
    outline = Boundary.from_points(np.vstack([[0.0, 0.0], arc]), corners=[0, 1, 1 + n // 2, n + 1])
    fine = np.linspace(0.0, np.pi / 2, 200000)
    distance = cKDTree(np.c_[a * np.cos(fine), b * np.sin(fine)]).query  # (distances, indices)
    sagitta = distance(0.5 * (arc[1:] + arc[:-1]))[0].max()
    dense = _between_samples(outline, gap=outline.perimeter / 256, deviation=sagitta)
    assert len(dense.points) > 2 * len(outline.points)  # points were inserted (not the samples given back)
    kept = np.flatnonzero((dense.points[:, None, :] == outline.points[None, :, :]).all(axis=2).any(axis=1))
    assert kept.size == len(outline.points) and np.array_equal(dense.parameters[kept], outline.parameters)
    on_arc = np.arange(dense.corners[1], dense.corners[3] + 1)  # sides 1 and 2: the arc
    polyline = shapely.LineString(arc)
    assert shapely.distance(shapely.points(dense.points[on_arc]), polyline).max() <= sagitta * (1 + 1e-9)
    assert distance(dense.points[on_arc])[0].max() <= 2 * sagitta + 1e-5  # the ellipse's discretisation < 1e-5


def test_the_sampling_deviation_is_a_length_in_the_boundarys_units():
    """A Boundary of exact curves carries its samples' chord deviation (chord_deviation of its curves); in
    working coordinates it is scaled with the points, as the diagonal is."""
    from dataclasses import replace

    from thbcad.boundary import Boundary
    from thbcad.geometry.local import LocalCoordinates

    curve = BSplineCurve(2, [0, 0, 0, 1, 1, 1], [[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    back = BSplineCurve(1, [0, 0, 1, 1], [[3.0, 0.0], [0.0, 0.0]])
    boundary = Boundary.from_curves([curve, back], samples_per_curve=16)
    assert boundary.sampling_deviation > 0.0
    assert boundary.sampling_deviation == pytest.approx(chord_deviation([curve, back], 16), rel=1e-12)
    moved = replace(boundary, points=boundary.points * 1000.0 + 5e5, diagonal=boundary.diagonal * 1000.0,
                    sampling_deviation=boundary.sampling_deviation * 1000.0)
    local = LocalCoordinates.of(moved.points)
    working = local.boundary_to_local(moved)
    assert working.sampling_deviation == pytest.approx(moved.sampling_deviation / local.scale, rel=1e-15)
    assert working.sampling_deviation / working.diagonal == pytest.approx(
        boundary.sampling_deviation / boundary.diagonal, rel=1e-12)


@pytest.mark.slow  # about 7 s
def test_a_split_face_is_sampled_within_a_quarter_of_the_tolerance_of_its_diagonal():
    """The fit tolerance is relative to the face's box diagonal, the sampler's to the face's size (outer wire
    length / pi): for a comb with a round hole the size is over twice the diagonal, and split_face_region samples
    it again so that the samples' chord deviation is at most a quarter of the tolerance of the diagonal (the
    first guess, the tolerance as if the two were alike, is coarser)."""
    import build123d as bd

    from thbcad.cad import face_region, split_face_region
    from thbcad.cad.sampling import split_sample_tolerance

    teeth = [p for i in range(6) for p in ((2 * i, 0), (2 * i + 1, 0), (2 * i + 1, -8), (2 * i + 2, -8))][:-2]
    comb = bd.Face(bd.Wire.make_polygon([*teeth, (11, 2), (0, 2)], close=True))
    face = (comb - bd.Pos(5.5, 1.0) * bd.Circle(0.6)).faces()[0]
    region, _ = split_face_region(face.wrapped, 1e-4)
    assert region.num_holes == 1
    assert region.sampling_deviation <= 0.25 * 1e-4 * region.diagonal * (1 + 1e-12)
    naive, _ = face_region(face.wrapped, tolerance=split_sample_tolerance(1e-4))
    assert naive.sampling_deviation > 1.5 * region.sampling_deviation


@pytest.mark.parametrize("bad", [float("nan"), -1e-3, float("inf")])
def test_a_region_refuses_a_sampling_deviation_that_is_no_length(bad):
    """A NaN would switch the patches' check between the samples off (max(x, nan) is x): refused, typed."""
    from thbcad.errors import BoundaryError
    from thbcad.layout import Region

    with pytest.raises(BoundaryError, match="sampling_deviation"):
        Region.from_rings(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float), polyline=False, sampling_deviation=bad)


def test_a_transformed_boundary_keeps_its_samples_of_curves():
    """Boundary.transformed keeps sampled_curves and scales the sampling deviation by the largest stretch."""
    from thbcad.boundary import Boundary

    curve = BSplineCurve(2, [0, 0, 0, 1, 1, 1], [[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    back = BSplineCurve(1, [0, 0, 1, 1], [[3.0, 0.0], [0.0, 0.0]])
    boundary = Boundary.from_curves([curve, back], samples_per_curve=16)
    image = boundary.transformed(np.array([[3.0, 0.0], [0.0, 0.5]]), [10.0, -2.0])
    assert image.sampled_curves == boundary.sampled_curves
    assert image.sampling_deviation == pytest.approx(3.0 * boundary.sampling_deviation, rel=1e-12)
