"""Tests of the nonlinear direct method (issue 4; paper section 4): residuals, Jacobians, the puzzle-piece repair.

Agreement with the paper's implementation: 90 undamped Gauss-Newton steps (``damping="none"``, p x q Gauss nodes,
no stopping test: G+Smo's gsQualityMeasure as run for the fixture) from ``thbPuzzlePieceSingular.xml`` give
``thbPuzzlePiece.xml`` to 1.8e-11 of the diagonal, so Q_s, Q_e, their Jacobians and the step are the paper's.

The paper's Austria claim (section 6: folded area 4% -> 2% with s = 1, e = 0.001, 25 iterations) is NOT
reproduced from this package's linear result, and no globalisation can reproduce it from there: see
:func:`test_austria_paper_weights_alone_raise_folded_area` for what was tried and measured.
"""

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


@pytest.mark.slow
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


@pytest.mark.slow
def test_linear_result_jigsaw01_certified_with_untangling():
    """Measured: 15.7% folded area -> certified regular after 41 iterations (untangle 100, delta 0.1)."""
    s = _linear_result("jigsaw01")
    assert 0.15 < quality.assess(s).negative_jacobian_area_fraction < 0.165
    run = optimize(s, weights=dict(s=1, e=0.001), untangle=100.0, max_iter=90)
    assert run.stopped_by == "certified_regular" and run.iterations <= 60
    assert quality.assess(run.spline).certified_regular
    print(f"\njigsaw01: certified after {run.iterations} iterations")


@pytest.fixture(scope="module")
def austria_linear() -> THBSpline:
    return _linear_result("AustriaSmooth")


@pytest.mark.slow
def test_linear_result_austria_folded_area_drops(austria_linear):
    """With the untangling term (beyond the paper): 4.7% -> 0.0002% folded area in 25 iterations."""
    s = austria_linear
    before = quality.assess(s).negative_jacobian_area_fraction
    assert 0.04 < before < 0.05
    run = optimize(s, weights=dict(s=1, e=0.001), untangle=100.0, max_iter=25)
    after = quality.assess(run.spline).negative_jacobian_area_fraction
    assert after < 1e-4 < before
    print(f"\nAustria: folded area {before:.4f} -> {after:.2e} after {run.iterations} iterations")


def test_undamped_gauss_newton_reproduces_gismo_thb_puzzle_piece():
    """G+Smo's ``gsQualityMeasure -I thbPuzzlePieceSingular.xml -i 90 -s 1 -e 0.001`` made thbPuzzlePiece.xml.

    Its iteration is a full Gauss-Newton step (A x = J^T q solved, c -= x) on p x q Gauss nodes per leaf cell, run a
    fixed number of times.  ``damping="none"`` with ``stop_when_regular=False`` is that iteration; measured: the
    result agrees with the file to 1.8e-11 of the diagonal (the inner coefficients moved by 0.198 of it), folded
    area 3.4% -> 0 (first zero at iteration 82), functional 0.1253 -> 0.0256; 2.7 s CPU.
    """
    singular = read_gismo(gismo_file("paper-era/thbPuzzlePieceSingular.xml"))
    gismo = read_gismo(gismo_file("paper-era/thbPuzzlePiece.xml"))
    diag = float(np.hypot(*np.ptp(singular.coefficients, axis=0)))
    assert np.abs(gismo.coefficients - singular.coefficients).max() > 0.1 * diag
    run = optimize(singular, weights=dict(s=1, e=0.001), max_iter=90, damping="none", stop_when_regular=False)
    assert run.iterations == 90 and run.stopped_by == "max_iter"
    assert np.abs(run.spline.coefficients - gismo.coefficients).max() < 1e-9 * diag
    assert run.certified_regular


