"""thbcad.cad on faces built with build123d (and CadQuery when installed) and on gmsh's STEP files."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from thbcad.cad import (  # noqa: E402
    FaceBoundary,
    FaceFailure,
    describe_faces,
    face_boundaries,
    face_area,
    face_boundary,
    read_faces,
)
from thbcad.errors import BoundaryError, FormatError, UnsupportedFaceError  # noqa: E402

GMSH_DOC = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples"
AS1 = GMSH_DOC / "api" / "as1-tu-203.stp"
COMPONENT8 = GMSH_DOC / "boolean" / "component8.step"


# ---------------------------------------------------------------------------------------------- test faces
def plate_with_spline_side() -> "bd.Face":
    edges = [bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)),
             bd.Edge.make_spline([(4, 2), (2, 3), (0, 2)]), bd.Edge.make_line((0, 2), (0, 0))]
    return bd.Face(bd.Wire(edges))


def rounded_rectangle(w=4.0, h=2.0, r=0.5) -> "bd.Face":
    return bd.RectangleRounded(w, h, r).faces()[0]


def l_shape() -> "bd.Face":
    return bd.Polygon((0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2), align=None).faces()[0]


def hexagon() -> "bd.Face":
    return bd.RegularPolygon(1.0, 6).faces()[0]


def face_with_hole() -> "bd.Face":
    return (bd.Rectangle(4, 4) - bd.Circle(1)).faces()[0]


def cylinder_face() -> "bd.Face":
    return bd.Cylinder(1, 2).faces().filter_by(bd.GeomType.CYLINDER)[0]


def kinked_bspline_face() -> "bd.Face":
    """Unit-height plate whose edge (0,0)->(2,0)->(2,1) is ONE quadratic B-spline with a C0 knot at (2, 0)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge
    from OCP.Geom import Geom_BSplineCurve
    from OCP.gp import gp_Pnt
    try:
        from OCP.TColgp import TColgp_Array1OfPnt
        from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal
    except ImportError:  # OCP >= 8 names the NCollection arrays differently
        from OCP.OCP.collections import Array1_double as TColStd_Array1OfReal
        from OCP.OCP.collections import Array1_gp_Pnt as TColgp_Array1OfPnt
        from OCP.OCP.collections import Array1_int as TColStd_Array1OfInteger

    poles = TColgp_Array1OfPnt(1, 5)
    for i, p in enumerate([(0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 0.5, 0), (2, 1, 0)], start=1):
        poles.SetValue(i, gp_Pnt(*p))
    knots, mults = TColStd_Array1OfReal(1, 3), TColStd_Array1OfInteger(1, 3)
    for i, (k, m) in enumerate([(0.0, 3), (1.0, 2), (2.0, 3)], start=1):
        knots.SetValue(i, k)
        mults.SetValue(i, m)
    spline = bd.Edge(BRepBuilderAPI_MakeEdge(Geom_BSplineCurve(poles, knots, mults, 2)).Edge())
    return bd.Face(bd.Wire([spline, bd.Edge.make_line((2, 1), (0, 1)), bd.Edge.make_line((0, 1), (0, 0))]))


def corner_points_3d(fb: FaceBoundary) -> np.ndarray:
    return fb.points_3d[fb.corners]


