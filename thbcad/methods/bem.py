"""Isogeometric collocation BEM for the 2-D Laplace-Dirichlet problem (paper section 5.2-5.3).

Direct formulation, eqs. (5)-(8): for y on the boundary

    alpha(y) h(y) = int G(x, y) dh/dn(x) ds_x - int h(x) dG/dn_x(x, y) ds_x,   G = -log|x - y| / (2 pi),

with ``alpha = 1/2`` at smooth points and ``alpha = theta / (2 pi)`` at a corner of interior angle theta (the
paper's footnote 1).  The boundary ``rho(u)`` and the Dirichlet data ``f(u) = h(rho(u))`` are 1-periodic
splines of degree p (corners are knots of multiplicity p, so both are exact at corners and rho may have a
kink there); the flux ``g(u) = dh/dn(rho(u))`` is sought in a periodic spline space over the same panels.

Choices made here (documented, tested in tests/test_bem.py):

* **Flux space.**  By default (``flux_space="discontinuous"``) the corner knots of the flux space have
  multiplicity p + 1, so g may jump at corners (it does: the normal turns there).  The two flux B-splines
  that meet at a corner would share the Greville abscissa at the corner; their collocation points are moved
  into their own elements by ``h / (2 p)`` (smooth points, alpha = 1/2).  With ``flux_space="C0"`` the flux
  is continuous, the corner itself is a collocation point and the corner coefficient alpha = theta / (2 pi)
  is used there.
* **Singular integrals** (collocation point on the panel): singularity subtraction plus log-weighted Gauss
  quadrature.  The panel is split at the collocation point, ``log|x - y| = log(|x - y| / |u - v|) +
  log|u - v|``; the first term is smooth and integrated by Gauss-Legendre, the second by the Gauss rule of
  the weight ``-log t`` on [0, 1] (:func:`log_gauss_rule`).  The double-layer kernel is bounded on the own
  panel and integrated by Gauss-Legendre on both halves, with ``x - y`` formed from the panel polynomial in
  factored form (no cancellation).
* **Nearly singular integrals** (a point closer than ``near_factor`` panel lengths to a panel, in the
  assembly and in the representation formula): the panel is split at the parameter of the nearest point and
  each half subdivided geometrically (ratio 1/2) towards it until the last piece is shorter than half the
  distance; every piece gets the panel's Gauss rule.
* **Scaling.**  The geometry is translated and scaled internally to a bounding-box diagonal of 1, so the
  logarithmic capacity is below 1 and the single-layer operator is invertible (for the unit circle it would
  not be).  ``flux`` returns the flux of the original problem.

The linear system ``A c = B`` (eq. (10)) is dense with two right-hand sides and solved by one LU
factorisation.  Assembly and evaluation are numpy array arithmetic over (points x panels x quadrature
points), in row chunks so that memory stays bounded.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, Sequence

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..errors import BoundaryError, ParameterizationError, SpaceError
from .periodic_spline import PeriodicSpline, PeriodicSplineSpace, eval_poly, fit_periodic

__all__ = ["LaplaceBEM", "HarmonicMap", "harmonic_map", "log_gauss_rule", "gauss_rule01"]

_TWO_PI = 2.0 * np.pi
_CHUNK_ENTRIES = 2_000_000  # kernel entries per chunk: a few arrays of this size at once (~16 MB each)
_HO_NODES = 16  # interpolation nodes per panel of the nearly singular rule
_HO_RADIUS = 2.0  # |w0| below which (panel scaled to [-1, 1]) the product rule is used, else N-point Gauss


# ---------------------------------------------------------------------------------------------- quadrature
@lru_cache(maxsize=None)
def gauss_rule01(q: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1] with q points."""
    x, w = np.polynomial.legendre.leggauss(q)
    return 0.5 * (x + 1.0), 0.5 * w


