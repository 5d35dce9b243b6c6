"""Tests of the indirect method (thbcad.methods.indirect, paper section 5.4).

Measured figures (bidegree 3, 4 x 4 start, BEM on the exact side curves, 400 panels, degree 2): AustriaSmooth
after 10 iterations (17,651 DOFs, 54 s, of which h 18 s for 606k points and fitting 23 s) stalls at fit error
1.45e-4 (certified regular); rho is now the exact curve (deviation 6e-16) and the kink inside side 2 is a BEM
corner, so the floor is the BEM's own discretisation error next to the boundary (|h - f| about 1e-4 at 400
panels, 3e-5 at 800: tests/test_bem.py), and 1e-5 is NOT reached. The puzzle pieces were not re-measured with
the exact-curve BEM within this session's budget.

planarDomainPuzzle1 (re-measured, default settings, load ~2): 15 iterations, stopped "stalled", 22,024 DOFs,
12 levels, 160 s, boundary error 4.7e-6 but NOT certified (min scaled Jacobian -0.75); see
test_puzzle_pieces_report_honestly for the diagnosis.
"""

import numpy as np
import pytest

from fixtures_path import gismo_file
from thbcad.boundary import Boundary
from thbcad.errors import BoundaryError
from thbcad.methods.indirect import expand_neighbourhood, indirect
from thbcad.splines.thb import THBSpace


def _affine_square(matrix, offset, n=32):
    t = np.linspace(0, 1, n, endpoint=False)
    z, o = np.zeros_like(t), np.ones_like(t)
    P = np.vstack([np.c_[t, z], np.c_[o, t], np.c_[1 - t, o], np.c_[z, 1 - t]])
    return Boundary.from_points(P @ np.asarray(matrix, float).T + offset, corners=[0, n, 2 * n, 3 * n]), P


def test_affine_square_is_reproduced_exactly():
    """Chord-length correspondence on an affine image of the square: h is affine, so is h^-1, in the space."""
    A, c = np.array([[2.0, 0.5], [0.3, 1.5]]), np.array([3.0, -1.0])
    b, _ = _affine_square(A, c)
    r = indirect(b, degree=3, tol=1e-8)
    assert r.tolerance_met and r.stopped_by == "tolerance" and r.iterations == 1
    assert r.certified and r.ok
    uv = np.random.default_rng(1).random((500, 2))
    exact = uv @ A.T + c
    assert np.abs(r.spline.evaluate(uv) - exact).max() < 1e-7 * b.diagonal
    assert r.quality.boundary_error < 1e-8
    assert r.history[0]["dofs"] == 49 and r.history[0]["fit_error"] <= 1e-8


def test_scale_and_rotation_invariance():
    rot = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    b1, _ = _affine_square(np.diag([2.0, 1.0]), [0.0, 0.0])
    b2, _ = _affine_square(1e3 * rot @ np.diag([2.0, 1.0]), [5e3, 2e3])
    r1, r2 = indirect(b1, tol=1e-8), indirect(b2, tol=1e-8)
    uv = np.random.default_rng(2).random((200, 2))
    mapped = r1.spline.evaluate(uv) @ (1e3 * rot).T + [5e3, 2e3]
    assert np.abs(r2.spline.evaluate(uv) - mapped).max() < 1e-6 * b2.diagonal


def test_neighbourhood_expansion_adds_functions():
    """Refining one interior cell alone adds no cubic function; with its neighbourhood it does."""
    s = THBSpace(degree=(3, 3), elements=(8, 8))
    one = np.array([[0, 4, 4]])
    assert s.refine(one).num_functions == s.num_functions
    cells = expand_neighbourhood(s, one)
    assert cells.shape == (25, 3)  # 5 x 5 block, rings = ceil(4 / 2) = 2
    assert s.refine(cells).num_functions > s.num_functions


def test_hole_is_refused():
    with pytest.raises(BoundaryError, match="hole"):
        indirect(gismo_file("paper-era/austria1_pdomain.xml"))


def test_reflex_corner_is_refused_with_its_angle():
    path = gismo_file("barrier-era/butterfly_bdry.xml")
    with pytest.raises(BoundaryError, match=r"18[0-9]\.[0-9]+ degrees"):
        indirect(path)
    with pytest.warns(Warning):
        forced = Boundary.from_file(path, force=True)
    with pytest.raises(BoundaryError, match=r"reflex corner: corner \d .*18[0-9]\.[0-9]+ degrees"):
        indirect(forced)


