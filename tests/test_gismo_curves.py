"""G+Smo boundary curves: B-spline/NURBS evaluation against independent formulas, exact operations, fixtures."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from thbcad.errors import FormatError
from thbcad.geometry.curves import BSplineCurve, chain_loop, join_curves
from thbcad.io.gismo_curves import read_curves

from fixtures_path import GISMO as FIXTURES  # noqa: E402
from fixtures_path import gismo_file as fixture  # noqa: E402


def bernstein_curve(ctrl: np.ndarray, t: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Independent Bezier evaluation by the Bernstein form (rational when w is given)."""
    p = len(ctrl) - 1
    B = np.array([[comb(p, i) * ti**i * (1 - ti) ** (p - i) for i in range(p + 1)] for ti in t])
    if w is None:
        return B @ ctrl
    return (B * w) @ ctrl / (B @ w)[:, None]


# ------------------------------------------------------------------------------------------ evaluation
def test_bezier_matches_bernstein_form():
    rng = np.random.default_rng(1)
    ctrl = rng.normal(size=(5, 2))
    curve = BSplineCurve(4, [0] * 5 + [1] * 5, ctrl)
    t = np.linspace(0, 1, 37)
    assert np.abs(curve.evaluate(t) - bernstein_curve(ctrl, t)).max() < 1e-14
    w = rng.uniform(0.5, 2.0, 5)
    rat = BSplineCurve(4, [0] * 5 + [1] * 5, ctrl, w)
    assert np.abs(rat.evaluate(t) - bernstein_curve(ctrl, t, w)).max() < 1e-14


def test_nurbs_quarter_circle_is_exact_and_derivative_matches_differences():
    c = BSplineCurve(2, [0, 0, 0, 1, 1, 1], [[1, 0], [1, 1], [0, 1]], [1, np.sqrt(0.5), 1])
    t = np.linspace(0, 1, 101)
    assert np.abs(np.linalg.norm(c.evaluate(t), axis=1) - 1).max() < 1e-15
    h = 1e-6
    tt = np.linspace(0.1, 0.9, 9)
    fd = (c.evaluate(tt + h) - c.evaluate(tt - h)) / (2 * h)
    assert np.abs(c.evaluate(tt, nu=1) - fd).max() < 1e-8
    # tangent of a circle is orthogonal to the radius
    assert np.abs(np.einsum("ij,ij->i", c.evaluate(tt), c.evaluate(tt, nu=1))).max() < 1e-14


def test_bad_curve_data_is_a_format_error():
    with pytest.raises(FormatError, match="knots"):
        BSplineCurve(2, [0, 0, 1, 1], [[0, 0], [1, 0], [1, 1]])
    with pytest.raises(FormatError, match="weights"):
        BSplineCurve(1, [0, 0, 1, 1], [[0, 0], [1, 0]], [1, -1])
    with pytest.raises(FormatError, match="non-decreasing"):
        BSplineCurve(1, [0, 1, 0.5, 1], [[0, 0], [1, 0]])


# ------------------------------------------------------------------------------------------ exact operations
@pytest.fixture
def wiggly():
    rng = np.random.default_rng(7)
    knots = np.concatenate([[0.0] * 4, np.sort(rng.uniform(0.1, 0.9, 5)), [2.0] * 4])
    knots[4:9] *= 2.0
    ctrl = rng.normal(size=(9, 2))
    return BSplineCurve(3, knots, ctrl, rng.uniform(0.5, 1.5, 9))


def test_reversed_reparameterized_restricted_elevated_are_exact(wiggly):
    a, b = wiggly.domain
    t = np.linspace(a, b, 57)
    rev = wiggly.reversed()
    assert rev.domain == (a, b)
    assert np.abs(rev.evaluate(a + b - t) - wiggly.evaluate(t)).max() < 1e-13
    rp = wiggly.reparameterized(0.0, 1.0)
    assert np.abs(rp.evaluate((t - a) / (b - a)) - wiggly.evaluate(t)).max() < 1e-13
    r = wiggly.restricted(0.3, 1.7)
    tr = np.linspace(0.3, 1.7, 41)
    assert r.domain == (0.3, 1.7)
    assert np.abs(r.evaluate(tr) - wiggly.evaluate(tr)).max() < 1e-12
    e = wiggly.elevated(5)
    assert e.degree == 5
    assert np.abs(e.evaluate(t) - wiggly.evaluate(t)).max() < 1e-11