@lru_cache(maxsize=None)
def log_gauss_rule(q: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss rule for the weight ``-log t`` on [0, 1]: ``int_0^1 phi(t) (-log t) dt ~ sum w_i phi(t_i)``.

    Exact for polynomials of degree < 2 q.  Built by the discretised Stieltjes procedure: the weight is
    discretised by Gauss-Legendre rules on dyadic intervals [2^-(k+1), 2^-k] (on each of which -log t is
    smooth), the three-term recurrence of the orthogonal polynomials is computed from that discrete measure,
    and the nodes and weights follow from the Jacobi matrix (Golub-Welsch).
    """
    xs, ws = np.polynomial.legendre.leggauss(40)
    lo = 2.0 ** -np.arange(1, 80)
    hi = 2.0 * lo
    t = (lo[:, None] + 0.5 * (xs[None, :] + 1.0) * (hi - lo)[:, None]).ravel()
    mw = (0.5 * ws[None, :] * (hi - lo)[:, None]).ravel() * -np.log(t)
    a = np.zeros(q)
    b = np.zeros(q)
    p_prev = np.zeros_like(t)
    p_cur = np.ones_like(t)
    norm_prev = 1.0
    for k in range(q):
        norm = np.sum(mw * p_cur * p_cur)
        a[k] = np.sum(mw * t * p_cur * p_cur) / norm
        b[k] = norm / norm_prev if k > 0 else norm
        p_next = (t - a[k]) * p_cur - (b[k] if k > 0 else 0.0) * p_prev
        p_prev, p_cur, norm_prev = p_cur, p_next, norm
    J = np.diag(a) + np.diag(np.sqrt(b[1:]), 1) + np.diag(np.sqrt(b[1:]), -1)
    nodes, vecs = np.linalg.eigh(J)
    return nodes, b[0] * vecs[0] ** 2


def _graded_pieces(tstar: np.ndarray, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """Sub-intervals of [0, 1] graded geometrically (ratio 1/2) towards tstar on both sides.

    Returns lower and upper ends, each (P, 2 (levels + 1)); zero-length pieces occur when tstar is an end.
    """
    frac = np.append(0.5 ** np.arange(levels + 1), 0.0)  # 1, 1/2, ..., 2^-levels, 0
    right = tstar[:, None] + (1.0 - tstar)[:, None] * frac[None, :]  # decreasing towards tstar
    left = tstar[:, None] - tstar[:, None] * frac[None, :]  # increasing towards tstar
    lo = np.concatenate([right[:, 1:], left[:, :-1]], axis=1)
    hi = np.concatenate([right[:, :-1], left[:, 1:]], axis=1)
    return lo, hi


# ------------------------------------------------------------------------------------------- the solver
class LaplaceBEM:
    """Collocation BEM for ``Laplace h = 0`` in the domain bounded by ``rho``, ``h = f`` on the boundary.

    Parameters
    ----------
    boundary : :class:`PeriodicSpline` rho(u) with values in R^2, counter-clockwise.  Breakpoints of
        multiplicity >= degree are corners (rho may have a kink there).
    dirichlet : :class:`PeriodicSpline` f(u) (any number of components) over the same space as ``boundary``.
    flux_space : "discontinuous" (default: g may jump at corners) or "C0" (g continuous, corners collocated
        with alpha = interior angle / (2 pi)).
    quad_order : Gauss points per panel (default max(6, p + 4)).
    near_factor : a point closer than ``near_factor`` panel lengths to a panel gets the graded quadrature.

    After construction ``solve()`` has been run: ``flux(u)`` gives g = dh/dn at boundary parameters and
    ``evaluate(points)`` the representation formula (7) at interior points.  Use :meth:`from_functions` to
    build the splines from callables.
    """

    def __init__(self, boundary: PeriodicSpline, dirichlet: PeriodicSpline, *, flux_space: str = "discontinuous",
                 quad_order: int | None = None, near_factor: float = 1.5,
                 near_method: str = "interp") -> None:
        space = boundary.space
        if dirichlet.space is not space and not (
                np.array_equal(dirichlet.space.breaks, space.breaks)
                and np.array_equal(dirichlet.space.multiplicities, space.multiplicities)
                and dirichlet.space.degree == space.degree):
            raise SpaceError("boundary and Dirichlet data must be splines over the same periodic space")
        if boundary.coefficients.shape[1] != 2:
            raise BoundaryError("the boundary spline must have values in R^2 (coefficients of shape (n, 2))")
        if flux_space not in ("discontinuous", "C0"):
            raise ParameterizationError(f"flux_space must be 'discontinuous' or 'C0', got {flux_space!r}")
        p = space.degree
        self.degree = p
        self.flux_space_kind = flux_space
        self.near_factor = float(near_factor)
        if near_method not in ("interp", "graded"):
            raise ParameterizationError(f"near_method must be 'interp' or 'graded', got {near_method!r}")
        self.near_method = near_method
        self.quad_order = int(quad_order or max(6, p + 4))
        self.corners = _space_corners(space)
        # ---- internal scaling (bounding-box diagonal 1)
        uu = space.a[:, None] + np.linspace(0, 1, 9)[None, :] * space.h[:, None]
        pts = boundary(uu.ravel())
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self._x0 = 0.5 * (lo + hi)
        self._scale = 1.0 / float(np.hypot(*(hi - lo)))
        self.boundary = boundary
        self.dirichlet = dirichlet
        self.space_f = space
        rho_s = PeriodicSpline(space, (boundary.coefficients - self._x0) * self._scale)
        self._rho = rho_s
        self._area_check(rho_s)
        mult_g = space.multiplicities.copy()
        if flux_space == "discontinuous":
            mult_g[np.isin(space.breaks, self.corners)] = p + 1
        self.space_g = PeriodicSplineSpace(space.breaks, p, mult_g)
        self._setup_quadrature()
        self._setup_collocation()
        self.solve()

    # ------------------------------------------------------------------ construction from callables
    @classmethod
    def from_functions(cls, rho: Callable[[np.ndarray], np.ndarray], f: Callable[[np.ndarray], np.ndarray],
                       corners: Sequence[float] = (), elements: int = 64, degree: int = 2,
                       **kwargs) -> "LaplaceBEM":
        """Fit rho and f (callables of u in [0, 1), 1-periodic) by least squares in a periodic spline space.

        The space has ``elements`` panels, distributed over the arcs between consecutive ``corners``
        (parameters) in proportion to their parameter length, uniform on each arc; corner knots have
        multiplicity ``degree`` and the fits interpolate rho and f there.
        """
        space = periodic_space(corners, elements, degree)
        q = 2 * (degree + 1)
        tq, _ = gauss_rule01(q)
        u = (space.a[:, None] + tq[None, :] * space.h[:, None]).ravel()
        fixed_r, fixed_f = _corner_fix(space, lambda c: np.asarray(rho(c), float), lambda c: np.asarray(f(c), float))
        R = fit_periodic(space, u, np.asarray(rho(u), float), fixed_r)
        F = fit_periodic(space, u, np.asarray(f(u), float).reshape(u.size, -1), fixed_f)
        return cls(R, F, **kwargs)

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _area_check(rho: PeriodicSpline) -> None:
        tq, wq = gauss_rule01(8)
        sp_ = rho.space
        u = (sp_.a[:, None] + tq[None, :] * sp_.h[:, None]).ravel()
        w = (wq[None, :] * sp_.h[:, None]).ravel()
        x, d = rho(u), rho(u, 1)
        area = 0.5 * np.sum(w * (x[:, 0] * d[:, 1] - x[:, 1] * d[:, 0]))
        if not area > 1e-8:
            raise BoundaryError("the boundary curve must be counter-clockwise and enclose a positive area "
                                f"(signed area {area:.3g} after scaling); reverse the point order")

    def _setup_quadrature(self) -> None:
        sg, sf, P = self.space_g, self.space_f, self._rho.poly
        tq, wq = gauss_rule01(self.quad_order)
        E, Q = sf.num_panels, tq.size
        t = np.broadcast_to(tq, (E, Q))
        e = np.broadcast_to(np.arange(E)[:, None], (E, Q))
        self._tq = tq
        self._xq = eval_poly(P[e], t)  # (E, Q, 2)
        d = eval_poly(P[e], t, sf.h[e], 1)
        speed = np.hypot(d[..., 0], d[..., 1])
        if np.any(speed < 1e-12):
            raise BoundaryError("the boundary spline has a vanishing derivative (a cusp or repeated points); "
                                "remove duplicate boundary points")
        self._nq = np.stack([d[..., 1], -d[..., 0]], axis=-1) / speed[..., None]
        self._jw = speed * sf.h[:, None] * wq[None, :]  # arc-length weights
        self._panel_len = self._jw.sum(axis=1)
        ends = np.stack([eval_poly(P, np.zeros(E)), eval_poly(P, np.ones(E))], axis=1)  # (E, 2, 2)
        self._pc = 0.5 * (ends[:, 0] + ends[:, 1])
        self._pr = np.max(np.hypot(*(np.concatenate([self._xq, ends], axis=1) - self._pc[:, None]).transpose(2, 0, 1)),
                          axis=1)
        self._Bg = sg.local_basis(e, t)  # (E, Q, p+1)
        self._Bf = sf.local_basis(e, t)
        rows = np.repeat(np.arange(E * Q), sf.degree + 1)
        self._Sg = sp.csc_matrix(((self._Bg * self._jw[..., None]).ravel(), (rows, np.repeat(sg.idx, Q, axis=0).ravel())),
                                 shape=(E * Q, sg.num_functions))
        self._Sf = sp.csc_matrix(((self._Bf * self._jw[..., None]).ravel(), (rows, np.repeat(sf.idx, Q, axis=0).ravel())),
                                 shape=(E * Q, sf.num_functions))

    def _setup_collocation(self) -> None:
        sg, p = self.space_g, self.degree
        v = sg.greville()
        if self.flux_space_kind == "discontinuous":
            T = sg._ext
            j = np.arange(sg.num_functions)
            for c in self.corners:
                at = np.isclose(sg.wrap(v - c + 0.5) - 0.5, 0.0, atol=1e-13)
                if not np.any(at):
                    continue
                ends_here = np.isclose(sg.wrap(T[j + p + 1] - c + 0.5) - 0.5, 0.0, atol=1e-13)
                e_c, _ = sg.locate(np.array([c]))
                h_right = sg.h[e_c[0]]
                h_left = sg.h[(e_c[0] - 1) % sg.num_panels]
                v = np.where(at & ends_here, c - h_left / (2 * p), np.where(at, c + h_right / (2 * p), v))
        v = sg.wrap(v)
        # snap points that are breakpoints up to round-off onto them (so the self panels are found exactly)
        brk = np.append(sg.breaks, sg.breaks[0] + 1.0)
        j = np.clip(np.searchsorted(brk, v), 1, brk.size - 1)
        near_lo = np.abs(v - brk[j - 1]) < 1e-11
        near_hi = np.abs(v - brk[j]) < 1e-11
        v = sg.wrap(np.where(near_lo, brk[j - 1], np.where(near_hi, brk[j], v)))
        self.collocation = v
        # alpha = interior angle / (2 pi) from the one-sided tangents of rho (1/2 where rho is C1)
        left, right = self._rho.one_sided(v, 1)
        turn = np.arctan2(left[:, 0] * right[:, 1] - left[:, 1] * right[:, 0], np.sum(left * right, axis=1))
        alpha = (np.pi - turn) / _TWO_PI
        if self.corners.size:
            l_c, r_c = self._rho.one_sided(self.corners, 1)
            turn_c = np.arctan2(l_c[:, 0] * r_c[:, 1] - l_c[:, 1] * r_c[:, 0], np.sum(l_c * r_c, axis=1))
            self.corner_angles = np.pi - turn_c
        else:
            self.corner_angles = np.zeros(0)
        self.alpha = alpha

    # ------------------------------------------------------------------ kernel integrals on single panels
    def _self_integrals(self, e: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integrals over panel e of G N_a^g ds and dG/dn N_a^f ds for y = rho(ts) on the panel (singular)."""
        sf, p = self.space_f, self.degree
        P = self._rho.poly[e]  # (K, p+1, 2)
        h = sf.h[e]
        tq, wq = gauss_rule01(self.quad_order)
        tl, wl = log_gauss_rule(self.quad_order)
        SG = np.zeros((e.size, p + 1))
        SD = np.zeros((e.size, p + 1))
        for sign in (1.0, -1.0):
            s = 1.0 - ts if sign > 0 else ts  # side length in t
            for nodes, kind in ((tq, "reg"), (tl, "log")):
                t = ts[:, None] + sign * s[:, None] * nodes[None, :]
                W = self._factored_diff(P, t, ts)  # (K, M, 2): (rho(t) - rho(ts)) / (t - ts)
                d = eval_poly(P[:, None], t, h[:, None], 1)
                speed = np.hypot(d[..., 0], d[..., 1])
                Ng = self.space_g.local_basis(np.broadcast_to(e[:, None], t.shape), t)
                if kind == "reg":
                    Nf = sf.local_basis(np.broadcast_to(e[:, None], t.shape), t)
                    wgt = (s * h)[:, None] * wq[None, :] * speed  # ds
                    absW = np.hypot(W[..., 0], W[..., 1])
                    with np.errstate(divide="ignore"):
                        logs = np.where(s[:, None] > 0, np.log(np.maximum(s, 1e-300))[:, None], 0.0)
                    # G = -(1/2pi)[log(|W|/h) + log h + log(s tau)] ; log(s tau) part: log s here, log tau below
                    g_reg = -(np.log(absW) + logs) / _TWO_PI
                    SG += np.einsum("km,kma->ka", g_reg * wgt, Ng)
                    n = np.stack([d[..., 1], -d[..., 0]], axis=-1) / speed[..., None]
                    s_safe = np.where(s > 0, s, 1.0)
                    dgdn = -np.sum(W * n, axis=-1) / (sign * s_safe[:, None] * nodes[None, :] * absW ** 2) / _TWO_PI
                    SD += np.einsum("km,kma->ka", dgdn * wgt, Nf)
                else:
                    wgt = (s * h)[:, None] * wl[None, :] * speed
                    SG += np.einsum("km,kma->ka", (wgt / _TWO_PI), Ng)  # -(1/2pi) log tau, weight -log tau
        return SG, SD

    @staticmethod
    def _factored_diff(P: np.ndarray, t: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """(rho(t) - rho(ts)) / (t - ts) from the power form: sum_m P_m sum_{j<m} t^j ts^(m-1-j)."""
        p = P.shape[-2] - 1
        out = np.zeros(t.shape + (P.shape[-1],))
        tsb = ts[:, None]
        for m in range(1, p + 1):
            q = sum(t ** j * tsb ** (m - 1 - j) for j in range(m))
            out += q[..., None] * P[:, None, m, :]
        return out

    def _near_integrals(self, y: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integrals over panel e of G N^g ds and dG/dn N^f ds for points y near (not on) the panel.

        Graded subdivision towards the nearest point: pieces of ratio 1/2 down to half the distance.
        """
        sf, p = self.space_f, self.degree
        P = self._rho.poly[e]
        h = sf.h[e]
        ts = self._nearest_t(y, e)
        foot = eval_poly(P, ts)
        dist = np.maximum(np.hypot(*(y - foot).T), 1e-300)
        L = self._panel_len[e]
        levels = np.clip(np.ceil(np.log2(2.0 * L / dist)), 0, 60).astype(int)
        SG = np.zeros((e.size, p + 1))
        SD = np.zeros((e.size, p + 1))
        tq, wq = gauss_rule01(self.quad_order)
        for K in np.unique(levels):
            sel = np.nonzero(levels == K)[0]
            lo, hi = _graded_pieces(ts[sel], int(K))  # (S, R)
            t = (lo[..., None] + (hi - lo)[..., None] * tq).reshape(sel.size, -1)
            w = ((hi - lo)[..., None] * wq).reshape(sel.size, -1)
            Pe = P[sel][:, None]
            x = eval_poly(Pe, t)
            d = eval_poly(Pe, t, h[sel][:, None], 1)
            speed = np.hypot(d[..., 0], d[..., 1])
            diff = x - y[sel][:, None, :]
            r2 = np.maximum(np.sum(diff * diff, axis=-1), 1e-300)
            ds = w * h[sel][:, None] * speed
            es = np.broadcast_to(e[sel][:, None], t.shape)
            G = -np.log(r2) / (2 * _TWO_PI)
            dn = -(diff[..., 0] * d[..., 1] - diff[..., 1] * d[..., 0]) / speed / r2 / _TWO_PI
            SG[sel] = np.einsum("km,kma->ka", G * ds, self.space_g.local_basis(es, t))
            SD[sel] = np.einsum("km,kma->ka", dn * ds, sf.local_basis(es, t))
        return SG, SD

    def _nearest_t(self, y: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Local parameter of the point of panel e nearest to y (sampling + clamped Newton steps)."""
        P = self._rho.poly[e]
        cand = np.linspace(0.0, 1.0, 17)
        x = eval_poly(P[:, None], np.broadcast_to(cand, (e.size, cand.size)))
        t = cand[np.argmin(np.sum((x - y[:, None]) ** 2, axis=-1), axis=1)]
        for _ in range(6):
            r = eval_poly(P, t) - y
            d1 = eval_poly(P, t, 1.0, 1)
            d2 = eval_poly(P, t, 1.0, 2)
            f1 = np.sum(r * d1, axis=-1)
            f2 = np.sum(d1 * d1, axis=-1) + np.sum(r * d2, axis=-1)
            t = np.clip(t - f1 / np.where(f2 > 0, f2, np.inf), 0.0, 1.0)
        return t

    # ------------------------------------------------------------------ assembly and solve
    def _colloc_self_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e, t = self.space_f.locate(self.collocation)
        k = np.arange(e.size)
        at_start = t < 1e-12
        ks = np.concatenate([k, k[at_start]])
        es = np.concatenate([e, (e[at_start] - 1) % self.space_f.num_panels])
        ts = np.concatenate([t, np.ones(at_start.sum())])
        return ks, es, ts

    def assemble(self) -> tuple[np.ndarray, np.ndarray]:
        """Collocation matrices: A (single layer on the flux space) and D (double layer on the data space)."""
        sg, sf = self.space_g, self.space_f
        v = self.collocation
        Y = self._rho(v)
        n = v.size
        E, Q = self._jw.shape
        A = np.zeros((n, sg.num_functions))
        D = np.zeros((n, sf.num_functions))
        ks, es, ts = self._colloc_self_pairs()
        self_mask = sp.coo_matrix((np.ones(ks.size), (ks, es)), shape=(n, E)).toarray() > 0
        near_k, near_e = [], []
        chunk = max(1, _CHUNK_ENTRIES // (E * Q))
        for r0 in range(0, n, chunk):
            r1 = min(n, r0 + chunk)
            G, Dn, near = self._far_kernels(Y[r0:r1], skip=self_mask[r0:r1])
            kk, ee = np.nonzero(near)
            near_k.append(kk + r0)
            near_e.append(ee)
            A[r0:r1] = (self._Sg.T @ G.reshape(r1 - r0, -1).T).T
            D[r0:r1] = (self._Sf.T @ Dn.reshape(r1 - r0, -1).T).T
        SG, SD = self._self_integrals(es, ts)
        np.add.at(A, (ks[:, None], sg.idx[es]), SG)
        np.add.at(D, (ks[:, None], sf.idx[es]), SD)
        nk, ne = np.concatenate(near_k), np.concatenate(near_e)
        if nk.size:
            SG, SD = self._near_integrals(Y[nk], ne)
            np.add.at(A, (nk[:, None], sg.idx[ne]), SG)
            np.add.at(D, (nk[:, None], sf.idx[ne]), SD)
        return A, D

    def _far_kernels(self, Y: np.ndarray, skip: np.ndarray | None = None):
        """Kernels at all quadrature points for the points Y: G, dG/dn (m, E, Q), zeroed on near/skipped panels."""
        dx = self._xq[None, :, :, 0] - Y[:, None, None, 0]
        dy = self._xq[None, :, :, 1] - Y[:, None, None, 1]
        r2 = dx * dx + dy * dy
        # near: within near_factor panel lengths of the panel, tested conservatively with the panel's
        # enclosing disk (cheaper than a minimum over the quadrature points)
        cd = np.hypot(self._pc[None, :, 0] - Y[:, None, 0], self._pc[None, :, 1] - Y[:, None, 1])
        near = cd < self._pr[None, :] + self.near_factor * self._panel_len[None, :]
        if skip is not None:
            near &= ~skip
            drop = near | skip
        else:
            drop = near
        r2[drop] = 1.0
        G = np.log(r2)
        G *= -1.0 / (2 * _TWO_PI)
        Dn = (dx * self._nq[None, ..., 0] + dy * self._nq[None, ..., 1])
        Dn /= r2
        Dn *= -1.0 / _TWO_PI
        G[drop] = 0.0
        Dn[drop] = 0.0
        return G, Dn, near

    def solve(self) -> None:
        """Assemble eq. (10), ``A c = alpha f(v) + D d_f``, and solve both right-hand sides with one LU."""
        A, D = self.assemble()
        fv = self.dirichlet(self.collocation)
        B = self.alpha[:, None] * fv + D @ self.dirichlet.coefficients
        try:
            lu = sla.lu_factor(A, check_finite=True)
        except ValueError as exc:
            raise ParameterizationError("BEM matrix contains non-finite entries; the boundary spline is "
                                        "degenerate (check for repeated or crossing points)") from exc
        c = sla.lu_solve(lu, B, check_finite=False)
        if not np.all(np.isfinite(c)):
            raise ParameterizationError("BEM system is singular; refine the boundary or check the input curve")
        self.A, self.B = A, B
        self.flux_coefficients = c  # flux of the scaled problem
        self._g = PeriodicSpline(self.space_g, c)
        self._tree = None
        self._ho_a = None
        self._gq = np.einsum("eqa,ead->eqd", self._Bg, c[self.space_g.idx]) * self._jw[..., None]
        self._fq = np.einsum("eqa,ead->eqd", self._Bf, self.dirichlet.coefficients[self.space_f.idx]) \
            * self._jw[..., None]

    @property
    def num_unknowns(self) -> int:
        """Number of flux coefficients n (size of the dense system)."""
        return self.space_g.num_functions

    def flux(self, u: np.ndarray) -> np.ndarray:
        """The flux g(u) = dh/dn(rho(u)) (outward normal) at parameters u: (m, components)."""
        return self._g(u) * self._scale

    # ------------------------------------------------------------------ representation formula
    def evaluate(self, points: np.ndarray, method: str = "auto") -> np.ndarray:
        """h at interior points by the representation formula (7) with alpha = 1: (m, components).

        Panels within ``near_factor`` panel lengths of a point use the graded (nearly singular) rule, all
        others the panel Gauss rule.  ``method="direct"`` sums over all quadrature points (chunked over
        points, O(m n)); ``method="tree"`` groups far panels in a binary tree of contiguous panel ranges with
        Laurent expansions of the complex kernels (``log(y - z)`` and ``1 / (z - y)``), O(m log n);
        ``"auto"`` takes the tree when m n is large.  Points outside the domain give meaningless values;
        points exactly on the boundary are not supported.
        """
        Y = (np.asarray(points, float).reshape(-1, 2) - self._x0) * self._scale
        E, Q = self._jw.shape
        if method == "auto":
            method = "tree" if Y.shape[0] * E * Q > 4 * _CHUNK_ENTRIES and E >= 16 else "direct"
        if method == "direct":
            return self._evaluate_direct(Y)
        if method == "tree":
            return self._evaluate_tree(Y)
        raise ParameterizationError(f"method must be 'auto', 'direct' or 'tree', got {method!r}")

    def _evaluate_direct(self, Y: np.ndarray) -> np.ndarray:
        m = Y.shape[0]
        E, Q = self._jw.shape
        ncomp = self._gq.shape[-1]
        out = np.zeros((m, ncomp))
        gq = self._gq.reshape(E * Q, ncomp)
        fq = self._fq.reshape(E * Q, ncomp)
        chunk = max(1, _CHUNK_ENTRIES // (E * Q))
        for r0 in range(0, m, chunk):
            r1 = min(m, r0 + chunk)
            G, Dn, near = self._far_kernels(Y[r0:r1])
            out[r0:r1] = G.reshape(r1 - r0, -1) @ gq - Dn.reshape(r1 - r0, -1) @ fq
            kk, ee = np.nonzero(near)
            if kk.size:
                out += self._near_contrib(Y[r0:r1][kk], ee, r0 + kk, m)
        return out

    def _near_contrib(self, y: np.ndarray, e: np.ndarray, target: np.ndarray, m: int) -> np.ndarray:
        """Nearly singular contributions of panels e to h at points y, summed per target index.

        ``near_method="interp"`` (default): :meth:`_near_values` (complex-polynomial product rule);
        ``"graded"``: the graded subdivision of :meth:`_near_integrals` (slower; kept as a reference).
        """
        if self.near_method == "graded":
            SG, SD = self._near_integrals(y, e)
            cg = self.flux_coefficients[self.space_g.idx[e]]
            cf = self.dirichlet.coefficients[self.space_f.idx[e]]
            val = np.einsum("ka,kad->kd", SG, cg) - np.einsum("ka,kad->kd", SD, cf)
        else:
            val = np.zeros((e.size, self._gq.shape[-1]))
            step = max(1, _CHUNK_ENTRIES // (4 * _HO_NODES))
            for s0 in range(0, e.size, step):
                val[s0:s0 + step] = self._near_values(y[s0:s0 + step], e[s0:s0 + step])
        return np.stack([np.bincount(target, weights=val[:, d], minlength=m) for d in range(val.shape[1])], axis=1)

    # ---- nearly singular evaluation by complex polynomial interpolation (Helsing & Ojala 2008)
    def _setup_near(self) -> None:
        """Per panel: N Gauss nodes, the panel in the scaled complex variable w = (z - c) / hl (the ends at
        -1, 1), and the monomial coefficients (in w) of f and of g conj(tau) interpolated at the nodes."""
        N = _HO_NODES
        sg, sf, P = self.space_g, self.space_f, self._rho.poly
        E = sf.num_panels
        tn, wn = gauss_rule01(N)
        e = np.broadcast_to(np.arange(E)[:, None], (E, N))
        t = np.broadcast_to(tn, (E, N))
        x = eval_poly(P[e], t)
        d = eval_poly(P[e], t, sf.h[e], 1)
        z = x[..., 0] + 1j * x[..., 1]
        dz = d[..., 0] + 1j * d[..., 1]
        speed = np.abs(dz)
        zs = eval_poly(P, np.zeros(E))
        ze = eval_poly(P, np.ones(E))
        zs, ze = zs[:, 0] + 1j * zs[:, 1], ze[:, 0] + 1j * ze[:, 1]
        c, hl = 0.5 * (zs + ze), 0.5 * (ze - zs)
        w = (z - c[:, None]) / hl[:, None]
        V = w[..., None] ** np.arange(N)  # (E, N, N)
        Vinv = np.linalg.inv(V)
        fv = np.einsum("eqa,ead->eqd", sf.local_basis(e, t), self.dirichlet.coefficients[sf.idx])
        gv = np.einsum("eqa,ead->eqd", sg.local_basis(e, t), self.flux_coefficients[sg.idx])
        tau_conj = np.conj(dz) / speed
        self._ho_a = np.einsum("ejq,eqd->ejd", Vinv, fv.astype(complex))  # f ~ sum_j a_j w^j
        self._ho_b = np.einsum("ejq,eqd->ejd", Vinv, gv * tau_conj[..., None])  # g ds/dz ~ sum_j b_j w^j
        self._ho_c, self._ho_hl = c, hl
        self._ho_loghl = np.log(hl)
        # power form of w(t) on each panel (for the test whether a point lies between the panel and its chord)
        Pc = (P[..., 0] + 1j * P[..., 1])  # (E, p+1) in t
        Pw = Pc / hl[:, None]
        Pw[:, 0] -= c / hl
        self._ho_pw = Pw
        self._ho_bulge = np.max(np.abs(w.imag), axis=1) * 1.5 + 1e-12
        # plain N-point Gauss rule for the near pairs that are not very near
        ds = speed * sf.h[:, None] * wn[None, :]
        self._ho_x = z
        self._ho_n = -1j * dz / speed  # outward unit normal as a complex number
        self._ho_gds = gv * ds[..., None]
        self._ho_fds = fv * ds[..., None]

    def _near_values(self, y: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Contributions to h(y) (scaled problem) of panels e at near points y: (k, components).

        Very near pairs (|w0| < :data:`_HO_RADIUS` in the panel's scaled variable) use exact integrals of the
        interpolating polynomials: with p_k = int w^k / (w - w0) dw along the panel (p_0 = the log of the end
        ratio, corrected by 2 pi i when w0 lies between the panel and its chord; p_k = w0 p_(k-1) + int w^(k-1)),
        int f dG/dn ds = -(1/2pi) Im sum a_k p_k and int g G ds = -(1/2pi) Re hl sum b_k (q_k + log(hl) m_k)
        where q_k = int w^k log(w - w0) dw follows from p_(k+1) by parts.  Others use the N-point Gauss rule.
        """
        if getattr(self, "_ho_a", None) is None:
            self._setup_near()
        N = _HO_NODES
        ncomp = self._gq.shape[-1]
        yc = y[:, 0] + 1j * y[:, 1]
        w0 = (yc - self._ho_c[e]) / self._ho_hl[e]
        out = np.zeros((e.size, ncomp))
        very = np.abs(w0) < _HO_RADIUS
        # ---- N-point Gauss for the rest
        o = np.flatnonzero(~very)
        if o.size:
            dzy = self._ho_x[e[o]] - yc[o][:, None]
            r2 = np.abs(dzy) ** 2
            G = -np.log(r2) / (2 * _TWO_PI)
            Dn = -np.real(self._ho_n[e[o]] * np.conj(dzy)) / r2 / _TWO_PI
            out[o] = np.einsum("kq,kqd->kd", G, self._ho_gds[e[o]]) - np.einsum("kq,kqd->kd", Dn, self._ho_fds[e[o]])
        v = np.flatnonzero(very)
        if v.size == 0:
            return out
        ev, w0 = e[v], w0[v]
        Ls = np.log(-1.0 - w0)
        p0 = np.log((1.0 - w0) / (-1.0 - w0))
        # between the panel and its chord? then the angle differs from the chord's by 2 pi
        cand = (np.abs(w0.real) < 1.0) & (np.abs(w0.imag) < self._ho_bulge[ev])
        if np.any(cand):
            ci = np.flatnonzero(cand)
            Pw = self._ho_pw[ev[ci]]
            p = Pw.shape[1] - 1
            t = 0.5 * (w0[ci].real + 1.0)
            for _ in range(8):
                val = np.zeros(ci.size, complex)
                der = np.zeros(ci.size, complex)
                for k in range(p, -1, -1):
                    der = der * t + val
                    val = val * t + Pw[:, k]
                dre = np.where(np.abs(der.real) > 1e-300, der.real, 1e-300)
                t = np.clip(t - (val.real - w0[ci].real) / dre, 0.0, 1.0)
            val = np.zeros(ci.size, complex)
            for k in range(p, -1, -1):
                val = val * t + Pw[:, k]
            yi, wi = w0[ci].imag, val.imag
            up = (wi > 0) & (yi >= 0) & (yi < wi)
            down = (wi < 0) & (yi < 0) & (yi > wi)
            p0[ci] += np.where(up, -2j * np.pi, np.where(down, 2j * np.pi, 0.0))
        pk = np.empty((v.size, N + 1), complex)
        pk[:, 0] = p0
        for k in range(1, N + 1):
            pk[:, k] = w0 * pk[:, k - 1] + (1.0 - (-1.0) ** k) / k
        kk = np.arange(N)
        Le = Ls + p0
        mk = (1.0 - (-1.0) ** (kk + 1)) / (kk + 1)
        qk = (Le[:, None] - ((-1.0) ** (kk + 1))[None, :] * Ls[:, None]) / (kk + 1) - pk[:, 1:] / (kk + 1)
        qk = qk + self._ho_loghl[ev][:, None] * mk[None, :]
        dbl = np.einsum("kj,kjd->kd", pk[:, :N], self._ho_a[ev])
        sgl = np.einsum("kj,kjd->kd", qk, self._ho_b[ev]) * self._ho_hl[ev][:, None]
        out[v] = (-sgl.real + dbl.imag) / _TWO_PI
        return out

    # ---- tree code
    _TREE_TERMS = 24
    _TREE_THETA = 0.45
    _TREE_LEAF = 4

    def _build_tree(self) -> None:
        E, Q = self._jw.shape
        P = self._TREE_TERMS
        z = self._xq[..., 0] + 1j * self._xq[..., 1]  # (E, Q)
        tau = (-self._nq[..., 1] + 1j * self._nq[..., 0])  # unit tangent (n = -i tau)
        q = self._gq  # (E, Q, d) real charges g ds
        mu = self._fq * tau[..., None]  # f ds tau
        depth = max(0, int(np.floor(np.log2(E / self._TREE_LEAF))))
        levels = []
        for lev in range(depth + 1):
            b = np.round(np.linspace(0, E, 2 ** lev + 1)).astype(int)
            lo, hi = b[:-1], b[1:]
            # per-node sums via cumulative sums over panels
            zc = np.add.reduceat(z.sum(axis=1), lo) / ((hi - lo) * Q)
            owner = np.repeat(np.arange(lo.size), hi - lo)  # node of each panel
            dz = z - zc[owner][:, None]  # (E, Q)
            R = np.zeros(lo.size)
            np.maximum.at(R, owner, np.abs(dz).max(axis=1))
            C = np.zeros((lo.size, P + 1, q.shape[-1]), complex)
            pw = np.ones_like(dz)
            for k in range(1, P + 1):
                # b_k uses (z - c)^(k-1), a_k uses (z - c)^k / k
                bk = np.einsum("eq,eqd->ed", pw, mu)
                pw = pw * dz
                ak = np.einsum("eq,eqd->ed", pw, q) / k
                C[:, k] = np.add.reduceat(ak + 1j * bk, lo, axis=0)
            C[:, 0] = np.add.reduceat(q.sum(axis=1), lo, axis=0)
            levels.append((lo, hi, zc, R, C))  # C: (nodes, P + 1, d)
        self._tree = levels

    def _evaluate_tree(self, Y: np.ndarray) -> np.ndarray:
        if getattr(self, "_tree", None) is None:
            self._build_tree()
        m = Y.shape[0]
        ncomp = self._gq.shape[-1]
        out = np.zeros((m, ncomp))
        y = Y[:, 0] + 1j * Y[:, 1]
        pi = np.arange(m)
        node = np.zeros(m, int)
        P = self._TREE_TERMS
        for lev, (lo, hi, zc, R, C) in enumerate(self._tree):
            if pi.size == 0:
                break
            diff = y[pi] - zc[node]
            ok = np.abs(diff) * self._TREE_THETA > R[node]
            if np.any(ok):
                # group the accepted (point, node) pairs by node: Horner with the node's constant coefficients
                order = np.argsort(node[ok], kind="stable")
                pa, na, da = pi[ok][order], node[ok][order], diff[ok][order]
                w = 1.0 / da
                val = np.empty((pa.size, ncomp))
                starts = np.flatnonzero(np.r_[True, na[1:] != na[:-1]])
                ends = np.r_[starts[1:], na.size]
                for a, b in zip(starts, ends):
                    Cn = C[na[a]]  # (P + 1, d)
                    wb = w[a:b, None]
                    S = Cn[P] * wb
                    for k in range(P - 1, 0, -1):
                        S += Cn[k]
                        S *= wb
                    val[a:b] = (-np.log(np.abs(da[a:b]))[:, None] * Cn[0].real + S.real) / _TWO_PI
                for d in range(ncomp):
                    out[:, d] += np.bincount(pa, weights=val[:, d], minlength=m)
            pi, node = pi[~ok], node[~ok]
            if lev + 1 < len(self._tree):
                pi = np.repeat(pi, 2)
                node = 2 * np.repeat(node, 2) + np.tile([0, 1], node.size)
        if pi.size:
            lo, hi = self._tree[-1][0], self._tree[-1][1]
            cnt = hi[node] - lo[node]
            pp = np.repeat(pi, cnt)
            ee = np.repeat(lo[node] - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())
            out += self._direct_pairs(Y, pp, ee, m)
        return out

    def _direct_pairs(self, Y: np.ndarray, pp: np.ndarray, ee: np.ndarray, m: int) -> np.ndarray:
        """Contributions of single panels ee to points pp (Gauss rule, or graded rule when near)."""
        ncomp = self._gq.shape[-1]
        out = np.zeros((m, ncomp))
        step = max(1, _CHUNK_ENTRIES // self._jw.shape[1])
        for s0 in range(0, pp.size, step):
            p_, e_ = pp[s0:s0 + step], ee[s0:s0 + step]
            dx = self._xq[e_, :, 0] - Y[p_, 0][:, None]
            dy = self._xq[e_, :, 1] - Y[p_, 1][:, None]
            r2 = dx * dx + dy * dy
            near = r2.min(axis=1) < (self.near_factor * self._panel_len[e_]) ** 2
            r2[near] = 1.0
            G = -np.log(r2) / (2 * _TWO_PI)
            Dn = -(dx * self._nq[e_, :, 0] + dy * self._nq[e_, :, 1]) / r2 / _TWO_PI
            val = np.einsum("kq,kqd->kd", G, self._gq[e_]) - np.einsum("kq,kqd->kd", Dn, self._fq[e_])
            val[near] = 0.0
            for d in range(ncomp):
                out[:, d] += np.bincount(p_, weights=val[:, d], minlength=m)
            if np.any(near):
                out += self._near_contrib(Y[p_[near]], e_[near], p_[near], m)
        return out


# ---------------------------------------------------------------------------------------------- helpers
def periodic_space(corners: Sequence[float], elements: int, degree: int,
                   weights: Sequence[float] | None = None) -> PeriodicSplineSpace:
    """Periodic space with ``elements`` panels; corners (parameters) get multiplicity ``degree``.

    Panels are spread over the arcs between consecutive corners in proportion to ``weights`` (default the
    parameter lengths of the arcs), uniformly in the parameter on each arc.
    """
    elements = int(elements)
    c = np.sort(np.mod(np.asarray(corners, float).ravel(), 1.0))
    if c.size and np.any(np.diff(np.append(c, c[0] + 1.0)) <= 0):
        raise BoundaryError("corner parameters must be distinct")
    if c.size == 0:
        if elements < degree + 1:
            raise BoundaryError(f"need at least {degree + 1} elements for degree {degree}")
        return PeriodicSplineSpace(np.arange(elements) / elements, degree)
    arcs = np.diff(np.append(c, c[0] + 1.0))
    wts = arcs if weights is None else np.asarray(weights, float)
    counts = np.maximum(1, np.round(elements * wts / wts.sum()).astype(int))
    br, mu = [], []
    for ci, ai, ni in zip(c, arcs, counts):
        br.append(ci + ai * np.arange(ni) / ni)
        m = np.ones(ni, int)
        m[0] = degree
        mu.append(m)
    br, mu = np.concatenate(br), np.concatenate(mu)
    space = PeriodicSplineSpace(br, degree, mu)
    space.corners = c
    return space


def _space_corners(space: PeriodicSplineSpace) -> np.ndarray:
    """Corner parameters of a space: its ``corners`` attribute, else the breakpoints of multiplicity >= p
    (for p = 1 every breakpoint is C0, so corners must be given explicitly)."""
    c = getattr(space, "corners", None)
    if c is not None:
        return np.asarray(c, float)
    if space.degree == 1:
        return np.zeros(0)
    return space.breaks[space.multiplicities >= space.degree]


def _corner_fix(space: PeriodicSplineSpace, rho_c: Callable, f_c: Callable) -> tuple[dict, dict]:
    """Coefficients fixed at corners: the one B-spline that is 1 at a C0 knot takes the corner value."""
    corners = _space_corners(space)
    if corners.size == 0:
        return {}, {}
    M = space.design_matrix(corners).toarray()
    j = np.argmax(M, axis=1)
    R, F = np.atleast_2d(rho_c(corners)), np.asarray(f_c(corners), float).reshape(corners.size, -1)
    return ({int(jj): R[i] for i, jj in enumerate(j)}, {int(jj): F[i] for i, jj in enumerate(j)})


class HarmonicMap:
    """The harmonic map h: Omega -> [0, 1]^2 computed by :class:`LaplaceBEM` (paper section 5.2)."""

    def __init__(self, bem: LaplaceBEM, corner_parameters: np.ndarray, sample_parameters: np.ndarray) -> None:
        self.bem = bem
        self.corner_parameters = corner_parameters
        self.sample_parameters = sample_parameters

    def evaluate(self, xy: np.ndarray) -> np.ndarray:
        """h at interior points xy (m, 2) -> (m, 2) points of the unit square."""
        return self.bem.evaluate(xy)

    __call__ = evaluate

    def boundary(self, u: np.ndarray) -> np.ndarray:
        """The fitted boundary rho(u) and its image f(u) on the square: two (m, 2) arrays."""
        return self.bem.boundary(u), self.bem.dirichlet(u)


_SQUARE_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def harmonic_map(points: np.ndarray, targets: np.ndarray, corners: Sequence[int], elements: int | None = None,
                 degree: int = 2, **kwargs) -> HarmonicMap:
    """Harmonic map of the domain bounded by the CCW ring ``points`` onto [0, 1]^2 (paper section 5).

    ``points`` (n, 2) is the boundary ring without a repeated closing point, ``targets`` (n, 2) the images of
    the points on the boundary of the unit square and ``corners`` the 4 indices of the points mapped to
    (0, 0), (1, 0), (1, 1), (0, 1).  The boundary and the data are fitted by least squares at chord-length
    parameters (u = 0 at the first corner) in a periodic spline space of ``degree`` with ``elements`` panels
    (default ``clip(n // 2, 16, 1000)``), interpolating at the corners.  Extra keyword arguments go to
    :class:`LaplaceBEM`.
    """
    X = np.asarray(points, float)
    Tg = np.asarray(targets, float)
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 8:
        raise BoundaryError(f"boundary points must be an (n, 2) array with n >= 8, got shape {X.shape}")
    if Tg.shape != X.shape:
        raise BoundaryError(f"targets must have the shape of points {X.shape}, got {Tg.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Tg))):
        raise BoundaryError("boundary points and targets must be finite")
    n = X.shape[0]
    seg = np.hypot(*np.diff(np.vstack([X, X[:1]]), axis=0).T)
    if np.any(seg <= 1e-14 * max(seg.max(), 1e-300)):
        i = int(np.argmin(seg))
        raise BoundaryError(f"boundary points {i} and {(i + 1) % n} coincide; remove repeated points "
                            "(the ring must not repeat its first point at the end)")
    area = 0.5 * np.sum(X[:, 0] * np.roll(X[:, 1], -1) - np.roll(X[:, 0], -1) * X[:, 1])
    if area <= 0:
        raise BoundaryError("boundary points must be ordered counter-clockwise (signed area "
                            f"{area:.3g} <= 0); reverse them")
    ci = np.asarray(corners).ravel()
    if ci.size != 4 or not np.issubdtype(ci.dtype, np.integer) or np.any(ci < 0) or np.any(ci >= n) \
            or np.unique(ci).size != 4:
        raise BoundaryError(f"corners must be 4 distinct point indices in 0..{n - 1}, got {corners!r}")
    shifted = np.mod(ci - ci[0], n)
    if np.any(np.diff(shifted) <= 0):
        raise BoundaryError("corner indices must follow the counter-clockwise order of the points "
                            "((0,0), (1,0), (1,1), (0,1))")
    if not np.allclose(Tg[ci], _SQUARE_CORNERS, atol=1e-9):
        raise BoundaryError("targets of the corners must be (0,0), (1,0), (1,1), (0,1) in this order")
    on_side = np.min(np.stack([Tg[:, 0], 1 - Tg[:, 0], Tg[:, 1], 1 - Tg[:, 1]]), axis=0)
    if np.max(np.abs(on_side)) > 1e-9 or Tg.min() < -1e-9 or Tg.max() > 1 + 1e-9:
        raise BoundaryError("targets must lie on the boundary of the unit square [0, 1]^2")
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    u = np.mod((cum[:-1] - cum[ci[0]]) / total, 1.0)
    uc = np.mod((cum[ci] - cum[ci[0]]) / total, 1.0)
    if elements is None:
        elements = int(np.clip(n // 2, 16, 1000))
    space = periodic_space(uc, elements, degree)
    e, _ = space.locate(u)
    if np.bincount(e, minlength=space.num_panels).min() < 1:
        raise BoundaryError(f"{elements} elements are too many for {n} boundary points (an element holds no "
                            "sample); pass fewer elements")
    fr, ff = _corner_fix(space, lambda c: X[ci], lambda c: Tg[ci])
    try:
        R = fit_periodic(space, u, X, fr)
        F = fit_periodic(space, u, Tg, ff)
    except SpaceError as exc:
        raise BoundaryError(str(exc)) from exc
    return HarmonicMap(LaplaceBEM(R, F, **kwargs), uc, u)


# ---------------------------------------------------------------------------------------------- exact curves
#: Tangent jumps (radians) above this at a curve knot make the knot a kink of the BEM (C0 breakpoint).
KINK_ANGLE = 1e-8


def _side_square(side: int, t: np.ndarray) -> np.ndarray:
    """Side k of [0,1]^2 at side parameter t: (t,0), (1,t), (1-t,1), (0,1-t) (thbcad.boundary's convention)."""
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.column_stack([(t, o, 1.0 - t, z)[side], (z, t, o, 1.0 - t)[side]])


def _curve_spans(curve) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints of a clamped curve on [0, 1] and the multiplicity of each interior knot."""
    bp = curve.breakpoints
    k = np.asarray(curve.knots, float)
    mult = np.array([int(np.sum(k == b)) for b in bp[1:-1]], int)
    return bp, mult


def curve_boundary_space(curves: Sequence, elements: int, degree: int = 2, grading: int = 4):
    """Periodic space and exact splines rho, f of a boundary given by four polynomial B-spline side curves.

    Side k (``curves[k]``, CCW, domain [0, 1], curve parameter t = side parameter) occupies the BEM parameters
    ``u = s_k + (s_{k+1} - s_k) t`` with s_k proportional to the cumulative arc length (s_0 = 0).  The space has
    degree P = max(degree, curve degrees) and contains every side curve exactly: its breakpoints are the
    curves' breakpoints (curve knot multiplicity m of a degree-p curve becomes P - p + m), subdivided
    uniformly in t so that there are about ``elements`` panels spread in proportion to arc length; the four
    corners and every *kink* (an interior knot where the tangent direction jumps by more than
    :data:`KINK_ANGLE`) have multiplicity P and are BEM corners (the flux may jump there, alpha = angle/2pi);
    ``grading`` extra breakpoints are placed geometrically (ratio 1/2) towards each corner and kink on both
    sides.  rho is then the least-squares fit of the curves at 2 (P + 1) Gauss points per panel, which
    reproduces them up to round-off because they lie in the space, and f(u) = the side of the unit square at
    t, which is affine in u per side (exact too).

    Returns ``(space, rho, f, corner_u, kink_u)``.
    """
    curves = list(curves)
    if len(curves) != 4:
        raise BoundaryError(f"need four side curves, got {len(curves)}")
    if any(c.is_rational for c in curves):
        raise BoundaryError("rational side curves are not represented exactly by the BEM's polynomial splines; "
                            "use the sampled boundary (harmonic_map) instead")
    curves = [c.clamped() for c in curves]
    P = max(int(degree), max(int(c.degree) for c in curves))
    tg, wg = gauss_rule01(8)
    span_len, span_bp, span_mult, kinks_t = [], [], [], []
    for c in curves:
        bp, mult = _curve_spans(c)
        a, b = bp[:-1], bp[1:]
        t = (a[:, None] + (b - a)[:, None] * tg[None, :])
        sp_ = np.linalg.norm(c.evaluate(t.ravel(), 1), axis=1).reshape(t.shape)
        span_len.append((sp_ * wg[None, :]).sum(axis=1) * (b - a))
        inner = bp[1:-1]
        if inner.size:
            # one-sided tangents: just inside the two spans meeting at the knot
            eps = 1e-9 * np.minimum(inner - bp[:-2], bp[2:] - inner)
            dl = c.evaluate(inner - eps, 1)
            dr = c.evaluate(inner + eps, 1)
            ang = np.abs(np.arctan2(dl[:, 0] * dr[:, 1] - dl[:, 1] * dr[:, 0], np.sum(dl * dr, axis=1)))
            kink = (ang > KINK_ANGLE) | (mult >= c.degree)
        else:
            kink = np.zeros(0, bool)
        span_bp.append(bp)
        span_mult.append(np.minimum(P, mult + (P - c.degree)))
        kinks_t.append(kink)
    side_len = np.array([s.sum() for s in span_len])
    total = side_len.sum()
    s_k = np.concatenate([[0.0], np.cumsum(side_len) / total])
    s_k[-1] = 1.0
    breaks, mults, corner_u, kink_u = [], [], [], []
    for k in range(4):
        bp, L = span_bp[k], span_len[k]
        width = s_k[k + 1] - s_k[k]
        n_sub = np.maximum(1, np.round(elements * L / total)).astype(int)
        special = np.concatenate([[True], kinks_t[k], [True]])  # span ends that are corners or kinks
        tb, mb = [], []
        for i in range(bp.size - 1):
            a, b = bp[i], bp[i + 1]
            pts = list(a + (b - a) * np.arange(n_sub[i]) / n_sub[i])
            mu = [P if special[i] else (span_mult[k][i - 1] if i > 0 else P)] + [1] * (n_sub[i] - 1)
            h = (b - a) / n_sub[i]
            extra = []
            if special[i] and grading > 0:
                extra += list(a + h * 0.5 ** np.arange(1, grading + 1))
            if special[i + 1] and grading > 0:
                extra += list(b - h * 0.5 ** np.arange(1, grading + 1))
            pts += extra
            mu += [1] * len(extra)
            tb.append(np.asarray(pts))
            mb.append(np.asarray(mu))
        tb, mb = np.concatenate(tb), np.concatenate(mb)
        o = np.argsort(tb)
        tb, mb = tb[o], mb[o]
        u = s_k[k] + width * tb
        breaks.append(u)
        mults.append(mb)
        corner_u.append(s_k[k])
        kink_u.extend(list(s_k[k] + width * bp[1:-1][kinks_t[k]]))
    breaks, mults = np.concatenate(breaks), np.concatenate(mults)
    space = PeriodicSplineSpace(breaks, P, mults)
    corner_u = np.asarray(corner_u)
    kink_u = np.asarray(kink_u, float)
    # snap the kinks onto the stored breakpoints (same arithmetic, but be safe)
    if kink_u.size:
        kink_u = breaks[np.argmin(np.abs(breaks[None, :] - kink_u[:, None]), axis=1)]
    space.corners = np.sort(np.concatenate([corner_u, kink_u]))

    def side_of(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.mod(u, 1.0)
        k = np.clip(np.searchsorted(s_k, w, side="right") - 1, 0, 3)
        return k, np.clip((w - s_k[k]) / (s_k[k + 1] - s_k[k]), 0.0, 1.0)

    def rho_fn(u: np.ndarray) -> np.ndarray:
        k, t = side_of(u)
        out = np.empty((u.size, 2))
        for s in range(4):
            m = k == s
            if np.any(m):
                out[m] = np.asarray(curves[s].evaluate(t[m]), float)[:, :2]
        return out

    def f_fn(u: np.ndarray) -> np.ndarray:
        k, t = side_of(u)
        out = np.empty((u.size, 2))
        for s in range(4):
            m = k == s
            out[m] = _side_square(s, t[m])
        return out

    q = 2 * (P + 1)
    tq, _ = gauss_rule01(q)
    uq = (space.a[:, None] + tq[None, :] * space.h[:, None]).ravel()
    fr, ff = _corner_fix(space, lambda c: rho_fn(c), lambda c: f_fn(c))
    # corners of the fix are all C0 breakpoints (square corners and kinks): the one B-spline equal to 1 there
    R = fit_periodic(space, uq, rho_fn(uq), fr)
    F = fit_periodic(space, uq, f_fn(uq), ff)
    space.side_breaks = s_k
    return space, R, F, corner_u, kink_u


def harmonic_map_from_curves(curves: Sequence, elements: int = 400, degree: int = 2, grading: int = 4,
                             **kwargs) -> HarmonicMap:
    """Harmonic map onto [0, 1]^2 of the domain bounded by four exact polynomial side curves (paper section 5).

    The BEM geometry and data are the curves themselves (:func:`curve_boundary_space`): no fitting error, and
    kinks inside sides are breakpoints where the flux may jump.  ``HarmonicMap.corner_parameters`` are the BEM
    parameters of the four corners; ``HarmonicMap.kink_parameters`` those of the kinks;
    ``HarmonicMap.fit_deviation`` the largest distance (relative to the diagonal) between rho and the curves
    at check points (round-off).  Extra keyword arguments go to :class:`LaplaceBEM`.
    """
    space, R, F, corner_u, kink_u = curve_boundary_space(curves, elements, degree, grading)
    hm = HarmonicMap(LaplaceBEM(R, F, **kwargs), corner_u, space.breaks)
    hm.kink_parameters = kink_u
    s_k = space.side_breaks
    uc = np.concatenate([s_k[k] + (s_k[k + 1] - s_k[k]) * np.linspace(0, 1, 257)[:-1] for k in range(4)])
    tt = np.linspace(0, 1, 257)[:-1]
    exact = np.vstack([np.asarray(c.evaluate(tt), float)[:, :2] for c in curves])
    diag = float(np.hypot(*(exact.max(axis=0) - exact.min(axis=0))))
    hm.fit_deviation = float(np.max(np.linalg.norm(R(uc) - exact, axis=1)) / diag)
    hm.side_breaks = s_k
    return hm