def assert_same_point_set(a: np.ndarray, b: np.ndarray, tol: float) -> None:
    """Each point of a has a point of b within tol (order free)."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    assert d.min(axis=1).max() < tol, d.min(axis=1)


def area_bound(fb: FaceBoundary) -> float:
    # chord deviation <= delta on every segment, so |A_poly - A| <= delta * perimeter (the 2/3 factor of a
    # parabolic segment dropped)
    return fb.tolerance * fb.perimeter


# ------------------------------------------------------------------------------------------------- tests
def test_import_is_cheap():
    code = "import sys, thbcad.cad; assert 'OCP' not in sys.modules and 'build123d' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cad_sits_below_the_methods_and_the_api():
    """thbcad.cad imports neither the methods nor the API layers that use it (nor OCP at import time)."""
    code = ("import sys, thbcad.cad.faces, thbcad.cad.step_io, thbcad.cad.surfaces; "
            "above = [m for m in sys.modules if m.split('.')[:2] in (['thbcad', 'methods'], ['thbcad', 'api'], "
            "['thbcad', 'convert'], ['thbcad', 'outputs'], ['thbcad', 'plot'])]; "
            "assert not above and 'OCP' not in sys.modules, above")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_corner_choosers_have_distinct_names():
    """The CAD corner choice (from corner candidates) and the polyline one are two functions, two names."""
    import thbcad.boundary
    import thbcad.cad
    from thbcad.cad import corners

    assert thbcad.cad.choose_face_corners is corners.choose_face_corners is not thbcad.boundary.choose_corners
    with pytest.raises(ImportError):
        from thbcad.cad.faces import choose_corners  # noqa: F401


@pytest.mark.slow
def test_build123d_face_does_not_import_cadquery():
    code = ("import sys, build123d as bd, thbcad.cad as c; c.face_boundary(bd.Rectangle(2, 1).faces()[0]); "
            "c.describe_faces(bd.Box(1, 1, 1)); assert 'cadquery' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_plate_with_spline_side():
    face = plate_with_spline_side()
    fb = face_boundary(face)
    assert fb.edge_types == ("Line", "Line", "BSplineCurve", "Line")
    assert fb.corner_source == "sharp"
    assert_same_point_set(corner_points_3d(fb), np.array([[0, 0, 0], [4, 0, 0], [4, 2, 0], [0, 2, 0.0]]), 1e-9)
    assert fb.corners[0] == 0 and np.all(np.diff(fb.corners) > 0)
    assert abs(fb.face_area - face.area) < 1e-9
    err = abs(fb.sampled_area - fb.face_area)
    assert 0 < err <= area_bound(fb)
    assert fb.sampled_area < fb.face_area  # chords of a convex spline side cut area off
    # the area error falls with the chord tolerance (second order: about 100x less for 100x smaller tolerance)
    coarse = face_boundary(face, tolerance=1e-2, max_spacing=1.0)
    fine = face_boundary(face, tolerance=1e-4, max_spacing=1.0)
    e_coarse, e_fine = (abs(b.sampled_area - b.face_area) for b in (coarse, fine))
    assert e_fine <= area_bound(fine) and e_coarse <= area_bound(coarse)
    assert e_fine < e_coarse / 10  # bisection: deviation lands in (tol/4, tol], ratio 25..400
    # per-point edge indices: each edge's samples are one contiguous run, in walk order
    runs = np.flatnonzero(np.diff(np.roll(fb.edge_index, -fb.edges[0].start)) != 0)
    assert len(runs) == 3
    assert sum(e.count for e in fb.edges) == len(fb.points)
    # lines are sampled only every max_spacing; the spline densely enough for the chord tolerance
    assert fb.points.shape == (len(fb.edge_index), 2)


def test_frame_round_trip_and_points_on_face():
    fb = face_boundary(plate_with_spline_side())
    f = fb.frame
    axes = np.array([f.x_axis, f.y_axis, f.normal])
    assert np.allclose(axes @ axes.T, np.eye(3), atol=1e-15)
    assert np.allclose(np.cross(f.x_axis, f.y_axis), f.normal, atol=1e-15)
    p3 = fb.points_3d
    assert np.abs(f.offset(p3)).max() < 1e-12
    assert np.abs(f.to_3d(f.to_2d(p3)) - p3).max() < 1e-12
    assert np.abs(f.to_2d(f.to_3d(fb.points)) - fb.points).max() < 1e-12
    assert np.allclose(f.normal, [0, 0, 1])  # build123d's XY face looks up: outer wire CCW seen from +z


def test_reversed_face_keeps_ccw_and_outward_normal():
    bottom = bd.Box(2, 3, 1).faces().sort_by(bd.Axis.Z)[0]
    fb = face_boundary(bottom)
    assert np.allclose(fb.frame.normal, [0, 0, -1])
    assert fb.sampled_area == pytest.approx(6.0, abs=1e-12) and not fb.warnings


@pytest.mark.parametrize("make", [plate_with_spline_side, rounded_rectangle, l_shape])
def test_tilted_plane_gives_same_shape_up_to_rigid_motion(make):
    face = make()
    moved = face.rotate(bd.Axis((1, 2, 3), (1, 1, 0.3)), 37).translate((5, -2, 7))
    a, b = face_boundary(face), face_boundary(moved)
    assert b.sampled_area == pytest.approx(a.sampled_area, rel=1e-9)
    assert b.perimeter == pytest.approx(a.perimeter, rel=1e-9)
    assert np.allclose(np.sort(b.corner_angles), np.sort(a.corner_angles), atol=1e-6)
    # rigid 2-D motion (rotation, no reflection) taking a's corners to b's, by least squares (Kabsch)
    ca, cb = a.points[a.corners], b.points[b.corners]
    best = None
    for shift in range(4):
        q = np.roll(cb, shift, axis=0)
        pa, pb = ca - ca.mean(0), q - q.mean(0)
        u, _, vt = np.linalg.svd(pa.T @ pb)
        r = (u @ vt).T
        if np.linalg.det(r) < 0:
            continue
        res = np.abs(pa @ r.T - pb).max()
        if best is None or res < best[0]:
            best = (res, r, q.mean(0) - ca.mean(0) @ r.T)
    res, r, t = best
    assert res < 1e-9
    mapped = a.points @ r.T + t
    assert_same_point_set(mapped, b.points, 1e-9)
    # and the 3-D points of the moved face are the moved 3-D points
    assert np.abs(b.frame.offset(b.points_3d)).max() < 1e-12


def test_rounded_rectangle_corners_are_fillet_midpoints():
    w, h, r = 4.0, 2.0, 0.5
    fb = face_boundary(rounded_rectangle(w, h, r))
    assert fb.corner_source == "fillet"
    assert not [c for c in fb.candidates if c.kind in ("joint", "kink") and abs(c.turning) > 1e-6]
    assert fb.edge_types.count("Circle") == 4 and fb.edge_types.count("Line") == 4
    s = r / math.sqrt(2)
    expected = np.array([[sx * (w / 2 - r + s), sy * (h / 2 - r + s), 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    # the sample nearest to the arc midpoint: within one sample spacing on the arc (max_turn 10 deg)
    assert_same_point_set(corner_points_3d(fb), expected, r * math.radians(10))
    assert np.allclose(fb.corner_angles, 90.0)
    assert 0 < fb.face_area - fb.sampled_area <= area_bound(fb)
    assert fb.face_area == pytest.approx(w * h - (4 - math.pi) * r * r, rel=1e-12)


def test_six_corners_maximal_quadrilateral():
    fb = face_boundary(l_shape())
    conv = [c for c in fb.candidates if c.kind == "joint" and c.turning > 0]
    conc = [c for c in fb.candidates if c.kind == "joint" and c.turning < 0]
    assert len(conv) == 5 and len(conc) == 1
    assert np.allclose(fb.points_3d[conc[0].index], [1, 1, 0])
    chosen = fb.points[fb.corners]
    assert not np.any(np.all(np.isclose(fb.points_3d[fb.corners], [1, 1, 0]), axis=1))  # not the reflex one
    # the largest quadrilateral on 4 of the 5 convex corners (area 3) would put the reflex vertex and the
    # fifth convex one in one side; the corners that put them on opposite sides leave out (0, 0): area 1.5
    assert_same_point_set(corner_points_3d(fb), np.array([[2, 0, 0], [2, 1, 0], [1, 2, 0], [0, 2, 0.0]]), 1e-12)
    x, y = chosen[:, 0], chosen[:, 1]
    assert 0.5 * (x @ np.roll(y, -1) - np.roll(x, -1) @ y) == pytest.approx(1.5, abs=1e-12)
    sides = (np.searchsorted(fb.corners, [conc[0].index, int(np.argmin(np.linalg.norm(fb.points_3d, axis=1)))],
                             side="right") - 1) % 4
    assert abs(sides[0] - sides[1]) == 2

    hexa = face_boundary(hexagon())
    assert len([c for c in hexa.candidates if c.kind == "joint" and c.turning > 0]) == 6
    q = hexa.points[hexa.corners]
    x, y = q[:, 0], q[:, 1]
    assert 0.5 * (x @ np.roll(y, -1) - np.roll(x, -1) @ y) == pytest.approx(math.sqrt(3), abs=1e-9)


def test_kink_inside_bspline_edge_is_a_corner():
    fb = face_boundary(kinked_bspline_face())
    kinks = [c for c in fb.candidates if c.kind == "kink"]
    assert len(kinks) == 1
    assert np.allclose(fb.points_3d[kinks[0].index], [2, 0, 0], atol=1e-12)
    assert kinks[0].turning_deg == pytest.approx(90.0, abs=1e-9)
    assert_same_point_set(corner_points_3d(fb), np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0.0]]), 1e-12)
    assert fb.sampled_area == pytest.approx(2.0, abs=1e-12)  # straight pieces: sampled exactly


def test_user_corners():
    face = l_shape()
    fb = face_boundary(face, corners=[(0, 0, 0), (2, 0, 0), (1, 1, 0), (0, 2, 0)])
    assert fb.corner_source == "user"
    assert_same_point_set(corner_points_3d(fb), np.array([[0, 0, 0], [2, 0, 0], [1, 1, 0], [0, 2, 0.0]]), 1e-12)
    by_edge = face_boundary(face, corners=[0, 1, 2, 4])
    assert len(set(by_edge.corners.tolist())) == 4
    with pytest.raises(BoundaryError, match="exactly 4"):
        face_boundary(face, corners=[0, 1, 2])
    with pytest.raises(BoundaryError, match="away from the face boundary"):
        face_boundary(face, corners=[(0, 0, 0), (2, 0, 0), (1.5, 1.5, 0), (0, 2, 0)])


def test_hole_refused():
    with pytest.raises(UnsupportedFaceError, match=r"has 1 hole .*simply connected"):
        face_boundary(face_with_hole())


def test_cylinder_refused():
    with pytest.raises(UnsupportedFaceError, match=r"not planar \(surface type Cylinder"):
        face_boundary(cylinder_face())


def test_accepts_topods_and_refuses_multi_face_objects():
    face = l_shape()
    a = face_boundary(face.wrapped)
    b = face_boundary(face)
    assert np.array_equal(a.points, b.points)
    with pytest.raises(UnsupportedFaceError, match="6 faces"):
        face_boundary(bd.Box(1, 1, 1))
    with pytest.raises(UnsupportedFaceError, match="cannot take a face"):
        face_boundary(42)


def test_multi_face_shape_describe_and_boundaries(tmp_path):
    part = bd.Box(4, 4, 2) - bd.Cylinder(0.5, 2)
    rows = describe_faces(part)
    assert len(rows) == 7
    assert sum(r["planar"] for r in rows) == 6 and sum(r["holes"] for r in rows) == 2
    assert sorted(r["corners"] for r in rows if r["ok"]) == [4, 4, 4, 4]
    res = face_boundaries(part)
    fails = [r for r in res if isinstance(r, FaceFailure)]
    assert len(res) == 7 and len(fails) == 3
    assert sorted(f.reason.split(" (")[0] for f in fails) == ["the face has 1 hole", "the face has 1 hole",
                                                              "the face is not planar"]
    # BREP file round trip with face selection
    from OCP.BRepTools import BRepTools

    path = tmp_path / "part.brep"
    BRepTools.Write_s(part.wrapped, str(path))
    assert len(read_faces(path)) == 7
    assert len(read_faces(path, select="planar")) == 6
    (largest,) = read_faces(path, select="largest")
    assert face_area(largest.face) == pytest.approx(4 * 4 - math.pi * 0.25, rel=1e-9)  # top or bottom
    with pytest.raises(UnsupportedFaceError, match="1 hole"):
        largest.boundary()
    assert [r.index for r in read_faces(path, select="0,2")] == [0, 2]
    with pytest.raises(FormatError, match="out of range"):
        read_faces(path, select=[7])
    with pytest.raises(FormatError, match="unknown CAD file type"):
        read_faces(tmp_path / "part.iges")
    with pytest.raises(FormatError, match="no such file"):
        read_faces(tmp_path / "missing.step")


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(0.0, 2 * math.pi), min_size=4, max_size=9, unique=True),
       st.floats(0.3, 3.0), st.floats(0.0, 2 * math.pi))
@example(angles=[0.0, 2.0, 2.5, 2.25], radius=1.0, tilt=0.0)  # a 14-degree vertex: three sharp corners + a flat
def test_convex_polygons(angles, radius, tilt):
    """Random convex polygons in a random plane: exact area; the four corners are vertices when at least four
    vertices turn by more than min_corner_deg (20 degrees), else those vertices plus flat points."""
    ang = np.sort(np.asarray(angles))
    if np.min(np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))) < 0.2:
        return  # near-duplicate vertices: not an interesting CAD face
    gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))
    turning = np.degrees(0.5 * (gaps + np.roll(gaps, 1)))  # exterior angle at vertex i of the inscribed polygon
    if np.any(np.abs(turning - 20.0) < 0.5):
        return  # at the eligibility threshold (min_corner_deg = 20): either answer is right
    verts = [(radius * math.cos(a), radius * math.sin(a)) for a in ang]
    axis, deg = bd.Axis((0, 0, 0), (1, 0.5, 0.2)), math.degrees(tilt)
    face = bd.Polygon(*verts, align=None).faces()[0].rotate(axis, deg)
    fb = face_boundary(face)
    assert fb.sampled_area == pytest.approx(face.area, rel=1e-12)
    assert len(fb.corners) == 4
    v3 = np.array([tuple(v) for v in face.vertices()])
    eligible = np.array([tuple(bd.Vertex(x, y, 0).rotate(axis, deg)) for (x, y), t in zip(verts, turning) if t > 20])
    if len(eligible) >= 4:  # the four corners are polygon vertices
        assert fb.corner_source == "sharp"
        assert_same_point_set(corner_points_3d(fb), v3, 1e-9)
    else:  # every vertex that turns enough is a corner, the others are flat midpoints of long stretches
        assert fb.corner_source == ("sharp+flat" if len(eligible) else "flat")
        assert_same_point_set(eligible, corner_points_3d(fb), 1e-9)


def test_to_boundary():
    for make in (plate_with_spline_side, rounded_rectangle, l_shape):
        fb = face_boundary(make())
        b = fb.to_boundary()
        assert np.array_equal(np.asarray(b.corners), fb.corners)
        assert np.allclose(b.points, fb.points)


# --------------------------------------------------------------------------------- sampling tolerance
def occ_points(edge, u) -> np.ndarray:
    """3-D points of an edge at curve parameters u, by BRepAdaptor_Curve (the location of the edge applied)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve

    adaptor = BRepAdaptor_Curve(edge)
    out = []
    for x in np.ravel(u):
        p = adaptor.Value(float(x))
        out.append((p.X(), p.Y(), p.Z()))
    return np.array(out).reshape(np.shape(u) + (3,))


