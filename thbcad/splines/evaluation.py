"""Evaluation of all functions of a THB space at points, by per-cell extraction.

A point whose representation level is m (the finest level whose domain F_m holds its level-m cell) sees every
THB function as sum_k c^m_k B^m_k, a combination of the (p+1)(q+1) level-m tensor B-splines that do not
vanish on its level-m cell (the extraction of :mod:`thbcad.splines.thb`). For every cell that holds points,
the extraction rows of those B-splines form a small dense matrix D_c ((p+1)(q+1) x w_c, one column per THB
function that does not vanish on the cell). On the cell [a, a + h] x [b, b + k] the B-splines are polynomials
in the local coordinates t = (u - a) / h, s = (v - b) / k, B_r(u) = sum_i C_ri t^i (the Taylor tables of
:class:`~thbcad.splines.bspline.KnotLevels`), so every THB function on the cell is sum_ij G_c[ij] t^i s^j
with the monomial coefficients G_c = (C^u (x) C^v)^T D_c. Evaluation is then:

1. locate the points' cells (one binary search per direction at the finest level, integer shifts after that);
2. form each point's monomials t^i s^j, or their derivatives d^a/du^a d^b/dv^b (local coordinates only: no
   table look-up per function);
3. multiply each point's monomials by its cell's G_c: where the points come in runs of one cell, one dense
   product (BLAS) per run, written straight into the CSR arrays; elsewhere one sparse-times-dense product for
   all points of a block, the G_c stacked and padded with zero columns to the widest cell, and the padding
   dropped. The points of crowded cells are sorted by cell first, so that they come in runs, and the rows
   are put back in the points' order at the end;
4. drop the exact zeros: the CSR result.

No Python loop runs over points or functions; the one loop over cells runs over runs of RUN_LENGTH points
or more on average (so it is short beside the work). Steps 2-3 run on blocks of BLOCK_POINTS points, whose
temporaries stay in the processor's cache, writing into the preallocated CSR arrays. The G_c of all cells are
built once when they fit ENTRY_BUDGET entries, otherwise for each block's cells (and no cell counts as
crowded). A single-level space needs no extraction: its functions are the tensor B-splines, evaluated by
Horner's rule.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Sequence

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:  # pragma: no cover
    from .thb import THBSpace

__all__ = ["basis_matrices", "BLOCK_POINTS", "ENTRY_BUDGET", "CROWDED_POINTS", "RUN_LENGTH", "RUN_PRODUCTS"]

BLOCK_POINTS = 1 << 12  # points per block of steps 2-4
ENTRY_BUDGET = 1 << 24  # entries of the stacked cell matrices G_c of all cells at most (128 MB)
CROWDED_POINTS = 64  # a cell holding this many points gets dense products of its own (BLAS)
RUN_LENGTH = 8  # a block whose points come in runs of one cell this long on average gets dense products
RUN_PRODUCTS = 1 << 18  # multiply-adds of one dense product at most (OpenBLAS runs these on one thread)


def basis_matrices(space: "THBSpace", uv: np.ndarray, orders: Sequence[tuple[int, int]]) -> list[sp.csr_matrix]:
    """Partial derivatives d^(du+dv)/du^du dv^dv of all functions at the points ``uv``: one CSR matrix
    (points x functions) per order (du, dv). ``uv`` must be checked and the orders at most the degree."""
    orders = list(orders)
    if uv.shape[0] == 0:
        return [sp.csr_matrix((0, space.num_functions)) for _ in orders]
    h = space.hierarchy
    points = (uv, *h.point_cells(uv))  # step 1: (uv, levels, span_u, span_v)
    if space._extraction_is_identity:  # a single-level space: the tensor B-splines are the functions
        nloc = (space.degree[0] + 1) * (space.degree[1] + 1)
        output = _Output(np.full(uv.shape[0], nloc), len(orders))
        _assemble(space, points, orders, output, None, None)
        return output.matrices(space.num_functions)
    return _with_cell_matrices(space, points, orders)


def _with_cell_matrices(space: "THBSpace", points, orders) -> list[sp.csr_matrix]:
    """The multi-level case. The cells' matrices G_c are built for all cells at once when they fit
    ENTRY_BUDGET, else block by block (for the cells of each block only). With all of them at hand, the points
    of crowded cells (CROWDED_POINTS or more) go first, sorted by cell, so that they come in long runs of one
    cell (dense products, :func:`_run_products`); the others follow in their order; the rows are put back in
    the points' order at the end."""
    cell_of_point, cells = _cells_of(space, *points[1:])
    rows = _extraction_rows(space, *cells)
    width = _cell_widths(space, rows)
    matrices, order = None, None
    if rows.size * int(width.max()) <= ENTRY_BUDGET:
        matrices = _CellMatrices(*_cell_matrices(space, rows, cells))
        counts = np.bincount(cell_of_point, minlength=width.size)
        crowded = counts >= CROWDED_POINTS
        if crowded.any():
            key = np.where(crowded[cell_of_point], cell_of_point, width.size).astype(np.min_scalar_type(width.size))
            order = np.argsort(key, kind="stable")  # a radix sort for keys of 16 bits or fewer
            points = tuple(a[order] for a in points)
            cell_of_point = cell_of_point[order]
    output = _Output(width[cell_of_point], len(orders))
    _assemble(space, points, orders, output, matrices, cell_of_point)
    if order is None:
        return output.matrices(space.num_functions)
    place = np.empty_like(order)
    place[order] = np.arange(order.size)
    return output.matrices(space.num_functions, place)


