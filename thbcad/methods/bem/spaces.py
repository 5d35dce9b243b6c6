"""Periodic spline spaces and the boundary and data splines of the BEM (paper section 5.3).

The boundary ``rho(u)`` and the Dirichlet data ``f(u)`` are 1-periodic splines over one space whose corner
knots have multiplicity p, so both are exact at corners and rho may have a kink there.  They come either
from a least-squares fit to samples that interpolates the corners (:func:`periodic_space`,
:func:`corner_fix`) or, for a boundary of four polynomial B-spline side curves, from a space that contains
the curves exactly (:func:`curve_boundary_space`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ...errors import BoundaryError
from ...geometry.polygon import angle_between
from ...geometry.square import side_points
from .periodic_spline import PeriodicSpline, PeriodicSplineSpace, fit_periodic
from .quadrature import gauss_rule01

__all__ = ["periodic_space", "corner_fix", "CurveBoundary", "curve_boundary_space", "KINK_ANGLE"]

#: Tangent jumps (radians) above this at a curve knot make the knot a kink of the BEM (C0 breakpoint).
KINK_ANGLE = 1e-8
#: One-sided tangents at a curve knot are taken this fraction of the shorter neighbouring span inside it.
ONE_SIDED_STEP = 1e-9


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
    return PeriodicSplineSpace(br, degree, mu, corners=c)


def corner_fix(space: PeriodicSplineSpace, rho_c: Callable, f_c: Callable) -> tuple[dict, dict]:
    """Coefficients fixed at corners: the one B-spline that is 1 at a C0 knot takes the corner value.

    ``rho_c`` and ``f_c`` give the boundary point and the data at the corner parameters; the two dicts map
    function indices to coefficients (the ``fixed`` argument of :func:`fit_periodic`).
    """
    corners = space.corner_parameters()
    if corners.size == 0:
        return {}, {}
    M = space.design_matrix(corners).toarray()
    j = np.argmax(M, axis=1)
    R, F = np.atleast_2d(rho_c(corners)), np.asarray(f_c(corners), float).reshape(corners.size, -1)
    return ({int(jj): R[i] for i, jj in enumerate(j)}, {int(jj): F[i] for i, jj in enumerate(j)})


# ---------------------------------------------------------------------------------------------- exact curves
@dataclass(frozen=True, eq=False)
class CurveBoundary:
    """The exact BEM boundary of four side curves: the space, rho and f, the BEM parameters of the four
    corners and of the kinks, and ``side_breaks`` s_0 = 0 < s_1 < s_2 < s_3 < s_4 = 1 (side k is
    [s_k, s_k+1])."""

    space: PeriodicSplineSpace
    rho: PeriodicSpline
    f: PeriodicSpline
    corner_u: np.ndarray
    kink_u: np.ndarray
    side_breaks: np.ndarray


@dataclass(frozen=True, eq=False)
class _SideSpans:
    """One side curve's knot spans: breakpoints on [0, 1], arc length of each span, the multiplicity in the
    BEM space of each interior breakpoint and which interior breakpoints are kinks."""

    breaks: np.ndarray
    lengths: np.ndarray
    mult: np.ndarray
    kinks: np.ndarray


def _curve_spans(curve, P: int) -> _SideSpans:
    """Spans of a clamped curve of degree <= P: knot multiplicity m of a degree-p curve becomes P - p + m; an
    interior knot is a kink when the tangent direction jumps by more than :data:`KINK_ANGLE` or the curve is
    only C0 there."""
    bp = curve.breakpoints
    k = np.asarray(curve.knots, float)
    mult = np.array([int(np.sum(k == b)) for b in bp[1:-1]], int)
    tg, wg = gauss_rule01(8)
    a, b = bp[:-1], bp[1:]
    t = (a[:, None] + (b - a)[:, None] * tg[None, :])
    speed = np.linalg.norm(curve.evaluate(t.ravel(), 1), axis=1).reshape(t.shape)
    inner = bp[1:-1]
    if inner.size:
        # one-sided tangents: just inside the two spans meeting at the knot
        eps = ONE_SIDED_STEP * np.minimum(inner - bp[:-2], bp[2:] - inner)
        ang = np.abs(angle_between(curve.evaluate(inner - eps, 1), curve.evaluate(inner + eps, 1)))
        kink = (ang > KINK_ANGLE) | (mult >= curve.degree)
    else:
        kink = np.zeros(0, bool)
    return _SideSpans(bp, (speed * wg[None, :]).sum(axis=1) * (b - a), np.minimum(P, mult + (P - curve.degree)),
                      kink)


def _side_breaks(sp_: _SideSpans, n_sub: np.ndarray, P: int, grading: int) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (side parameter t) and multiplicities of one side: each span subdivided uniformly into
    n_sub pieces, plus ``grading`` points graded (ratio 1/2) towards every end that is a corner or a kink."""
    bp = sp_.breaks
    special = np.concatenate([[True], sp_.kinks, [True]])  # span ends that are corners or kinks
    tb, mb = [], []
    for i in range(bp.size - 1):
        a, b = bp[i], bp[i + 1]
        pts = list(a + (b - a) * np.arange(n_sub[i]) / n_sub[i])
        mu = [P if special[i] else (sp_.mult[i - 1] if i > 0 else P)] + [1] * (n_sub[i] - 1)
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
    return tb[o], mb[o]