def polyline_deviation(fb: FaceBoundary, per_edge: int = 3000) -> float:
    """Largest distance (relative to the face size) from dense points of the true edges (BRepAdaptor_Curve at
    uniform parameters, independent of the samples' parameters) to the samples' closed polygon."""
    import shapely
    from OCP.BRepAdaptor import BRepAdaptor_Curve

    dense = []
    for edge in fb.edge_shapes:
        a = BRepAdaptor_Curve(edge)
        dense.append(occ_points(edge, np.linspace(a.FirstParameter(), a.LastParameter(), per_edge)))
    xy = fb.frame.to_2d(np.vstack(dense))
    ring = shapely.LinearRing(fb.points)
    return float(shapely.distance(ring, shapely.points(xy)).max()) / fb.size


def spline_plate() -> "bd.Face":
    """Three lines and a cubic B-spline side with chord-length interior knots."""
    edges = [bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)),
             bd.Edge.make_spline([(4, 2), (3, 2.8), (2, 3), (1, 2.5), (0, 2)]), bd.Edge.make_line((0, 2), (0, 0))]
    return bd.Face(bd.Wire(edges))


@pytest.mark.parametrize("make", [rounded_rectangle, spline_plate])
def test_sample_tolerance_controls_deviation(make):
    """A smaller sampling tolerance: more samples, and a polygon closer to the true edges (within tol)."""
    face = make()
    tols = (1e-4, 1e-5, 1e-6)
    fbs = [face_boundary(face, tolerance=t) for t in tols]
    counts = [len(fb.points) for fb in fbs]
    devs = [polyline_deviation(fb) for fb in fbs]
    assert counts[0] < counts[1] < counts[2] and counts[2] >= 3 * counts[0], counts
    for t, d in zip(tols, devs):
        assert d <= t, (t, d)
    assert devs[2] < devs[0] / 20, devs
    for fb in fbs:  # the samples lie on the edges
        pts = np.vstack([occ_points(fb.edge_shapes[e], fb.params[fb.edge_index == e]) for e in range(len(fb.edges))])
        order = np.concatenate([np.flatnonzero(fb.edge_index == e) for e in range(len(fb.edges))])
        assert np.abs(fb.points_3d[order] - pts).max() < 1e-12 * fb.size


