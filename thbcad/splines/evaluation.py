"""Evaluation of all functions of a THB space at points, by per-cell extraction (DESIGN.md, "Speed").

A point whose representation level is m (the finest level whose domain F_m holds its level-m cell) sees every
THB function as sum_k c^m_k B^m_k, a combination of the (p+1)(q+1) level-m tensor B-splines that do not
vanish on its level-m cell (the extraction of :mod:`thbcad.splines.thb`). For every cell that holds points,
the extraction rows of those B-splines form a small dense matrix D_c ((p+1)(q+1) x w_c, one column per THB
function that does not vanish on the cell). Evaluation is then:

1. locate the points' cells (one binary search per direction at the finest level, integer shifts after that);
2. evaluate the 1-D bases of each point's level for all points at once (Taylor tables, Horner's rule);
3. form the outer products of the 1-D values, the (p+1)(q+1) local tensor values of each point;
4. multiply each point's local values by its cell's D_c -- one sparse-times-dense product for all points, the
   D_c stacked and padded with zero columns to the widest cell;
5. drop the padding and the exact zeros: the CSR result.

No loop over points, cells or functions runs in Python. Steps 2-5 run on blocks of BLOCK_POINTS points, whose
temporaries stay in the processor's cache, writing into the preallocated CSR arrays; sets of points whose
cells' matrices would exceed ENTRY_BUDGET entries are split in halves.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:  # pragma: no cover
    from .thb import THBSpace

BLOCK_POINTS = 1 << 14  # points per block of steps 2-5
ENTRY_BUDGET = 1 << 24  # entries of the stacked cell matrices D_c per set of points (128 MB)
MIN_SPLIT = 1 << 12  # sets of points are not split below this size


def basis_matrices(space: "THBSpace", uv: np.ndarray, orders: Sequence[tuple[int, int]]) -> list[sp.csr_matrix]:
    """Partial derivatives d^(du+dv)/du^du dv^dv of all functions at the points ``uv``: one CSR matrix
    (points x functions) per order (du, dv). ``uv`` must be checked and the orders at most the degree."""
    orders = list(orders)
    if uv.shape[0] == 0:
        return [sp.csr_matrix((0, space.num_functions)) for _ in orders]
    h = space.hierarchy
    levels, span_u, span_v = h.point_cells(uv)  # step 1
    if space._extraction_is_identity:  # a single-level space: the tensor B-splines are the functions
        columns = _extraction_rows(space, levels, span_u, span_v)
        return _assemble(space, uv, orders, levels, span_u, span_v, None, columns)
    return _with_cell_matrices(space, uv, orders, levels, span_u, span_v)


def _with_cell_matrices(space, uv, orders, levels, span_u, span_v) -> list[sp.csr_matrix]:
    """The multi-level case: the cells' matrices D_c, then steps 2-5 (halving sets whose D_c are too big)."""
    h = space.hierarchy
    spans_u = np.array([h.u.num_spans(level) for level in range(h.num_levels)])
    spans_v = np.array([h.v.num_spans(level) for level in range(h.num_levels)])
    cell_id = np.concatenate([[0], np.cumsum(spans_u * spans_v)])[levels] + span_v * spans_u[levels] + span_u
    _, first, cell_of_point = np.unique(cell_id, return_index=True, return_inverse=True)
    rows = _extraction_rows(space, levels[first], span_u[first], span_v[first])
    n = uv.shape[0]
    cells = _cell_matrices(space, rows, ENTRY_BUDGET if n > MIN_SPLIT else None)
    if cells is None:
        half = n // 2
        parts = [_with_cell_matrices(space, uv[sl], orders, levels[sl], span_u[sl], span_v[sl])
                 for sl in (slice(0, half), slice(half, n))]
        return [sp.vstack(pair, format="csr") for pair in zip(*parts)]
    matrix, columns, width = cells
    return _assemble(space, uv, orders, levels, span_u, span_v, (cell_of_point, matrix, width), columns)


def _extraction_rows(space: "THBSpace", levels: np.ndarray, span_u: np.ndarray, span_v: np.ndarray) -> np.ndarray:
    """(points, nloc) rows of the stacked extraction of the level-m tensor B-splines j * nfu + i that do not
    vanish on the given level-m spans, in the local order r * (q + 1) + s."""
    p, q = space.degree
    h = space.hierarchy
    first_u = h.u.first_functions(levels, span_u, h.num_levels)
    first_v = h.v.first_functions(levels, span_v, h.num_levels)
    nfu = np.array([h.u.num_functions(level) for level in range(h.num_levels)])[levels]
    keys = (first_v[:, None, None] + np.arange(q + 1)[None, None, :]) * nfu[:, None, None] + (
        first_u[:, None, None] + np.arange(p + 1)[None, :, None])
    keys = keys.reshape(keys.shape[0], -1)
    rows = np.empty_like(keys)
    for level in np.unique(levels):
        at = levels == level
        rows[at] = space._extraction_rows(int(level), keys[at])
    return rows


