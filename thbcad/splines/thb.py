"""Truncated hierarchical B-splines (THB-splines) on [0, 1]^2.

The space follows Giannelli, Juttler & Speleers (CAGD 29, 2012) and section 2 of Falini, Speh & Juttler
(CAGD 2015): a tensor-product B-spline of level l is *active* when its support lies in Omega^l but not in
Omega^{l+1} (Kraft's selection), and each active function is *truncated*: written in the level-(l+1) basis,
the terms of level-(l+1) B-splines whose support lies in Omega^{l+1} are dropped, then again at level l + 2,
and so on.

Evaluation uses a per-level extraction: on every leaf cell whose representation level is m, each THB function
equals sum_k c^m_k B^m_k, the coefficients c^m of its level-m representation (truncation never touches the
leaves below level m+1). The matrix C_m of these coefficients (level-m tensor B-splines x THB functions) is
stored sparsely, only for the B-splines that reach such leaves. Evaluation restricts it to the cells that hold
points, one small dense matrix per cell (:mod:`thbcad.splines.evaluation`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from typing import Iterable, Sequence

import numpy as np
import scipy.sparse as sp

from ..atomic import write_text
from ..errors import SpaceError
from ..geometry.square import bilinear_points
from ..tolerances import ROUNDOFF_RTOL
from .bspline import KnotLevels, uniform_open_knots
from .evaluation import basis_matrices
from .hierarchy import Hierarchy, member

__all__ = ["THBSpace", "THBSpline", "JSON_FORMAT", "JSON_VERSION", "SUBDIVIDE_CHUNK", "ROW_TABLE_LIMIT",
           "EXTRACTION_GROUP", "EDGE_ZERO"]


#: ``format`` and ``version`` of thbcad's lossless JSON documents.
JSON_FORMAT, JSON_VERSION = "thbcad-thb", 1


@dataclass(frozen=True)
class _Extraction:
    """The extraction of all levels: level l owns rows offsets[l]:offsets[l+1] of ``matrix``."""

    rows: tuple[np.ndarray, ...]  # per level: sorted keys of the level-l B-splines with a row
    offsets: np.ndarray
    matrix: object  # CSR (all rows x num_functions): the coefficients c^l, or _IDENTITY


_IDENTITY = object()  # marks a single-level space, whose extraction is the identity
SUBDIVIDE_CHUNK = 1 << 20  # entries per chunk when carrying representations to the next level
ROW_TABLE_LIMIT = 1 << 22  # tensor spaces up to this size get a dense key -> row table (32 MB at most)
EXTRACTION_GROUP = 128  # THB functions per group when building the extraction (bounds peak memory)
#: A THB function whose values on a side of [0, 1]^2 stay at or below this is taken to vanish there: the
#: values are partition-of-unity sums of magnitude <= 1, so this is round-off of an exact zero.
EDGE_ZERO = 1e-13


class THBSpace:
    """A THB-spline space of bidegree (p, q) on [0, 1]^2 (immutable: refining returns a new space).

    Args:
        degree: (p, q), each from 1 to 5.
        elements: number of level-0 cells per direction (uniform open knot vectors); ignored with ``knots``.
        knots: (ku, kv) open knot vectors on [0, 1].

    Example:
        >>> space = THBSpace(degree=(3, 3), elements=(4, 4))
        >>> space.refine([(0, 0, 0)]).num_functions
        52
    """

    def __init__(
        self,
        degree: Sequence[int] = (3, 3),
        elements: Sequence[int] = (4, 4),
        knots: Sequence[np.ndarray] | None = None,
        *,
        _hierarchy: Hierarchy | None = None,
    ):
        if _hierarchy is None:
            degree = tuple(int(d) if float(d) == int(d) else d for d in np.atleast_1d(degree))
            if len(degree) != 2:
                raise SpaceError("degree must be a pair (p, q)")
            if knots is None:
                elements = tuple(np.atleast_1d(elements))
                if len(elements) != 2:
                    raise SpaceError("elements must be a pair (nu, nv)")
                for d in degree:
                    if not isinstance(d, int) or not 1 <= d <= 5:
                        raise SpaceError(f"degree {d!r} is out of range: use an integer from 1 to 5")
                knots = [uniform_open_knots(e, d) for e, d in zip(elements, degree)]
            elif len(knots) != 2:
                raise SpaceError("knots must be a pair (ku, kv) of open knot vectors")
            _hierarchy = Hierarchy.full(KnotLevels(knots[0], degree[0]), KnotLevels(knots[1], degree[1]))
        self.hierarchy = _hierarchy

    # ---- basic properties ---------------------------------------------------------------------------
    @property
    def degree(self) -> tuple[int, int]:
        return self.hierarchy.u.degree, self.hierarchy.v.degree

    @property
    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """The level-0 knot vectors (ku, kv)."""
        return self.hierarchy.u.base_knots, self.hierarchy.v.base_knots

    @property
    def num_levels(self) -> int:
        return self.hierarchy.num_levels

    def level_knots(self, level: int) -> tuple[np.ndarray, np.ndarray]:
        return self.hierarchy.u.knots(level), self.hierarchy.v.knots(level)

    def level_shape(self, level: int) -> tuple[int, int]:
        """Number of cells (nu_l, nv_l) of the level-l grid."""
        return self.hierarchy.shape(level)

    def tensor_shape(self, level: int) -> tuple[int, int]:
        """Number of level-l tensor-product B-splines per direction."""
        return self.hierarchy.u.num_functions(level), self.hierarchy.v.num_functions(level)

    def __repr__(self) -> str:
        return (
            f"THBSpace(degree={self.degree}, levels={self.num_levels}, functions={self.num_functions}, "
            f"leaf_cells={len(self.hierarchy.leaves[0])})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, THBSpace):
            return NotImplemented
        a, b = self.hierarchy, other.hierarchy
        return (
            a.u == b.u
            and a.v == b.v
            and a.num_levels == b.num_levels
            and all(np.array_equal(x, y) for x, y in zip(a.domains, b.domains))
        )

    __hash__ = None  # mutable-free but compared by value; not meant as dict keys (use ``signature``)

    @cached_property
    def signature(self) -> tuple:
        """A hashable value equal for equal spaces (degree, level-0 knots, the domain of every level): a key
        for caches of what depends on the space alone, e.g. the functional matrices of the linear method."""
        return (self.degree, self.knots[0].tobytes(), self.knots[1].tobytes(),
                tuple(np.asarray(d, dtype=np.int64).tobytes() for d in self.hierarchy.domains))

    # ---- functions on cells -----------------------------------------------------------------------------
    def _functions_on_cells(self, level: int, cell_keys: np.ndarray) -> np.ndarray:
        """Keys of level-l B-splines that do not vanish on the given cells (with repetitions, (n, (p+1)(q+1)))."""
        h = self.hierarchy
        p, q = self.degree
        i, j = h.unkey(level, cell_keys)
        a0 = h.u.span_knot_index(level)[i] - p
        b0 = h.v.span_knot_index(level)[j] - q
        a = a0[:, None, None] + np.arange(p + 1)[None, :, None]
        b = b0[:, None, None] + np.arange(q + 1)[None, None, :]
        nfu = h.u.num_functions(level)
        return (b * nfu + a).reshape(len(cell_keys), -1)

    def _support_size(self, level: int, fkeys: np.ndarray) -> np.ndarray:
        h = self.hierarchy
        nfu = h.u.num_functions(level)
        fu, lu = h.u.function_cells(level)
        fv, lv = h.v.function_cells(level)
        a, b = fkeys % nfu, fkeys // nfu
        return (lu[a] - fu[a] + 1) * (lv[b] - fv[b] + 1)

    def _functions_inside(self, level: int, cell_keys: np.ndarray) -> np.ndarray:
        """Sorted keys of level-l B-splines whose support lies in the union of the given cells."""
        if cell_keys.size == 0:
            return np.empty(0, dtype=np.int64)
        fk, counts = np.unique(self._functions_on_cells(level, cell_keys), return_counts=True)
        return fk[counts == self._support_size(level, fk)]

    def _functions_touching(self, level: int, cell_keys: np.ndarray) -> np.ndarray:
        if cell_keys.size == 0:
            return np.empty(0, dtype=np.int64)
        return np.unique(self._functions_on_cells(level, cell_keys))

    # ---- active functions and extraction ----------------------------------------------------------------
    @cached_property
    def _active(self) -> tuple[np.ndarray, ...]:
        """Kraft's selection per level: sorted keys of B-splines with support in Omega^l, not in Omega^{l+1}."""
        h = self.hierarchy
        out = []
        for level in range(h.num_levels):
            inside = self._functions_inside(level, h.domains[level])
            deeper = self._functions_inside(level, h.refined(level))
            out.append(np.setdiff1d(inside, deeper, assume_unique=True))
        return tuple(out)

    @cached_property
    def _extraction(self) -> _Extraction:
        """The per-level extraction (see the module docstring), built on first evaluation.

        THB functions are independent of each other here, so they are processed in groups of consecutive
        functions; each group's level-l coefficients become a CSR block, and the blocks are merged into the
        stacked matrix at the end (freeing each block once copied). Peak memory stays near twice the result.
        """
        h = self.hierarchy
        active = self._active
        offsets = np.cumsum([0] + [a.size for a in active])
        n_total = int(offsets[-1])
        rows = [self._functions_touching(level, h.touched[level]) for level in range(h.num_levels)]
        inside = [None] + [self._functions_inside(level, h.domains[level]) for level in range(1, h.num_levels)]
        carry = [
            self._functions_touching(level, np.unique(h.parent_keys(level + 1, h.touched[level + 1])))
            for level in range(h.num_levels - 1)
        ]
        group = EXTRACTION_GROUP
        parts: list[list[tuple[int, sp.csc_matrix]]] = [[] for _ in range(h.num_levels)]
        for f0 in range(0, n_total, group):
            f1 = min(f0 + group, n_total)
            first_level = int(np.searchsorted(offsets, f0, side="right") - 1)
            fid = np.empty(0, dtype=np.int64)
            fkey = np.empty(0, dtype=np.int64)
            coef = np.empty(0)
            for level in range(first_level, h.num_levels):
                if fid.size:
                    fid, fkey, coef = self._subdivide(level - 1, fid, fkey, coef)
                    # truncation: drop level-l B-splines whose support lies in Omega^l
                    keep = ~member(inside[level], fkey)
                    fid, fkey, coef = fid[keep], fkey[keep], coef[keep]
                lo, hi = max(f0, offsets[level]), min(f1, offsets[level + 1])
                if hi > lo:
                    fid = np.concatenate([fid, np.arange(lo, hi)])
                    fkey = np.concatenate([fkey, active[level][lo - offsets[level]:hi - offsets[level]]])
                    coef = np.concatenate([coef, np.ones(hi - lo)])
                # only B-splines reaching cells of level >= l matter from here on
                keep = member(rows[level], fkey)
                fid, fkey, coef = fid[keep], fkey[keep], coef[keep]
                # entries stay sorted by (function, key): the block is built column-wise without a sort,
                # over the group's own columns f0 <= fid < f1
                col_ptr = np.searchsorted(fid, np.arange(f0, f1 + 1))
                parts[level].append((f0, sp.csc_matrix(
                    (coef, np.searchsorted(rows[level], fkey).astype(np.int32), col_ptr),
                    shape=(rows[level].size, f1 - f0))))
                if level + 1 < h.num_levels:
                    # only entries reaching cells with children in the finer levels are carried further
                    keep = member(carry[level], fkey)
                    fid, fkey, coef = fid[keep], fkey[keep], coef[keep]
                if fid.size == 0 and hi >= f1:
                    break
        row_offsets = np.cumsum([0] + [r.size for r in rows])
        matrix = _merge_blocks(parts, row_offsets, n_total)
        if h.num_levels == 1 and _is_identity(matrix):
            return _Extraction(tuple(rows), row_offsets, _IDENTITY)
        return _Extraction(tuple(rows), row_offsets, matrix)

    @property
    def extraction_nnz(self) -> int:
        """Number of stored extraction coefficients (memory is about 12 bytes each)."""
        m = self._extraction.matrix
        return self.num_functions if m is _IDENTITY else int(m.nnz)

    def _subdivide(self, level: int, fid: np.ndarray, fkey: np.ndarray, coef: np.ndarray):
        """Write level-l representation entries in the level-(l+1) basis.

        The entries are sorted by (function, b, a). The two-scale relation is applied one direction at a time
        as sparse matrix products, which also sum the contributions that meet: along u, the rows are the
        (function, b) pairs; along v, a block-diagonal operator maps (function, b) rows to (function, b') rows.
        The result is again sorted by (function, b', a').
        """
        if fid.size > SUBDIVIDE_CHUNK:
            # functions are independent: split at function boundaries to bound the temporaries
            cuts = np.searchsorted(fid, fid[np.arange(SUBDIVIDE_CHUNK, fid.size, SUBDIVIDE_CHUNK)])
            bounds = np.unique(np.concatenate([[0], cuts, [fid.size]]))
            parts = [self._subdivide(level, fid[i:j], fkey[i:j], coef[i:j]) for i, j in zip(bounds[:-1], bounds[1:])]
            return tuple(np.concatenate(x) for x in zip(*parts))
        h = self.hierarchy
        nfu0 = h.u.num_functions(level)
        nfu1, nfv1 = h.u.num_functions(level + 1), h.v.num_functions(level + 1)
        if fid.size == 0:
            return fid, fkey, coef
        a, b = fkey % nfu0, fkey // nfu0
        # step u: rows (function, b), columns a  ->  columns a'
        start = np.flatnonzero(np.concatenate([[True], (fid[1:] != fid[:-1]) | (b[1:] != b[:-1])]))
        pair_fid, pair_b = fid[start], b[start]
        x = sp.csr_matrix((coef, a, np.append(start, fid.size)), shape=(start.size, nfu0))
        y = (x @ h.u.subdivision(level).T).tocsr()
        del x, a, b
        # step v: (function, b) rows -> (function, b') rows
        sv_t = h.v.subdivision(level).T.tocsr()  # coarse b -> fine b'
        counts = np.diff(sv_t.indptr)[pair_b]
        owner = np.repeat(np.arange(start.size), counts)
        pos = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts) + sv_t.indptr[pair_b][owner]
        child_b, weight = sv_t.indices[pos], sv_t.data[pos]
        out_pairs, out_row = np.unique(pair_fid[owner] * nfv1 + child_b, return_inverse=True)
        kv = sp.csr_matrix((weight, (out_row, owner)), shape=(out_pairs.size, start.size))
        z = (kv @ y).tocsr()
        del y, kv
        z.sort_indices()
        row = np.repeat(np.arange(out_pairs.size), np.diff(z.indptr))
        new_fid, new_b = out_pairs[row] // nfv1, out_pairs[row] % nfv1
        return new_fid, new_b * nfu1 + z.indices, z.data

    @property
    def functions_per_level(self) -> list[int]:
        return [int(a.size) for a in self._active]

    @property
    def num_functions(self) -> int:
        return int(sum(self.functions_per_level))

    def active_functions(self, level: int) -> np.ndarray:
        """(k, 2) tensor indices (a, b) of the active level-l B-splines, in the order of the THB functions."""
        key = self._active[level]
        nfu = self.hierarchy.u.num_functions(level)
        return np.column_stack([key % nfu, key // nfu])

    def greville(self) -> np.ndarray:
        """(n, 2) Greville abscissae of the THB functions: a level-l function of tensor index (a, b) gets
        (mean of u-knots a+1..a+p, mean of v-knots b+1..b+q) of level l. They are the coefficients of the
        identity map: u = sum_a g_a B_a(u) for a B-spline basis of degree >= 1 (Marsden's identity), and
        truncation keeps the coefficients of a coarser level's functions (Giannelli, Juttler, Speleers 2012)."""
        return self._greville.copy()

    @cached_property
    def _greville(self) -> np.ndarray:
        out = []
        for level in range(self.num_levels):
            means = [np.convolve(k[1:-1], np.full(d, 1.0 / d), mode="valid")
                     for k, d in zip(self.level_knots(level), self.degree)]
            ab = self.active_functions(level)
            out.append(np.column_stack([means[0][ab[:, 0]], means[1][ab[:, 1]]]))
        return np.vstack(out)

    def function_levels(self) -> np.ndarray:
        """Level of every THB function."""
        return np.repeat(np.arange(self.num_levels), self.functions_per_level)

    # ---- cells --------------------------------------------------------------------------------------------
    def leaf_cells(self) -> np.ndarray:
        """(n, 3) int array (level, i, j) of the leaf cells, a partition of [0, 1]^2."""
        g, i, j, _ = self.hierarchy.leaves
        return np.column_stack([g, i, j])

    @property
    def num_leaf_cells(self) -> int:
        return int(self.hierarchy.leaves[0].size)

    def cell_bounds(self, cells: np.ndarray) -> np.ndarray:
        """(n, 4) array [u0, u1, v0, v1] of cells given as (level, i, j) rows."""
        cells = np.atleast_2d(np.asarray(cells, dtype=np.int64))
        level, i, j = cells[:, 0], cells[:, 1], cells[:, 2]
        self.hierarchy.check_cells(level, i, j)
        out = np.empty((cells.shape[0], 4))
        for lev in np.unique(level):
            sel = level == lev
            bu = self.hierarchy.u.breaks(int(lev))
            bv = self.hierarchy.v.breaks(int(lev))
            out[sel] = np.column_stack([bu[i[sel]], bu[i[sel] + 1], bv[j[sel]], bv[j[sel] + 1]])
        return out

    @cached_property
    def _leaf_lookup(self) -> list[tuple[np.ndarray, np.ndarray]]:
        g, i, j, _ = self.hierarchy.leaves
        out = []
        for level in range(int(g.max()) + 1):
            sel = np.flatnonzero(g == level)
            keys = self.hierarchy.key(level, i[sel], j[sel])
            order = np.argsort(keys)
            out.append((keys[order], sel[order]))
        return out

    def locate(self, uv: np.ndarray) -> np.ndarray:
        """Index into :meth:`leaf_cells` of the leaf holding each point (cells half-open, closed at 1)."""
        uv = self._check_points(uv)
        h = self.hierarchy
        out = np.full(uv.shape[0], -1, dtype=np.int64)
        for level, (keys, index) in enumerate(self._leaf_lookup):
            if keys.size == 0:
                continue
            k = h.key(level, h.u.locate(level, uv[:, 0]), h.v.locate(level, uv[:, 1]))
            pos = np.minimum(np.searchsorted(keys, k), keys.size - 1)
            hit = keys[pos] == k
            out[hit] = index[pos[hit]]
        return out

    # ---- refinement -----------------------------------------------------------------------------------------
    def refine(self, cells: Iterable[Sequence[int]]) -> "THBSpace":
        """A new space in which the given leaf cells (level, i, j) are split into their four children."""
        cells = np.asarray(list(cells) if not isinstance(cells, np.ndarray) else cells, dtype=np.int64)
        if cells.size == 0:
            return self
        cells = np.atleast_2d(cells)
        if cells.shape[1] != 3:
            raise SpaceError("cells must be rows (level, i, j)")
        h = self.hierarchy
        level, i, j = cells[:, 0], cells[:, 1], cells[:, 2]
        h.check_cells(level, i, j)
        g, li, lj, rep = h.leaves
        leaf_keys = {}
        idx = np.full(cells.shape[0], -1, dtype=np.int64)
        for lev in np.unique(level):
            lev = int(lev)
            if lev not in leaf_keys:
                sel_leaf = np.flatnonzero(g == lev)
                keys = h.key(lev, li[sel_leaf], lj[sel_leaf])
                order = np.argsort(keys)
                leaf_keys[lev] = (keys[order], sel_leaf[order])
            keys, index = leaf_keys[lev]
            sel = np.flatnonzero(level == lev)
            k = h.key(lev, i[sel], j[sel])
            if keys.size:
                pos = np.minimum(np.searchsorted(keys, k), keys.size - 1)
                hit = keys[pos] == k
                idx[sel[hit]] = index[pos[hit]]
        if np.any(idx < 0):
            bad = cells[np.argmax(idx < 0)]
            raise SpaceError(f"cell ({bad[0]}, {bad[1]}, {bad[2]}) is not a leaf cell of this space; "
                             "refine only cells listed by leaf_cells()")
        additions: dict[int, list[np.ndarray]] = {}
        r = rep[idx]
        whole = r == level  # ordinary leaves: the four children join Omega^{l+1}
        for lev in np.unique(level[whole]):
            sel = whole & (level == lev)
            kids = h.children_keys(int(lev), h.key(int(lev), i[sel], j[sel])).ravel()
            additions.setdefault(int(lev) + 1, []).append(kids)
        part = ~whole  # pieces of partially refined cells: their level-(rep+1) ancestor joins Omega^{rep+1}
        for lev, rr in set(zip(level[part].tolist(), r[part].tolist())):
            sel = part & (level == lev) & (r == rr)
            shift = lev - (rr + 1)
            anc = h.key(rr + 1, i[sel] >> shift, j[sel] >> shift)
            additions.setdefault(rr + 1, []).append(anc)
        merged = {lev: np.concatenate(v) for lev, v in additions.items()}
        return THBSpace(_hierarchy=h.with_cells(merged))

    def finest_boundary_cells(self, sides: Sequence[int] = (0, 1, 2, 3)) -> np.ndarray:
        """(n, 3) leaf cells of the finest level that touch the given sides of [0, 1]^2 (0: v=0, 1: u=1,
        2: v=1, 3: u=0): what the paper's Table 1 experiment refines at every step."""
        cells = self.leaf_cells()
        top = int(cells[:, 0].max())
        fine = cells[cells[:, 0] == top]
        nu, nv = self.level_shape(top)
        tests = [fine[:, 2] == 0, fine[:, 1] == nu - 1, fine[:, 2] == nv - 1, fine[:, 1] == 0]
        return fine[np.any([tests[s] for s in sides], axis=0)]

    def refine_boxes(self, boxes: Iterable[Sequence[int]]) -> "THBSpace":
        """Insert G+Smo boxes (level, i0, j0, i1, j1): level-l cells i0 <= i < i1, j0 <= j < j1 join Omega^l."""
        h = self.hierarchy
        additions: dict[int, list[np.ndarray]] = {}
        for box in boxes:
            level, i0, j0, i1, j1 = (int(x) for x in box)
            nu, nv = h.shape(level) if level >= 0 else (0, 0)
            if level < 0 or not (0 <= i0 < i1 <= nu and 0 <= j0 < j1 <= nv):
                raise SpaceError(
                    f"box {tuple(box)} is outside level {level}, whose cells are 0..{nu} x 0..{nv} (upper bounds "
                    "exclusive); give (level, i0, j0, i1, j1) with i0 < i1 and j0 < j1"
                )
            ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
            additions.setdefault(level, []).append(h.key(level, ii.ravel(), jj.ravel()))
        merged = {lev: np.concatenate(v) for lev, v in additions.items()}
        return THBSpace(_hierarchy=h.with_cells(merged)) if merged else self

    def refine_admissible(self, cells: Iterable[Sequence[int]], m: int = 2) -> "THBSpace":
        """Refine cells and whatever admissibility of class m requires (Buffa & Giannelli, M3AS 2016).

        The neighbourhood of a level-l cell Q is the set of leaf cells of level l - m + 1 that meet the
        support extension of Q with respect to level l - m + 2 (the union of the supports of the level-(l-m+2)
        B-splines that do not vanish on Q). Refining those first (recursively, coarser levels last) keeps at
        most m levels of THB functions acting on any cell.
        """
        if m < 2:
            raise SpaceError("admissibility class m must be at least 2")
        cells = np.atleast_2d(np.asarray(list(cells), dtype=np.int64)).reshape(-1, 3)
        h = self.hierarchy
        leaves = self.leaf_cells()
        leaf_set = {tuple(c) for c in leaves.tolist()}
        marked = {tuple(c) for c in cells.tolist()}
        frontier = sorted(marked, reverse=True)
        while frontier:
            level, i, j = frontier.pop(0)
            target = level - m + 1
            if target < 0:
                continue
            ext = level - m + 2
            shift = level - ext
            ci, cj = i >> shift, j >> shift
            fu = h.u.span_knot_index(ext)[ci] - self.degree[0]
            fv = h.v.span_knot_index(ext)[cj] - self.degree[1]
            first_u, last_u = h.u.function_cells(ext)
            first_v, last_v = h.v.function_cells(ext)
            u0, u1 = first_u[fu], last_u[fu + self.degree[0]]
            v0, v1 = first_v[fv], last_v[fv + self.degree[1]]
            for ti in range(u0 >> 1, (u1 >> 1) + 1):
                for tj in range(v0 >> 1, (v1 >> 1) + 1):
                    cell = (target, ti, tj)
                    if cell in leaf_set and cell not in marked:
                        marked.add(cell)
                        frontier.append(cell)
            frontier.sort(reverse=True)
        return self.refine(sorted(marked))

    # ---- evaluation ---------------------------------------------------------------------------------------
    @staticmethod
    def _check_points(uv: np.ndarray) -> np.ndarray:
        uv = np.asarray(uv, dtype=float)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise SpaceError(f"points must be an (n, 2) array of (u, v); got shape {uv.shape}")
        if not np.all(np.isfinite(uv)):
            raise SpaceError("points contain NaN or infinite values")
        if uv.size and (uv.min() < 0.0 or uv.max() > 1.0):
            bad = uv[np.argmax(((uv < 0) | (uv > 1)).any(axis=1))]
            raise SpaceError(f"point ({bad[0]}, {bad[1]}) is outside the parameter domain [0, 1]^2")
        return uv

    def basis(self, uv: np.ndarray, orders: Sequence[tuple[int, int]] = ((0, 0),)) -> list[sp.csr_matrix]:
        """Values or partial derivatives d^(du+dv)/du^du dv^dv of all functions, one CSR matrix per order.

        Points and the locating of their cells are shared between the orders; this is the fast path (per-cell
        extraction, :mod:`thbcad.splines.evaluation`). Exact zeros are not stored.
        """
        uv = self._check_points(uv)
        orders = [tuple(int(d) for d in o) for o in orders]
        if not orders or any(len(o) != 2 or min(o) < 0 or o[0] > self.degree[0] or o[1] > self.degree[1]
                             for o in orders):
            raise SpaceError(f"derivative orders {list(orders)} must be between 0 and the degree {self.degree}")
        return basis_matrices(self, uv, orders)

    @property
    def _extraction_is_identity(self) -> bool:
        return self._extraction.matrix is _IDENTITY

    def _extraction_rows(self, level: int, keys: np.ndarray) -> np.ndarray:
        """Rows of the stacked extraction of level-l tensor B-splines given by their keys: a dense table when
        the level's tensor space is small enough (a gather), a binary search otherwise."""
        ext = self._extraction
        nfu, nfv = self.tensor_shape(level)
        if nfu * nfv > ROW_TABLE_LIMIT:
            return ext.offsets[level] + np.searchsorted(ext.rows[level], keys)
        table = self._row_tables.get(level)
        if table is None:
            table = np.full(nfu * nfv, -1, dtype=np.int64)
            table[ext.rows[level]] = ext.offsets[level] + np.arange(ext.rows[level].size)
            self._row_tables[level] = table
        return table[keys]

    @cached_property
    def _row_tables(self) -> dict:
        return {}

    def evaluate(self, uv: np.ndarray, du: int = 0, dv: int = 0) -> sp.csr_matrix:
        """Values (du = dv = 0) or partial derivatives of all THB functions: CSR, points x functions."""
        return self.basis(uv, ((du, dv),))[0]

    def boundary_functions(self) -> np.ndarray:
        """Sorted indices of the functions that do not vanish on the boundary of [0, 1]^2.

        Each function is a polynomial of degree p (q) on every boundary edge of a leaf cell, so testing it at
        p + 1 (q + 1) distinct interior points of every such edge decides exactly.
        """
        return np.unique(np.concatenate([self.edge_functions(side) for side in range(4)]))

    def edge_points(self, side: int, per_cell: int | None = None) -> np.ndarray:
        """Points on one side of [0, 1]^2 (0: v=0, 1: u=1, 2: v=1, 3: u=0), ``per_cell`` inside every leaf edge."""
        cells = self.leaf_cells()
        b = self.cell_bounds(cells)
        p, q = self.degree
        k = per_cell or (max(p, q) + 1)
        t = (np.arange(k) + 0.5) / k
        if side in (0, 2):
            on = np.isclose(b[:, 2 if side == 0 else 3], 0.0 if side == 0 else 1.0, atol=0.0)
            lo, hi = b[on, 0], b[on, 1]
            s = (lo[:, None] + (hi - lo)[:, None] * t[None, :]).ravel()
            return np.column_stack([s, np.full(s.size, 0.0 if side == 0 else 1.0)])
        on = np.isclose(b[:, 1 if side == 1 else 0], 1.0 if side == 1 else 0.0, atol=0.0)
        lo, hi = b[on, 2], b[on, 3]
        s = (lo[:, None] + (hi - lo)[:, None] * t[None, :]).ravel()
        return np.column_stack([np.full(s.size, 1.0 if side == 1 else 0.0), s])

    def edge_functions(self, side: int) -> np.ndarray:
        """Sorted indices of functions that do not vanish on one side of [0, 1]^2 (see :meth:`edge_points`);
        read-only, computed once per space (the patches of a split face share their space: 640 patches of a plate
        with a hole asked 5,120 times, 6.4 s)."""
        found = self._edge_functions.get(side)
        if found is None:
            values = self.evaluate(self.edge_points(side)).tocsc()
            values.eliminate_zeros()
            found = np.flatnonzero(np.abs(values).max(axis=0).toarray().ravel() > EDGE_ZERO)
            found.setflags(write=False)
            self._edge_functions[side] = found
        return found

    @cached_property
    def _edge_functions(self) -> dict:
        return {}

    def to_document(self) -> dict:
        """The space as a JSON-ready document: bidegree, level-0 knot vectors, and the cell keys
        ``j * nu_l + i`` of every domain F_l, l >= 1 (:mod:`thbcad.splines.json_format`)."""
        return {
            "format": JSON_FORMAT,
            "version": JSON_VERSION,
            "space": {
                "degree": list(self.degree),
                "knots": [self.knots[0].tolist(), self.knots[1].tolist()],
                "domains": [d.tolist() for d in self.hierarchy.domains[1:]],
            },
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write the space in the lossless JSON format to ``path``, atomically."""
        write_text(path, json.dumps(self.to_document()))


class THBSpline:
    """A THB-spline map s(u, v) = sum_j c_j tau_j(u, v) with coefficients in R^d (equation (1) of the paper).

    Example:
        >>> space = THBSpace(degree=(2, 2), elements=(2, 2))
        >>> identity = THBSpline.fit_identity(space)
        >>> bool(np.allclose(identity.evaluate(np.array([[0.3, 0.7]])), [[0.3, 0.7]]))
        True
    """

    def __init__(self, space: THBSpace, coefficients: np.ndarray):
        c = np.asarray(coefficients, dtype=float)
        if c.ndim == 1:
            c = c[:, None]
        if c.ndim != 2 or c.shape[0] != space.num_functions:
            raise SpaceError(
                f"coefficients must have one row per function: expected ({space.num_functions}, d), got {c.shape}"
            )
        if not np.all(np.isfinite(c)):
            raise SpaceError("coefficients contain NaN or infinite values")
        c = c.copy()
        c.setflags(write=False)
        self.space = space
        self.coefficients = c

    @property
    def dim(self) -> int:
        return self.coefficients.shape[1]

    def __repr__(self) -> str:
        return f"THBSpline(dim={self.dim}, {self.space!r})"

    def evaluate(self, uv: np.ndarray, du: int = 0, dv: int = 0) -> np.ndarray:
        """(n, d) values or partial derivatives at the points."""
        return self.space.evaluate(uv, du, dv) @ self.coefficients

    def derivatives(self, uv: np.ndarray, orders: Sequence[tuple[int, int]]) -> list[np.ndarray]:
        """Several derivative orders at once, sharing the evaluation work."""
        return [m @ self.coefficients for m in self.space.basis(uv, orders)]

    def jacobian(self, uv: np.ndarray) -> np.ndarray:
        """(n, d, 2) Jacobian matrices [ds/du, ds/dv]."""
        su, sv = self.derivatives(uv, ((1, 0), (0, 1)))
        return np.stack([su, sv], axis=2)

    def det_jacobian(self, uv: np.ndarray) -> np.ndarray:
        """det [s_u, s_v] of a planar map (d = 2)."""
        if self.dim != 2:
            raise SpaceError("det_jacobian needs a planar map (d = 2)")
        su, sv = self.derivatives(uv, ((1, 0), (0, 1)))
        return su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]

    def refined_into(self, space: THBSpace) -> "THBSpline":
        """The same map written exactly in a finer ``space`` (nestedness: the spaces must be nested).

        The coefficients are found by collocation at enough points per leaf cell of the finer space and checked
        afterwards; a space that does not contain this map raises :class:`SpaceError`.
        """
        from .quadrature import gauss_rule

        p, q = space.degree
        uv, _ = gauss_rule(space, (p + 1, q + 1))
        A = space.evaluate(uv).tocsc()
        rhs = self.evaluate(uv)
        import scipy.sparse.linalg as spla

        solve = spla.factorized((A.T @ A).tocsc())
        coef = np.column_stack([solve(A.T @ rhs[:, k]) for k in range(self.dim)])
        err = np.abs(A @ coef - rhs).max() if rhs.size else 0.0
        scale = max(1.0, float(np.abs(self.coefficients).max()))
        if err > ROUNDOFF_RTOL * scale:
            raise SpaceError("the target space does not contain this spline: refine the space, do not coarsen it")
        return THBSpline(space, coef)

    def refined(self, cells: Iterable[Sequence[int]]) -> "THBSpline":
        """The same map in the space refined at the given leaf cells."""
        return self.refined_into(self.space.refine(cells))

    @classmethod
    def fit_identity(cls, space: THBSpace) -> "THBSpline":
        """The identity map (u, v) -> (u, v), exact in any space of degree >= 1: its coefficients are the
        Greville abscissae (:meth:`THBSpace.greville`)."""
        return cls(space, space.greville())

    @classmethod
    def bilinear(cls, space: THBSpace, corners: np.ndarray) -> "THBSpline":
        """The bilinear map of the quadrilateral with ``corners`` (4, d), corner k at the k-th corner (0,0), (1,0),
        (1,1), (0,1) of the square: x(u, v) = (1-u)(1-v) c0 + u(1-v) c1 + uv c2 + (1-u)v c3, exact in any space
        of degree >= 1. Its coefficients are x at the identity map's coefficients (g_i, h_j): u = sum_i g_i B_i
        and v = sum_j h_j B_j give uv = sum g_i h_j B_i B_j for a tensor product, and truncation keeps the
        coefficients of coarser levels (Giannelli, Juttler, Speleers 2012), so the same holds for THB-splines."""
        return cls(space, bilinear_points(corners, space.greville()))

    def to_document(self) -> dict:
        """The spline as a JSON-ready document of thbcad's lossless format (:mod:`thbcad.splines.json_format`)."""
        return {**self.space.to_document(), "coefficients": self.coefficients.tolist()}

    def save(self, path: str | os.PathLike) -> None:
        """Write the lossless JSON format (:mod:`thbcad.splines.json_format`) to ``path``, atomically."""
        write_text(path, json.dumps(self.to_document()))


def _is_identity(block: sp.csr_matrix) -> bool:
    """True when a square extraction block is the identity (a single-level space)."""
    n = block.shape[1]
    return (block.shape[0] == n and block.nnz == n and np.array_equal(block.indices, np.arange(n))
            and bool(np.all(block.data == 1.0)))


def _merge_blocks(parts: list[list[tuple[int, sp.csc_matrix]]], row_offsets: np.ndarray, n_cols: int) -> sp.csr_matrix:
    """Stack the levels' rows; inside a level, add the groups' blocks (first column, CSC block).

    The groups' column ranges are disjoint and increasing, so row r of a level is the concatenation of row r
    of its blocks in order, which keeps columns sorted. Each block is freed once copied.
    """
    nnz = sum(b.nnz for level in parts for _, b in level)
    data = np.empty(nnz)
    indices = np.empty(nnz, dtype=np.int32)
    counts = np.zeros(row_offsets[-1], dtype=np.int64)
    for level, blocks in enumerate(parts):
        r0 = row_offsets[level]
        for _, b in blocks:
            counts[r0:r0 + b.shape[0]] += np.bincount(b.indices, minlength=b.shape[0])
    indptr = np.concatenate([[0], np.cumsum(counts)])
    for level, blocks in enumerate(parts):
        r0, r1 = row_offsets[level], row_offsets[level + 1]
        fill = indptr[r0:r1].copy()  # next free position in every row of this level
        while blocks:
            f0, block = blocks.pop(0)
            b = block.tocsr()
            del block
            row_nnz = np.diff(b.indptr)
            dest = np.repeat(fill - b.indptr[:-1], row_nnz) + np.arange(b.nnz)
            data[dest] = b.data
            indices[dest] = b.indices + f0
            fill += row_nnz
    return sp.csr_matrix((data, indices, indptr), shape=(row_offsets[-1], n_cols))
