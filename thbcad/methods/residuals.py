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
eps = 1e-6).  Where |s_u| = 0 exactly the skewness and eccentricity residuals are then 0, as in
:func:`thbcad.quality.functionals`, and stay smooth nearby.

The map's derivatives are linear in the coefficients, s_u = B_u c etc. with B the sampled basis matrices
(:meth:`THBSpace.basis`); only the *free* (inner) coefficients X are unknowns, the others enter as constants.
The Jacobian of a residual row is then sum_t alpha_t(x_i) B_t[i, :] per coordinate (chain rule for the
rational terms); all B_t are stored on one common sparsity pattern so the Jacobian is built by elementwise
products on the nonzeros only (cost linear in the number of nonzeros).  Unknowns are ordered
[X[:, 0]; X[:, 1]].
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterizationError
from ..splines.quadrature import gauss_rule

__all__ = ["TERMS", "Residuals"]

#: Functional names accepted in ``weights`` (paper's omega_u, omega_l, omega_o, omega_s, omega_e).
TERMS = ("u", "l", "o", "s", "e")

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
        eps: float = 1e-6,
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
        uv, w = gauss_rule(space, self.order)
        self.uv, self.w = uv, w
        self.sqw = np.sqrt(w)
        orders = sorted({o for k in active for o in _ORDERS[k]} | {(1, 0), (0, 1)})
        mats = space.basis(uv, orders)
        # common sparsity pattern of the free columns of all basis matrices
        free_mats = [m.tocsc()[:, self.free].tocoo() for m in mats]
        keys = [m.row.astype(np.int64) * max(self.n, 1) + m.col for m in free_mats]
        union = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
        self.rows = union // max(self.n, 1)
        self.cols = union % max(self.n, 1)
        self.m = uv.shape[0]
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(self.rows, minlength=self.m))])
        self.data: dict[str, np.ndarray] = {}
        self.op: dict[str, sp.csr_matrix] = {}
        self.const: dict[str, np.ndarray] = {}
        for o, m, fm, k in zip(orders, mats, free_mats, keys):
            d = np.zeros(union.size)
            d[np.searchsorted(union, k)] = fm.data
            name = _NAMES[o]
            self.data[name] = d
            self.op[name] = sp.csr_matrix((d, self.cols, self.indptr), shape=(self.m, self.n))
            self.const[name] = m.tocsc()[:, fixed] @ c[fixed] if fixed.size else np.zeros((self.m, 2))
        self._setup_cells()
        x0 = c[self.free]
        su, sv = self._derivs(x0)["u"], self._derivs(x0)["v"]
        self.area = abs(float(w @ (su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0])))
        self.mean_det = self.area / float(w.sum()) if self.area > 0 else 1.0

    def _setup_cells(self) -> None:
        """Dense per-cell basis blocks for the normal equations.

        gauss_rule lists the nodes cell after cell, npc = nu * nv per cell; every node of a cell sees the same
        functions (those not vanishing on the cell).  B_t is stored as (cells, npc, nmax) with the cell's free
        functions ``local`` (cells, nmax; -1 = padding), and the global CSR structure of the normal matrix is
        found once: ``_inverse`` maps every valid entry of the per-cell blocks to its CSR position.
        """
        npc = self.order[0] * self.order[1]
        ncell = self.m // npc
        n = max(self.n, 1)
        cell = self.rows // npc
        ukeys, inv = np.unique(cell * n + self.cols, return_inverse=True)
        ucell = ukeys // n
        start = np.searchsorted(ucell, np.arange(ncell))
        count = np.bincount(ucell, minlength=ncell)
        nmax = int(count.max()) if count.size else 0
        pos_u = np.arange(ukeys.size) - start[ucell]
        local = np.full((ncell, nmax), -1, dtype=np.int64)
        local[ucell, pos_u] = ukeys % n
        pos = pos_u[inv]
        self.npc, self.ncell, self.nmax, self.local = npc, ncell, nmax, local
        self.dense: dict[str, np.ndarray] = {}
        for name, d in self.data.items():
            b = np.zeros((ncell, npc, nmax))
            b[cell, self.rows % npc, pos] = d
            self.dense[name] = b
        gl = np.concatenate([local, np.where(local >= 0, local + self.n, -1)], axis=1)  # (cells, 2 nmax)
        valid = (gl[:, :, None] >= 0) & (gl[:, None, :] >= 0)
        keys = (gl[:, :, None] * (2 * n) + gl[:, None, :])[valid]
        hkeys, hinv = np.unique(keys, return_inverse=True)
        self._valid = valid
        self._inverse = hinv
        self._h_rows, self._h_cols = hkeys // (2 * n), hkeys % (2 * n)
        self._h_indptr = np.concatenate([[0], np.cumsum(np.bincount(self._h_rows, minlength=2 * self.n))])
        self._glocal = gl

    def normal_equations(self, X: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray]:
        """(r, J^T J, J^T r) at X, assembled from dense per-cell blocks (cost linear in the number of cells)."""
        rs, blocks = [], []
        for _, r, coef in self._groups(X, want_jac=True):
            rs.append(r)
            jg = np.zeros((self.ncell, self.npc, 2, self.nmax))
            for b, alpha in coef.items():
                base = self.dense[b]
                for k in range(2):
                    jg[:, :, k, :] += alpha[k].reshape(self.ncell, self.npc, 1) * base
            blocks.append(jg.reshape(self.ncell, self.npc, 2 * self.nmax))
        jd = np.concatenate(blocks, axis=1)  # (cells, groups * npc, 2 nmax)
        rd = np.concatenate([r.reshape(self.ncell, self.npc) for r in rs], axis=1)
        hc = np.matmul(jd.transpose(0, 2, 1), jd)
        gc = np.einsum("cri,cr->ci", jd, rd)
        n2 = 2 * self.n
        hdata = np.bincount(self._inverse, weights=hc[self._valid], minlength=self._h_rows.size)
        h = sp.csr_matrix((hdata, self._h_cols, self._h_indptr), shape=(n2, n2))
        ok = self._glocal >= 0
        g = np.bincount(self._glocal[ok], weights=gc[ok], minlength=n2)
        return np.concatenate(rs), h, g

    # -------------------------------------------------------------------------------------------------
    def pack(self, X: np.ndarray) -> np.ndarray:
        """(n, 2) free coefficients -> unknown vector [X[:, 0]; X[:, 1]]."""
        return np.concatenate([X[:, 0], X[:, 1]])

    def unpack(self, x: np.ndarray) -> np.ndarray:
        return np.column_stack([x[: self.n], x[self.n :]])

    def _derivs(self, X: np.ndarray) -> dict[str, np.ndarray]:
        return {k: self.op[k] @ X + self.const[k] for k in self.op}

    def _groups(self, X: np.ndarray, want_jac: bool):
        """Yield (name, residual (m,), coefficient lists) per residual group.

        The coefficients are {basis name: (alpha_x (m,), alpha_y (m,))}: d r / d X[:, k] = sum_t alpha_k diag B_t.
        """
        d = self._derivs(X)
        su, sv = d["u"], d["v"]
        zero = np.zeros(self.m)
        one = np.ones(self.m)
        for name in self.active:
            if name == "untangle":
                s = np.sqrt(self.untangle) * self.sqw
            else:
                s = np.sqrt(self.weights[name]) * self.sqw
            if name in ("l", "u"):
                comps = (("u", 1.0), ("v", 1.0)) if name == "l" else (("uu", 1.0), ("uv", np.sqrt(2.0)), ("vv", 1.0))
                for b, f in comps:
                    for k in range(2):
                        r = s * f * d[b][:, k]
                        alpha = (s * f * one, zero) if k == 0 else (zero, s * f * one)
                        yield name, r, {b: alpha}
            elif name == "o":
                g = _dot(su, sv)
                yield name, s * g, {"u": (s * sv[:, 0], s * sv[:, 1]), "v": (s * su[:, 0], s * su[:, 1])}
            elif name == "s":
                g = _dot(su, sv)
                a = _dot(su, su) + self.guard
                b = _dot(sv, sv) + self.guard
                ab = a * b
                r = s * g * g / ab
                if not want_jac:
                    yield name, r, {}
                    continue
                cg = s * 2 * g / ab
                ca = -s * g * g / (a * ab)
                cb = -s * g * g / (b * ab)
                yield name, r, {
                    "u": (cg * sv[:, 0] + 2 * ca * su[:, 0], cg * sv[:, 1] + 2 * ca * su[:, 1]),
                    "v": (cg * su[:, 0] + 2 * cb * sv[:, 0], cg * su[:, 1] + 2 * cb * sv[:, 1]),
                }
            elif name == "e":
                for t, tt in (("u", "uu"), ("v", "vv")):
                    st, stt = d[t], d[tt]
                    a = _dot(st, st) + self.guard
                    h = _dot(st, stt)
                    r = s * h / a
                    coef_t = (s * (stt[:, 0] / a - 2 * h * st[:, 0] / a**2), s * (stt[:, 1] / a - 2 * h * st[:, 1] / a**2))
                    yield name, r, {t: coef_t, tt: (s * st[:, 0] / a, s * st[:, 1] / a)}
            else:  # untangle
                det = (su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]) / self.mean_det
                act = det < self.delta
                r = np.where(act, s * (self.delta - det), 0.0)
                c = np.where(act, -s / self.mean_det, 0.0)
                # d det / d X_x = sv_y B_u - su_y B_v ; d det / d X_y = su_x B_v - sv_x B_u
                yield name, r, {"u": (c * sv[:, 1], -c * sv[:, 0]), "v": (-c * su[:, 1], c * su[:, 0])}

    def values(self, X: np.ndarray) -> np.ndarray:
        """Residual vector r(X) (X: (n, 2) free coefficients), sum r^2 = weighted functional."""
        return np.concatenate([r for _, r, _ in self._groups(X, want_jac=False)])

    def terms(self, X: np.ndarray) -> dict[str, float]:
        """Unweighted value of every active functional (Q_k, and the untangling term) at X."""
        out: dict[str, float] = {}
        for name, r, _ in self._groups(X, want_jac=False):
            wgt = self.untangle if name == "untangle" else self.weights[name]
            out[name] = out.get(name, 0.0) + float(r @ r) / wgt
        return out

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
        """Residuals and their Jacobian d r / d [X[:, 0]; X[:, 1]] (CSR, len(r) x 2n)."""
        rs, blocks = [], []
        nnz_row = np.diff(self.indptr)
        for _, r, coef in self._groups(X, want_jac=True):
            rs.append(r)
            parts = []
            for k in range(2):
                dat = np.zeros(self.rows.size)
                for b, alpha in coef.items():
                    dat += alpha[k][self.rows] * self.data[b]
                parts.append(dat)
            blocks.append(parts)
        nrows = [r.size for r in rs]
        # interleave the x and y parts row by row: row i holds its x entries, then its y entries
        indptr = np.concatenate([[0], np.cumsum(np.tile(2 * nnz_row, len(rs)))])
        row_start = self.indptr[:-1]
        pos = np.arange(self.rows.size) - row_start[self.rows] + 2 * row_start[self.rows]
        k = self.rows.size
        data = np.empty(2 * k * len(rs))
        idx = np.empty(2 * k * len(rs), dtype=np.int64)
        for g, (dx, dy) in enumerate(blocks):
            off = 2 * k * g
            data[off + pos] = dx
            data[off + pos + nnz_row[self.rows]] = dy
            idx[off + pos] = self.cols
            idx[off + pos + nnz_row[self.rows]] = self.cols + self.n
        jac = sp.csr_matrix((data, idx, indptr), shape=(sum(nrows), 2 * self.n))
        return np.concatenate(rs), jac