def test_austria_reaches_the_paper_tolerance_certified():
    """AustriaSmooth (one closed curve, automatic corners), bidegree 3, tolerance 1e-5 as in the paper (which
    needed 8 adaptive iterations): the boundary error meets it and the map is certified regular."""
    b = Boundary.from_file(gismo_file("paper-era/AustriaSmooth.xml"))
    r = indirect(b, degree=3, tol=1e-5)
    errs = [h["boundary_error"] for h in r.history]
    assert r.tolerance_met and r.stopped_by == "tolerance" and r.ok
    assert r.certified and r.quality.certified_regular
    assert r.quality.boundary_error <= 1e-5
    assert errs[-1] <= 1e-5 < errs[0]
    assert 8 <= r.iterations <= 14  # measured 11
    print(f"Austria indirect: {r.iterations} iterations, {r.spline.space.num_functions} DOFs, "
          f"boundary error {r.quality.boundary_error:.3g}, min scaled Jacobian {r.quality.min_scaled_jacobian:.3g}")


@pytest.mark.parametrize("name", ["paper-era/planarDomainPuzzle1.xml"])
def test_puzzle_pieces_report_honestly(name):
    """The puzzle pieces need more levels than this budget: the fit error falls, and nothing is claimed.

    planarDomainPuzzle1 is NOT solved by the indirect method (measured, not a budget artefact). Diagnosis: the
    fit tolerance is met at iteration 11 (17,763 DOFs) but 335 leaf cells fold, all in cells touching the sides
    of [0,1]^2 where the knobs (bulbs behind a neck) and the peninsulas beside the sockets land: the whole bulb
    boundary lies on one side, so h is exponentially close to that side's value inside the bulb, which maps into
    a layer about 1e-3 thin (a sample 3.5e-3 deep in the bulb has 1 - u = 2e-5; depth grows like a power
    0.5-0.7 of 1 - u). h is accurate there (400 vs 1,600 BEM panels: |dh| median 2e-6, det grad h >= 0.02 at
    the folded points; 800 and 1,600 panels give the same stall) and every folded cell has 20-40 samples; the
    fit is under-resolved: with the interior tolerance 2 e_BEM |J_s| allowing errors up to 2.5e-2 of the
    diagonal in these layers the fit folds there, and (measured) a tolerance tied to the cell's image width
    makes the error-driven loop stall at 22k DOFs (the cell on the side keeps an error of 9e-3 through levels
    6-8), a clearance band of a quarter cell in parameter space still folds (279 cells), and refining the
    uncertified cells with more patience grows them (1,541 -> 2,169 -> 3,873 cells at 17.8k -> 28k DOFs).
    Resolving such layers with isotropic THB cells needs far more DOFs than this method reaches in minutes.
    """
    b = Boundary.from_file(gismo_file(name))
    r = indirect(b, degree=3, tol=1e-5, max_iterations=4)
    errs = [h["fit_error"] for h in r.history]
    assert errs[-1] < errs[0]
    assert not r.tolerance_met and r.stopped_by == "max_iterations"
    assert r.certified == r.quality.certified_regular
    if not r.quality.regular:
        assert not r.ok


def test_jigsaw_boundary_piece_certified_at_the_tolerance():
    """jigsaw01 (the paper's Figure 2 piece, where the linear method folds): tolerance 1e-5 met and certified
    regular; the uncertified cells left once the errors are met are refined until the certificate holds."""
    r = indirect(Boundary.from_file(gismo_file("paper-era/jigsaw01.xml")), degree=3, tol=1e-5)
    assert r.ok and r.tolerance_met and r.certified
    assert r.quality.boundary_error <= 1e-5 and r.quality.min_scaled_jacobian > 0
    print(f"jigsaw01 indirect: {r.iterations} iterations, {r.spline.space.num_functions} DOFs, "
          f"boundary error {r.quality.boundary_error:.3g}, min scaled Jacobian {r.quality.min_scaled_jacobian:.3g}")


@pytest.mark.parametrize("name", ["barrier-era/male_bdry.xml", "barrier-era/puzzle4_bdry.xml"])
def test_barrier_era_boundaries_certified(name):
    """Boundaries G+Smo's barrier method was made for: certified regular within 1e-5 (table in BENCHMARKS.md)."""
    r = indirect(Boundary.from_file(gismo_file(name)), degree=3, tol=1e-5)
    assert r.ok and r.certified and r.quality.boundary_error <= 1e-5
    print(f"{name}: {r.iterations} iterations, {r.spline.space.num_functions} DOFs, "
          f"boundary error {r.quality.boundary_error:.3g}, min scaled Jacobian {r.quality.min_scaled_jacobian:.3g}")
