"""1-periodic B-spline spaces and curves, stored panel by panel (paper section 5.3, eq. (9)).

A space is given by its breakpoints in one period ``[b0, b0 + 1)`` and a multiplicity per breakpoint; a
breakpoint of multiplicity ``degree`` makes the functions C0 there (a corner of the boundary), multiplicity
``degree + 1`` makes them discontinuous (a flux that may jump at a corner).  Every knot span ("panel") stores
the restriction of its ``degree + 1`` non-vanishing B-splines as polynomials in the local variable
``t = (u - a) / (b - a)`` in [0, 1], which gives cheap vectorised values and derivatives anywhere.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.interpolate import BSpline

from ...errors import SpaceError

__all__ = ["PeriodicSplineSpace", "PeriodicSpline", "eval_poly", "fit_periodic", "AT_BREAK"]

#: Local parameters t below this are the start of their panel (a breakpoint) for one-sided limits.
AT_BREAK = 1e-12
#: A normal-matrix diagonal entry below this times the largest one: a B-spline without samples in its support.
EMPTY_SUPPORT = 1e-12
#: An LU pivot below this times the largest one: the fit's normal matrix is singular.
SINGULAR_PIVOT = 1e-11


class PeriodicSplineSpace:
    """The 1-periodic B-splines of degree ``degree`` with the given breakpoints and multiplicities.

    Parameters
    ----------
    breaks : (E,) strictly increasing, ``breaks[-1] < breaks[0] + 1``; the period is ``[breaks[0], breaks[0] + 1)``.
    degree : polynomial degree p >= 1.
    multiplicities : (E,) ints in 1..p+1 (default 1 everywhere: C^{p-1}).
    corners : parameters of the boundary's corners, when they are not just the breakpoints of multiplicity
        >= p (see :meth:`corner_parameters`).

    Attributes
    ----------
    num_functions : n, the sum of the multiplicities.
    a, h : (E,) start and length of each panel (knot span).
    idx : (E, p+1) indices of the B-splines that do not vanish on each panel.
    coef : (E, p+1, p+1) ``N_idx[e, i](a[e] + t h[e]) = sum_m coef[e, i, m] t**m``.
    extended_knots : the knots of one period with p knots before it and p + 1 after it; the ext function j
        (knots ``extended_knots[j .. j+p+1]``) is global function j.
    """

    def __init__(self, breaks: np.ndarray, degree: int, multiplicities: np.ndarray | None = None,
                 corners: np.ndarray | None = None) -> None:
        breaks = np.asarray(breaks, dtype=float).ravel()
        p = int(degree)
        if p < 1:
            raise SpaceError(f"periodic spline degree must be >= 1, got {degree}")
        if breaks.size < 2 or np.any(np.diff(breaks) <= 0) or breaks[-1] >= breaks[0] + 1.0:
            raise SpaceError("periodic breakpoints must be strictly increasing within one period [b0, b0 + 1)")
        mult = np.ones(breaks.size, dtype=int) if multiplicities is None else np.asarray(multiplicities, int).ravel()
        if mult.shape != breaks.shape or np.any(mult < 1) or np.any(mult > p + 1):
            raise SpaceError(f"multiplicities must be one int in 1..{p + 1} per breakpoint")
        self.degree = p
        self.breaks = breaks
        self.multiplicities = mult
        self.b0 = float(breaks[0])
        self.corners = None if corners is None else np.asarray(corners, float)
        knots = np.repeat(breaks, mult)  # one period, with multiplicity
        n = knots.size
        if n < p + 1:
            raise SpaceError(f"a periodic space of degree {p} needs at least {p + 1} functions, got {n}")
        self.num_functions = n
        self.knots = knots
        # extended knot vector: p knots before the period, n in it, p + 1 after it
        reps = p // n + 2
        wide = np.concatenate([knots + s for s in range(-reps, reps + 1)])
        start = reps * n
        self.extended_knots = wide[start - p: start + n + p + 1]  # knots[0] is extended_knots[p]
        ends = np.append(breaks[1:], breaks[0] + 1.0)
        self.a = breaks.copy()
        self.h = ends - breaks
        E = breaks.size
        self.num_panels = E
        # ext span index s with T_s <= u < T_{s+1} at the panel midpoints
        mid = self.a + 0.5 * self.h
        s = np.searchsorted(self.extended_knots, mid, side="right") - 1
        ext_cols = s[:, None] + np.arange(-p, 1)[None, :]  # (E, p+1) ext basis indices
        self.idx = np.mod(ext_cols, n)
        # local polynomials from values at p+1 Chebyshev points per panel
        tn = 0.5 - 0.5 * np.cos(np.pi * (np.arange(p + 1) + 0.5) / (p + 1))
        u = (self.a[:, None] + tn[None, :] * self.h[:, None]).ravel()
        D = BSpline.design_matrix(u, self.extended_knots, p).toarray().reshape(E, p + 1, -1)
        vals = np.take_along_axis(D, np.broadcast_to(ext_cols[:, None, :], (E, p + 1, p + 1)), axis=2)
        V = np.vander(tn, p + 1, increasing=True)  # (points, powers)
        # vals[e, point, i] = sum_m coef[e, i, m] V[point, m]
        self.coef = np.linalg.solve(V[None], vals).transpose(0, 2, 1)  # (E, i, m)

    # ------------------------------------------------------------------ helpers
    def corner_parameters(self) -> np.ndarray:
        """The corners given to the constructor, else the breakpoints of multiplicity >= p (for p = 1 every
        breakpoint is C0, so corners must be given explicitly)."""
        if self.corners is not None:
            return self.corners
        if self.degree == 1:
            return np.zeros(0)
        return self.breaks[self.multiplicities >= self.degree]

    def wrap(self, u: np.ndarray) -> np.ndarray:
        """Reduce parameters into the period [b0, b0 + 1)."""
        w = self.b0 + np.mod(np.asarray(u, float) - self.b0, 1.0)
        return np.where(w >= self.b0 + 1.0, self.b0, w)

    def locate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Panel index and local parameter t in [0, 1) of each parameter."""
        w = self.wrap(u)
        e = np.clip(np.searchsorted(self.breaks, w, side="right") - 1, 0, self.num_panels - 1)
        return e, (w - self.a[e]) / self.h[e]

    def greville(self) -> np.ndarray:
        """Greville abscissae (mean of the p inner knots of each B-spline), wrapped into the period."""
        p, n = self.degree, self.num_functions
        T = self.extended_knots
        j = np.arange(n)  # ext function j (knots T[j .. j+p+1]) is global function j mod n = j
        g = np.stack([T[j + 1 + r] for r in range(p)], axis=1).mean(axis=1)
        return self.wrap(g)

    def local_basis(self, e: np.ndarray, t: np.ndarray, der: int = 0) -> np.ndarray:
        """Values (or ``der``-th u-derivatives) of the p+1 local B-splines of panel(s) e at local t: (..., p+1)."""
        e = np.asarray(e)
        t = np.asarray(t, float)
        pw = _powers(t, self.degree, der)  # (..., m)
        c = self.coef[e]  # (..., i, m)
        return np.einsum("...im,...m->...i", c, pw) / self.h[e][..., None] ** der

    def design_matrix(self, u: np.ndarray, der: int = 0) -> sp.csr_matrix:
        """Sparse (m, n) matrix of the B-splines (or derivatives) at the parameters u."""
        e, t = self.locate(np.asarray(u, float).ravel())
        vals = self.local_basis(e, t, der)
        m = e.size
        rows = np.repeat(np.arange(m), self.degree + 1)
        M = sp.coo_matrix((vals.ravel(), (rows, self.idx[e].ravel())), shape=(m, self.num_functions))
        return M.tocsr()

    def panel_polynomials(self, coefficients: np.ndarray) -> np.ndarray:
        """Per-panel power-basis coefficients (E, p+1, d) of the spline with the given (n, d) coefficients."""
        c = np.asarray(coefficients, float)
        return np.einsum("eim,eid->emd", self.coef, c[self.idx])


