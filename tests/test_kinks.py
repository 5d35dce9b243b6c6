"""C0 knot lines through kinks inside sides (thbcad.methods.linear, "Kinks inside sides"; Boundary.kinks).

A C2 map cannot follow a corner of the boundary inside a side without det J -> 0 there; a knot of multiplicity p
at the kink's parameter makes the map C0 along the line through it. Figures measured on curvedL.xml (G+Smo's
curved L, C0 along v = 0.5 of its patch: a reflex kink in side 0, a convex one in side 2) are in BENCHMARKS.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from fixtures_path import gismo_file
from thbcad import domains, parameterize
from thbcad.boundary import KINK_ANGLE_DEG, Boundary, Kink, kink_penalties, turning_angles
from thbcad.geometry.curves import BSplineCurve
from thbcad.splines.knots import KINK_MERGE_TOL, KINK_SNAP, MAX_KINK_LINES, kink_lines, level0_knots

P3 = [0.0] * 4
ONE3 = [1.0] * 4


def _dense_det(spline, n: int = 201) -> np.ndarray:
    """det J on a grid that also straddles the kink lines u = 1/3, 1/2, 2/3 from both sides (independent of the
    certificate: plain evaluation of the map's Jacobian)."""
    extra = np.array([x + s for x in (1 / 3, 0.5, 2 / 3) for s in (-1e-9, 1e-9)])
    u = np.unique(np.concatenate([np.linspace(0, 1, n), extra]))
    uu, vv = np.meshgrid(u, np.linspace(0, 1, n), indexing="ij")
    jac = spline.jacobian(np.column_stack([uu.ravel(), vv.ravel()]))
    return jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]


def _polygon(vertices, per_unit: int = 32):
    """Samples of a closed polygon, ``per_unit`` per unit length on every edge; (points, index of each vertex)."""
    v = np.asarray(vertices, dtype=float)
    pts, starts = [], []
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        m = max(1, int(round(np.linalg.norm(b - a) * per_unit)))
        starts.append(sum(len(p) for p in pts))
        pts.append(a + (b - a) * (np.arange(m) / m)[:, None])
    return np.vstack(pts), starts


L_VERTICES = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]  # (1, 1) is the reflex vertex


# ---------------------------------------------------------------------------------------------- the knots
def test_kink_lines_map_sides_to_square_coordinates_and_merge():
    kinks = [Kink(0, 10, 0.3, -90.0), Kink(2, 50, 0.7, 90.0),  # u = 0.3 and 1 - 0.7: one line
             Kink(0, 12, 0.3 + 1e-6, 50.0),                    # 1e-6 away: a line of its own
             Kink(1, 30, 0.2, 60.0), Kink(3, 70, 0.2, 60.0)]   # v = 0.2 and v = 0.8
    u, v, dropped = kink_lines(kinks)
    assert u.tolist() == pytest.approx([0.3, 0.3 + 1e-6], abs=1e-15) and len(u) == 2
    assert v.tolist() == pytest.approx([0.2, 0.8], abs=1e-15) and dropped == 0
    assert 1e-6 > KINK_MERGE_TOL
    # more than max_lines lines in a direction: none there (a jagged boundary), the other direction keeps its own
    many = [Kink(0, i, (i + 1) / 10, 60.0) for i in range(9)] + [Kink(1, 99, 0.5, 60.0)]
    assert kink_lines(many, max_lines=9)[0].size == 9
    u, v, dropped = kink_lines(many, max_lines=8)
    assert u.size == 0 and v.tolist() == [0.5] and dropped == 9
    assert MAX_KINK_LINES == 8
    u, v, dropped = kink_lines(domains.coastline().kinks())
    assert u.size == v.size == 0 and dropped > 2 * MAX_KINK_LINES


def test_level0_knots_snap_the_grid_and_keep_full_multiplicity():
    assert KINK_SNAP == 0.25
    # 0.3 is 0.05 < 0.25 / 4 from the grid knot 0.25, which it replaces
    assert level0_knots(3, 4, [0.3]).tolist() == P3 + [0.3] * 3 + [0.5, 0.75] + ONE3
    # 0.34 is 0.09 away: the grid keeps 0.25
    assert level0_knots(3, 4, [0.34]).tolist() == P3 + [0.25] + [0.34] * 3 + [0.5, 0.75] + ONE3
    # on a grid knot: multiplicity p, not p + 1
    assert level0_knots(2, 4, [0.5]).tolist() == [0.0] * 3 + [0.25, 0.5, 0.5, 0.75] + [1.0] * 3
    assert level0_knots(3, 4, []).tolist() == P3 + [0.25, 0.5, 0.75] + ONE3
    assert level0_knots(3, 4, np.linspace(0.01, 0.99, 90), max_knots=256) is None