def test_join_is_exact_and_c0_at_the_joint(wiggly):
    p1 = wiggly.restricted(0.0, 0.8)
    p2 = wiggly.restricted(0.8, 2.0)
    line = BSplineCurve(1, [0, 0, 1, 1], [wiggly.end, wiggly.end + [1.0, 0.0]])
    joined = join_curves([p1, p2, line], [0.0, 0.4, 0.7, 1.0])
    assert joined.domain == (0.0, 1.0) and joined.degree == 3
    s = np.linspace(0, 0.4, 21)
    assert np.abs(joined.evaluate(s) - wiggly.evaluate(s / 0.4 * 0.8)).max() < 1e-12
    s = np.linspace(0.4, 0.7, 21)
    assert np.abs(joined.evaluate(s) - wiggly.evaluate(0.8 + (s - 0.4) / 0.3 * 1.2)).max() < 1e-12
    s = np.linspace(0.7, 1.0, 21)
    expect = wiggly.end + np.outer((s - 0.7) / 0.3, [1.0, 0.0])
    assert np.abs(joined.evaluate(s) - expect).max() < 1e-12


def test_chain_loop_orders_and_flips():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    segs = [BSplineCurve(1, [0, 0, 1, 1], [sq[i], sq[(i + 1) % 4]]) for i in range(4)]
    shuffled = [segs[0], segs[2].reversed(), segs[3], segs[1].reversed()]
    chained, notes = chain_loop(shuffled)
    starts = np.array([c.start for c in chained])
    assert np.array_equal(starts, sq)
    assert any("reversed" in n for n in notes)
    with pytest.raises(FormatError, match="closed loop"):
        chain_loop([segs[0], BSplineCurve(1, [0, 0, 1, 1], [[5, 5], [6, 5]])])


# ------------------------------------------------------------------------------------------ fixtures
EXPECTED_LOOPS = {
    "paper-era/AustriaSmooth.xml": [1],
    "paper-era/amoeba0_pdomain.xml": [1],
    "paper-era/amoeba1_pdomain.xml": [1, 1],
    "paper-era/amoeba2_pdomain.xml": [1, 1, 1],
    "paper-era/austria0_pdomain.xml": [1],
    "paper-era/austria1_pdomain.xml": [1, 1],
    "paper-era/curvedL.xml": [4],
    "paper-era/deformedSquare.xml": [4],
    "paper-era/heart2p.xml": [6],
    "paper-era/jigsaw01.xml": [4],
    "paper-era/lake_pd.xml": [4],
    "paper-era/mask_pd.xml": [10, 4, 4],
    "paper-era/planaDomainPuzzleMod2.xml": [1],
    "paper-era/planarDomainCurtain.xml": [1],
    "paper-era/planarDomainPuzzle1.xml": [1],
    "paper-era/planarDomainPuzzle2.xml": [1],
    "paper-era/yeti_pd.xml": [14, 10, 4, 4, 4],
    "barrier-era/butterfly_bdry.xml": [4],
    "barrier-era/duck_BRep.xml": [4],
    "barrier-era/male_bdry.xml": [4],
    "barrier-era/puzzle3_bdry.xml": [4],
    "barrier-era/puzzle4_bdry.xml": [4],
    "barrier-era/rotor_bdry.xml": [4],
}


def test_every_fixture_file_is_covered():
    if not FIXTURES.exists():
        pytest.skip(f"shared fixtures folder {FIXTURES} is absent")
    names = {str(p.relative_to(FIXTURES)) for era in ("paper-era", "barrier-era") for p in (FIXTURES / era).glob("*.xml")}
    thb = {"paper-era/indiana_thb.xml", "paper-era/thbPuzzlePiece.xml", "paper-era/thbPuzzlePieceSingular.xml"}
    assert names == set(EXPECTED_LOOPS) | thb


@pytest.mark.parametrize("name", sorted(EXPECTED_LOOPS))
def test_fixture_loops_are_closed_chains(name):
    cs = read_curves(fixture(name))
    assert [len(loop) for loop in cs.loops] == EXPECTED_LOOPS[name]
    assert cs.has_holes == (len(EXPECTED_LOOPS[name]) > 1)
    for loop in cs.loops:
        pts = np.vstack([c.control_points for c in loop])
        diag = np.linalg.norm(pts.max(0) - pts.min(0))
        gaps = [np.linalg.norm(a.end - b.start) for a, b in zip(loop, loop[1:] + loop[:1])]
        # planaDomainPuzzleMod2's single curve closes only to 1.3e-6 in the file itself
        assert max(gaps) <= 2e-6 * diag


@pytest.mark.parametrize("name", ["indiana_thb.xml", "thbPuzzlePiece.xml", "thbPuzzlePieceSingular.xml"])
def test_thb_geometry_files_say_what_they_hold(name):
    with pytest.raises(FormatError, match="THBSpline2"):
        read_curves(fixture("paper-era/" + name))


