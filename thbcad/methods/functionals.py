"""Quadratic functionals of the linear direct method (Falini, Speh, Juttler 2015, section 3.1).

For a map s = sum_j c_j tau_j in a THB space the functionals are quadratic forms in the coefficients, the same
for each coordinate of s:

* parametric length  Q_l(c) = int_[0,1]^2 |s_u|^2 + |s_v|^2            = sum_k c_k^T K_l c_k,
* uniformity (thin plate energy)
  Q_u(c) = int_[0,1]^2 |s_uu|^2 + 2 |s_uv|^2 + |s_vv|^2               = sum_k c_k^T K_u c_k,

k running over the coordinates (columns of c). ``K`` is assembled by tensor Gauss-Legendre quadrature on the
leaf cells: THB functions are polynomials of bidegree (p, q) on every leaf cell, so with (p + 1) x (q + 1)
nodes per cell (exact to degree 2p + 1 in u) both integrands, of degree at most 2p in u and 2q in v, are
integrated exactly. K is symmetric positive semi-definite; its kernel is the constants (Q_l) or the affine
maps (Q_u), which the boundary term of the method removes.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse as sp

from ..caching import KeyedCache
from ..errors import ParameterizationError
from ..splines.quadrature import gauss_legendre, gauss_rule

__all__ = ["FUNCTIONALS", "functional_matrix", "functional_matrix_reference", "level_weights"]

#: Accepted names (and aliases) of the functionals.
FUNCTIONALS = {"length": "length", "q_l": "length", "uniformity": "uniformity", "q_u": "uniformity"}


def _lagrange_derivative(x: np.ndarray) -> np.ndarray:
    """D with (D f)(x_i) = f'(x_i) for every polynomial f of degree < len(x) sampled at the nodes x."""
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    c = np.prod(diff, axis=1)  # barycentric: c_i = prod_{j != i} (x_i - x_j)
    d = (c[:, None] / c[None, :]) / diff
    np.fill_diagonal(d, 0.0)
    np.fill_diagonal(d, -d.sum(axis=1))
    return d


def _cell_blocks(values: sp.csr_matrix, per_cell: int):
    """Dense per-cell blocks of a basis matrix whose rows come ``per_cell`` at a time, cell after cell.

    Yields (cells, dense (len(cells), per_cell, k) values, (len(cells), k) global function indices) for groups
    of cells with the same number k of functions that do not vanish on them (no padding).
    """
    coo = values.tocoo()
    n = values.shape[1]
    ncells = values.shape[0] // per_cell
    cell = coo.row // per_cell
    pair = cell.astype(np.int64) * n + coo.col
    upair, inv = np.unique(pair, return_inverse=True)
    ucell = upair // n
    counts = np.bincount(ucell, minlength=ncells)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(upair.size) - start[ucell]  # rank of the function among those of its cell
    order = np.argsort(counts, kind="stable")
    sorted_counts = counts[order]
    cuts = np.flatnonzero(np.diff(sorted_counts)) + 1
    group_of = np.empty(ncells, dtype=np.int64)
    pos = np.empty(ncells, dtype=np.int64)
    groups = np.split(order, cuts)
    for g, members in enumerate(groups):
        group_of[members] = g
        pos[members] = np.arange(members.size)
    entry_group = group_of[cell]
    by_group = np.argsort(entry_group, kind="stable")
    entry_cuts = np.searchsorted(entry_group[by_group], np.arange(1, len(groups)))
    loc = coo.row % per_cell
    for members, entries in zip(groups, np.split(by_group, entry_cuts)):
        k = int(counts[members[0]])
        if k == 0:
            continue
        ids = upair[(start[members][:, None] + np.arange(k)[None, :])] % n
        dense = np.zeros((members.size, per_cell, k))
        dense[pos[cell[entries]], loc[entries], slot[inv[entries]]] = coo.data[entries]
        yield members, dense, ids


#: The integrand of each functional: terms (du, dv, factor) of sum factor |d^(du,dv) s|^2.
INTEGRANDS = {"length": ((1, 0, 1.0), (0, 1, 1.0)), "uniformity": ((2, 0, 1.0), (1, 1, 2.0), (0, 2, 1.0))}