# ---------------------------------------------------------------------------------------------- detection
def test_polygon_kinks_follow_the_documented_threshold():
    """A kink of turning just above KINK_ANGLE_DEG inside a side is found, one just below is not, and one of
    exactly KINK_ANGLE_DEG is (as the corner choosers count it, |turning| >= KINK_ANGLE_DEG)."""
    assert np.degrees(turning_angles(np.array([(0, 0), (1, 0), (2, 1.0)]))[1]) == KINK_ANGLE_DEG
    for turn, found in ((KINK_ANGLE_DEG + 2.0, 1), (KINK_ANGLE_DEG - 2.0, 0), (KINK_ANGLE_DEG, 1)):
        a = np.radians(turn)
        apex = (1.0 + np.cos(a), np.sin(a))  # bottom side: (0,0) -> (1,0) -> apex turns left by `turn`
        verts = [(0, 0), (1, 0), apex, (apex[0], 2.5), (0, 2.5)]
        pts, starts = _polygon(verts)
        b = Boundary.from_points(pts, corners=[starts[0], starts[2], starts[3], starts[4]])
        k = b.kinks()
        assert len(k) == found
        if found:
            assert k[0].side == 0 and k[0].index == starts[1] and k[0].turning_deg == pytest.approx(turn)
            assert k[0].t == pytest.approx(1.0 / 2.0, abs=0.02)


def test_curve_kinks_are_c0_knots_that_turn():
    """Joints of given curves: a collinear joint inside a side is no kink; a 90-degree joint is one."""
    line = lambda a, b: BSplineCurve(1, [0, 0, 1, 1], [a, b])  # noqa: E731
    square = [line((0, 0), (1, 0)), line((1, 0), (2, 0)), line((2, 0), (2, 1)), line((2, 1), (0, 1)),
              line((0, 1), (0, 0))]
    b = Boundary.from_curves(square, samples_per_curve=16)
    assert sorted(b.corner_points.tolist()) == [[0, 0], [0, 1], [2, 0], [2, 1]]
    assert b.kinks() == []
    ell = [line(L_VERTICES[i], L_VERTICES[(i + 1) % 6]) for i in range(6)]
    b = Boundary.from_curves(ell, samples_per_curve=16)
    inner = [v for v in L_VERTICES if list(v) not in b.corner_points.tolist()]
    k = b.kinks()
    assert sorted(b.points[[kk.index for kk in k]].tolist()) == sorted(map(list, inner))
    assert all(abs(abs(kk.turning_deg) - 90.0) < 1e-9 for kk in k)


def test_boundaries_without_kinks_get_no_extra_knots():
    """Smooth domains (and polynomial exact curves without C0 knots): no kink, the same space and the same map
    with kink lines on and off."""
    for b in (domains.wiggly_rectangle(), domains.jigsaw_piece(), domains.distorted_puzzle_piece(),
              Boundary.from_file(gismo_file("paper-era/deformedSquare.xml"))):
        assert b.kinks() == []
    b = domains.wiggly_rectangle()
    on, off = parameterize(b, method="linear", tol=1e-4), parameterize(b, method="linear", tol=1e-4, kinks=False)
    assert on.details["kink_lines"] == {**off.details["kink_lines"], "enabled": True}
    assert on.details["kink_lines"]["u"] == [] and on.details["kink_lines"]["v"] == []
    for a, c in zip(on.spline.space.knots, off.spline.space.knots):
        assert a.tolist() == c.tolist() == P3 + [0.25, 0.5, 0.75] + ONE3
    assert on.dofs == off.dofs and np.array_equal(on.spline.coefficients, off.spline.coefficients)


# ---------------------------------------------------------------------------------------------- curvedL
def test_curved_l_is_certified_with_its_kink_line():
    b = Boundary.from_file(gismo_file("paper-era/curvedL.xml"))
    r = parameterize(b, method="linear", tol=1e-5)
    kl = r.details["kink_lines"]
    print("curvedL kinks:", r.quality.certified_regular, r.quality.min_scaled_jacobian, r.dofs,
          r.quality.boundary_error, r.seconds)
    assert [(k["side"], k["t"]) for k in kl["found"]] == [(0, 0.5), (2, 0.5)]
    assert [round(k["turning_deg"], 9) for k in kl["found"]] == [-90.0, 90.0]  # reflex, convex
    assert kl["u"] == [0.5] and kl["v"] == [] and kl["dropped"] == 0
    assert r.spline.space.knots[0].tolist() == P3 + [0.25] + [0.5] * 3 + [0.75] + ONE3
    assert r.quality.certified_regular and r.quality.min_scaled_jacobian > 0.4
    assert r.tolerance_met and r.quality.boundary_error <= 1e-5
    assert _dense_det(r.spline).min() > 0
    # the C0 line goes through both kinks
    ends = r.spline.evaluate(np.array([[0.5, 0.0], [0.5, 1.0]]))
    assert np.abs(ends - b.points[[128, 640]]).max() < 1e-5 * b.diagonal


