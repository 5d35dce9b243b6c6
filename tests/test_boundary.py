"""Boundary: parameters, corners, orientation, validation, invariance, G+Smo fixtures."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from thbcad.boundary import Boundary, turning_angles
from thbcad.errors import BoundaryError, FormatError
from thbcad.geometry.curves import BSplineCurve
from thbcad.io.gismo_curves import read_curves

from fixtures_path import gismo_file as fixture  # noqa: E402

SQUARE_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def side_t(b: Boundary) -> np.ndarray:
    """t along its side of every point, read back from the parameters."""
    u, v = b.parameters.T
    return np.choose(b.side_ids, [u, v, 1 - u, 1 - v])


def check_invariants(b: Boundary) -> None:
    n = len(b)
    assert b.points.shape == (n, 2) and b.parameters.shape == (n, 2)
    assert b.corners[0] == 0 and np.all(np.diff(b.corners) > 0) and b.corners[-1] < n
    assert np.array_equal(b.parameters[b.corners], SQUARE_CORNERS)
    # CCW, no repeats, no closing repeat
    x, y = b.points.T
    assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0
    assert np.all(np.linalg.norm(np.roll(b.points, -1, 0) - b.points, axis=1) > 0)
    # on the boundary of the unit square, each side's t strictly increasing from 0 to 1
    for k, side in enumerate(b.sides()):
        idx = b.side_indices(k)
        assert np.array_equal(side, b.points[idx])
        t = side_t(b)[idx[:-1]]
        assert t[0] == 0 and np.all(np.diff(t) > 0) and t[-1] < 1
    u, v = b.parameters.T
    on_edge = (u == 0) | (u == 1) | (v == 0) | (v == 1)
    assert on_edge.all() and (b.parameters >= 0).all() and (b.parameters <= 1).all()
    assert np.unique(b.source_indices).size == n


# ------------------------------------------------------------------------------------------ exact values
def test_rectangle_chord_and_centripetal_parameters_exact():
    pts = [[0, 0], [1, 0], [4, 0], [4, 2], [0, 2], [0, 1.5]]
    b = Boundary.from_points(pts, corners=[0, 2, 3, 4])
    expect = [[0, 0], [0.25, 0], [1, 0], [1, 1], [0, 1], [0, 0.75]]
    assert np.allclose(b.parameters, expect, atol=1e-15)
    c = Boundary.from_points(pts, corners=[0, 2, 3, 4], parameterization="centripetal")
    t1 = 1 / (1 + np.sqrt(3))
    t3 = np.sqrt(0.5) / (np.sqrt(0.5) + np.sqrt(1.5))
    assert np.allclose(c.parameters, [[0, 0], [t1, 0], [1, 0], [1, 1], [0, 1], [0, 1 - t3]], atol=1e-15)
    assert np.allclose(b.corner_angles, 90)
    assert b.diagonal == pytest.approx(np.sqrt(20))
    assert not b.corners_automatic


def test_rotation_to_corner_zero_and_source_indices():
    pts = np.array([[4, 2], [0, 2], [0, 1.5], [0, 0], [1, 0], [4, 0]], float)
    b = Boundary.from_points(pts, corners=[3, 5, 0, 1])
    assert np.array_equal(b.points[0], [0, 0]) and b.corners.tolist() == [0, 2, 3, 4]
    assert np.array_equal(pts[b.source_indices], b.points)


def test_repeats_and_closing_point_dropped():
    pts = [[0, 0], [0, 0], [2, 0], [2, 1], [2, 1], [0, 1], [0, 0]]
    b = Boundary.from_points(pts)
    assert len(b) == 4
    assert sorted(b.source_indices.tolist()) == [0, 2, 3, 5]
    # a corner index on a dropped repeat maps to the point it repeats
    c = Boundary.from_points(pts, corners=[1, 2, 4, 5])
    assert c.source_indices[c.corners].tolist() == [0, 2, 3, 5]


def test_clockwise_input_is_reversed_and_corners_remapped():
    ccw = np.array([[0, 0], [1, 0], [3, 0], [3, 1], [1.5, 2], [0, 1]], float)
    a = Boundary.from_points(ccw, corners=[0, 2, 3, 5])
    cw = ccw[::-1]  # index i -> 5 - i; in the CW order the corners read 5, 0, 1, 3 -> give (0,0) first
    b = Boundary.from_points(cw, corners=[5, 0, 2, 3])
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.corners, b.corners)
    assert np.array_equal(a.parameters, b.parameters)
    assert any("clockwise" in n for n in b.notes)
    assert np.array_equal(cw[b.source_indices], b.points)


def test_automatic_corners_of_a_polygon_with_a_weak_kink():
    # a 3 x 1 rectangle with a 20-degree kink on its long bottom side: the four right angles are the corners
    pts = np.array([[0, 0], [1.5, -0.27], [3, 0], [3, 1], [0, 1]], float)
    b = Boundary.from_points(pts)
    assert b.corners_automatic
    assert sorted(b.source_indices[b.corners].tolist()) == [0, 2, 3, 4]
    # densely sampled: the same corners, found among hundreds of points
    dense = np.vstack([np.linspace(pts[i], pts[(i + 1) % 5], 60, endpoint=False) for i in range(5)])
    d = Boundary.from_points(dense)
    assert sorted(d.source_indices[d.corners].tolist()) == [0, 120, 180, 240]


def test_automatic_corners_of_a_circle_balance_the_sides():
    b = Boundary.from_callable(lambda t: np.c_[np.cos(2 * np.pi * t), np.sin(2 * np.pi * t)], n=400)
    lengths = np.array([np.linalg.norm(np.diff(s, axis=0), axis=1).sum() for s in b.sides()])
    assert lengths.max() / lengths.min() < 1.05
    check_invariants(b)


def test_automatic_corners_avoid_reflex_points():
    # an L shape: five convex right angles and one reflex one
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    b = Boundary.from_points(L)
    assert (b.corner_angles <= 180).all()
    assert 3 not in b.source_indices[b.corners]


def test_automatic_corners_do_not_depend_on_the_sampling_density():
    def flower(n):
        t = 2 * np.pi * np.arange(n) / n
        r = 1 + 0.2 * np.sin(7 * t) + 0.05 * np.cos(31 * t)
        return np.c_[r * np.cos(t), r * np.sin(t)]

    found = []
    for n in (2000, 8000, 40000):
        b = Boundary.from_points(flower(n))
        found.append(np.sort(b.source_indices[b.corners]) / n)
    assert np.abs(np.array(found) - found[-1]).max() < 2e-3


def test_two_curves_keep_their_joints_as_corners():
    w = [1, np.sqrt(0.5), 1, np.sqrt(0.5), 1]
    upper = BSplineCurve(2, [0, 0, 0, 0.5, 0.5, 1, 1, 1], [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0]], w)
    lower = BSplineCurve(2, [0, 0, 0, 0.5, 0.5, 1, 1, 1], [[-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]], w)
    b = Boundary.from_curves([lower, upper])
    cp = b.corner_points
    assert np.any(np.all(np.abs(cp - [1, 0]) < 1e-15, axis=1)) and np.any(np.all(np.abs(cp - [-1, 0]) < 1e-15, axis=1))
    assert b.corners_automatic


def test_from_callable_scalar_function():
    b = Boundary.from_callable(lambda t: (np.cos(2 * np.pi * t), 0.5 * np.sin(2 * np.pi * t)), n=64)
    assert len(b) == 64


# ------------------------------------------------------------------------------------------ errors
SQ = [[0, 0], [1, 0], [1, 1], [0, 1]]


@pytest.mark.parametrize(
    "points, corners, word",
    [
        ([[0, 0], [1, 0], [1, 1], [0, 0]], None, "fewer than four"),
        ([[0, 0], [1, 0]], None, "fewer than four"),
        ([[0, 0], [1, np.nan], [1, 1], [0, 1]], None, "NaN"),
        ([[0, 0], [1, np.inf], [1, 1], [0, 1]], None, "infinite"),
        ([[0, 0], [1, 1], [2, 2], [3, 3], [1.5, 1.5]], None, "zero area"),
        ([[0, 0], [1, 1], [1, 0], [0, 1]], None, r"self-intersecting at \(0.5, 0.5\)"),
        ([[0, 0], [2, 0], [2, 2], [0, 2], [3, 1]], None, "self-intersecting at"),
        ([[0, 0], [1, 0, 0]], None, "points"),
        (SQ, [0, 1, 2, 4], "out of range"),
        (SQ, [-1, 0, 1, 2], "out of range"),
        (SQ, [0, 1, 2], "four integer"),
        (SQ, [0, 1, 1, 2], "repeated"),
        (SQ, [0, 2, 1, 3], "out of order"),
        ([[0, 0], [2, 0], [2, 2], [1, 1], [0, 2]], [0, 1, 2, 3], r"reflex corner.*270\.00 degrees"),
    ],
)
def test_bad_input_raises_boundary_error(points, corners, word):
    with pytest.raises(BoundaryError, match=word):
        Boundary.from_points(points, corners=corners)


def test_reflex_corner_with_force_warns():
    arrow = [[0, 0], [2, 0], [2, 2], [1, 1], [0, 2]]
    with pytest.warns(UserWarning, match="reflex corner"):
        b = Boundary.from_points(arrow, corners=[0, 1, 2, 3], force=True)
    assert b.corner_angles[3] == pytest.approx(270)


def test_unknown_parameterization():
    with pytest.raises(BoundaryError, match="parameterization"):
        Boundary.from_points(SQ, parameterization="uniform")


# ------------------------------------------------------------------------------------------ properties
def convex_polygon(draw) -> np.ndarray:
    from scipy.spatial import ConvexHull

    n = draw(st.integers(6, 40))
    seed = draw(st.integers(0, 2**32 - 1))
    pts = np.random.default_rng(seed).normal(size=(n, 2)) * [draw(st.floats(0.2, 5)), 1]
    hull = ConvexHull(pts)
    ring = pts[hull.vertices]  # CCW
    if len(ring) < 4:
        ring = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    return ring


def star_polygon(draw) -> np.ndarray:
    n = draw(st.integers(5, 120))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # jittered angles: every angular gap below pi, so the ring is simple and star-shaped about the origin
    ang = 2 * np.pi * (np.arange(n) + rng.uniform(0, 0.9, n)) / n + rng.uniform(0, 2 * np.pi)
    r = rng.uniform(0.3, 1.0, ang.size)
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


@st.composite
def rings(draw):
    return convex_polygon(draw) if draw(st.booleans()) else star_polygon(draw)


def usable(ring: np.ndarray) -> bool:
    """Rings with four convex vertices (the others are refused, see the test above)."""
    x, y = ring.T
    ccw = ring if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0 else ring[::-1]
    return np.count_nonzero(turning_angles(ccw, 1) > 0) >= 4


SETTINGS = settings(max_examples=int(__import__("os").environ.get("THB_EXAMPLES", 60)), deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(rings(), st.sampled_from(["chord", "centripetal"]))
def test_random_rings_parameters_and_corners(ring, kind):
    x, y = ring.T
    ccw = ring if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0 else ring[::-1]
    if np.count_nonzero(turning_angles(ccw, 1) > 0) < 4:
        # fewer than four convex vertices: any choice of four vertices has a reflex corner
        with pytest.raises(BoundaryError, match="reflex corner"):
            Boundary.from_points(ring, parameterization=kind)
        return
    b = Boundary.from_points(ring, parameterization=kind)
    check_invariants(b)
    assert np.array_equal(ring[b.source_indices], b.points)
    assert b.corners_automatic
    assert (b.corner_angles < 180).all()


@SETTINGS
@given(rings())
def test_clockwise_ring_gives_the_same_boundary(ring):
    assume(usable(ring))
    a = Boundary.from_points(ring)
    b = Boundary.from_points(ring[::-1])
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.corners, b.corners)
    assert np.allclose(a.parameters, b.parameters, rtol=0, atol=1e-14)


@SETTINGS
@given(rings(), st.floats(0, 2 * np.pi), st.sampled_from([1e-3, 1.0, 1e6]), st.floats(-1e3, 1e3))
def test_similarity_invariance(ring, angle, scale, shift):
    assume(usable(ring))
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) * scale
    a = Boundary.from_points(ring)
    # the shift is relative to the size: a shift of 1e6 sizes costs six digits in any floating-point code
    moved = ring @ rot.T + np.array([shift, -2 * shift]) * scale
    b = Boundary.from_points(moved)
    assert np.array_equal(a.source_indices, b.source_indices)
    assert np.array_equal(a.corners, b.corners)
    assert np.abs(a.parameters - b.parameters).max() < 1e-9
    assert np.abs(a.corner_angles - b.corner_angles).max() < 1e-7
    # the bounding box turns with the ring: its diagonal is that of the moved points, not a scaled copy
    assert b.diagonal == pytest.approx(np.linalg.norm(np.ptp(moved, axis=0)), rel=1e-12)
    assert a.diagonal * scale / np.sqrt(2) <= b.diagonal * (1 + 1e-12) <= a.diagonal * scale * np.sqrt(2)
    c = a.transformed(rot, np.array([shift, -2 * shift]) * scale)
    assert np.abs(c.parameters - a.parameters).max() < 1e-9
    assert np.abs(c.points - b.points).max() <= 1e-9 * b.diagonal


def test_transformed_by_a_reflection_stays_ccw():
    pts = np.array([[0, 0], [1, 0], [3, 0], [3, 1], [1.5, 2], [0, 1]], float)
    a = Boundary.from_points(pts, corners=[0, 2, 3, 5])
    m = np.diag([-1.0, 1.0])
    b = a.transformed(m)
    check_invariants(b)
    direct = Boundary.from_points(pts @ m.T, corners=[0, 2, 3, 5])  # same cyclic order in the mirrored ring
    assert np.array_equal(b.points, direct.points) and np.array_equal(b.corners, direct.corners)
    assert np.allclose(b.parameters, direct.parameters, atol=1e-15)


# ------------------------------------------------------------------------------------------ files and curves
def test_point_files(tmp_path):
    csv = tmp_path / "ring.csv"
    csv.write_text("# x,y\n0,0\n2,0  # corner\n2,1\n\n0,1\n")
    txt = tmp_path / "ring.txt"
    txt.write_text("0 0\n2 0\n2 1\n0 1\n0 0\n")
    a, b = Boundary.from_file(csv), Boundary.from_file(txt, corners="auto")
    assert np.array_equal(a.points, b.points) and len(a) == 4
    c = Boundary.from_file(csv, corners=[1, 2, 3, 0])
    assert np.array_equal(c.points[0], [2, 0]) and not c.corners_automatic
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n1,x\n")
    with pytest.raises(FormatError, match="line 2"):
        Boundary.from_file(bad)
    with pytest.raises(FormatError, match="unknown boundary file type"):
        Boundary.from_file(tmp_path / "ring.dat")


def exactness(b: Boundary) -> float:
    """max |curves[k](t_i) - b_i| / diagonal over all points: the parameters are the curves' own."""
    t = side_t(b)
    err = 0.0
    for k in range(4):
        idx = b.side_indices(k)
        tt = np.r_[t[idx[:-1]], 1.0]
        err = max(err, np.abs(b.curves[k].evaluate(tt) - b.points[idx]).max())
    return err / b.diagonal