@pytest.mark.parametrize("bad", [0, -1e-3, 0.5, 1e-9, float("nan"), float("inf"), "x", None])
def test_bad_sample_tolerance_refused(bad):
    with pytest.raises(BoundaryError, match=r"sample tolerance .*from 1e-07 to 0\.1"):
        face_boundary(rounded_rectangle(), tolerance=bad)
    with pytest.raises(BoundaryError, match="from 1e-07 to 0.1"):  # before any face is read
        face_boundaries(bd.Box(1, 1, 1), tolerance=bad)


# ------------------------------------------------------------------------------ exact sides (Remark 1)
def check_exact_sides(fb: FaceBoundary, degree=3, rng=np.random.default_rng(0)) -> float:
    """Largest distance (relative to the face size) between each exact side curve at random t and the OCC
    edge at u_start + t (u_end - u_start), evaluated by BRepAdaptor_Curve and mapped into the frame."""
    worst = 0.0
    for s in fb.side_curves(degree):
        assert s.exact, s.reason
        assert s.curve.domain == (0.0, 1.0) and not s.curve.is_rational
        t = np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 40)])
        ref = fb.frame.to_2d(occ_points(fb.edge_shapes[s.edges[0]], s.u_start + t * (s.u_end - s.u_start)))
        worst = max(worst, float(np.abs(s.curve.evaluate(t)[:, :2] - ref).max()) / fb.size)
    return worst