class _Output:
    """Preallocated CSR arrays of one matrix per order: rows of the given widths (entries before the exact
    zeros go), one array of function indices for all orders."""

    def __init__(self, widths: np.ndarray, count: int) -> None:
        self.indptr = np.concatenate([[0], np.cumsum(widths)])
        self.data = [np.empty(self.indptr[-1]) for _ in range(count)]
        self.indices = np.empty(self.indptr[-1], dtype=np.int32)

    def entries(self, start: int, stop: int) -> slice:
        """The entries of rows start .. stop - 1."""
        return slice(self.indptr[start], self.indptr[stop])

    def matrices(self, num_functions: int, rows: np.ndarray | None = None) -> list[sp.csr_matrix]:
        """Step 4: the CSR matrices, their rows taken in the order ``rows`` if given, exact zeros not stored.
        Each order's array is let go once its matrix is made (the output is spent)."""
        result = []
        for k in range(len(self.data)):
            data, self.data[k] = self.data[k], None
            indices = self.indices if rows is not None or k == len(self.data) - 1 else self.indices.copy()
            matrix = sp.csr_matrix((data, indices, self.indptr.copy()), shape=(self.indptr.size - 1, num_functions))
            if rows is not None:
                matrix = matrix[rows]
            if not matrix.data.all():
                matrix.eliminate_zeros()
            result.append(matrix)
        return result


def _cells_of(space: "THBSpace", levels: np.ndarray, span_u: np.ndarray, span_v: np.ndarray):
    """(index of every point's cell among the distinct cells, in the order of the cells' ids, and (level,
    u span, v span) of the distinct cells)."""
    ids = _cell_ids(space, levels, span_u, span_v)
    if ids.max() < 4 * ids.size:  # few cells in all: count them instead of sorting the points
        present = np.bincount(ids) > 0
        cell_of_point = (np.cumsum(present) - 1)[ids]
        first = np.empty(int(present.sum()), dtype=np.int64)
        first[cell_of_point] = np.arange(ids.size)  # a point of every cell (any one: they share the cell)
    else:
        _, first, cell_of_point = np.unique(ids, return_index=True, return_inverse=True)
    return cell_of_point, (levels[first], span_u[first], span_v[first])


def _cell_ids(space: "THBSpace", levels: np.ndarray, span_u: np.ndarray, span_v: np.ndarray) -> np.ndarray:
    """One integer per cell (level, span_u, span_v): the level's offset plus the cell's key."""
    h = space.hierarchy
    spans_u = np.array([h.u.num_spans(level) for level in range(h.num_levels)])
    spans_v = np.array([h.v.num_spans(level) for level in range(h.num_levels)])
    return np.concatenate([[0], np.cumsum(spans_u * spans_v)])[levels] + span_v * spans_u[levels] + span_u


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


def _cell_widths(space: "THBSpace", rows: np.ndarray) -> np.ndarray:
    """Number w_c of THB functions that do not vanish on each cell: the union of its extraction rows' columns,
    as the pattern of (cells x rows incidence) @ extraction (the coefficients are positive: no cancellation).
    Cheaper than :func:`_cell_matrices`; used to size the output before the matrices exist."""
    ncell, nloc = rows.shape
    incidence = sp.csr_matrix((np.ones(rows.size), rows.ravel(), np.arange(0, rows.size + 1, nloc)),
                              shape=(ncell, space._extraction.matrix.shape[0]))
    return np.diff((incidence @ space._extraction.matrix).indptr)


