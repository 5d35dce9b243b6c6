"""Tests of thbcad.quality: boundary error, dense sampling, functionals, Bernstein certificate of det J > 0."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thbcad import quality

from thbcad import THBSpace, THBSpline


def make_space(degree=(3, 3), elements=(4, 4), refine=0):
    """A THB space with ``refine`` levels of refinement towards the corner (0, 0)."""
    space = THBSpace(degree=degree, elements=elements)
    for _ in range(refine):
        cells = space.leaf_cells()
        b = space.cell_bounds(cells)
        top = cells[:, 0] == cells[:, 0].max()
        mark = top & (b[:, 0] < 0.3) & (b[:, 2] < 0.45)
        space = space.refine([tuple(int(x) for x in c) for c in cells[mark]])
    assert space.num_levels == refine + 1
    return space


def make_spline(space, coefficients):
    return THBSpline(space, coefficients)


def cell_grid(space, xu, xv):
    """Points xu x xv (reference coordinates) of every leaf cell, cell after cell (a plain loop on purpose)."""
    out = []
    for u0, u1, v0, v1 in space.cell_bounds(space.leaf_cells()):
        uu, vv = np.meshgrid(u0 + (u1 - u0) * xu, v0 + (v1 - v0) * xv, indexing="ij")
        out.append(np.stack([uu.ravel(), vv.ravel()], 1))
    return np.concatenate(out)


def fit(space, func):
    """Least-squares fit of func: (n, 2) -> (n, 2) on a grid of (p+2)(q+2) points per leaf cell.

    Exact (to round-off) when func is a polynomial the space contains."""
    p, q = space.degree
    uv = cell_grid(space, (np.arange(p + 2) + 0.5) / (p + 2), (np.arange(q + 2) + 0.5) / (q + 2))
    m = space.evaluate(uv).toarray()
    coef, *_ = np.linalg.lstsq(m, func(uv), rcond=None)
    return make_spline(space, coef)


def interior_functions(space):
    return np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())


def identity(uv):
    return uv.copy()


def fold_line(a, b):
    """x = f(u) with f'(u) = 3 (u - a)(u - b), y = v: det J = f'(u) < 0 exactly for a < u < b."""

    def f(uv):
        u, v = uv[:, 0], uv[:, 1]
        return np.stack([u**3 - 1.5 * (a + b) * u**2 + 3 * a * b * u, v], 1)

    return f


def bernstein_eval(coef, a, b):
    """Independent evaluation of sum C[k, l] B_k(a) B_l(b) from the binomial formula."""
    n, m = coef.shape[0] - 1, coef.shape[1] - 1
    ba = np.array([[comb(n, k) * x**k * (1 - x) ** (n - k) for k in range(n + 1)] for x in a])
    bb = np.array([[comb(m, k) * y**k * (1 - y) ** (m - k) for k in range(m + 1)] for y in b])
    return np.einsum("ik,kl,il->i", ba, coef, bb)


# ------------------------------------------------------------------------------------------------------
# boundary error
# ------------------------------------------------------------------------------------------------------


def test_boundary_error_known_offsets():
    s = fit(make_space((2, 2), (3, 3)), identity)
    t = np.array([[0, 0], [0.5, 0], [1, 0.3], [1, 1], [0.2, 1], [0, 0.7]], float)
    offs = np.array([1e-3, 5e-3, 2e-3, 0, 1e-4, 3e-3])
    pts = t + offs[:, None] * np.array([0.6, 0.8])
    e = quality.boundary_error(s, t, pts)
    diag = np.linalg.norm(pts.max(0) - pts.min(0))
    assert e["argmax"] == 1
    assert e["absolute"] == pytest.approx(5e-3, rel=1e-9)
    assert e["relative"] == pytest.approx(5e-3 / diag, rel=1e-9)
    with pytest.raises(ValueError):
        quality.boundary_error(s, t[:3], pts)


# ------------------------------------------------------------------------------------------------------
# Bernstein form of det J
# ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("degree", [(1, 1), (2, 3), (3, 3)])
def test_bernstein_coefficients_reproduce_det_j(degree):
    rng = np.random.default_rng(1)
    space = make_space(degree, (3, 4), refine=2)
    s = fit(space, identity)
    c = s.coefficients + 0.05 * rng.standard_normal(s.coefficients.shape)
    s = make_spline(space, c)
    cells = space.leaf_cells()
    pick = cells[rng.choice(len(cells), size=6, replace=False)]
    coef, bounds = quality.bernstein_coefficients(s, pick)
    assert coef.shape == (6, 2 * degree[0], 2 * degree[1])
    for C, bd in zip(coef, bounds):
        a, b = rng.random(50), rng.random(50)
        uv = np.stack([bd[0] + (bd[1] - bd[0]) * a, bd[2] + (bd[3] - bd[2]) * b], 1)
        ref = s.det_jacobian(uv)
        np.testing.assert_allclose(bernstein_eval(C, a, b), ref, rtol=0, atol=1e-10 * np.abs(C).max())
        # corner coefficients are corner values
        corner = np.array([[bd[0] + 1e-12, bd[2] + 1e-12]])
        assert C[0, 0] == pytest.approx(s.det_jacobian(corner)[0], abs=1e-8 * np.abs(C).max())


def _wavy(space, amp=0.03, seed=5):
    rng = np.random.default_rng(seed)
    s = fit(space, identity)
    inner = interior_functions(space)
    c = s.coefficients.copy()
    c[inner] += amp * rng.uniform(-1, 1, (inner.size, 2))
    return make_spline(space, c)


def test_cell_polynomials_match_direct_evaluation():
    # the per-cell polynomial pipeline against the spline's own evaluation, on a 3-level hierarchy
    space = make_space((3, 2), (3, 4), refine=2)
    s = _wavy(space)
    k = 7
    dense = quality.sample_jacobian(s, k)
    x = np.linspace(0, 1, k)
    uv = cell_grid(space, x, x)
    det = s.det_jacobian(uv)
    assert dense.num_samples == det.size
    assert dense.min_det_j == pytest.approx(det.min(), rel=1e-12)
    assert dense.num_nonpositive == np.count_nonzero(det <= 0)
    jac = s.jacobian(uv)
    sj = det / (np.linalg.norm(jac[:, :, 0], axis=1) * np.linalg.norm(jac[:, :, 1], axis=1))
    assert dense.min_scaled_jacobian == pytest.approx(sj.min(), rel=1e-12)
    # functionals against the core's Gauss rule and derivatives
    from thbcad.splines.quadrature import gauss_rule

    order = (8, 6)
    g, w = gauss_rule(space, order=order)
    su, sv, suu, svv = s.derivatives(g, ((1, 0), (0, 1), (2, 0), (0, 2)))
    dot = np.sum(su * sv, 1)
    uu, vv = np.sum(su * su, 1), np.sum(sv * sv, 1)
    ref = {
        "orthogonality": w @ dot**2,
        "skewness": w @ (dot**2 / (uu * vv)) ** 2,
        "eccentricity": w @ ((np.sum(su * suu, 1) / uu) ** 2 + (np.sum(sv * svv, 1) / vv) ** 2),
    }
    got = quality.functionals(s, order=order)
    for key, val in ref.items():
        assert got[key] == pytest.approx(val, rel=1e-10), key


# ------------------------------------------------------------------------------------------------------
# regular maps: certificate and sampling agree
# ------------------------------------------------------------------------------------------------------


def _regular_maps():
    rng = np.random.default_rng(7)
    A = np.array([[2.0, 0.7], [-0.3, 1.1]])
    yield "identity", fit(make_space((3, 3), (4, 4), refine=2), identity)
    yield "affine", fit(make_space((2, 3), (3, 5), refine=1), lambda uv: uv @ A.T + np.array([5.0, -3.0]))

    def annulus(uv):
        r, th = 1 + uv[:, 0], np.pi / 2 * uv[:, 1]
        return np.stack([r * np.cos(th), r * np.sin(th)], 1)

    yield "annulus", fit(make_space((3, 3), (4, 4), refine=2), annulus)
    space = make_space((3, 3), (5, 5), refine=2)
    s = fit(space, identity)
    inner = interior_functions(space)
    for k in range(3):
        c = s.coefficients.copy()
        c[inner] += 0.02 * rng.uniform(-1, 1, (inner.size, 2))
        yield f"perturbed{k}", make_spline(space, c)


@pytest.mark.parametrize("name,spline", list(_regular_maps()))
def test_regular_maps_certified(name, spline):
    rep = quality.assess(spline, samples=12)
    dense = quality.sample_jacobian(spline, 30)
    assert dense.regular and dense.min_det_j > 0
    assert rep.regular, name
    assert rep.certified_regular, (name, rep.certificate.cells)
    assert rep.uncertified_cells == 0
    assert rep.negative_jacobian_area_fraction == 0.0
    assert 0 < rep.min_scaled_jacobian <= rep.mean_scaled_jacobian <= 1 + 1e-12


@pytest.mark.parametrize("scale", [1e-8, 1e-3, 1e6, 1e9])
def test_certificate_threshold_is_relative(scale):
    # det J = scale^2 everywhere: certified at any size (an absolute threshold would fail one end) ...
    space = make_space((3, 3), (3, 3), refine=1)
    s = fit(space, identity)
    big = make_spline(space, scale * s.coefficients)
    assert quality.certify_regularity(big).certified_regular
    # ... and a fold of relative depth 7.5e-5 is found at any size
    f = fit(space, fold_line(0.495, 0.505))
    cert = quality.certify_regularity(make_spline(space, scale * f.coefficients))
    assert not cert.certified_regular and cert.proven_singular.all()
    assert np.all((cert.bounds[:, 1] > 0.495) & (cert.bounds[:, 0] < 0.505))


def test_exact_values_affine_shear():
    c = 0.6
    s = fit(make_space((2, 2), (3, 2), refine=1), lambda uv: np.stack([uv[:, 0] + c * uv[:, 1], uv[:, 1]], 1))
    rep = quality.assess(s)
    assert rep.min_det_j == pytest.approx(1.0, rel=1e-10)
    assert rep.min_scaled_jacobian == pytest.approx(1 / np.sqrt(1 + c * c), rel=1e-10)
    assert rep.mean_scaled_jacobian == pytest.approx(1 / np.sqrt(1 + c * c), rel=1e-10)
    assert rep.orthogonality == pytest.approx(c * c, rel=1e-10)
    assert rep.skewness == pytest.approx((c * c / (1 + c * c)) ** 2, rel=1e-10)
    assert rep.eccentricity == pytest.approx(0.0, abs=1e-12)


def test_eccentricity_quadratic():
    # x = u^2 + u: (s_u . s_uu) / |s_u|^2 = 2 / (2u + 1); its square integrates to 4/3 over [0, 1]
    s = fit(make_space((2, 2), (4, 4)), lambda uv: np.stack([uv[:, 0] ** 2 + uv[:, 0], uv[:, 1]], 1))
    f = quality.functionals(s, order=(8, 8))
    assert f["eccentricity"] == pytest.approx(4 / 3, rel=1e-8)
    assert f["orthogonality"] == pytest.approx(0.0, abs=1e-14)


# ------------------------------------------------------------------------------------------------------
# folded maps
# ------------------------------------------------------------------------------------------------------


def test_pulled_control_point_folds():
    space = make_space((3, 3), (4, 4), refine=1)
    s = fit(space, identity)
    c = s.coefficients.copy()
    inner = interior_functions(space)
    # the interior function nearest to the corner (0, 0), pulled across the boundary
    k = inner[np.argmin(np.linalg.norm(c[inner], axis=1))]
    c[k] = [-0.6, -0.6]
    s = make_spline(space, c)
    rep = quality.assess(s)
    dense = quality.sample_jacobian(s, 30)
    assert not dense.regular and not rep.regular
    assert not rep.certified_regular
    cert = rep.certificate
    assert cert.witnesses.shape[0] == np.count_nonzero(cert.proven_singular) >= 1
    assert np.all(s.det_jacobian(cert.witnesses) <= 0)
    assert rep.negative_jacobian_area_fraction > 0
    # the uncertified cells include the cell of the dense-sampling minimum
    b = cert.bounds
    m = dense.argmin
    assert np.any((b[:, 0] <= m[0]) & (m[0] <= b[:, 1]) & (b[:, 2] <= m[1]) & (m[1] <= b[:, 3]))


@pytest.mark.parametrize("a,b", [(0.3137, 0.5731), (0.137, 0.821)])  # off every level's grid
def test_negative_area_fraction_fold_line(a, b):
    space = make_space((3, 1), (5, 3), refine=2)
    s = fit(space, fold_line(a, b))
    order = (10, 4)
    frac = quality.negative_jacobian_area_fraction(s, order=order)
    # error bound: the Gauss weights of the one column of cells the lines u = a and u = b cross
    w = np.polynomial.legendre.leggauss(order[0])[1].max() / 2
    h = 1 / 5
    assert abs(frac - (b - a)) <= 2 * h * w
    # the sampled and certified verdicts agree: both see the fold
    rep = quality.assess(s)
    assert not rep.regular and not rep.certified_regular
    assert rep.certificate.proven_singular.all()
    # the uncertified cells are those whose u-range meets [a, b]
    cells = space.leaf_cells()
    bd = space.cell_bounds(cells)
    expect = (bd[:, 1] > a) & (bd[:, 0] < b)
    got = {tuple(c) for c in rep.certificate.cells.tolist()}
    assert got == {tuple(c) for c in cells[expect].tolist()}


@pytest.mark.parametrize(
    "elements,refine,centre,d",
    [((1, 1), 0, 0.5, 0.01), ((2, 2), 2, 0.1875, 0.002)],  # one Bezier cell; the middle of level-2 cells
)
def test_certificate_catches_fold_missed_by_sampling(elements, refine, centre, d):
    # a dip of det J below zero on (centre - d, centre + d), between the uniform samples of the cells
    space = make_space((3, 3), elements, refine=refine)
    s = fit(space, fold_line(centre - d, centre + d))
    coarse = quality.sample_jacobian(s)  # default 2 (p + 1) = 8 points per direction
    assert coarse.num_samples == 64 * len(space.leaf_cells())
    assert coarse.regular and coarse.min_det_j > 0
    cert = quality.certify_regularity(s)
    assert not cert.certified_regular and cert.proven_singular.all()
    bd = space.cell_bounds(space.leaf_cells())
    assert cert.num_uncertified == np.count_nonzero((bd[:, 0] < centre) & (bd[:, 1] > centre))
    assert np.all(np.abs(cert.witnesses[:, 0] - centre) <= d)
    assert np.all(s.det_jacobian(cert.witnesses) < 0)
    np.testing.assert_allclose(cert.witness_values, -3 * d * d, rtol=1e-6)
    rep = quality.assess(s)
    assert not rep.regular  # the certificate's witness counts as a sample
    assert rep.min_det_j == pytest.approx(-3 * d * d, rel=1e-6)


def test_certificate_gives_up_honestly():
    # det J = 3 ((u - c)^2 + e^2) > 0 with a narrow minimum at a non-dyadic c: one subdivision round cannot
    # certify it (the cell is reported undecided, not singular); enough rounds certify it.
    e, c = 1e-3, 0.3137

    def f(uv):
        u, v = uv[:, 0], uv[:, 1]
        return np.stack([(u - c) ** 3 + 3 * e * e * u, v], 1)

    s = fit(make_space((3, 3), (1, 1)), f)
    c1 = quality.certify_regularity(s, max_subdivisions=1)
    assert not c1.certified_regular and c1.num_uncertified == 1 and not c1.proven_singular.any()
    c12 = quality.certify_regularity(s, max_subdivisions=12)
    assert c12.certified_regular and c12.rounds >= 8


# ------------------------------------------------------------------------------------------------------
# hypothesis: consistency with dense sampling, invariance
# ------------------------------------------------------------------------------------------------------

_SPACE = make_space((3, 3), (4, 4), refine=1)
_ID = fit(_SPACE, identity).coefficients
_INNER = interior_functions(_SPACE)


def _perturbed(seed, amp):
    rng = np.random.default_rng(seed)
    c = _ID.copy()
    c[_INNER] += amp * rng.uniform(-1, 1, (_INNER.size, 2))
    return make_spline(_SPACE, c)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), amp=st.floats(0.0, 0.25))
def test_certificate_never_contradicts_sampling(seed, amp):
    s = _perturbed(seed, amp)
    cert = quality.certify_regularity(s)
    dense = quality.sample_jacobian(s, 24)
    if cert.certified_regular:
        assert dense.min_det_j > 0
    if not dense.regular:
        assert not cert.certified_regular
    if dense.regular and not cert.certified_regular:
        # only a nearly degenerate map may escape both a fold witness and a certificate
        assert dense.min_det_j < 0.05 * dense.max_det_j
    for w in cert.witnesses:
        assert s.det_jacobian(w[None])[0] <= 1e-12


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    amp=st.floats(0.0, 0.3),
    theta=st.floats(0, 2 * np.pi),
    shift=st.tuples(st.floats(-100, 100), st.floats(-100, 100)),
    scale=st.sampled_from([1e-3, 1.0, 1e6]),
)
def test_invariance_under_similarity(seed, amp, theta, shift, scale):
    s = _perturbed(seed, amp)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    size = 1.0 * scale
    t = size * np.asarray(shift)
    s2 = make_spline(_SPACE, scale * s.coefficients @ rot.T + t)
    rng = np.random.default_rng(seed)
    tb = np.concatenate([np.stack([rng.random(20), np.zeros(20)], 1), np.stack([np.ones(20), rng.random(20)], 1)])
    pts = s.evaluate(tb) + 1e-3 * rng.standard_normal((40, 2))
    pts2 = scale * pts @ rot.T + t
    r1 = quality.assess(s, tb, pts)
    r2 = quality.assess(s2, tb, pts2)
    tol = 1e-8
    # the paper's measure (axis-aligned box) is invariant under translation and scaling; a rotation changes
    # the box diagonal by a factor within [1/sqrt 2, sqrt 2] ...
    ratio = r2.boundary_error / r1.boundary_error
    assert 2**-0.5 - tol <= ratio <= 2**0.5 + tol
    # the geometric error is invariant in absolute terms, up to its bisection's gap (5 %)
    assert r2.geometric_boundary_error_absolute == pytest.approx(scale * r1.geometric_boundary_error_absolute, rel=0.06)
    s3 = make_spline(_SPACE, scale * s.coefficients + t)
    r3 = quality.boundary_error(s3, tb, scale * pts + t)
    assert r3["relative"] == pytest.approx(r1.boundary_error, rel=tol)
    # ... and the oriented box makes it rotation invariant too
    o1 = quality.boundary_error(s, tb, pts, box="oriented")
    o2 = quality.boundary_error(s2, tb, pts2, box="oriented")
    assert o2["relative"] == pytest.approx(o1["relative"], rel=1e-7)
    assert o2["argmax"] == o1["argmax"] == r1.boundary_error_argmax
    assert r2.boundary_error_absolute == pytest.approx(scale * r1.boundary_error_absolute, rel=tol)
    assert r2.min_scaled_jacobian == pytest.approx(r1.min_scaled_jacobian, rel=tol, abs=tol)
    assert r2.mean_scaled_jacobian == pytest.approx(r1.mean_scaled_jacobian, rel=tol)
    assert r2.min_det_j == pytest.approx(scale**2 * r1.min_det_j, rel=1e-6, abs=1e-8 * scale**2)
    assert r2.skewness == pytest.approx(r1.skewness, rel=1e-7, abs=1e-12)
    assert r2.eccentricity == pytest.approx(r1.eccentricity, rel=1e-7, abs=1e-12)
    assert r2.orthogonality == pytest.approx(scale**4 * r1.orthogonality, rel=1e-7, abs=1e-12 * scale**4)
    assert r2.certified_regular == r1.certified_regular
    assert r2.regular == r1.regular
    assert r2.certificate.cells.tolist() == r1.certificate.cells.tolist()
    assert r2.negative_jacobian_area_fraction == pytest.approx(r1.negative_jacobian_area_fraction, abs=1e-12)


def test_report_to_dict_keys_and_json():
    import json

    s = _perturbed(3, 0.05)
    tb = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 1.0]])
    d = quality.assess(s, tb, s.evaluate(tb)).to_dict()
    keys = {
        "boundary_error", "boundary_error_absolute", "regular", "certified_regular", "min_det_j",
        "min_scaled_jacobian", "mean_scaled_jacobian", "negative_jacobian_area_fraction", "orthogonality",
        "skewness", "eccentricity", "uncertified_cells", "geometric_boundary_error",
        "geometric_boundary_error_absolute", "geometric_boundary_error_lower",
    }
    assert keys <= set(d)
    assert json.loads(json.dumps(d))["boundary_error"] == pytest.approx(0.0, abs=1e-14)
    # the three samples hit, but the map's boundary is far from their triangle
    assert d["geometric_boundary_error"] >= d["geometric_boundary_error_lower"] > 0.01
    assert d["certified_regular"] is True and d["uncertified_cells"] == 0


def test_assess_takes_a_boundary():
    from thbcad import Boundary

    # a 2 x 1 rectangle sampled with 8 points per side; the affine map (2u, v) reproduces it exactly
    t = np.arange(8) / 8
    zero, one = 0 * t, 1 + 0 * t
    ring = np.concatenate([np.c_[2 * t, zero], np.c_[2 * one, t], np.c_[2 - 2 * t, one], np.c_[zero, 1 - t]])
    b = Boundary.from_points(ring, corners=[0, 8, 16, 24])
    s = fit(make_space((2, 2), (2, 2), refine=1), lambda uv: uv * np.array([2.0, 1.0]))
    rep = quality.assess(s, b)
    assert rep.boundary_error == pytest.approx(0.0, abs=1e-14)
    # a shifted copy of the points: the error is the shift, relative to the diagonal sqrt(5)
    rep2 = quality.assess(s, b.parameters, b.points + np.array([0.0, 1e-3]))
    assert rep2.boundary_error_absolute == pytest.approx(1e-3, rel=1e-9)
    assert rep2.boundary_error == pytest.approx(1e-3 / np.sqrt(5), rel=1e-9)
    with pytest.raises(ValueError):
        quality.assess(s, b.parameters)


from fixtures_path import gismo_file  # noqa: E402


@pytest.mark.parametrize(
    "name,expect_regular",
    [("thbPuzzlePieceSingular.xml", False), ("thbPuzzlePiece.xml", True), ("indiana_thb.xml", True)],
)
def test_gismo_thb_maps(name, expect_regular):
    # G+Smo's own results: a singular puzzle-piece map, its Gauss-Newton repair, and Indiana
    path = gismo_file(f"paper-era/{name}")
    from thbcad.io.gismo import read_thb

    s = read_thb(path)
    assert s.space.num_levels > 1
    rep = quality.assess(s)
    dense = quality.sample_jacobian(s, 16)
    assert rep.regular == dense.regular == rep.certified_regular == expect_regular
    if expect_regular:
        assert rep.uncertified_cells == 0 and rep.negative_jacobian_area_fraction == 0.0
    else:
        cert = rep.certificate
        assert cert.proven_singular.all() and cert.num_uncertified > 0
        assert np.all(s.det_jacobian(cert.witnesses) <= 0)
        assert 0 < rep.negative_jacobian_area_fraction < 0.2
        # every cell holding a negative dense sample is among the uncertified ones
        x = (np.arange(12) + 0.5) / 12
        leaves = s.space.leaf_cells()
        d = s.det_jacobian(cell_grid(s.space, x, x)).reshape(len(leaves), -1)
        bad = {tuple(c) for c in leaves[(d <= 0).any(axis=1)].tolist()}
        assert 0 < len(bad) <= cert.num_uncertified
        assert bad <= {tuple(c) for c in cert.cells.tolist()}