def bezier_plate(deg: int) -> "bd.Face":
    top = [(4, 2)] + [(4 - 4 * (i + 1) / deg, 2 + 0.8 * (-1) ** i) for i in range(deg - 1)] + [(0, 2)]
    edges = [bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)), bd.Edge.make_bezier(*top),
             bd.Edge.make_line((0, 2), (0, 0))]
    return bd.Face(bd.Wire(edges))


def test_exact_side_curves():
    tilt = bd.Location((1, -2, 3), (1, 2, 0.5), 37)  # a located face: the edge location must be applied
    quad = bd.Polygon((0, 0), (3, 0.5), (2.5, 2), (0.2, 1.5), align=None).faces()[0]
    for face, types in ((quad, ["Line"] * 4), (tilt * quad, ["Line"] * 4),
                        (spline_plate(), ["Line", "Line", "BSplineCurve", "Line"]),
                        (tilt * spline_plate(), ["Line", "Line", "BSplineCurve", "Line"]),
                        (plate_with_spline_side(), ["Line", "Line", "BSplineCurve", "Line"]),
                        (bezier_plate(3), ["Line", "Line", "BezierCurve", "Line"])):
        fb = face_boundary(face)
        assert [s.curve_type for s in fb.side_curves()] == types
        assert check_exact_sides(fb) < 1e-13
        b = fb.to_boundary(degree=3)
        assert b.curves is not None and b.parameterization == "curve"
        assert np.abs(b.corner_points - fb.points[fb.corners]).max() < 1e-13 * fb.size
        assert any("exact side curves" in n for n in b.notes)
    # the spline side keeps its interior knots (chord length, 3 of them) and degree 3 (no elevation needed)
    side = face_boundary(spline_plate()).side_curves(3)[2]
    assert side.curve.degree == 3 and side.curve.num_control_points == 7
    # a triangle: the fourth corner is a flat point inside the longest edge, which gives two exact line pieces
    fb = face_boundary(bd.Polygon((0, 0), (4, 0), (1, 2), align=None).faces()[0])
    assert fb.corner_source == "sharp+flat" and check_exact_sides(fb) < 1e-13
    # degree elevation: lines and the quadratic spline side to degree (4, 5); a degree-5 Bezier side needs p >= 5
    fb = face_boundary(plate_with_spline_side())
    assert [s.curve.degree for s in fb.side_curves((4, 5))] == [4, 5, 4, 5]
    assert check_exact_sides(fb, (4, 5)) < 1e-13
    fb = face_boundary(bezier_plate(5))
    assert check_exact_sides(fb, 5) < 1e-13
    assert "degree-5 Bezier edge, above the space's degree 3" in fb.side_curves(3)[2].reason