def _powers(t: np.ndarray, p: int, der: int = 0) -> np.ndarray:
    """(..., p+1) array of d^der/dt^der t**m, m = 0..p."""
    m = np.arange(p + 1)
    fac = np.ones(p + 1)
    for r in range(der):
        fac = fac * np.maximum(m - r, 0)
    expo = np.maximum(m - der, 0)
    return fac * np.asarray(t)[..., None] ** expo


def eval_poly(P: np.ndarray, t: np.ndarray, h: np.ndarray | float = 1.0, der: int = 0) -> np.ndarray:
    """Evaluate per-point local polynomials ``P`` (..., p+1, d) at ``t`` (...): the der-th u-derivative (..., d)."""
    p = P.shape[-2] - 1
    pw = _powers(t, p, der)
    return np.einsum("...md,...m->...d", P, pw) / np.asarray(h)[..., None] ** der


@dataclass
class PeriodicSpline:
    """A vector-valued 1-periodic spline ``sum_j coefficients[j] N_j(u)`` over a :class:`PeriodicSplineSpace`."""

    space: PeriodicSplineSpace
    coefficients: np.ndarray  # (n, d)

    def __post_init__(self) -> None:
        c = np.asarray(self.coefficients, float)
        if c.ndim == 1:
            c = c[:, None]
        if c.shape[0] != self.space.num_functions:
            raise SpaceError(f"expected {self.space.num_functions} coefficients, got {c.shape[0]}")
        self.coefficients = c
        self.poly = self.space.panel_polynomials(c)  # (E, p+1, d)

    def __call__(self, u: np.ndarray, der: int = 0) -> np.ndarray:
        """Values (m, d) of the spline (or its der-th derivative) at parameters u (m,)."""
        e, t = self.space.locate(np.asarray(u, float).ravel())
        return eval_poly(self.poly[e], t, self.space.h[e], der)

    def one_sided(self, u: np.ndarray, der: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Left and right limits of the der-th derivative at parameters u that are breakpoints."""
        e, t = self.space.locate(np.asarray(u, float).ravel())
        right = eval_poly(self.poly[e], t, self.space.h[e], der)
        at_break = t < AT_BREAK
        el = np.where(at_break, (e - 1) % self.space.num_panels, e)
        tl = np.where(at_break, 1.0, t)
        left = eval_poly(self.poly[el], tl, self.space.h[el], der)
        return left, right


def fit_periodic(space: PeriodicSplineSpace, u: np.ndarray, values: np.ndarray,
                 fixed: dict[int, np.ndarray] | None = None) -> PeriodicSpline:
    """Least-squares fit of ``values`` (m, d) at parameters ``u`` (m,) in ``space``.

    ``fixed`` maps function indices to prescribed coefficients (used to make the fit interpolate exactly at
    corners, where one B-spline alone is non-zero).  Raises :class:`SpaceError` if the remaining system is
    rank deficient (too few samples in some panel).
    """
    u = np.asarray(u, float).ravel()
    Y = np.asarray(values, float).reshape(u.size, -1)
    M = space.design_matrix(u).tocsc()
    n = space.num_functions
    c = np.zeros((n, Y.shape[1]))
    free = np.ones(n, bool)
    if fixed:
        for j, v in fixed.items():
            c[j] = v
            free[j] = False
        Y = Y - M[:, ~free] @ c[~free]
    Mf = M[:, free]
    N = (Mf.T @ Mf).tocsc()
    rhs = Mf.T @ Y
    diag = N.diagonal()
    if diag.size and np.min(diag) <= EMPTY_SUPPORT * np.max(diag):
        raise SpaceError("boundary spline fit is singular: some B-spline has no samples in its support; "
                         "use fewer elements or more boundary points")
    msg = ("boundary spline fit is singular: too few samples for the number of elements (each B-spline needs "
           "enough samples in its support); use fewer elements or more boundary points")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", spla.MatrixRankWarning)
            lu = spla.splu(N, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0)
    except (RuntimeError, spla.MatrixRankWarning) as exc:
        raise SpaceError(msg) from exc
    piv = np.abs(lu.U.diagonal())
    if piv.min() <= SINGULAR_PIVOT * piv.max():
        raise SpaceError(msg)
    sol = np.asarray(lu.solve(np.asarray(rhs))).reshape(-1, Y.shape[1])
    c[free] = sol
    return PeriodicSpline(space, c)
