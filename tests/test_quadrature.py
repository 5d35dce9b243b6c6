"""Gauss-Legendre and Gauss-Lobatto rules on the leaf cells of THB spaces (:mod:`thbcad.splines.quadrature`):
exactness against the closed-form integrals of monomials, the Lobatto nodes on every cell's edges and corners,
each node located in its own cell."""

from __future__ import annotations

import numpy as np
import pytest

from thbcad import THBSpace
from thbcad.splines.quadrature import LOBATTO_INSET, gauss_lobatto, gauss_rule, lobatto_rule


def _hierarchical_space() -> THBSpace:
    space = THBSpace(degree=(3, 2), elements=(4, 3))
    space = space.refine([(0, 1, 1), (0, 2, 1)])
    return space.refine([(1, 2, 2), (1, 3, 3)])


@pytest.mark.parametrize("n", range(2, 8))
def test_lobatto_1d_exact_to_degree_2n_minus_3_and_not_beyond(n):
    x, w = gauss_lobatto(n)
    assert x[0] == -1.0 and x[-1] == 1.0 and np.all(np.diff(x) > 0) and np.all(w > 0)
    for k in range(2 * n - 2):
        assert w @ x**k == pytest.approx(2.0 / (k + 1) if k % 2 == 0 else 0.0, abs=1e-14)
    k = 2 * n - 2  # the first degree the rule does not integrate exactly
    assert abs(w @ x**k - 2.0 / (k + 1)) > 1e-6


def test_lobatto_rule_needs_two_nodes():
    with pytest.raises(ValueError, match="at least 2 nodes"):
        gauss_lobatto(1)


# the Lobatto end nodes lie LOBATTO_INSET inside each cell: exact to a few times that; Gauss to round-off
@pytest.mark.parametrize("rule, order, degree, rtol", [(gauss_rule, (3, 2), (5, 3), 1e-13),
                                                        (lobatto_rule, (4, 3), (5, 3), 20 * LOBATTO_INSET)])
def test_rules_integrate_polynomials_of_their_degree_exactly(rule, order, degree, rtol):
    space = _hierarchical_space()
    uv, w = rule(space, order)
    assert uv.shape == (space.num_leaf_cells * order[0] * order[1], 2)
    for a in range(degree[0] + 1):
        for b in range(degree[1] + 1):
            exact = 1.0 / ((a + 1) * (b + 1))
            assert w @ (uv[:, 0] ** a * uv[:, 1] ** b) == pytest.approx(exact, rel=rtol)


def test_lobatto_nodes_lie_on_each_cells_edges_and_corners_inside_their_cell():
    space = _hierarchical_space()
    order = (4, 3)
    uv, _ = lobatto_rule(space, order)
    cells = space.leaf_cells()
    bounds = space.cell_bounds(cells)
    per_cell = uv.reshape(len(cells), order[0] * order[1], 2)
    width = np.column_stack([bounds[:, 1] - bounds[:, 0], bounds[:, 3] - bounds[:, 2]])
    lo = np.column_stack([bounds[:, 0], bounds[:, 2]])
    relative = (per_cell - lo[:, None, :]) / width[:, None, :]
    assert relative.min() == pytest.approx(LOBATTO_INSET, rel=1e-3)
    assert relative.max() == pytest.approx(1.0 - LOBATTO_INSET, rel=1e-9)
    # the four corners of every cell are among its nodes, up to the inset
    for corner in ([0, 0], [1, 0], [0, 1], [1, 1]):
        nearest = np.abs(relative - np.array(corner, float)).max(axis=2).min(axis=1)
        assert nearest.max() < 2 * LOBATTO_INSET
    # every node is located in the cell whose rule it belongs to (derivatives are that cell's one-sided limits)
    np.testing.assert_array_equal(space.locate(uv), np.repeat(np.arange(len(cells)), order[0] * order[1]))
