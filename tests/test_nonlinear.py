"""Tests of the nonlinear direct method (issue 4; paper section 4): residuals, Jacobians, the puzzle-piece repair."""

from __future__ import annotations

import numpy as np
import pytest

from thbcad import THBSpace, THBSpline, quality
from thbcad.errors import ParameterizationError
from thbcad.io.gismo import read_gismo
from thbcad.methods.nonlinear import AUTO_SCHEDULE, optimize, optimize_auto
from thbcad.methods.residuals import TERMS, Residuals

from fixtures_path import gismo_file


def _space() -> THBSpace:
    """Bicubic-by-quadratic, two levels (truncated functions present)."""
    return THBSpace(degree=(3, 2), elements=(3, 4)).refine([(0, 1, 1), (0, 2, 1), (0, 1, 2)])


def _random_map(seed: int, amplitude: float = 0.05) -> THBSpline:
    space = _space()
    c = THBSpline.fit_identity(space).coefficients
    rng = np.random.default_rng(seed)
    return THBSpline(space, c + amplitude * rng.standard_normal(c.shape))


def _inner(space: THBSpace) -> np.ndarray:
    return np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())


def _fd_jacobian(res: Residuals, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((res.values(res.unpack(x + e)) - res.values(res.unpack(x - e))) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("term", list(TERMS) + ["untangle"])
def test_jacobian_matches_finite_differences(term):
    s = _random_map(1)
    free = _inner(s.space)
    # untangling: a map whose det J crosses the threshold in part of the domain (delta > mean det J)
    weights, untangle, delta = ({}, 1.0, 1.1) if term == "untangle" else ({term: 1.0}, None, 0.1)
    res = Residuals(s.space, s.coefficients, free, weights, untangle=untangle, untangle_threshold=delta)
    X = s.coefficients[free]
    r, jac = res.evaluate(X)
    np.testing.assert_array_equal(r, res.values(X))
    fd = _fd_jacobian(res, res.pack(X))
    scale = np.abs(fd).max()
    assert scale > 1e-3  # the term depends on the coefficients at all
    assert np.abs(jac.toarray() - fd).max() <= 1e-6 * scale
    if term == "untangle":  # both sides of the hinge are present
        assert 0 < np.count_nonzero(r) < r.size
    # the per-cell normal equations agree with J^T J and J^T r of the explicit Jacobian
    r2, h, g = res.normal_equations(X)
    np.testing.assert_allclose(r2, r, rtol=0, atol=0)
    jd = jac.toarray()
    np.testing.assert_allclose(h.toarray(), jd.T @ jd, rtol=0, atol=1e-10 * np.abs(jd.T @ jd).max())
    np.testing.assert_allclose(g, jd.T @ r, rtol=0, atol=1e-10 * np.abs(jd.T @ r).max())


def test_residual_sums_equal_independent_functionals():
    """sum r^2 against quality.functionals (Q_o, Q_s, Q_e) and exact quadratic forms (Q_l, Q_u)."""
    s = _random_map(2)
    space, c = s.space, s.coefficients
    free = _inner(space)
    order = (6, 5)
    ref = quality.functionals(s, order=order)
    names = {"o": "orthogonality", "s": "skewness", "e": "eccentricity"}
    for k, name in names.items():
        res = Residuals(space, c, free, {k: 2.5}, order=order, eps=0.0)
        r = res.values(c[free])
        assert r @ r == pytest.approx(2.5 * ref[name], rel=1e-12)
        assert res.terms(c[free])[k] == pytest.approx(ref[name], rel=1e-12)
    # Q_l and Q_u are exact with (p + 1, q + 1) nodes; compare with a finer rule built independently
    uv, w = np.polynomial.legendre.leggauss(8)
    for k, orders, factors in (("l", ((1, 0), (0, 1)), (1, 1)), ("u", ((2, 0), (1, 1), (0, 2)), (1, 2, 1))):
        res = Residuals(space, c, free, {k: 1.0}, order=(4, 3))
        r = res.values(c[free])
        from thbcad.splines.quadrature import gauss_rule

        pts, wts = gauss_rule(space, (8, 8))
        ders = s.derivatives(pts, orders)
        exact = sum(f * wts @ (d**2).sum(axis=1) for f, d in zip(factors, ders))
        assert r @ r == pytest.approx(exact, rel=1e-11)


def test_guard_keeps_degenerate_derivatives_finite():
    """A map whose s_u vanishes at nodes (all inner coefficients collapsed) gives finite residuals/Jacobian."""
    space = THBSpace(degree=(2, 2), elements=(3, 3))
    c = THBSpline.fit_identity(space).coefficients.copy()
    c[:] = 0.5  # constant map: s_u = s_v = 0 everywhere
    free = _inner(space)
    res = Residuals(space, c + 1e-3 * np.eye(space.num_functions, 2), free, {"s": 1, "e": 1})
    r, jac = res.evaluate((c + 1e-3 * np.eye(space.num_functions, 2))[free])
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(jac.data))


@pytest.fixture(scope="module")
def puzzle():
    singular = read_gismo(gismo_file("paper-era/thbPuzzlePieceSingular.xml"))
    repaired = read_gismo(gismo_file("paper-era/thbPuzzlePiece.xml"))
    run = optimize(singular, weights=dict(u=0, l=0, o=0, s=1, e=0.001), max_iter=90)
    return singular, repaired, run


def test_puzzle_piece_becomes_certified_regular(puzzle):
    singular, repaired, run = puzzle
    before = quality.assess(singular)
    assert not before.regular and before.certificate.proven_singular.any()
    assert run.stopped_by == "certified_regular" and run.iterations <= 90
    after = quality.assess(run.spline)
    ref = quality.assess(repaired)
    assert after.certified_regular and after.negative_jacobian_area_fraction == 0.0
    assert after.min_scaled_jacobian > 0 and ref.certified_regular
    print(
        f"\npuzzle piece, s=1 e=0.001: certified regular after {run.iterations} iterations; "
        f"min scaled Jacobian {after.min_scaled_jacobian:.4f} (G+Smo's thbPuzzlePiece.xml: "
        f"{ref.min_scaled_jacobian:.4f}); functional {run.functional_before:.5f} -> {run.functional_after:.5f}"
    )


def test_boundary_bit_for_bit_and_monotone_decrease(puzzle):
    singular, _, run = puzzle
    bnd = singular.space.boundary_functions()
    assert bnd.size > 0
    assert np.array_equal(run.spline.coefficients[bnd], singular.coefficients[bnd])
    inner = _inner(singular.space)
    assert not np.array_equal(run.spline.coefficients[inner], singular.coefficients[inner])
    f = np.array([run.functional_before] + [h["functional"] for h in run.history])
    assert f.size == run.iterations + 1
    assert np.all(np.diff(f) < 0)
    assert run.functional_after == f[-1] < 0.5 * run.functional_before


def test_untangling_term_reaches_regularity_faster(puzzle):
    singular, _, plain = puzzle
    run = optimize(singular, weights=dict(s=1, e=0.001), untangle=1.0, max_iter=90)
    assert run.stopped_by == "certified_regular"
    assert run.iterations < plain.iterations
    assert quality.assess(run.spline).min_scaled_jacobian > quality.assess(plain.spline).min_scaled_jacobian
    print(f"\npuzzle piece with untangling weight 1: certified after {run.iterations} iterations")


def test_scale_and_translation_invariance():
    s = _random_map(3, amplitude=0.08)
    a = optimize(s, weights=dict(s=1, e=0.01, o=0.1), max_iter=4, stop_when_regular=False)
    moved = THBSpline(s.space, 250.0 * s.coefficients + np.array([1e3, -7.0]))
    b = optimize(moved, weights=dict(s=1, e=0.01, o=0.1), max_iter=4, stop_when_regular=False)
    assert a.iterations == b.iterations == 4
    np.testing.assert_allclose(b.spline.coefficients, 250.0 * a.spline.coefficients + [1e3, -7.0], rtol=1e-8, atol=1e-6)
    assert b.functional_after == pytest.approx(a.functional_after, rel=1e-8)


def test_regular_input_is_returned_unchanged():
    s = THBSpline.fit_identity(_space())
    run = optimize(s)
    assert run.iterations == 0 and run.stopped_by == "certified_regular"
    assert np.array_equal(run.spline.coefficients, s.coefficients)


def test_folded_map_and_auto_schedule():
    """An inner control point pushed across its neighbours folds the identity; auto repairs it."""
    space = THBSpace(degree=(2, 2), elements=(5, 5))
    c = THBSpline.fit_identity(space).coefficients.copy()
    inner = _inner(space)
    k = inner[np.argmin(np.linalg.norm(c[inner] - [0.5, 0.5], axis=1))]
    c[k] += [0.45, 0.3]
    folded = THBSpline(space, c)
    assert not quality.assess(folded).regular
    auto = optimize_auto(folded, max_iter=40)
    assert len(auto.tried) == len(AUTO_SCHEDULE)
    assert auto.best is not None and auto.best.certified_regular
    certified = [t for t in auto.tried if t["certified_regular"]]
    assert auto.best is not None
    assert quality.assess(auto.spline).min_scaled_jacobian == pytest.approx(
        max(t["min_scaled_jacobian"] for t in certified)
    )
    for t in auto.tried:
        print(t)


def test_invalid_settings():
    s = _random_map(4)
    with pytest.raises(ParameterizationError, match="unknown weight"):
        optimize(s, weights={"x": 1.0})
    with pytest.raises(ParameterizationError, match="all weights are zero"):
        optimize(s, weights={"s": 0.0})
    with pytest.raises(ParameterizationError, match="degree"):
        optimize(THBSpline.fit_identity(THBSpace((1, 1), (3, 3))), weights={"e": 1.0})
    with pytest.raises(ParameterizationError, match="damping"):
        optimize(s, damping="wolfe")


def _linear_result(name: str) -> THBSpline:
    import thbcad

    return thbcad.parameterize(gismo_file(f"paper-era/{name}.xml"), method="linear", degree=3).spline


def test_linear_result_planar_domain_puzzle1_certified_with_untangling():
    """Measured: 10.2% folded area -> certified regular after 13 iterations (untangle 100, delta 0.3)."""
    s = _linear_result("planarDomainPuzzle1")
    before = quality.assess(s)
    assert 0.09 < before.negative_jacobian_area_fraction < 0.11
    run = optimize(s, weights=dict(s=1, e=0.001), untangle=100.0, untangle_threshold=0.3, max_iter=90)
    assert run.stopped_by == "certified_regular" and run.iterations <= 20
    after = quality.assess(run.spline)
    assert after.certified_regular and after.min_scaled_jacobian > 0
    bnd = s.space.boundary_functions()
    assert np.array_equal(run.spline.coefficients[bnd], s.coefficients[bnd])
    print(f"\nplanarDomainPuzzle1: certified after {run.iterations} iterations, msj {after.min_scaled_jacobian:.4f}")


def test_linear_result_jigsaw01_certified_with_untangling():
    """Measured: 15.7% folded area -> certified regular after 41 iterations (untangle 100, delta 0.1)."""
    s = _linear_result("jigsaw01")
    assert 0.15 < quality.assess(s).negative_jacobian_area_fraction < 0.165
    run = optimize(s, weights=dict(s=1, e=0.001), untangle=100.0, max_iter=90)
    assert run.stopped_by == "certified_regular" and run.iterations <= 60
    assert quality.assess(run.spline).certified_regular
    print(f"\njigsaw01: certified after {run.iterations} iterations")


def test_linear_result_austria_folded_area_drops():
    """Paper: 4% -> 2% (s = 1, e = 0.001, 25 iterations).  Measured with untangle 100: 4.7% -> 0.0002%."""
    s = _linear_result("AustriaSmooth")
    before = quality.assess(s).negative_jacobian_area_fraction
    assert 0.04 < before < 0.05
    run = optimize(s, weights=dict(s=1, e=0.001), untangle=100.0, max_iter=25)
    after = quality.assess(run.spline).negative_jacobian_area_fraction
    assert after < 1e-4 < before
    print(f"\nAustria: folded area {before:.4f} -> {after:.2e} after {run.iterations} iterations")