SINGLE_LOOP = [
    "paper-era/AustriaSmooth.xml", "paper-era/amoeba0_pdomain.xml", "paper-era/austria0_pdomain.xml",
    "paper-era/curvedL.xml", "paper-era/deformedSquare.xml", "paper-era/heart2p.xml", "paper-era/jigsaw01.xml",
    "paper-era/lake_pd.xml", "paper-era/planaDomainPuzzleMod2.xml", "paper-era/planarDomainCurtain.xml",
    "paper-era/planarDomainPuzzle1.xml", "paper-era/planarDomainPuzzle2.xml", "barrier-era/butterfly_bdry.xml",
    "barrier-era/duck_BRep.xml", "barrier-era/male_bdry.xml", "barrier-era/puzzle3_bdry.xml",
    "barrier-era/puzzle4_bdry.xml", "barrier-era/rotor_bdry.xml",
]


@pytest.mark.parametrize("name", SINGLE_LOOP)
def test_fixture_loads_with_automatic_corners_and_exact_curves(name):
    b = Boundary.from_file(fixture(name), corners="auto")
    check_invariants(b)
    assert (b.corner_angles <= 180 + 1e-6).all()
    assert b.curves is not None and len(b.curves) == 4
    # the file's own gap (1.3e-6 of the diagonal in planaDomainPuzzleMod2) bounds the deviation
    assert exactness(b) < (2e-6 if "Mod2" in name else 1e-13)