@pytest.mark.slow
def test_austria_paper_weights_alone_raise_folded_area(austria_linear):
    """The paper's Austria claim with the paper's weights alone is not reproduced; this records what happens.

    Paper (section 6): bidegree 3, the linear result folds on 4% of the parameter area, 25 Gauss-Newton iterations
    with omega_s = 1, omega_e = 0.001 bring it to 2%.  Start here: ``parameterize(AustriaSmooth.xml, "linear",
    degree=3)``, 778 DOFs, 6 levels, folded area 4.68% (Gauss nodes; a 100 x 100 grid as G+Smo's example samples
    gives 4.63%).  Measured, folded area after 25 iterations (smallest over the 25 iterates in brackets):

    * undamped Gauss-Newton as G+Smo (this test): 12.5% (12.5%); with 2 x 2 Gauss nodes 11.1%, 4 x 4 12.5%;
      the same step by conjugate gradients from 0 (G+Smo's solver) gives the same iterates to 3 digits;
    * Levenberg-Marquardt (the default, monotone functional): 12.9% (12.4%); 2 x 2: 12.5%; 4 x 4: 13.5%;
    * G+Smo's "dumped" variant (step halved up to 10 times until the functional falls): 17.3% (9.2%);
    * longer runs: see BENCHMARKS.md (no iterate below the start either);
    * 29 other linear starts (lambda 1e-12 ... 1e-6, Q_u or Q_l, 4 to 6 levels, four corner choices): the folded
      area rose in every one, to 11-18%.

    Why no globalisation can help (step acceptance that forbids growth of the folded area, keeping the best
    iterate, a line search, any damping): along the Gauss-Newton direction, the Levenberg-Marquardt directions
    (mu = 1, 100 and the large-mu limit diag(J^T J)^-1 grad) and the steepest-descent direction of Q_s + 0.001 Q_e
    the folded area grows from the smallest step on (1e-4 of the GN step length: 4.676% -> 4.679 ... 4.685%;
    1e-3: 4.72 ... 4.74%), while the functional falls; so every descent step is refused by such a rule, and the
    best iterate is the input.  Mechanism: Q_s integrates
    cos^4 of the angle between s_u and s_v and does not see orientation; the linear map's fold is a thin sliver
    with nearly parallel derivatives (mean cos^2 0.90 there), and the functional falls (0.439 -> 0.108) by opening
    it into a larger reversed region with nearly orthogonal derivatives (mean cos^2 0.24), bounded by lines where
    |s_u| or |s_v| almost vanishes (median 2.6% of the typical length).  The paper's own start map is not
    available; the untangling term does reduce the folded area (test above).
    """
    s = austria_linear
    before = quality.negative_jacobian_area_fraction(s)
    assert 0.04 < before < 0.05
    # 1. the descent directions of the paper's functional fold more from the first small step
    space, c = s.space, s.coefficients
    free = _inner(space)
    res = Residuals(space, c, free, dict(s=1, e=0.001))
    x = res.pack(c[free])
    r, h, g = res.normal_equations(c[free])
    gn = np.linalg.solve(h.toarray(), -g)
    d = h.diagonal()
    lm1 = np.linalg.solve(h.toarray() + np.diag(d), -g)  # Levenberg-Marquardt, mu = 1
    for direction in (gn, lm1, -g / d, -g):  # ... and its large-mu limit, steepest descent
        direction = direction * (np.abs(gn).max() / np.abs(direction).max())
        for t in (1e-3, 1e-2):
            moved = c.copy()
            moved[free] = res.unpack(x + t * direction)
            r_new = res.values(moved[free])
            assert r_new @ r_new < r @ r  # a descent step ...
            assert quality.negative_jacobian_area_fraction(THBSpline(space, moved)) > before + 3e-4  # ... that folds
    # 2. G+Smo's iteration, 25 steps: every iterate folds at least twice as much as the start
    run = optimize(s, weights=dict(s=1, e=0.001), max_iter=25, damping="none", stop_when_regular=False,
                   track_folded=True)
    folded = np.array([e["negative_area_fraction"] for e in run.history])
    assert run.folded_area_before == before and folded.size == 25
    assert folded.min() > 2 * before and run.functional_after < 0.5 * run.functional_before
    # 3. the default (Levenberg-Marquardt, monotone) does the same from its first step
    lm = optimize(s, weights=dict(s=1, e=0.001), max_iter=3, stop_when_regular=False, track_folded=True)
    assert lm.iterations == 3 and min(e["negative_area_fraction"] for e in lm.history) > 2 * before
    print(f"\nAustria s=1 e=0.001 alone: folded {before:.4f} -> {folded[-1]:.4f} after 25 undamped GN steps "
          f"(min {folded.min():.4f}); LM after 3: {lm.history[-1]['negative_area_fraction']:.4f}")