class _CellMatrices(NamedTuple):
    """The G_c of a set of cells: ``matrix`` ((cells * nloc) x wmax, zero-padded), ``columns`` (cells x wmax:
    the THB function of every column, increasing, 0 in the padding) and ``width`` (w_c of every cell)."""

    matrix: np.ndarray
    columns: np.ndarray
    width: np.ndarray


def _cell_matrices(space: "THBSpace", rows: np.ndarray, cells) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(matrix, columns, width) of :class:`_CellMatrices` for the cells (level, u span, v span) with these
    extraction rows: D_c from the rows, then its monomial form G_c."""
    ncell, nloc = rows.shape
    sub = space._extraction.matrix[rows.ravel()]
    entry_row = np.repeat(np.arange(ncell * nloc), np.diff(sub.indptr))
    n_functions = space.num_functions
    cell_function, position = np.unique((entry_row // nloc) * n_functions + sub.indices, return_inverse=True)
    owner = cell_function // n_functions
    width = np.bincount(owner, minlength=ncell)
    column = np.arange(cell_function.size) - (np.cumsum(width) - width)[owner]
    extraction = np.zeros((ncell * nloc, int(width.max())))
    extraction[entry_row, column[position]] = sub.data
    columns = np.zeros((ncell, extraction.shape[1]), dtype=np.int32)
    columns[owner, column] = cell_function - owner * n_functions
    return _monomial_form(space, extraction, cells), columns, width


def _monomial_form(space: "THBSpace", extraction: np.ndarray, cells) -> np.ndarray:
    """G_c[i (q+1) + j, :] = sum_rs C^u_ri C^v_sj D_c[r (q+1) + s, :] for every cell (level, u span, v span),
    C the Taylor tables of the cell's spans: the coefficients of the functions in the monomials t^i s^j."""
    levels, span_u, span_v = cells
    h = space.hierarchy
    p, q = space.degree
    taylor_u = h.u.taylor_on_spans(levels, span_u, h.num_levels)  # (cells, r, i)
    taylor_v = h.v.taylor_on_spans(levels, span_v, h.num_levels)  # (cells, s, j)
    d = extraction.reshape(levels.size, p + 1, q + 1, -1)
    g = np.matmul(taylor_u.transpose(0, 2, 1)[:, None], d.transpose(0, 2, 1, 3))  # (cells, s, i, w)
    g = np.matmul(taylor_v.transpose(0, 2, 1)[:, None], g.transpose(0, 2, 1, 3))  # (cells, i, j, w)
    return g.reshape(extraction.shape)


def _block_cells(space, levels, span_u, span_v) -> tuple[np.ndarray, _CellMatrices]:
    """(the cell of every point, the G_c of the cells) of one block of points."""
    cell_of_point, cells = _cells_of(space, levels, span_u, span_v)
    return cell_of_point, _CellMatrices(*_cell_matrices(space, _extraction_rows(space, *cells), cells))


def _outer(values_u: np.ndarray, values_v: np.ndarray, orders) -> np.ndarray:
    """(orders, points, (p+1)(q+1)) products values_u[du][:, r] values_v[dv][:, s], index r * (q+1) + s."""
    n, pu = values_u.shape[1:]
    pv = values_v.shape[2]
    out = np.empty((len(orders), n, pu, pv))
    for k, (du, dv) in enumerate(orders):
        np.multiply(values_u[du][:, :, None], values_v[dv][:, None, :], out=out[k])
    return out.reshape(len(orders), n, pu * pv)


def _local_values(space: "THBSpace", uv, levels, span_u, span_v, orders) -> np.ndarray:
    """Step 2 of a single-level space: products of the 1-D B-splines of each point's span."""
    h = space.hierarchy
    values_u = h.u.basis_on_spans(levels, span_u, uv[:, 0], max(o[0] for o in orders), h.num_levels)
    values_v = h.v.basis_on_spans(levels, span_v, uv[:, 1], max(o[1] for o in orders), h.num_levels)
    return _outer(values_u, values_v, orders)