@pytest.mark.parametrize("name", ["paper-era/AustriaSmooth.xml", "paper-era/austria0_pdomain.xml"])
def test_austria_single_closed_curve_gets_automatic_corners(name):
    b = Boundary.from_file(fixture(name))
    assert b.corners_automatic and len(read_curves(fixture(name)).curves) == 1
    lengths = np.array([np.linalg.norm(np.diff(s, axis=0), axis=1).sum() for s in b.sides()])
    assert lengths.max() / lengths.min() < 2.0


@pytest.mark.parametrize(
    "name, expect",
    [
        ("paper-era/deformedSquare.xml", SQUARE_CORNERS),
        ("paper-era/jigsaw01.xml", 10 * SQUARE_CORNERS),
    ],
)
def test_four_curve_files_have_their_joints_as_corners(name, expect):
    b = Boundary.from_file(fixture(name))
    assert not b.corners_automatic
    assert np.abs(b.corner_points - expect).max() < 1e-12
    assert np.allclose(b.corner_angles, 90, atol=1e-9)
    assert exactness(b) < 1e-15


def test_curved_l_sides_are_the_patch_sides():
    path = fixture("paper-era/curvedL.xml")
    b = Boundary.from_file(path)
    sides = read_curves(path).curves  # CCW in the patch's parameter square; the patch itself is clockwise
    assert any("clockwise" in n for n in b.notes)
    t = np.linspace(0, 1, 17)
    # reversing keeps corner 0 and swaps u and v: the boundary's sides are the patch sides reversed
    for k, j in enumerate([3, 2, 1, 0]):
        assert np.abs(b.curves[k].evaluate(t) - sides[j].evaluate(1 - t)).max() < 1e-13