def test_curved_l_folds_without_kink_lines():
    b = Boundary.from_file(gismo_file("paper-era/curvedL.xml"))
    r = parameterize(b, method="linear", tol=1e-5, kinks=False)
    print("curvedL no kinks:", r.quality.certified_regular, r.quality.min_scaled_jacobian, r.dofs, r.seconds)
    assert r.details["kink_lines"] == {"enabled": False, "found": [], "u": [], "v": [], "dropped": 0,
                                       "max_lines": MAX_KINK_LINES}
    assert not r.quality.certified_regular and r.report()["proven_singular_cells"] > 0
    assert _dense_det(r.spline).min() <= 0


# ---------------------------------------------------------------------------------------------- L polygons
def test_l_polygon_with_the_reflex_vertex_inside_a_side():
    """Corners (2,1), (1,2), (0,2), (2,0): side 0 runs (2,1) -> (1,1) -> (1,2) through the reflex vertex, side 2
    (0,2) -> (0,0) -> (2,0) through the convex one, both at t = 1/2: one u line at 1/2."""
    pts, vi = _polygon(L_VERTICES)
    corners = [vi[2], vi[4], vi[5], vi[1]]
    r = parameterize(pts, method="linear", corners=corners, tol=1e-5)
    kl = r.details["kink_lines"]
    assert [(k["side"], k["index"]) for k in kl["found"]] == [(0, 32), (2, 160)]  # stored order starts at (2, 1)
    assert kl["u"] == [0.5] and kl["v"] == []
    assert r.spline.space.knots[0].tolist() == P3 + [0.25] + [0.5] * 3 + [0.75] + ONE3
    assert r.spline.space.knots[1].tolist() == P3 + [0.25, 0.5, 0.75] + ONE3
    assert r.quality.certified_regular and r.quality.min_scaled_jacobian > 0.5 and r.tolerance_met
    assert _dense_det(r.spline).min() > 0
    assert np.abs(r.spline.evaluate(np.array([[0.5, 0.0], [0.5, 1.0]])) - [[1, 1], [0, 0]]).max() < 1e-6
    off = parameterize(pts, method="linear", corners=corners, tol=1e-5, kinks=False)
    assert not off.quality.certified_regular and _dense_det(off.spline).min() <= 0


@pytest.mark.slow  # 5-20 s
def test_l_polygon_with_two_kinks_in_one_side_auto():
    """Corners (0,0), (2,0), (2,1), (0,2): side 2 runs (2,1) -> (1,1) -> (1,2) -> (0,2), kinks at t = 1/3 and
    2/3, i.e. u = 2/3 and u = 1/3 (side 2 runs backwards). The linear map folds; auto's nonlinear step, which
    starts from it, is certified on the same space."""
    pts, vi = _polygon(L_VERTICES)
    r = parameterize(pts, corners=[vi[0], vi[1], vi[2], vi[5]], method="auto", tol=1e-5)
    kl = r.details["kink_lines"]
    assert [(k["side"], round(k["t"], 12)) for k in kl["found"]] == [(2, round(1 / 3, 12)), (2, round(2 / 3, 12))]
    assert kl["u"] == pytest.approx([1 / 3, 2 / 3], abs=1e-15) and kl["v"] == []
    assert r.spline.space.knots[0].tolist() == pytest.approx(P3 + [0.25] + [1 / 3] * 3 + [0.5] + [2 / 3] * 3
                                                             + [0.75] + ONE3, abs=1e-14)
    assert r.details["chosen_method"] in ("linear", "nonlinear")
    assert r.quality.certified_regular and r.tolerance_met and _dense_det(r.spline).min() > 0


