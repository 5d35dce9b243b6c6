"""Residual form of the quality functionals of the nonlinear direct method (Falini, Speh, Juttler 2015, sec. 4.1).

Every functional is an integral of a sum of squares of functions of s_u, s_v, s_uu, s_uv, s_vv; tensor
Gauss-Legendre quadrature on the leaf cells (nodes x_i, weights w_i) turns it into a sum of squares of residuals

    Q(c) ~= sum_i w_i sum_j F_j(x_i)^2 = sum_i,j r_ij^2,    r_ij = sqrt(omega w_i) F_j(x_i),

which is what Gauss-Newton minimises.  With g = s_u . s_v, a = s_u . s_u, b = s_v . s_v:

* ``u``  uniformity      Q_u = int |s_uu|^2 + 2 |s_uv|^2 + |s_vv|^2   residuals s_uu, sqrt(2) s_uv, s_vv (per coordinate)
* ``l``  length          Q_l = int |s_u|^2 + |s_v|^2                  residuals s_u, s_v (per coordinate)
* ``o``  orthogonality   Q_o = int g^2                                residual  g
* ``s``  skewness        Q_s = int (g^2 / (a b))^2                    residual  g^2 / (a b)
* ``e``  eccentricity    Q_e = int (s_u.s_uu / a)^2 + (s_v.s_vv / b)^2  residuals s_u.s_uu / a, s_v.s_vv / b
* ``untangle`` (beyond the paper, cf. the self-intersection term of G+Smo's gsQualityMeasure):
  int max(0, delta - det J / A)^2 with A = |int det J| (the enclosed area, fixed by the boundary), residual
  max(0, delta - det J / A).  Its square is C^1 in the coefficients; it vanishes wherever det J >= delta * A.

Guard against |s_u|, |s_v| -> 0: the denominators a and b are replaced by a + (eps L)^2 and b + (eps L)^2 where L
is the diagonal of the bounding box of the map's coefficients (so the guard is scale invariant; default
eps = :data:`DEFAULT_EPS` = 1e-6).  Where |s_u| = 0 exactly the skewness and eccentricity residuals are then
0, as in :func:`thbcad.quality.functionals`, and stay smooth nearby.

The map's derivatives are linear in the coefficients, s_u = B_u c etc. with B the sampled basis matrices
(:meth:`THBSpace.basis`); only the *free* (inner) coefficients X are unknowns, the others enter as constants.
The Jacobian of a residual row is then sum_t alpha_t(x_i) B_t[i, :] per coordinate (chain rule for the
rational terms).  Every Gauss node of a leaf cell sees the same functions, so the B_t are stored as dense
per-cell blocks (cells, nodes per cell, functions per cell) and the normal equations J^T J, J^T r are formed
cell by cell and scattered into a CSR pattern computed once from the cell/function incidence (cost linear in
the number of cells; no sorting of entries).  Unknowns are ordered [X[:, 0]; X[:, 1]].
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterizationError
from ..splines.quadrature import gauss_rule, lobatto_rule

__all__ = ["TERMS", "DEFAULT_EPS", "Residuals"]

#: Functional names accepted in ``weights`` (paper's omega_u, omega_l, omega_o, omega_s, omega_e).
TERMS = ("u", "l", "o", "s", "e")

#: Default denominator guard eps (relative to the diagonal L, see the module docstring): (eps L)^2 = 1e-12 L^2
#: is negligible beside |s_u|^2 of any usable map, yet keeps g^2 / (a b) finite where |s_u| = 0.
DEFAULT_EPS = 1e-6

_ORDERS = {"u": ((2, 0), (1, 1), (0, 2)), "l": ((1, 0), (0, 1)), "o": ((1, 0), (0, 1)),
           "s": ((1, 0), (0, 1)), "e": ((1, 0), (0, 1), (2, 0), (0, 2)), "untangle": ((1, 0), (0, 1))}
_NAMES = {(1, 0): "u", (0, 1): "v", (2, 0): "uu", (1, 1): "uv", (0, 2): "vv"}


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]


class Residuals:
    """Residual vector r(X) and its sparse Jacobian for a weighted sum of the paper's functionals (eq. (3)).

    Args:
        space: the :class:`thbcad.THBSpace` of the map.
        coefficients: (num_functions, 2) coefficients; rows not in ``free`` are held at these values.
        free: indices of the unknown (inner) coefficients.
        weights: mapping from ``"u" "l" "o" "s" "e"`` to omega >= 0 (missing = 0).
        untangle: weight of the untangling term (None or 0: off).
        untangle_threshold: delta, relative to the mean det J (A / parameter area).
        order: Gauss nodes per direction and leaf cell (default (p, q), as G+Smo's gsQualityMeasure, the
            implementation behind the paper's examples; (p + 1, q + 1) integrates Q_l and Q_u exactly).
        eps: relative guard of the denominators (see the module docstring).
        untangle_order: Gauss nodes per direction and cell of the untangling term (default (p + 1, q + 1):
            more than the functionals' (p, q) so that folds between their nodes are seen).
        lobatto: the functionals' rule has Gauss-Lobatto nodes (:func:`thbcad.splines.quadrature.lobatto_rule`,
            ``order`` of them, on the cells' edges and corners too) instead of Gauss-Legendre ones.

    ``sum(values(X)**2)`` is the weighted functional sum_k omega_k Q_k (+ untangling term).
    """

    def __init__(
        self,
        space,
        coefficients: np.ndarray,
        free: np.ndarray,
        weights: Mapping[str, float],
        untangle: float | None = None,
        untangle_threshold: float = 0.1,
        order: tuple[int, int] | None = None,
        eps: float = DEFAULT_EPS,
        untangle_order: tuple[int, int] | None = None,
        lobatto: bool = False,
    ):
        c = np.asarray(coefficients, dtype=float)
        if c.ndim != 2 or c.shape != (space.num_functions, 2):
            raise ParameterizationError(f"coefficients must be ({space.num_functions}, 2); got {c.shape}")
        unknown = set(weights) - set(TERMS)
        if unknown:
            raise ParameterizationError(f"unknown weight names {sorted(unknown)}; use some of {list(TERMS)}")
        self.weights = {k: float(weights.get(k, 0.0)) for k in TERMS}
        if any(w < 0 or not np.isfinite(w) for w in self.weights.values()):
            raise ParameterizationError(f"weights must be finite and >= 0; got {self.weights}")
        self.untangle = float(untangle or 0.0)
        self.delta = float(untangle_threshold)
        active = [k for k in TERMS if self.weights[k] > 0] + (["untangle"] if self.untangle > 0 else [])
        if not active:
            raise ParameterizationError("all weights are zero: give at least one positive weight")
        p, q = space.degree
        if min(p, q) < 2 and (self.weights["u"] > 0 or self.weights["e"] > 0):
            raise ParameterizationError(
                f"Q_u and Q_e need second derivatives, i.e. degree >= 2 (got {space.degree}); set their weights to 0"
            )
        self.active = active
        self.space = space
        self.free = np.asarray(free, dtype=np.int64)
        fixed = np.setdiff1d(np.arange(space.num_functions), self.free)
        self.fixed = fixed
        self.n = self.free.size
        lo, hi = c.min(axis=0), c.max(axis=0)
        self.length = float(np.hypot(*(hi - lo))) or 1.0
        self.guard = (eps * self.length) ** 2

        self.order = tuple(int(k) for k in (order if order is not None else (p, q)))
        self.untangle_order = tuple(
            int(k) for k in (untangle_order if untangle_order is not None else (p + 1, q + 1))
        )
        self._pattern(space)
        x0 = c[self.free]
        orders = sorted({o for k in active if k != "untangle" for o in _ORDERS[k]} | {(1, 0), (0, 1)})
        self.main = self._rule(space, c, self.order, orders, lobatto_rule if lobatto else gauss_rule)
        self.unt = (self._rule(space, c, self.untangle_order, ((1, 0), (0, 1)), gauss_rule) if self.untangle > 0
                    else None)
        self.uv, self.w, self.sqw, self.m, self.npc = (
            self.main["uv"], self.main["w"], self.main["sqw"], self.main["m"], self.main["npc"])
        d = self._derivs(x0, self.main)
        su, sv = d["u"], d["v"]
        self.area = abs(float(self.w @ (su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0])))
        self.mean_det = self.area / float(self.w.sum()) if self.area > 0 else 1.0

    def _pattern(self, space) -> None:
        """Per-cell free functions and the CSR pattern of the normal matrix, from the cell structure directly.

        THB functions are non-negative combinations of B-splines that are positive inside their supports, so
        the functions whose value at a cell's centre is nonzero are exactly those not vanishing on the cell.
        ``local`` (cells, nmax) lists a cell's free functions (sorted, -1 = padding).  The n x n pattern S of
        the coupling of free functions (shared by the xx, xy, yx, yy blocks of the 2n x 2n normal matrix) is
        A^T A for the cell/function incidence A; ``_spos`` maps every pair of a cell's local functions to its
        position in S (globally sorted keys and searchsorted: cost O(entries log), no sort of the entries).
        """
        n = max(self.n, 1)
        bounds = space.cell_bounds(space.leaf_cells())
        centre = np.column_stack([(bounds[:, 0] + bounds[:, 1]) / 2, (bounds[:, 2] + bounds[:, 3]) / 2])
        colmap = np.full(space.num_functions, -1, dtype=np.int64)
        colmap[self.free] = np.arange(self.n)
        inc = space.basis(centre, ((0, 0),))[0].tocoo()
        keep = colmap[inc.col] >= 0
        a = sp.csr_matrix((np.ones(int(keep.sum())), (inc.row[keep], colmap[inc.col[keep]])),
                          shape=(centre.shape[0], n))
        a.sum_duplicates()
        a.sort_indices()
        ncell = centre.shape[0]
        count = np.diff(a.indptr)
        nmax = int(count.max()) if count.size else 0
        pos = np.arange(a.nnz) - np.repeat(a.indptr[:-1], count)
        local = np.full((ncell, nmax), -1, dtype=np.int64)
        local[np.repeat(np.arange(ncell), count), pos] = a.indices
        self.ncell, self.nmax, self.local, self.colmap = ncell, nmax, local, colmap
        self._cell_keys = np.repeat(np.arange(ncell), count) * n + a.indices  # sorted
        s = (a.T @ a).tocsr()
        s.sort_indices()
        self._s = s
        srows = np.repeat(np.arange(s.shape[0]), np.diff(s.indptr))
        skeys = srows * n + s.indices
        valid = (local[:, :, None] >= 0) & (local[:, None, :] >= 0)
        pairs = (local[:, :, None] * n + local[:, None, :])[valid]
        self._valid = valid
        self._spos = np.searchsorted(skeys, pairs)
        # the 2n x 2n pattern: row i (x) holds S_i then S_i + n, row n + i (y) the same
        nnz_row = np.diff(s.indptr)
        big_indptr = np.concatenate([[0], np.cumsum(np.concatenate([2 * nnz_row, 2 * nnz_row]))])
        rstart = 2 * s.indptr[:-1]
        within = np.arange(s.nnz) - np.repeat(s.indptr[:-1], nnz_row)
        base = np.repeat(rstart, nnz_row) + within
        shift = np.repeat(nnz_row, nnz_row)
        off = 2 * s.nnz
        self._bigpos = (base, base + shift, off + base, off + base + shift)  # xx, xy, yx, yy
        idx = np.empty(4 * s.nnz, dtype=np.int64)
        for k, blk in enumerate(self._bigpos):
            idx[blk] = s.indices + (self.n if k in (1, 3) else 0)
        self._big_indices, self._big_indptr = idx, big_indptr

    def _rule(self, space, c: np.ndarray, order: tuple[int, int], orders, tensor_rule) -> dict:
        """``tensor_rule`` (:mod:`thbcad.splines.quadrature`) with ``order`` nodes per cell direction; dense per-cell
        basis blocks of the free functions (cells, npc, nmax) for each derivative order and the contribution of the
        fixed coefficients (m, 2)."""
        uv, w = tensor_rule(space, order)
        npc = order[0] * order[1]
        m = uv.shape[0]
        n = max(self.n, 1)
        mats = space.basis(uv, orders)
        dense, const = {}, {}
        for o, mat in zip(orders, mats):
            coo = mat.tocoo()
            fr = self.colmap[coo.col]
            isfree = fr >= 0
            row = coo.row[isfree]
            cell = row // npc
            key = cell * n + fr[isfree]
            pos = np.searchsorted(self._cell_keys, key)
            if not np.array_equal(self._cell_keys[np.minimum(pos, self._cell_keys.size - 1)], key):
                raise ParameterizationError("internal: a basis function is nonzero outside its cell pattern")
            pos -= np.searchsorted(self._cell_keys, cell * n)  # position within the cell's list
            b = np.zeros((self.ncell, npc, self.nmax))
            b[cell, row % npc, pos] = coo.data[isfree]
            name = _NAMES[o]
            dense[name] = b
            fx = ~isfree
            const[name] = np.zeros((m, 2))
            if fx.any():
                np.add.at(const[name], coo.row[fx], coo.data[fx, None] * c[coo.col[fx]])
        return {"uv": uv, "w": w, "sqw": np.sqrt(w), "m": m, "npc": npc, "dense": dense, "const": const}

    def normal_equations(self, X: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray]:
        """(r, J^T J, J^T r) at X, assembled from dense per-cell blocks (cost linear in the number of cells)."""
        rs, jx, jy, rr = [], [], [], []
        for _, r, coef, rule in self._groups(X, want_jac=True):
            rs.append(r)
            npc = rule["npc"]
            for k, out in ((0, jx), (1, jy)):
                blk = np.zeros((self.ncell, npc, self.nmax))
                for b, alpha in coef.items():
                    blk += alpha[k].reshape(self.ncell, npc, 1) * rule["dense"][b]
                out.append(blk)
            rr.append(r.reshape(self.ncell, npc))
        jx, jy, rd = (np.concatenate(a, axis=1) for a in (jx, jy, rr))  # (cells, rows, nmax), (cells, rows)
        hxx = np.einsum("cri,crj->cij", jx, jx, optimize=True)
        hxy = np.einsum("cri,crj->cij", jx, jy, optimize=True)
        hyy = np.einsum("cri,crj->cij", jy, jy, optimize=True)
        gx = np.einsum("cri,cr->ci", jx, rd)
        gy = np.einsum("cri,cr->ci", jy, rd)
        n2 = 2 * self.n
        snnz = self._s.nnz
        data = np.empty(4 * snnz)
        for k, blk in enumerate((hxx, hxy, hxy.transpose(0, 2, 1), hyy)):
            data[self._bigpos[k]] = np.bincount(self._spos, weights=blk[self._valid], minlength=snnz)
        h = sp.csr_matrix((data, self._big_indices, self._big_indptr), shape=(n2, n2))
        ok = self.local >= 0
        g = np.concatenate([np.bincount(self.local[ok], weights=gk[ok], minlength=self.n) for gk in (gx, gy)])
        return np.concatenate(rs), h, g

    # -------------------------------------------------------------------------------------------------
    def pack(self, X: np.ndarray) -> np.ndarray:
        """(n, 2) free coefficients -> unknown vector [X[:, 0]; X[:, 1]]."""
        return np.concatenate([X[:, 0], X[:, 1]])

    def unpack(self, x: np.ndarray) -> np.ndarray:
        return np.column_stack([x[: self.n], x[self.n :]])

    def _derivs(self, X: np.ndarray, rule: dict) -> dict[str, np.ndarray]:
        """Derivatives of the map at the rule's nodes: per-cell blocks times the cell's free coefficients."""
        xl = np.where(self.local[:, :, None] >= 0, X[np.maximum(self.local, 0)], 0.0)  # (cells, nmax, 2)
        return {k: np.matmul(b, xl).reshape(rule["m"], 2) + rule["const"][k] for k, b in rule["dense"].items()}

    def _groups(self, X: np.ndarray, want_jac: bool):
        """Yield (name, residual (m,), coefficient lists, rule) per residual group.

        The coefficients are {basis name: (alpha_x (m,), alpha_y (m,))}: d r / d X[:, k] = sum_t alpha_k diag B_t.
        """
        d = self._derivs(X, self.main)
        su, sv = d["u"], d["v"]
        zero = np.zeros(self.m)
        one = np.ones(self.m)
        rule = self.main
        for name in self.active:
            if name == "untangle":
                rule = self.unt
                d = self._derivs(X, rule)
                su, sv = d["u"], d["v"]
                s = np.sqrt(self.untangle) * rule["sqw"]
            else:
                s = np.sqrt(self.weights[name]) * self.sqw
            if name in ("l", "u"):
                comps = (("u", 1.0), ("v", 1.0)) if name == "l" else (("uu", 1.0), ("uv", np.sqrt(2.0)), ("vv", 1.0))
                for b, f in comps:
                    for k in range(2):
                        r = s * f * d[b][:, k]
                        alpha = (s * f * one, zero) if k == 0 else (zero, s * f * one)
                        yield name, r, {b: alpha}, rule
            elif name == "o":
                g = _dot(su, sv)
                yield name, s * g, {"u": (s * sv[:, 0], s * sv[:, 1]), "v": (s * su[:, 0], s * su[:, 1])}, rule
            elif name == "s":
                g = _dot(su, sv)
                a = _dot(su, su) + self.guard
                b = _dot(sv, sv) + self.guard
                ab = a * b
                r = s * g * g / ab
                if not want_jac:
                    yield name, r, {}, rule
                    continue
                cg = s * 2 * g / ab
                ca = -s * g * g / (a * ab)
                cb = -s * g * g / (b * ab)
                yield name, r, {
                    "u": (cg * sv[:, 0] + 2 * ca * su[:, 0], cg * sv[:, 1] + 2 * ca * su[:, 1]),
                    "v": (cg * su[:, 0] + 2 * cb * sv[:, 0], cg * su[:, 1] + 2 * cb * sv[:, 1]),
                }, rule
            elif name == "e":
                for t, tt in (("u", "uu"), ("v", "vv")):
                    st, stt = d[t], d[tt]
                    a = _dot(st, st) + self.guard
                    h = _dot(st, stt)
                    r = s * h / a
                    coef_t = (s * (stt[:, 0] / a - 2 * h * st[:, 0] / a**2), s * (stt[:, 1] / a - 2 * h * st[:, 1] / a**2))
                    yield name, r, {t: coef_t, tt: (s * st[:, 0] / a, s * st[:, 1] / a)}, rule
            else:  # untangle
                det = (su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]) / self.mean_det
                act = det < self.delta
                r = np.where(act, s * (self.delta - det), 0.0)
                c = np.where(act, -s / self.mean_det, 0.0)
                # d det / d X_x = sv_y B_u - su_y B_v ; d det / d X_y = su_x B_v - sv_x B_u
                yield name, r, {"u": (c * sv[:, 1], -c * sv[:, 0]), "v": (-c * su[:, 1], c * su[:, 0])}, rule

    def first_derivatives(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s_u and s_v ((m, 2) each) at the Gauss nodes ``uv`` of the main rule, for free coefficients X."""
        d = self._derivs(X, self.main)
        return d["u"], d["v"]

    def pull_back(self, alpha_u: np.ndarray, alpha_v: np.ndarray) -> np.ndarray:
        """The gradient [d/dX[:, 0]; d/dX[:, 1]] of sum_i phi_i(s_u(x_i), s_v(x_i)) over the main rule's nodes
        from alpha_t = d phi_i / d s_t ((m, 2) each): sum_i alpha_u[i, k] B_u[i, :] + alpha_v[i, k] B_v[i, :]
        per coordinate k, cell by cell from the dense blocks, then scattered to the free functions."""
        npc, dense = self.main["npc"], self.main["dense"]
        ok = self.local >= 0
        out = []
        for k in range(2):
            per_cell = (np.einsum("cr,cri->ci", alpha_u[:, k].reshape(self.ncell, npc), dense["u"])
                        + np.einsum("cr,cri->ci", alpha_v[:, k].reshape(self.ncell, npc), dense["v"]))
            out.append(np.bincount(self.local[ok], weights=per_cell[ok], minlength=self.n))
        return np.concatenate(out)

    def values(self, X: np.ndarray) -> np.ndarray:
        """Residual vector r(X) (X: (n, 2) free coefficients), sum r^2 = weighted functional."""
        return np.concatenate([r for _, r, _, _ in self._groups(X, want_jac=False)])

    def terms(self, X: np.ndarray) -> dict[str, float]:
        """Unweighted value of every active functional (Q_k, and the untangling term) at X."""
        out: dict[str, float] = {}
        for name, r, _, _ in self._groups(X, want_jac=False):
            wgt = self.untangle if name == "untangle" else self.weights[name]
            out[name] = out.get(name, 0.0) + float(r @ r) / wgt
        return out

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
        """Residuals and their explicit Jacobian d r / d [X[:, 0]; X[:, 1]] (CSR, len(r) x 2n; for checks)."""
        rs, rows, cols, vals = [], [], [], []
        offset = 0
        ok = self.local >= 0
        for _, r, coef, rule in self._groups(X, want_jac=True):
            npc = rule["npc"]
            rs.append(r)
            row = offset + np.arange(rule["m"]).reshape(self.ncell, npc, 1)
            for k in range(2):
                blk = np.zeros((self.ncell, npc, self.nmax))
                for b, alpha in coef.items():
                    blk += alpha[k].reshape(self.ncell, npc, 1) * rule["dense"][b]
                sel = np.broadcast_to(ok[:, None, :], blk.shape)
                rows.append(np.broadcast_to(row, blk.shape)[sel])
                cols.append(np.broadcast_to(self.local[:, None, :] + k * self.n, blk.shape)[sel])
                vals.append(blk[sel])
            offset += r.size
        jac = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=(offset, 2 * self.n))
        return np.concatenate(rs), jac
