"""Tests of thbcad.iga: Galerkin IGA (Poisson, heat) on THB maps, verified by manufactured solutions.

* exact reproduction: fields in the discrete space (linear functions of x, y on a polynomial map) are solved
  exactly, also in a hierarchical (multi-level) space;
* convergence: L2 and H1 errors fall at rates p + 1 and p under uniform refinement (p = 2, 3) on a polynomial
  deformed square and on a quarter annulus fitted by a THB map (the domain is the fitted map's image; the
  manufactured solution is defined on all of R^2, so there is no geometry error);
* heat: implicit Euler tends to the steady Poisson solution; Crank-Nicolson converges at order 2 in dt,
  implicit Euler at order 1 (against a fine-dt reference on the same mesh);
* G+Smo's puzzle piece (paper Figure 3): boundary temperature 1, the discrete maximum principle holds up to
  a small undershoot; the folded version is refused.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from thbcad import THBSpace, THBSpline
from thbcad.errors import ParameterizationError, SpaceError
from thbcad.iga import IGAProblem, check_regular, heat, poisson, solution_at
from thbcad.splines.quadrature import gauss_rule

from fixtures_path import gismo_file

PI = np.pi


# ---- maps and manufactured solutions -----------------------------------------------------------------------


def fit_map(space: THBSpace, fn) -> THBSpline:
    """Least-squares fit of a map fn(u, v) -> (n, 2) at the Gauss points of ``space`` (exact if fn is in it)."""
    uv, _ = gauss_rule(space, tuple(d + 2 for d in space.degree))
    A = space.evaluate(uv).tocsc()
    solve = spla.factorized((A.T @ A).tocsc())
    X = fn(uv[:, 0], uv[:, 1])
    return THBSpline(space, np.column_stack([solve(A.T @ X[:, k]) for k in range(2)]))


def deformed_square(u, v):
    """An exactly polynomial map of bidegree (2, 1): s(u, v) = (u + 0.2 u v (1 - u), v + 0.15 u^2 v)."""
    return np.column_stack([u + 0.2 * u * v * (1 - u), v + 0.15 * u**2 * v])


def quarter_annulus(u, v):
    """The quarter annulus 1 <= r <= 2, 0 <= phi <= pi/2, positively oriented (fitted by THB maps below)."""
    r, phi = 1.0 + u, PI / 2 * v
    return np.column_stack([r * np.cos(phi), r * np.sin(phi)])


def u_exact(x, y):
    return np.sin(PI * x) * np.sinh(y)


def grad_exact(x, y):
    return PI * np.cos(PI * x) * np.sinh(y), np.sin(PI * x) * np.cosh(y)


def f_exact(x, y):
    """-Delta u for u = sin(pi x) sinh(y)."""
    return (PI**2 - 1.0) * u_exact(x, y)


def uniform(space: THBSpace) -> THBSpace:
    """Uniform dyadic refinement of every leaf cell (a new hierarchical level)."""
    return space.refine(space.leaf_cells())


def observed_rates(geometry: THBSpline, refinements: int) -> tuple[np.ndarray, np.ndarray, list]:
    space = geometry.space
    errs = []
    for _ in range(refinements + 1):
        problem = IGAProblem(geometry, space)
        sol = problem.solve_poisson(f_exact, u_exact).solution
        errs.append(problem.errors(sol, u_exact, grad_exact))
        space = uniform(space)
    l2 = np.array([e.l2 for e in errs])
    h1 = np.array([e.h1_seminorm for e in errs])
    return np.log2(l2[:-1] / l2[1:]), np.log2(h1[:-1] / h1[1:]), errs


# ---- exact reproduction ------------------------------------------------------------------------------------


def test_quadratic_field_is_reproduced_on_the_identity_map_in_a_hierarchical_space():
    space = THBSpace(degree=(2, 2), elements=(4, 4)).refine([(0, 0, 0), (0, 1, 0), (0, 1, 1)])
    space = space.refine([(1, 0, 0), (1, 1, 1)])
    assert space.num_levels == 3
    geometry = THBSpline.fit_identity(space)

    def u(x, y):
        return x**2 + 3 * x * y - 0.5 * y**2 + x

    result = poisson(geometry, f=-1.0, g=u)  # Delta u = 2 - 1
    rng = np.random.default_rng(1)
    uv = rng.random((500, 2))
    assert np.max(np.abs(result.solution_at(uv) - u(uv[:, 0], uv[:, 1]))) < 1e-10
    assert result.solution.dim == 1 and result.solution.space is space


def test_errors_of_a_field_in_another_space_object_equal_those_in_the_problems_own():
    """errors() keeps the analysis basis on its rule for fields of the problem's own space; a field given in an
    equal space that is another object is evaluated in that space, with the same figures; asking again gives
    them again (the rule kept)."""
    space = THBSpace(degree=(2, 2), elements=(3, 3))
    square = THBSpline.fit_identity(space)
    problem = IGAProblem(square)
    rng = np.random.default_rng(4)
    coefficients = rng.normal(size=(space.num_functions, 1))
    own, other = THBSpline(space, coefficients), THBSpline(THBSpace(degree=(2, 2), elements=(3, 3)), coefficients)

    def zero(x, y):
        return 0.0 * x

    def no_gradient(x, y):
        return 0.0 * x, 0.0 * y

    first = problem.errors(own, zero, no_gradient)
    assert problem.errors(other, zero, no_gradient) == pytest.approx(first, rel=1e-13)
    assert problem.errors(own, zero, no_gradient) == first
    # the L2 norm of the field against an independent dense midpoint rule on the unit square
    t = (np.arange(400) + 0.5) / 400
    uv = np.column_stack([np.tile(t, 400), np.repeat(t, 400)])
    assert first.l2 == pytest.approx(np.sqrt(np.mean(own.evaluate(uv)[:, 0] ** 2)), rel=1e-4)


def test_linear_field_is_reproduced_on_a_polynomial_map_and_its_refinement():
    geometry = fit_map(THBSpace(degree=(2, 2), elements=(3, 3)), deformed_square)
    assert np.allclose(geometry.evaluate(np.array([[0.3, 0.8]])), deformed_square(np.array([0.3]), np.array([0.8])))

    def u(x, y):
        return 1.0 + 2.0 * x - 3.0 * y

    fine = geometry.space.refine([(0, 1, 1), (0, 2, 1)])
    for space in (None, fine):
        problem = IGAProblem(geometry, space)
        sol = problem.solve_poisson(0.0, u).solution
        err = problem.errors(sol, u, lambda x, y: (np.full_like(x, 2.0), np.full_like(x, -3.0)))
        assert err.l2 < 1e-11 and err.h1_seminorm < 1e-10
    # solution_at at parameter points equals u at the mapped physical points
    uv = np.array([[0.1, 0.2], [0.9, 0.4], [0.5, 1.0]])
    x = geometry.evaluate(uv)
    assert np.allclose(solution_at(sol, uv), u(x[:, 0], x[:, 1]), atol=1e-11)


def test_mass_and_stiffness_against_independent_integrals():
    geometry = fit_map(THBSpace(degree=(3, 3), elements=(4, 4)).refine([(0, 1, 2)]), quarter_annulus)
    problem = IGAProblem(geometry)
    ones = np.ones(problem.space.num_functions)
    area = ones @ problem.mass @ ones  # partition of unity: sum M_ij = |Omega|
    # area of the fitted domain by Green's theorem, 1/2 oint (x dy - y dx), counter-clockwise around [0,1]^2
    t, w = np.polynomial.legendre.leggauss(12)
    pieces = np.linspace(0.0, 1.0, 9)  # the edges of the finest leaf cells: the map is polynomial on each
    t = ((pieces[:-1, None] + pieces[1:, None]) / 2 + (pieces[1:, None] - pieces[:-1, None]) / 2 * t).ravel()
    w = np.tile(w / 2 / 8, 8)
    green = 0.0
    for uv, sign, d in (
        (np.column_stack([t, 0 * t]), 1.0, (1, 0)),
        (np.column_stack([1 + 0 * t, t]), 1.0, (0, 1)),
        (np.column_stack([1 - t, 1 + 0 * t]), -1.0, (1, 0)),
        (np.column_stack([0 * t, 1 - t]), -1.0, (0, 1)),
    ):
        x = geometry.evaluate(uv)
        dx = sign * geometry.evaluate(uv, *d)
        green += 0.5 * np.sum(w * (x[:, 0] * dx[:, 1] - x[:, 1] * dx[:, 0]))
    assert abs(area - green) < 1e-10
    assert abs(area - 3 * PI / 4) < 1e-3  # close to the exact quarter annulus
    # K annihilates constants and x^T K x = int |grad x|^2 = area for the coordinate field x
    assert np.max(np.abs(problem.stiffness @ ones)) < 1e-11
    cx = geometry.coefficients[:, 0]
    assert abs(cx @ problem.stiffness @ cx - area) < 1e-10


# ---- convergence rates ------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [2, 3])
def test_poisson_rates_on_the_deformed_square(p):
    geometry = fit_map(THBSpace(degree=(p, p), elements=(2, 2)), deformed_square)
    rl2, rh1, errs = observed_rates(geometry, refinements=4)
    print(f"deformed square p={p}: L2 rates {np.round(rl2, 2)}, H1 rates {np.round(rh1, 2)}, "
          f"finest L2 {errs[-1].l2:.2e}, H1 {errs[-1].h1_seminorm:.2e}")
    assert rl2[-1] >= p + 1 - 0.3 and rl2[-2] >= p + 1 - 0.3
    assert rh1[-1] >= p - 0.3 and rh1[-2] >= p - 0.3
    assert rl2[-1] <= p + 1 + 0.5  # no accidental superconvergence hiding a wrong norm
    assert np.all(np.diff([e.l2 for e in errs]) < 0)


@pytest.mark.parametrize("p", [2, 3])
def test_poisson_rates_on_a_fitted_quarter_annulus(p):
    geometry = fit_map(THBSpace(degree=(p, p), elements=(4, 4)), quarter_annulus)
    x = geometry.evaluate(np.array([[0.0, 0.5], [1.0, 0.5]]))
    assert check_regular(geometry) == 1
    assert np.allclose(np.linalg.norm(x, axis=1), [1.0, 2.0], atol=1e-3)
    rl2, rh1, errs = observed_rates(geometry, refinements=4)
    print(f"quarter annulus p={p}: L2 rates {np.round(rl2, 2)}, H1 rates {np.round(rh1, 2)}, "
          f"finest L2 {errs[-1].l2:.2e}, H1 {errs[-1].h1_seminorm:.2e}")
    assert rl2[-1] >= p + 1 - 0.3 and rh1[-1] >= p - 0.3
    assert rl2[-2] >= p + 1 - 0.3 and rh1[-2] >= p - 0.3


def test_poisson_rates_in_a_locally_refined_thb_space():
    """A genuinely hierarchical mesh (a refined corner region, three levels) refined uniformly keeps the rates."""
    space = THBSpace(degree=(2, 2), elements=(4, 4)).refine([(0, 0, 0), (0, 1, 0), (0, 0, 1)])
    space = space.refine([(1, 0, 0), (1, 1, 0)])
    geometry = fit_map(space, deformed_square)
    assert geometry.space.num_levels == 3
    rl2, rh1, errs = observed_rates(geometry, refinements=3)
    print(f"hierarchical p=2: L2 rates {np.round(rl2, 2)}, H1 rates {np.round(rh1, 2)}")
    assert rl2[-1] >= 2.7 and rl2[-2] >= 2.7 and rh1[-1] >= 1.7 and rh1[-2] >= 1.7
    # local refinement of the map's own space (a user-given refinement) lowers the error
    problem = IGAProblem(geometry, geometry.space.refine([(0, 3, 3), (0, 2, 3), (0, 3, 2)]))
    local = problem.errors(problem.solve_poisson(f_exact, u_exact).solution, u_exact, grad_exact)
    assert local.l2 < errs[0].l2 and local.h1_seminorm < errs[0].h1_seminorm


# ---- condition number ---------------------------------------------------------------------------------------


def test_condition_number_matches_dense_and_grows_like_h_minus_2():
    geometry = fit_map(THBSpace(degree=(2, 2), elements=(2, 2)), deformed_square)
    space = geometry.space
    for _ in range(3):
        space = uniform(space)  # 16 x 16 cells: 256 interior unknowns (the Lanczos path)
    coarse = IGAProblem(geometry, space)
    assert coarse.num_dofs == 256
    ev = np.linalg.eigvalsh(coarse._blocks[0].toarray())
    assert abs(coarse.condition_number / (ev[-1] / ev[0]) - 1) < 1e-6
    fine = IGAProblem(geometry, uniform(space))
    ratio = fine.condition_number / coarse.condition_number
    print(f"condition numbers {coarse.condition_number:.1f} -> {fine.condition_number:.1f} (ratio {ratio:.2f})")
    assert 3.5 < ratio < 4.5


# ---- heat equation ------------------------------------------------------------------------------------------


def test_implicit_euler_reaches_the_steady_poisson_solution():
    geometry = fit_map(THBSpace(degree=(2, 2), elements=(8, 8)), deformed_square)
    problem = IGAProblem(geometry)
    steady = problem.solve_poisson(f_exact, u_exact).solution
    res = problem.solve_heat(dt=0.05, steps=200, f=f_exact, g=u_exact, initial=0.0, save=[0, 20, 200])
    assert list(res.steps) == [0, 20, 200] and np.allclose(res.times, [0.0, 1.0, 10.0])
    gaps = [np.max(np.abs(s.coefficients - steady.coefficients)) for s in res.solutions]
    print(f"implicit Euler distance to the steady state at t = 0, 1, 10: {gaps}")
    assert gaps[0] > 0.1 and gaps[1] < 1e-3 * gaps[0] and gaps[2] < 1e-10
    # the initial state carries the boundary data and is 0 inside
    assert np.allclose(res.solutions[0].coefficients[problem.boundary, 0], steady.coefficients[problem.boundary, 0])


def _u_t(x, y, t):
    return u_exact(x, y) * np.cos(3 * t)


def _f_t(x, y, t):
    """u_t - Delta u for u = sin(pi x) sinh(y) cos(3 t)."""
    return u_exact(x, y) * (-3 * np.sin(3 * t) + (PI**2 - 1) * np.cos(3 * t))


def test_time_schemes_converge_at_orders_two_and_one():
    geometry = fit_map(THBSpace(degree=(2, 2), elements=(6, 6)), deformed_square)
    problem = IGAProblem(geometry)
    T = 1.0  # (at T = 0.6 the leading implicit Euler error term happens to nearly vanish)

    def run(method, n):
        return problem.solve_heat(T / n, n, f=_f_t, g=_u_t, initial=u_exact, method=method).final.coefficients[:, 0]

    M = problem.mass
    for method, order in (("crank_nicolson", 2), ("implicit_euler", 1)):
        ref = run(method, 1024 if order == 2 else 4096)
        errs = np.array([np.sqrt((run(method, n) - ref) @ M @ (run(method, n) - ref)) for n in (8, 16, 32)])
        rates = np.log2(errs[:-1] / errs[1:])
        print(f"{method}: dt errors {errs}, rates {np.round(rates, 2)}")
        assert np.all(rates >= order - 0.25) and np.all(rates <= order + 0.5)
    # the fine CN solution is close to the exact one (spatial error only)
    err = problem.errors(problem.field(run("crank_nicolson", 256)), lambda x, y: _u_t(x, y, T))
    assert err.l2 < 1e-3


# ---- refusals and checks -------------------------------------------------------------------------------------


def test_folded_map_is_refused_and_mirrored_map_accepted():
    space = THBSpace(degree=(2, 2), elements=(3, 3))
    geometry = fit_map(space, deformed_square)
    c = geometry.coefficients.copy()
    inner = int(np.argmin(np.linalg.norm(c - [0.5, 0.5], axis=1)))
    c[inner] += [0.9, 0.9]  # drag an inner control point across the boundary
    with pytest.raises(ParameterizationError, match=r"the map folds \(det J <= 0 at .*--method nonlinear/indirect"):
        IGAProblem(THBSpline(space, c))
    # a mirrored (negatively oriented but injective) map gives the mirrored solution
    mirrored = THBSpline(space, geometry.coefficients[:, ::-1])
    assert check_regular(mirrored) == -1 and check_regular(geometry) == 1
    a = poisson(geometry, f_exact, u_exact).solution.coefficients
    b = poisson(mirrored, lambda x, y: f_exact(y, x), lambda x, y: u_exact(y, x)).solution.coefficients
    assert np.allclose(a, b, atol=1e-11)


def test_undecided_certificate_falls_back_to_dense_sampling(monkeypatch):
    from thbcad import quality

    space = THBSpace(degree=(2, 2), elements=(3, 3))
    regular = fit_map(space, deformed_square)
    c = regular.coefficients.copy()
    c[int(np.argmin(np.linalg.norm(c - [0.5, 0.5], axis=1)))] += [0.9, 0.9]
    folded = THBSpline(space, c)
    real = quality.certify_regularity

    def undecided(spline, **kw):
        cert = real(spline, **kw)
        n = spline.space.num_leaf_cells
        cert.certified_regular = False
        cert.cells, cert.bounds = spline.space.leaf_cells(), spline.space.cell_bounds(spline.space.leaf_cells())
        cert.proven_singular = np.zeros(n, dtype=bool)
        return cert

    monkeypatch.setattr(quality, "certify_regularity", undecided)
    assert check_regular(regular) == 1
    with pytest.raises(ParameterizationError, match=r"the map folds .* samples\), analysis on it is meaningless"):
        check_regular(folded)


def test_analysis_space_must_refine_the_map():
    geometry = fit_map(THBSpace(degree=(2, 2), elements=(4, 4)), deformed_square)
    with pytest.raises(SpaceError, match="refinement of the map"):
        IGAProblem(geometry, THBSpace(degree=(2, 2), elements=(3, 3)))
    with pytest.raises(SpaceError, match="degree"):
        IGAProblem(geometry, THBSpace(degree=(3, 3), elements=(4, 4)))
    with pytest.raises(ParameterizationError, match="time scheme"):
        IGAProblem(geometry).solve_heat(0.1, 1, method="rk4")


# ---- G+Smo's puzzle piece (paper Figure 3) ---------------------------------------------------------------------


def test_heat_on_the_puzzle_piece_with_boundary_temperature_one():
    from thbcad.io.gismo import read_gismo

    geometry = read_gismo(gismo_file("paper-era/thbPuzzlePiece.xml"))
    result = heat(geometry, dt=5e-5, steps=1000, g=1.0, initial=0.0, save=[10, 100, 1000])
    x = np.linspace(0.0, 1.0, 81)
    uv = np.stack(np.meshgrid(x, x), -1).reshape(-1, 2)
    values = [result.solution_at(uv, k) for k in range(3)]
    mins = [float(v.min()) for v in values]
    means = [float(v.mean()) for v in values]
    print(f"puzzle piece: {result.problem.num_dofs} unknowns, stiffness condition number "
          f"{result.condition_number:.4g}; after 10/100/1000 steps min {np.round(mins, 4)}, "
          f"max {[round(float(v.max()), 6) for v in values]}, mean {np.round(means, 4)}")
    for v in values:
        assert v.min() >= -0.06 and v.max() <= 1.0 + 1e-9  # max principle up to the consistent-mass undershoot
    assert means[0] < means[1] < means[2] and means[2] > 0.9  # it warms up towards u = 1
    assert mins[2] > 0.5
    on_boundary = uv[(uv == 0).any(1) | (uv == 1).any(1)]
    assert np.allclose(result.solution_at(on_boundary), 1.0, atol=1e-12)
    assert 10 < result.condition_number < 1e6
    # implicit Euler keeps the steady state u = 1 exactly
    steady = heat(geometry, dt=1e-3, steps=400, g=1.0, initial=0.0)
    assert np.max(np.abs(steady.final.coefficients - 1.0)) < 1e-9


def test_the_folded_puzzle_piece_is_refused():
    from thbcad.io.gismo import read_gismo

    geometry = read_gismo(gismo_file("paper-era/thbPuzzlePieceSingular.xml"))
    with pytest.raises(ParameterizationError) as info:
        heat(geometry, dt=2e-5, steps=10, g=1.0)
    message = str(info.value)
    assert "the map folds (det J <= 0 at" in message and "--method nonlinear/indirect" in message
    assert "56 of 316 leaf cells" in message