def test_sampled_side_fallbacks():
    """Sides that cannot be exact say why, and the boundary falls back to the samples."""
    arc = bd.Face(bd.Wire([bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)),
                           bd.Edge.make_three_point_arc((4, 2), (2, 3), (0, 2)), bd.Edge.make_line((0, 2), (0, 0))]))
    cases = {
        "rounded": (rounded_rectangle(), [None] * 4, "runs along 3 edges (Circle+Line+Circle)"),
        "arc": (arc, [True, True, None, True], "is a Circle edge, not a line or polynomial B-spline"),
        "l_shape": (l_shape(), [True, None, True, None], "runs along 2 edges (Line+Line)"),
        "bezier5": (bezier_plate(5), [True, True, None, True], "degree-5 Bezier edge"),
    }
    for name, (face, pattern, reason) in cases.items():
        fb = face_boundary(face)
        sides = fb.side_curves(3)
        if pattern is not None:
            assert [True if s.exact else None for s in sides] == pattern, name
        assert any(reason in s.reason for s in sides), (name, [s.reason for s in sides])
        b = fb.to_boundary(degree=3)
        assert b.curves is None and np.array_equal(b.points, fb.points) and np.array_equal(b.corners, fb.corners)
        note = next(n for n in b.notes if n.startswith("boundary sampled"))
        assert reason in note
        if name == "arc":
            assert "sides 0, 1, 3 could be exact" in note
    # a closed one-edge B-spline loop: corners inside the edge; a side across the edge's seam is not exact
    circle_like = bd.Face(bd.Wire([bd.Edge.make_spline([(1, 0), (0, 1), (-1, 0), (0, -1)], periodic=True)]))
    reasons = [s.reason for s in face_boundary(circle_like).side_curves(3)]
    assert reasons == ["is a periodic B-spline edge"] * 3 + ["crosses the start of the closed edge 0"], reasons