def tensor_eval(ku, kv, pu, pv, ctrl, w, uv):
    """Independent tensor-product (rational) evaluation by collocation matrices."""
    from scipy.interpolate import BSpline

    Bu = BSpline.design_matrix(uv[:, 0], ku, pu).toarray()
    Bv = BSpline.design_matrix(uv[:, 1], kv, pv).toarray()
    nu, nv = Bu.shape[1], Bv.shape[1]
    N = (Bv[:, :, None] * Bu[:, None, :]).reshape(len(uv), nv * nu)  # index j * nu + i
    ww = np.ones(nu * nv) if w is None else w
    return (N * ww) @ ctrl / (N @ ww)[:, None]


def assert_sides_match_patch(curves, ku, kv, ctrl, w):
    """The four curves are the patch's sides v=0, u=1, v=1 reversed, u=0 reversed (biquadratic patch)."""
    t = np.linspace(0, 1, 33)
    edges = [np.c_[t, 0 * t], np.c_[1 + 0 * t, t], np.c_[1 - t, 1 + 0 * t], np.c_[0 * t, 1 - t]]
    for curve, uv in zip(curves, edges):
        assert np.abs(curve.evaluate(t) - tensor_eval(ku, kv, 2, 2, ctrl, w, uv)).max() < 1e-14


def test_deformed_square_sides_match_the_patch():
    cs = read_curves(fixture("paper-era/deformedSquare.xml"))
    k = np.array([0, 0, 0, 0.5, 1, 1, 1.0])
    from thbcad.io.gismo_xml import parse_coefs, parse_file

    ctrl = parse_coefs(parse_file(fixture("paper-era/deformedSquare.xml")).find("Geometry/coefs"), "t")
    assert_sides_match_patch(cs.curves, k, k, ctrl, None)
    corners = np.array([c.start for c in cs.curves])
    assert np.abs(corners - [[0, 0], [1, 0], [1, 1], [0, 1]]).max() < 1e-9


def test_curved_l_nurbs_sides_match_the_patch_and_the_arc_is_circular():
    path = fixture("paper-era/curvedL.xml")
    cs = read_curves(path)
    assert cs.kind == "TensorNurbs2" and all(c.is_rational for c in cs.curves)
    from thbcad.io.gismo_xml import parse_coefs, parse_file, parse_numbers

    g = parse_file(path).find("Geometry")
    ctrl = parse_coefs(g.find("coefs"), "t")
    w = parse_numbers(g.find(".//weights"), "t")
    ku = np.array([0, 0, 0, 1, 1, 1.0])
    kv = np.array([0, 0, 0, 0.5, 0.5, 1, 1, 1.0])
    assert_sides_match_patch(cs.curves, ku, kv, ctrl, w)
    t = np.linspace(0, 1, 33)
    # side v=0 is an arc of the unit circle (the file's weights cos(pi/16) etc.)
    assert np.abs(np.linalg.norm(cs.curves[0].evaluate(t), axis=1) - 1.0).max() < 1e-13


def test_multipatch_of_surfaces_gives_its_boundary_sides(tmp_path):
    cs = read_curves(fixture("paper-era/heart2p.xml"))
    assert cs.kind == "MultiPatch" and len(cs.curves) == 6
    # the interface (patch sides on x = 0 between y = 0 and the tip) is not part of the boundary
    for c in cs.curves:
        mid = c.evaluate([np.mean(c.domain)])[0]
        assert abs(mid[0]) > 1.0


def test_malformed_files(tmp_path):
    empty = tmp_path / "empty.xml"
    empty.write_text('<?xml version="1.0"?><xml><Matrix rows="1" cols="1">1</Matrix></xml>')
    with pytest.raises(FormatError, match="no boundary curves found.*Matrix"):
        read_curves(empty)
    broken = tmp_path / "broken.xml"
    broken.write_text("<xml><Geometry type='BSpline'>")
    with pytest.raises(FormatError, match="malformed"):
        read_curves(broken)
    open_curve = tmp_path / "open.xml"
    open_curve.write_text(
        '<xml><Geometry type="BSpline"><Basis type="BSplineBasis"><KnotVector degree="1">0 0 1 1</KnotVector>'
        '</Basis><coefs geoDim="2">0 0 1 0</coefs></Geometry></xml>'
    )
    with pytest.raises(FormatError, match="do not close"):
        read_curves(open_curve)
    nurbs3d = tmp_path / "nurbs3d.xml"
    nurbs3d.write_text(
        '<xml><Geometry type="Nurbs"><Basis type="NurbsBasis"><Basis type="BSplineBasis">'
        '<KnotVector degree="2">0 0 0 0.5 0.5 1 1 1</KnotVector></Basis><weights>1 0.5 1 0.5 1</weights></Basis>'
        '<coefs geoDim="3">1 0 0 1 1 0 -1 1 0 -1 0 0 1 0 0</coefs></Geometry></xml>'
    )
    cs = read_curves(nurbs3d)
    assert cs.curves[0].is_rational and cs.curves[0].dim == 2
