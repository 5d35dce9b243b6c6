"""IGA on a multi-patch map of a plate with a hole: C0 coupling across interfaces, optimal convergence rates."""

from __future__ import annotations

import numpy as np
import pytest

import thbcad
from thbcad.errors import SpaceError
from thbcad.iga_multipatch import MultiPatchProblem, analysis_space, multipatch_poisson
from thbcad.layout import Region


def u(x, y):
    return x**2 * y + np.sin(x) * np.cos(y)


def grad(x, y):
    return 2 * x * y + np.cos(x) * np.cos(y), x**2 - np.sin(x) * np.sin(y)


def f(x, y):  # -Laplace u
    return -2 * y + 2 * np.sin(x) * np.cos(y)


@pytest.fixture(scope="module")
def plate():
    a = 2 * np.pi * np.arange(64) / 64
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    outer = np.vstack([square[i] + (square[(i + 1) % 4] - square[i]) * np.arange(16)[:, None] / 16 for i in range(4)])
    region = Region.from_rings(outer, [np.column_stack([0.5 + 0.2 * np.cos(a), 0.5 + 0.2 * np.sin(a)])])
    result = thbcad.parameterize(region, method="linear", tol=1e-3, degree=2)
    assert result.ok
    interfaces = [(i.patch_a, i.side_a, i.patch_b, i.side_b) for i in result.layout.interfaces]
    return result, interfaces


@pytest.mark.slow  # 37 s: Triangle's layout has 640 patches here (404 before), two refinements of each
def test_poisson_converges_at_the_optimal_rates_with_c0_interfaces(plate):
    result, interfaces = plate
    deepest = max(p.levels for p in result.patches) - 1
    errors, dofs = [], []
    for level in (deepest, deepest + 1):
        sol = multipatch_poisson(result.splines, interfaces, result.layout.boundary_sides(), f=f, g=u, level=level)
        assert sol.interface_jump() < 1e-13  # C0: the same trace from both patches
        errors.append(sol.errors(u, grad))
        dofs.append(sol.num_dofs)
    assert dofs[1] > 3 * dofs[0]
    # degree 2: L2 error ~ h^3, H1 seminorm ~ h^2 (halving h: factors 8 and 4)
    assert errors[0].l2 / errors[1].l2 > 7.0
    assert errors[0].h1_seminorm / errors[1].h1_seminorm > 3.6
    assert errors[1].l2 < 1e-6


def test_interfaces_are_shared_dofs(plate):
    result, interfaces = plate
    problem = MultiPatchProblem(result.splines, interfaces, result.layout.boundary_sides())
    per_patch = [p.space.num_functions for p in problem.problems]
    assert problem.num_functions < sum(per_patch)  # shared coefficients counted once
    sides = 2 * len(interfaces) + len(result.layout.boundary_sides())
    assert sides == 4 * len(result.patches)


def test_analysis_space_must_refine_the_map():
    space = thbcad.THBSpace(degree=(2, 2), elements=(4, 4)).refine([[0, 0, 0]])
    square = thbcad.THBSpline.fit_identity(space)
    with pytest.raises(SpaceError, match="coarser"):
        analysis_space(square, 0)
    assert analysis_space(square, 1).num_functions == 100


def test_heat_reaches_the_poisson_solution_and_decays(plate):
    result, interfaces = plate
    problem = MultiPatchProblem(result.splines, interfaces, result.layout.boundary_sides())
    steady = problem.solve_poisson(f=f, g=u)
    late = problem.solve_heat(dt=1.0, steps=40, f=f, g=u, initial=0.0)  # implicit Euler: stable at any dt
    diff = max(float(np.abs(a.coefficients - b.coefficients).max()) for a, b in zip(late.fields, steady.fields))
    assert diff < 1e-8
    bump = lambda x, y: np.sin(np.pi * x) * np.sin(np.pi * y)  # noqa: E731
    norms = [problem.solve_heat(dt=0.01, steps=n, initial=bump, method="crank_nicolson").errors(lambda x, y: 0 * x).l2
             for n in (0, 5, 10)]
    assert norms[0] > norms[1] > norms[2] > 0
    assert late.interface_jump() < 1e-13