def _side_of(s_k: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Side index k and side parameter t of BEM parameters u."""
    w = np.mod(u, 1.0)
    k = np.clip(np.searchsorted(s_k, w, side="right") - 1, 0, 3)
    return k, np.clip((w - s_k[k]) / (s_k[k + 1] - s_k[k]), 0.0, 1.0)


def curve_boundary_space(curves: Sequence, elements: int, degree: int = 2, grading: int = 4) -> CurveBoundary:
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
    """
    curves = list(curves)
    if len(curves) != 4:
        raise BoundaryError(f"need four side curves, got {len(curves)}")
    if any(c.is_rational for c in curves):
        raise BoundaryError("rational side curves are not represented exactly by the BEM's polynomial splines; "
                            "use the sampled boundary (harmonic_map) instead")
    curves = [c.clamped() for c in curves]
    P = max(int(degree), max(int(c.degree) for c in curves))
    spans = [_curve_spans(c, P) for c in curves]
    side_len = np.array([s.lengths.sum() for s in spans])
    total = side_len.sum()
    s_k = np.concatenate([[0.0], np.cumsum(side_len) / total])
    s_k[-1] = 1.0
    breaks, mults, kink_u = [], [], []
    for k in range(4):
        width = s_k[k + 1] - s_k[k]
        n_sub = np.maximum(1, np.round(elements * spans[k].lengths / total)).astype(int)
        tb, mb = _side_breaks(spans[k], n_sub, P, grading)
        breaks.append(s_k[k] + width * tb)
        mults.append(mb)
        kink_u.extend(list(s_k[k] + width * spans[k].breaks[1:-1][spans[k].kinks]))
    breaks, mults = np.concatenate(breaks), np.concatenate(mults)
    corner_u = s_k[:4].copy()
    kink_u = np.asarray(kink_u, float)
    # snap the kinks onto the stored breakpoints (same arithmetic, but be safe)
    if kink_u.size:
        kink_u = breaks[np.argmin(np.abs(breaks[None, :] - kink_u[:, None]), axis=1)]
    space = PeriodicSplineSpace(breaks, P, mults, corners=np.sort(np.concatenate([corner_u, kink_u])))

    def rho_fn(u: np.ndarray) -> np.ndarray:
        k, t = _side_of(s_k, u)
        out = np.empty((u.size, 2))
        for s in range(4):
            m = k == s
            if np.any(m):
                out[m] = np.asarray(curves[s].evaluate(t[m]), float)[:, :2]
        return out

    def f_fn(u: np.ndarray) -> np.ndarray:
        return side_points(*_side_of(s_k, u))

    tq, _ = gauss_rule01(2 * (P + 1))
    uq = (space.a[:, None] + tq[None, :] * space.h[:, None]).ravel()
    # the corners of the fix are all C0 breakpoints (square corners and kinks): the one B-spline equal to 1 there
    fr, ff = corner_fix(space, rho_fn, f_fn)
    return CurveBoundary(space, fit_periodic(space, uq, rho_fn(uq), fr), fit_periodic(space, uq, f_fn(uq), ff),
                         corner_u, kink_u, s_k)