def test_butterfly_reflex_joint_is_refused_and_automatic_corners_avoid_it():
    path = fixture("barrier-era/butterfly_bdry.xml")
    with pytest.raises(BoundaryError, match=r"reflex corner.*18[4-6]\.\d\d degrees") as info:
        Boundary.from_file(path)
    angle = float(str(info.value).split("interior angle of ")[1].split(" ")[0])
    assert 184 < angle < 186
    with pytest.warns(UserWarning, match="reflex"):
        forced = Boundary.from_file(path, force=True)
    assert forced.corner_angles.max() == pytest.approx(angle, abs=0.01)
    auto = Boundary.from_file(path, corners="auto")
    assert (auto.corner_angles <= 180 + 1e-6).all()
    assert not np.any(np.isclose(auto.corner_angles, angle))


@pytest.mark.parametrize("name", ["paper-era/austria1_pdomain.xml", "paper-era/yeti_pd.xml", "paper-era/mask_pd.xml",
                                  "paper-era/amoeba1_pdomain.xml"])
def test_domains_with_holes_are_refused(name):
    with pytest.raises(BoundaryError, match="hole"):
        Boundary.from_file(fixture(name))


def test_from_curves_explicit_corner_indices_and_transform():
    # a unit circle in two NURBS halves; corners at the sample indices of the four quarter points
    w = [1, np.sqrt(0.5), 1, np.sqrt(0.5), 1]
    upper = BSplineCurve(2, [0, 0, 0, 0.5, 0.5, 1, 1, 1], [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0]], w)
    lower = BSplineCurve(2, [0, 0, 0, 0.5, 0.5, 1, 1, 1], [[-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]], w)
    b0 = Boundary.from_curves([upper, lower], samples_per_curve=64)
    n = len(b0)
    quarter = [0, n // 4, n // 2, 3 * n // 4]
    b = Boundary.from_curves([upper, lower], samples_per_curve=64, corners=quarter)
    assert np.abs(b.corner_points - [[1, 0], [0, 1], [-1, 0], [0, -1]]).max() < 1e-15
    assert np.abs(np.linalg.norm(b.points, axis=1) - 1).max() < 1e-15
    assert exactness(b) < 1e-14
    assert np.allclose(b.corner_angles, 180)
    rot = np.array([[0.6, -0.8], [0.8, 0.6]]) * 1e6
    c = b.transformed(rot, [5e6, 0])
    assert np.abs(c.parameters - b.parameters).max() < 1e-15
    assert exactness(c) < 1e-13
    ch = Boundary.from_curves([upper, lower], samples_per_curve=64, corners=quarter, parameterization="chord")
    assert ch.parameterization == "chord"
    # equal arcs, uniform samples: chord-length parameters coincide with the (circular) curve's up to 1e-2
    assert np.abs(ch.parameters - b.parameters).max() < 2e-2