#: Matrices kept for reuse, keyed by the space's signature, the functional, the order and the cell weights: the
#: patches of a split face start from one space (colorado, 774 patches: 785 of 911 assemblies on one space).
CACHE_SIZE = 8
_cache = KeyedCache(CACHE_SIZE)

#: Entries of the dense cell matrices assembled at once (bounds the memory of deep hierarchies, where a cell
#: carries functions of many levels).
ASSEMBLY_CHUNK = 1 << 20


def _assemble(space, terms: list[tuple[int, int, float]], order: tuple[int, int],
              cell_weights: np.ndarray | None = None) -> sp.csr_matrix:
    """sum over leaf cells c and terms (du, dv, factor) of omega_c factor int_c d^(du,dv) tau_i d^(du,dv) tau_j
    (omega_c = ``cell_weights[c]``, 1 by default; cells in the order of ``space.leaf_cells()``).

    One evaluation of the THB values at the (nu x nv) Gauss nodes of every cell; since every THB function is a
    polynomial of bidegree (p, q) on a leaf cell and nu > p, nv > q, its derivatives at the same nodes follow
    exactly by the 1-D Lagrange differentiation matrices of the nodes (scaled by the cell size). The small
    dense cell matrices are formed by batched products (cells grouped by their number of functions) and
    summed into a sparse matrix.
    """
    nu, nv = order
    uv, w = gauss_rule(space, (nu, nv))
    xu = (gauss_legendre(nu)[0] + 1.0) / 2.0
    xv = (gauss_legendre(nv)[0] + 1.0) / 2.0
    du_ref, dv_ref = _lagrange_derivative(xu), _lagrange_derivative(xv)
    bounds = space.cell_bounds(space.leaf_cells())
    hu, hv = bounds[:, 1] - bounds[:, 0], bounds[:, 3] - bounds[:, 2]
    per = nu * nv
    values = space.evaluate(uv)
    n = space.num_functions
    wc = w.reshape(-1, per)
    mat = sp.csr_matrix((n, n))
    for group_cells, group_dense, group_ids in _cell_blocks(values, per):
        k = group_ids.shape[1]
        step = max(1, ASSEMBLY_CHUNK // (k * k))  # bound the dense cell matrices held at once
        for c0 in range(0, group_ids.shape[0], step):
            cells, ids = group_cells[c0:c0 + step], group_ids[c0:c0 + step]
            m = ids.shape[0]
            grid = group_dense[c0:c0 + step].reshape(m, nu, nv, k)
            local = np.zeros((m, k, k))
            for a, b, factor in terms:
                f = grid
                for _ in range(a):
                    f = np.einsum("ia,cabk->cibk", du_ref, f)
                for _ in range(b):
                    f = np.einsum("jb,cabk->cajk", dv_ref, f)
                f = f.reshape(m, per, k)
                scale = factor / (hu[cells] ** (2 * a) * hv[cells] ** (2 * b))
                if cell_weights is not None:
                    scale = scale * cell_weights[cells]
                local += np.einsum("cpi,cp,cpj->cij", f, wc[cells] * scale[:, None], f, optimize=True)
            rows = np.repeat(ids, k, axis=1).ravel()
            cols = np.tile(ids, (1, k)).ravel()
            mat = mat + sp.csr_matrix((local.ravel(), (rows, cols)), shape=(n, n))
    mat = ((mat + mat.T) * 0.5).tocsr()  # exact symmetry against round-off
    mat.eliminate_zeros()
    return mat


def functional_matrix(
    space, kind: Literal["length", "uniformity"] = "uniformity", order: tuple[int, int] | None = None,
    cell_weights: np.ndarray | None = None,
) -> sp.csr_matrix:
    """The matrix K of Q_l (``"length"``) or Q_u (``"uniformity"``) on ``space`` (paper section 3.1).

    Args:
        space: a :class:`thbcad.THBSpace`.
        kind: ``"length"`` (Q_l = int |s_u|^2 + |s_v|^2) or ``"uniformity"``
            (Q_u = int |s_uu|^2 + 2 |s_uv|^2 + |s_vv|^2); ``"q_l"``/``"q_u"`` are accepted too.
        order: Gauss nodes per direction and leaf cell (default (p + 1, q + 1), exact for both functionals).
        cell_weights: optional weight omega_c >= 0 of every leaf cell's integral (order of
            ``space.leaf_cells()``), e.g. :func:`level_weights`.

    Returns:
        Sparse symmetric positive semi-definite (num_functions x num_functions) CSR matrix K with
        Q(c) = sum_k c[:, k]^T K c[:, k] (a copy of the cached matrix when the same space, functional, order
        and weights came recently: :data:`CACHE_SIZE`).

    Raises:
        ParameterizationError: unknown ``kind``, or a degree too low for Q_u (needs p, q >= 2 to be a norm
            on the interior: with degree 1, s_uu = s_vv = 0 and the system would be singular).

    Example:
        >>> from thbcad import THBSpace
        >>> K = functional_matrix(THBSpace((2, 2), (2, 2)), "length")
        >>> bool(abs(K.sum()) < 1e-12)   # constants are in the kernel
        True
    """
    name = FUNCTIONALS.get(str(kind).lower())
    if name is None:
        raise ParameterizationError(
            f"unknown functional {kind!r}; use 'length' (Q_l, parametric length) or 'uniformity' (Q_u, thin plate)"
        )
    p, q = space.degree
    if name == "uniformity" and min(p, q) < 2:
        raise ParameterizationError(
            f"the uniformity functional Q_u needs degree >= 2 in both directions (got {space.degree}); "
            "use degree >= 2 or functional='length'"
        )
    order = order if order is not None else (p + 1, q + 1)
    if order[0] <= p or order[1] <= q:
        raise ParameterizationError(f"quadrature order {order} must exceed the degree {space.degree}")
    if cell_weights is not None:
        cell_weights = np.asarray(cell_weights, dtype=float)
        if cell_weights.shape != (space.num_leaf_cells,) or not np.all(cell_weights >= 0):
            raise ParameterizationError(f"cell_weights must be {space.num_leaf_cells} non-negative numbers, one per "
                                        "leaf cell")
    key = (space.signature, name, tuple(order), None if cell_weights is None else cell_weights.tobytes())
    return _cache.get(key, lambda: _assemble(space, list(INTEGRANDS[name]), order, cell_weights)).copy()


def level_weights(space, kind: str = "uniformity") -> np.ndarray:
    """Per-cell weights (h_c / h_0)^(2 (r - 1)) of a functional with derivatives of order r (2 for Q_u, 1 for
    Q_l): 4^-level for the thin plate energy, 1 for the length.

    With them the functional scales on a cell like the boundary term does when the cell is refined: on a cell of
    width h the thin plate energy of a boundary bend through an angle theta is about theta^2 whatever h, so a
    fixed weight holds the boundary residual at a kink at about theta sqrt(lambda / w) (w the samples' weight)
    at every level, and the adaptive loop stalls; scaled by h^2 it falls like h, the rate of the fit itself.
    Unrefined (level-0) cells keep the weight 1, so the functional's regularising effect in the interior is
    that of the paper's (section 3.1).
    """
    levels = space.leaf_cells()[:, 0]
    if FUNCTIONALS.get(str(kind).lower()) == "length":
        return np.ones(levels.size)
    return np.power(0.25, levels.astype(float))


def functional_matrix_reference(space, kind: str = "uniformity") -> sp.csr_matrix:
    """The same matrix by direct sparse products B^T W B of the sampled derivative matrices (slower; for tests)."""
    p, q = space.degree
    uv, w = gauss_rule(space, (p + 1, q + 1))
    terms = INTEGRANDS[FUNCTIONALS[kind]]
    mats = space.basis(uv, [(a, b) for a, b, _ in terms])
    total = sum(f * (m.T @ sp.diags(w) @ m) for m, (_, _, f) in zip(mats, terms))
    return sp.csr_matrix(total)