def _local_monomials(space: "THBSpace", uv, levels, span_u, span_v, orders) -> list[tuple[np.ndarray, np.ndarray]]:
    """Step 2: per order (du, dv), the derivatives of the monomials t^i s^j of each point's cell that do not
    vanish identically (i >= du, j >= dv): ((points, count) values, their local indices i * (q+1) + j)."""
    h = space.hierarchy
    p, q = space.degree
    mono_u = h.u.monomials_on_spans(levels, span_u, uv[:, 0], max(o[0] for o in orders), h.num_levels)
    mono_v = h.v.monomials_on_spans(levels, span_v, uv[:, 1], max(o[1] for o in orders), h.num_levels)
    result = []
    for du, dv in orders:
        values = mono_u[du][:, du:, None] * mono_v[dv][:, None, dv:]
        local = (np.arange(du, p + 1)[:, None] * (q + 1) + np.arange(dv, q + 1)[None, :]).ravel()
        result.append((values.reshape(values.shape[0], -1), local))
    return result


def _assemble(space, points, orders, output: _Output, cells, cell_of_point) -> None:
    """Steps 2-3 block by block for the points (uv, levels, span_u, span_v) into ``output``. ``cells``: the
    G_c of all cells (``cell_of_point`` indexes them), or None to build them per block; a single-level space
    needs none. A block whose points come in runs of one cell (RUN_LENGTH points on average or more: points sorted
    by cell, quadrature points of each cell in turn) gets one dense product per run, the others the padded
    sparse product."""
    n = points[0].shape[0]
    for first in range(0, n, BLOCK_POINTS):
        block = slice(first, min(first + BLOCK_POINTS, n))
        where = tuple(a[block] for a in points)
        out = output.entries(block.start, block.stop)
        if space._extraction_is_identity:  # the tensor B-splines are the functions
            output.indices[out] = _extraction_rows(space, *where[1:]).ravel()
            for k, order_values in enumerate(_local_values(space, *where, orders)):
                output.data[k][out] = order_values.ravel()
            continue
        here, matrices = _block_cells(space, *where[1:]) if cells is None else (cell_of_point[block], cells)
        monomials = _local_monomials(space, *where, orders)
        run_starts = np.flatnonzero(np.diff(here)) + 1
        if (run_starts.size + 1) * RUN_LENGTH <= here.size:
            _run_products(monomials, here, matrices, run_starts, output, block.start)
        else:
            _products(monomials, here, matrices, output.indices[out], [d[out] for d in output.data])


def _run_products(monomials, cell_of_point, cells: _CellMatrices, run_starts, output: _Output, row: int) -> None:
    """Step 3 for one block of points that come in runs of one cell (starting at ``run_starts``), rows row,
    row + 1, ... of ``output``: each run (split to at most RUN_PRODUCTS multiply-adds) times its cell's G_c by
    one dense product (BLAS), straight into the CSR arrays."""
    ncell, wmax = cells.columns.shape
    nloc = cells.matrix.shape[0] // ncell
    by_cell = cells.matrix.reshape(ncell, nloc, wmax)
    m = cell_of_point.size
    starts = np.unique(np.concatenate([run_starts, np.arange(0, m, max(1, RUN_PRODUCTS // (nloc * wmax)))]))
    for a, b in zip(starts, np.append(starts[1:], m)):
        cell = cell_of_point[a]
        w = cells.width[cell]
        out = output.entries(row + a, row + b)
        output.indices[out].reshape(b - a, w)[:] = cells.columns[cell, :w]
        for (values, local), data in zip(monomials, output.data):
            np.matmul(values[a:b], by_cell[cell, local, :w], out=data[out].reshape(b - a, w))


def _products(monomials, cell_of_point, cells: _CellMatrices, indices_out, data_out) -> None:
    """Step 3 for one block: each order's local monomials times their cells' G_c, padding dropped (by the
    cells' own widths), written to ``data_out`` (one array per order; a size that disagrees with the widths
    raises); the function of every entry goes to ``indices_out``."""
    m = cell_of_point.size
    nloc = cells.matrix.shape[0] // cells.width.size
    keep = np.flatnonzero(np.arange(cells.matrix.shape[1])[None, :] < cells.width[cell_of_point][:, None])
    np.take(cells.columns[cell_of_point], keep, out=indices_out)
    for (values, local), out in zip(monomials, data_out):
        local_columns = (cell_of_point[:, None] * nloc + local).astype(np.int32).ravel()
        local_ptr = np.arange(0, m * local.size + 1, local.size, dtype=np.int32)
        tensor = sp.csr_matrix((values.ravel(), local_columns, local_ptr), shape=(m, cells.matrix.shape[0]))
        np.take(tensor @ cells.matrix, keep, out=out)