# ------------------------------------------------------------------------------------------- gmsh STEP files
@pytest.mark.skipif(not AS1.is_file(), reason=f"gmsh's example STEP file is absent ({AS1}); pip install gmsh")
def test_gmsh_as1_tu_203():
    rows = describe_faces(AS1)
    assert len(rows) == 160
    assert sum(r["planar"] for r in rows) == 90
    assert sum(r["holes"] > 0 for r in rows) == 32  # 32 faces carry the model's 50 holes (inner wires)
    assert sum(r["holes"] for r in rows) == 50
    res = face_boundaries(AS1)
    good = [r for r in res if isinstance(r, FaceBoundary)]
    fails = [r for r in res if isinstance(r, FaceFailure)]
    ok = {r["index"] for r in rows if r["ok"]}
    assert {g.index for g in good} == ok and len(ok) == 58
    assert all(isinstance(f.error, UnsupportedFaceError) for f in fails)
    assert sum("not planar" in f.reason for f in fails) == 70
    assert sum("hole" in f.reason for f in fails) == 32
    check_boundaries(good)


@pytest.mark.skipif(not COMPONENT8.is_file(), reason=f"gmsh's example STEP file is absent ({COMPONENT8})")
def test_gmsh_component8_bspline_planes():
    rows = describe_faces(COMPONENT8)
    assert len(rows) == 21 and {r["surface"] for r in rows} == {"BSplineSurface"}
    assert sum(r["planar"] for r in rows) == 7
    good = [r for r in face_boundaries(COMPONENT8, select="planar") if isinstance(r, FaceBoundary)]
    assert len(good) == 6
    check_boundaries(good)


def check_boundaries(good: list[FaceBoundary]) -> None:
    for fb in good:
        assert len(fb.corners) == 4 and fb.corners[0] == 0
        assert abs(fb.sampled_area - fb.face_area) <= area_bound(fb), fb.index
        assert np.abs(fb.frame.offset(fb.points_3d)).max() < 1e-6 * fb.size
        fb.to_boundary()


# ------------------------------------------------------------------------------------------------- CadQuery
def test_cadquery_faces_and_round_trip():
    cq = pytest.importorskip("cadquery", reason="CadQuery is not installed in this environment (see the cad extra)")
    wp = cq.Workplane("XY").rect(4, 2).extrude(1).faces(">Z")
    fb = face_boundary(wp)
    assert fb.sampled_area == pytest.approx(8.0, abs=1e-12)
    assert np.allclose(fb.frame.normal, [0, 0, 1])
    # cadquery -> build123d -> cadquery: the same TopoDS face, the same boundary
    bd_face = bd.Face(wp.val().wrapped)
    back = cq.Face(bd_face.wrapped)
    for other in (bd_face, back):
        assert np.array_equal(face_boundary(other).points, fb.points)
    hole = cq.Workplane("XY").rect(4, 4).extrude(1).faces(">Z").workplane().hole(1).faces(">Z")
    with pytest.raises(UnsupportedFaceError, match="1 hole"):
        face_boundary(hole)