# ---------------------------------------------------------------------------------------------- a STEP face
def test_as1_six_line_face_with_kinks_on_opposite_sides():
    """gmsh's as1-tu-203.stp face 71, an L of six lines. With corners that put the outer vertex (-15, -20) and the
    reflex vertex (-5, -10) in opposite sides, the linear map with kink lines is certified; without them it folds.
    (thbcad.cad.faces.choose_corners makes the same choice by itself; tests/test_convert.py.)"""
    import sys
    from pathlib import Path

    pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
    path = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples" / "api" / "as1-tu-203.stp"
    if not path.is_file():
        pytest.skip(f"gmsh's example STEP file is absent ({path}); pip install gmsh")
    corners = [(35, -10), (-5, 40), (-15, 40), (35, -20)]
    r = parameterize(path, face=71, corners=corners, method="linear", tol=1e-5)
    kl = r.details["kink_lines"]
    found = sorted((k["side"], *np.round(r.boundary.points[k["index"]], 9).tolist()) for k in kl["found"])
    # the face's frame stores the corners from (-15, 40): side 0 runs (-15, 40) -> (-15, -20) -> (35, -20)
    assert r.boundary.corner_points.tolist() == [[-15, 40], [35, -20], [35, -10], [-5, 40]]
    assert found == [(0, -15.0, -20.0), (2, -5.0, -10.0)]
    # chord parameters: 60 of 110 along side 0 (u = 6/11), 40 of 90 along side 2 (u = 1 - 4/9 = 5/9)
    assert kl["u"] == pytest.approx([6 / 11, 5 / 9], abs=1e-9) and kl["v"] == []
    assert r.quality.certified_regular and r.tolerance_met and _dense_det(r.spline).min() > 0
    off = parameterize(path, face=71, corners=corners, method="linear", tol=1e-5, kinks=False)
    assert not off.quality.certified_regular


# ------------------------------------------------------------------------------------------ corner choice
def test_kink_penalties_count_crowded_sides_and_crossings():
    """Exact counts on hand-made choices: kinks at 5 (reflex) and 15 (convex) on a ring of 40 points."""
    kinks, reflex = np.array([5, 15]), np.array([True, False])
    choices = np.array([
        [0, 10, 20, 30],  # 5 in side 0, 15 in side 1: adjacent sides, the reflex u line crosses the v line
        [0, 2, 10, 20],  # 5 in side 1, 15 in side 2: crossing
        [0, 2, 3, 20],  # both in side 2, one reflex: crowded (and no crossing)
        [0, 10, 12, 20],  # 5 in side 0, 15 in side 2: opposite sides, parallel lines
        [5, 10, 20, 30],  # the reflex kink is a corner: nothing left to count with the other
        [0, 20, 25, 30],  # both in side 0: crowded
    ])
    got = kink_penalties(choices, kinks, reflex)
    assert got.tolist() == [[0, 1], [0, 1], [1, 0], [0, 0], [0, 0], [1, 0]]
    assert kink_penalties(choices, kinks[:1], reflex[:1]).tolist() == [[0, 0]] * 6  # one kink: no penalty


def test_l_polygon_automatic_corners_put_inner_vertices_on_opposite_sides():
    """An L polygon with automatic corners: the reflex vertex and the fifth convex vertex end on opposite sides
    (two parallel kink lines), and the linear map is certified with a good minimum scaled Jacobian (measured
    0.71 with 63 DOFs; the crossing choice made before gave 1e-7 with 90)."""
    ring = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], float)
    pts = np.vstack([a + np.linspace(0, 1, 41)[:-1, None] * (b - a) for a, b in zip(ring, np.roll(ring, -1, 0))])
    b = Boundary.from_points(pts)
    sides = sorted(k.side for k in b.kinks())
    assert len(sides) == 2 and sides[1] - sides[0] == 2
    r = parameterize(b, method="linear", tol=1e-5)
    assert r.quality.certified_regular and r.quality.min_scaled_jacobian > 0.5


# ------------------------------------------------------------------------------------------- export at kinks
def test_exported_faces_are_split_at_c0_knot_lines(tmp_path):
    """A six-line face whose automatic corners leave two kinks inside a side: the map has two C0 knot lines,
    and the exported faces are cut there (OCC's default area integration across a C0 knot gave 433.196 for
    this 432 face as one surface). The faces' build123d areas add up to the face's, the STEP file holds one
    sewn shell of them (one free boundary loop), and it reads back with the same area."""
    bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
    from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer

    face = bd.Polygon((0, 0), (24, 0), (24, 10), (12, 14), (8, 26), (0, 26), align=None).faces()[0]
    r = parameterize(face, method="linear", tol=1e-5)
    assert len(r.details["kink_lines"]["u"]) == 2 and r.details["kink_lines"]["v"] == [] and r.ok
    faces = r.to_faces()
    assert len(faces) == 3
    assert sum(f.area for f in faces) == pytest.approx(face.area, rel=1e-6)
    shell = bd.import_step(r.to_step(tmp_path / "l.step"))
    assert len(shell.faces()) == 3 and len(shell.shells()) == 1
    assert shell.area == pytest.approx(face.area, rel=1e-6)
    loops = TopExp_Explorer(ShapeAnalysis_FreeBounds(shell.wrapped).GetClosedWires(), TopAbs_WIRE)
    count = 0
    while loops.More():
        count += 1
        loops.Next()
    assert count == 1  # sewn: the cuts are shared edges, only the face's outline is free