def _cell_matrices(space: "THBSpace", rows: np.ndarray, budget: int | None):
    """The D_c of the cells with these extraction rows, stacked ((cells * nloc) x wmax, zero-padded), the THB
    function of every column (cells x wmax, increasing, 0 in the padding) and every cell's width w_c; None when
    the stacked matrix would have more than ``budget`` entries."""
    ncell, nloc = rows.shape
    sub = space._extraction.matrix[rows.ravel()]
    entry_row = np.repeat(np.arange(ncell * nloc), np.diff(sub.indptr))
    n_functions = space.num_functions
    cell_function, position = np.unique((entry_row // nloc) * n_functions + sub.indices, return_inverse=True)
    owner = cell_function // n_functions
    width = np.bincount(owner, minlength=ncell)
    if budget is not None and rows.size * int(width.max()) > budget:
        return None
    column = np.arange(cell_function.size) - (np.cumsum(width) - width)[owner]
    matrix = np.zeros((ncell * nloc, int(width.max())))
    matrix[entry_row, column[position]] = sub.data
    columns = np.zeros((ncell, matrix.shape[1]), dtype=np.int32)
    columns[owner, column] = cell_function - owner * n_functions
    return matrix, columns, width


def _local_values(space: "THBSpace", uv, levels, span_u, span_v, orders) -> np.ndarray:
    """Steps 2-3: (orders, points, nloc) products of the 1-D bases of each point's level, index r * (q+1) + s."""
    h = space.hierarchy
    p, q = space.degree
    values_u = h.u.basis_on_spans(levels, span_u, uv[:, 0], max(o[0] for o in orders), h.num_levels)
    values_v = h.v.basis_on_spans(levels, span_v, uv[:, 1], max(o[1] for o in orders), h.num_levels)
    n = uv.shape[0]
    values = np.empty((len(orders), n, p + 1, q + 1))
    for k, (du, dv) in enumerate(orders):
        np.multiply(values_u[du][:, :, None], values_v[dv][:, None, :], out=values[k])
    return values.reshape(len(orders), n, (p + 1) * (q + 1))


def _assemble(space, uv, orders, levels, span_u, span_v, cells, columns) -> list[sp.csr_matrix]:
    """Steps 2-5 block by block into preallocated CSR arrays. ``cells`` is None for a single-level space
    (``columns``: the functions of every point's local values) or (cell of every point, stacked D_c, widths)
    with ``columns`` the functions of every cell's matrix columns."""
    n = uv.shape[0]
    nloc = (space.degree[0] + 1) * (space.degree[1] + 1)
    point_width = np.full(n, nloc) if cells is None else cells[2][cells[0]]
    indptr = np.concatenate([[0], np.cumsum(point_width)])
    data = [np.empty(indptr[-1]) for _ in orders]
    indices = [np.empty(indptr[-1], dtype=np.int32) for _ in orders]
    for start in range(0, n, BLOCK_POINTS):
        block = slice(start, min(start + BLOCK_POINTS, n))
        out = slice(indptr[block.start], indptr[block.stop])
        values = _local_values(space, uv[block], levels[block], span_u[block], span_v[block], orders)
        if cells is None:
            for k in range(len(orders)):
                data[k][out] = values[k].ravel()
                indices[k][out] = columns[block].ravel()
            continue
        cell_of_point, matrix, _ = cells
        m = block.stop - block.start
        local_columns = (cell_of_point[block, None] * nloc + np.arange(nloc)).astype(np.int32).ravel()
        local_ptr = np.arange(0, m * nloc + 1, nloc, dtype=np.int32)
        keep = np.flatnonzero(np.arange(matrix.shape[1])[None, :] < point_width[block, None])
        np.take(columns[cell_of_point[block]], keep, out=indices[0][out])
        for k in range(len(orders)):
            tensor = sp.csr_matrix((values[k].ravel(), local_columns, local_ptr), shape=(m, matrix.shape[0]))
            np.take(tensor @ matrix, keep, out=data[k][out])  # step 4
            if k:
                indices[k][out] = indices[0][out]
    result = []
    for k in range(len(orders)):  # step 5: exact zeros are not stored
        matrix = sp.csr_matrix((data[k], indices[k], indptr.copy()), shape=(n, space.num_functions))
        matrix.eliminate_zeros()
        result.append(matrix)
    return result
