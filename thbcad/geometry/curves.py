"""Planar B-spline and NURBS curves, and loops of them chained end to start.

The paper (Falini, Speh, Juttler 2015, section 1.3) takes as input a parameterization b of the domain's
boundary; :class:`BSplineCurve` is that input when it comes as curves (G+Smo files, CAD edges), and
:func:`chain_loop`, :func:`join_curves` and :func:`piece_breaks` put several of them into one closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from ..errors import FormatError
from ..tolerances import TINY
from .polygon import segment_distance

__all__ = ["BSplineCurve", "CurveSet", "chain_loop", "join_curves", "loop_samples", "piece_breaks",
           "sample_parameters"]

#: Relative gap (to the diagonal of the control points) below which two curve ends count as one joint.
JOINT_TOLERANCE = 1e-6
#: Relative gap up to which :func:`chain_loop` still joins two curve ends (with a note); beyond it the curves
#: do not form a loop.
MAX_JOINT_GAP = 1e-3


@dataclass(frozen=True, eq=False)
class BSplineCurve:
    """A (rational) B-spline curve C(t) = sum_i w_i P_i N_i(t) / sum_i w_i N_i(t), t in ``domain``.

    Args:
        degree: polynomial degree p.
        knots: non-decreasing knot vector of length n + p + 1.
        control_points: (n, d) control points P_i.
        weights: optional (n,) positive weights w_i (NURBS); ``None`` for a polynomial B-spline.

    Example:
        >>> c = BSplineCurve(1, [0, 0, 1, 1], [[0, 0], [1, 1]])
        >>> c.evaluate([0.5]).tolist()
        [[0.5, 0.5]]
    """

    degree: int
    knots: np.ndarray
    control_points: np.ndarray
    weights: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = int(self.degree)
        knots = np.asarray(self.knots, dtype=float).ravel().copy()
        ctrl = np.asarray(self.control_points, dtype=float)
        if ctrl.ndim == 1:
            ctrl = ctrl[:, None]
        ctrl = ctrl.copy()
        if p < 0:
            raise FormatError(f"B-spline curve: negative degree {p}")
        n = ctrl.shape[0]
        if knots.size != n + p + 1:
            raise FormatError(
                f"B-spline curve: {knots.size} knots for {n} control points of degree {p}; "
                f"a curve needs n + p + 1 = {n + p + 1} knots"
            )
        if n < p + 1:
            raise FormatError(f"B-spline curve: {n} control points are too few for degree {p}")
        if np.any(np.diff(knots) < 0) or not np.all(np.isfinite(knots)):
            raise FormatError("B-spline curve: the knot vector must be finite and non-decreasing")
        if knots[p] >= knots[n]:
            raise FormatError("B-spline curve: empty parameter domain (knots[p] >= knots[n])")
        if not np.all(np.isfinite(ctrl)):
            raise FormatError("B-spline curve: control points contain NaN or infinite values")
        w = None
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=float).ravel().copy()
            if w.size != n:
                raise FormatError(f"NURBS curve: {w.size} weights for {n} control points")
            if not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise FormatError("NURBS curve: weights must be finite and positive")
            w.setflags(write=False)
        knots.setflags(write=False)
        ctrl.setflags(write=False)
        object.__setattr__(self, "degree", p)
        object.__setattr__(self, "knots", knots)
        object.__setattr__(self, "control_points", ctrl)
        object.__setattr__(self, "weights", w)

    # ----------------------------------------------------------------- basic properties
    @property
    def num_control_points(self) -> int:
        return self.control_points.shape[0]

    @property
    def dim(self) -> int:
        return self.control_points.shape[1]

    @property
    def is_rational(self) -> bool:
        return self.weights is not None

    @property
    def domain(self) -> tuple[float, float]:
        """Parameter interval [knots[p], knots[n]]."""
        return float(self.knots[self.degree]), float(self.knots[self.num_control_points])

    @property
    def breakpoints(self) -> np.ndarray:
        """Distinct knots inside the domain, both ends included."""
        a, b = self.domain
        k = np.unique(self.knots)
        return k[(k >= a) & (k <= b)]

    @property
    def start(self) -> np.ndarray:
        return self.evaluate([self.domain[0]])[0]

    @property
    def end(self) -> np.ndarray:
        return self.evaluate([self.domain[1]])[0]

    def homogeneous(self) -> np.ndarray:
        """(n, d+1) homogeneous control points (w P, w); w = 1 for a polynomial curve."""
        w = np.ones(self.num_control_points) if self.weights is None else self.weights
        return np.column_stack([self.control_points * w[:, None], w])

    @classmethod
    def from_homogeneous(cls, degree: int, knots: np.ndarray, hom: np.ndarray, rational: bool) -> "BSplineCurve":
        """Inverse of :meth:`homogeneous`."""
        hom = np.asarray(hom, dtype=float)
        if not rational:
            return cls(degree, knots, hom[:, :-1] / hom[:, -1:])
        w = hom[:, -1]
        return cls(degree, knots, hom[:, :-1] / w[:, None], w)

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, t: Sequence[float] | np.ndarray, nu: int = 0) -> np.ndarray:
        """Points (nu=0) or first derivatives (nu=1) at parameters ``t`` (clipped to the domain), shape (m, d).

        Rational curves use C = A / w and C' = (A' - w' C) / w with A = sum w_i P_i N_i, w = sum w_i N_i.
        """
        a, b = self.domain
        t = np.clip(np.asarray(t, dtype=float).ravel(), a, b)
        if nu not in (0, 1):
            raise ValueError("nu must be 0 or 1")
        spline = BSpline(self.knots, self.homogeneous(), self.degree, extrapolate=True)
        h = spline(t)
        num, w = h[:, :-1], h[:, -1:]
        c = num / w
        if nu == 0:
            return c
        dh = spline(t, nu=1)
        return (dh[:, :-1] - dh[:, -1:] * c) / w

    # ----------------------------------------------------------------- exact transformations
    def reversed(self) -> "BSplineCurve":
        """The same curve traversed backwards on the same domain: t -> a + b - t."""
        a, b = self.domain
        k = (a + b) - self.knots[::-1]
        w = None if self.weights is None else self.weights[::-1]
        return BSplineCurve(self.degree, k, self.control_points[::-1], w)

    def reparameterized(self, a: float, b: float) -> "BSplineCurve":
        """The same curve on the domain [a, b] by the affine change of parameter."""
        a0, b0 = self.domain
        k = a + (self.knots - a0) * ((b - a) / (b0 - a0))
        k[self.degree] = a
        k[self.num_control_points] = b
        k = np.maximum.accumulate(k)
        return BSplineCurve(self.degree, k, self.control_points, self.weights)

    def transformed(self, matrix: np.ndarray, offset: np.ndarray | None = None) -> "BSplineCurve":
        """Image under x -> M x + offset (exact for NURBS too: affine maps commute with the rational form)."""
        m = np.asarray(matrix, dtype=float)
        ctrl = self.control_points @ m.T
        if offset is not None:
            ctrl = ctrl + np.asarray(offset, dtype=float)
        return BSplineCurve(self.degree, self.knots, ctrl, self.weights)

    def _refit(self, degree: int, knots: np.ndarray, source: "BSplineCurve | None" = None) -> "BSplineCurve":
        """Represent the homogeneous curve of ``source`` (default self) exactly in the space (degree, knots).

        The curve lies in the target space, so interpolation at the Greville abscissae (which satisfy the
        Schoenberg-Whitney condition) reproduces it up to round-off.
        """
        src = self if source is None else source
        knots = np.asarray(knots, dtype=float)
        n = knots.size - degree - 1
        if degree == 0:
            x = 0.5 * (knots[:-1] + knots[1:])
        else:
            idx = np.arange(n)[:, None] + np.arange(1, degree + 1)[None, :]
            x = np.clip(knots[idx].mean(axis=1), knots[degree], knots[n])
        a0, b0 = src.domain
        spline = BSpline(src.knots, src.homogeneous(), src.degree, extrapolate=True)
        y = spline(np.clip(x, a0, b0))
        fit = make_interp_spline(x, y, k=degree, t=knots)
        return BSplineCurve.from_homogeneous(degree, knots, fit.c[:n], self.is_rational)

    def restricted(self, a: float, b: float) -> "BSplineCurve":
        """The piece of the curve over [a, b] as a clamped curve with domain [a, b] (exact)."""
        a0, b0 = self.domain
        if not (a0 <= a < b <= b0):
            raise ValueError(f"restriction [{a}, {b}] is not inside the domain [{a0}, {b0}]")
        p = self.degree
        inner = self.knots[(self.knots > a) & (self.knots < b)]
        knots = np.concatenate([np.full(p + 1, a), inner, np.full(p + 1, b)])
        return self._refit(p, knots)

    def elevated(self, degree: int) -> "BSplineCurve":
        """Degree elevation to ``degree`` >= p (exact): each distinct knot gains degree - p in multiplicity."""
        p = self.degree
        if degree < p:
            raise ValueError("cannot lower the degree exactly")
        if degree == p:
            return self
        clamped = self.clamped()
        values, counts = np.unique(clamped.knots, return_counts=True)
        knots = np.repeat(values, counts + (degree - p))
        return self._refit(degree, knots, clamped)

    def clamped(self) -> "BSplineCurve":
        """The same curve with end knots of multiplicity p + 1 (open knot vector) on its domain."""
        p, k, n = self.degree, self.knots, self.num_control_points
        if np.all(k[: p + 1] == k[p]) and np.all(k[n:] == k[n]):
            return self
        return self.restricted(*self.domain)


def join_curves(curves: Sequence[BSplineCurve], breaks: Sequence[float] | None = None) -> BSplineCurve:
    """Join curves end to start into one C0 B-spline on [0, 1] (exact up to the joint gaps).

    Piece i is reparameterized to [breaks[i], breaks[i+1]]; by default the breaks are proportional to the
    lengths of the pieces (measured on a fine sampling), so the joined parameter is close to arc length
    across pieces. Pieces of lower degree are elevated to the highest degree. At a joint the knot has multiplicity p and the shared
    control point is the mean of the two ends; rational pieces have their weights scaled so that the
    homogeneous coordinates agree at the joint.
    """
    curves = list(curves)
    if not curves:
        raise ValueError("no curves to join")
    p = max(c.degree for c in curves)
    curves = [c.elevated(p).clamped() for c in curves]
    breaks = piece_breaks(curves) if breaks is None else np.asarray(breaks, dtype=float)
    rational = any(c.is_rational for c in curves)
    knots: list[np.ndarray] = []
    homs: list[np.ndarray] = []
    scale = 1.0
    for i, c in enumerate(curves):
        c = c.reparameterized(breaks[i], breaks[i + 1])
        h = c.homogeneous()
        if i == 0:
            knots.append(c.knots[:-1])
            homs.append(h)
            continue
        prev = homs[-1]
        scale = prev[-1, -1] / h[0, -1]
        h = h * scale
        prev[-1] = 0.5 * (prev[-1] + h[0])
        knots.append(c.knots[p + 1 : -1])
        homs.append(h[1:])
    knots.append(np.array([breaks[-1]]))
    kv = np.concatenate(knots)
    kv[-(p + 1) :] = breaks[-1]
    return BSplineCurve.from_homogeneous(p, kv, np.vstack(homs), rational)


def piece_breaks(curves: Sequence[BSplineCurve]) -> np.ndarray:
    """Breaks 0 = s_0 < ... < s_m = 1 proportional to the (sampled) lengths of the curves."""
    lengths = np.array([_sampled_length(c) for c in curves])
    lengths = np.where(lengths > 0, lengths, TINY)
    breaks = np.concatenate([[0.0], np.cumsum(lengths) / lengths.sum()])
    breaks[-1] = 1.0
    return breaks


def _sampled_length(curve: BSplineCurve, per_span: int = 8) -> float:
    t = sample_parameters(curve, per_span * max(1, len(curve.breakpoints) - 1), include_end=True)
    pts = curve.evaluate(t)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def sample_parameters(curve: BSplineCurve, samples: int, include_end: bool = False) -> np.ndarray:
    """Parameters covering every knot span uniformly, all breakpoints included (so that kinks are samples)."""
    bp = curve.breakpoints
    spans = len(bp) - 1
    m = max(2, int(np.ceil(samples / spans)))
    frac = np.arange(m) / m
    t = (bp[:-1, None] + np.diff(bp)[:, None] * frac[None, :]).ravel()
    if include_end:
        t = np.append(t, bp[-1])
    return t


#: Parameters inside every sampled span at which :func:`chord_deviation` measures the curve's distance from the
#: span's chord (in fractions of the span), and the margin it adds for the peak between them.
CHORD_PROBES, CHORD_MARGIN = np.arange(1, 8) / 8.0, 1.05


def chord_deviation(curves: Sequence[BSplineCurve], samples_per_curve: int = 256) -> float:
    """How far the polyline of the samples of :func:`loop_samples` strays from the curves: the largest distance
    of the curve from the chord of two consecutive samples, measured at :data:`CHORD_PROBES` of every span's
    parameter range and increased by :data:`CHORD_MARGIN` (the distance is smooth in the parameter inside a
    span, whose ends are samples and whose breakpoints are samples too, so its peak lies within about 2 % of
    the largest probe's value; the margin covers that). An estimate, not a bound."""
    worst = 0.0
    for curve in curves:
        t = sample_parameters(curve, samples_per_curve, include_end=True)
        ends = np.asarray(curve.evaluate(t))[:, :2]
        probes = t[:-1, None] + np.diff(t)[:, None] * CHORD_PROBES[None, :]
        inner = np.asarray(curve.evaluate(probes.ravel()))[:, :2].reshape(*probes.shape, 2)
        worst = max(worst, float(segment_distance(inner, ends[:-1, None, :], ends[1:, None, :])[0].max()))
    return CHORD_MARGIN * worst


def loop_samples(curves: Sequence[BSplineCurve], samples_per_curve: int = 256) -> np.ndarray:
    """(n, 2) samples of a closed loop of chained curves (:func:`sample_parameters` of each, its end point
    left to the next curve)."""
    return np.vstack([np.asarray(c.evaluate(sample_parameters(c, samples_per_curve)))[:, :2] for c in curves])


@dataclass(frozen=True, eq=False)
class CurveSet:
    """Loops of curves read from a file: ``loops[0]`` is the outer loop; further loops are holes.

    Attributes:
        loops: list of loops, each a list of :class:`BSplineCurve` chained end to start.
        notes: what was found and done while reading (element types, reversed curves...).
        kind: the element the curves came from ("BSpline", "PlanarDomain", "MultiPatch", "TensorBSpline2"...).
    """

    loops: list[list[BSplineCurve]]
    notes: list[str] = field(default_factory=list)
    kind: str = ""

    @property
    def num_loops(self) -> int:
        return len(self.loops)

    @property
    def has_holes(self) -> bool:
        return len(self.loops) > 1

    @property
    def curves(self) -> list[BSplineCurve]:
        """The curves of the outer loop."""
        return self.loops[0]


def chain_loop(curves: Sequence[BSplineCurve], tol: float = JOINT_TOLERANCE) -> tuple[list[BSplineCurve], list[str]]:
    """Order and orient curves so that each ends where the next starts and the last ends at the first's start.

    Curve 0 keeps its direction; every further curve is the unused curve with an end nearest to the current
    end point (reversed when its end, not its start, is the nearer). Gaps up to ``tol`` times the diagonal
    of all control points are accepted silently, larger ones up to :data:`MAX_JOINT_GAP` (1e-3) with a note;
    beyond that the curves do not form a loop and :class:`FormatError` says where the gap is.

    Returns:
        (chained curves, notes)
    """
    curves = list(curves)
    if not curves:
        raise FormatError("no curves given")
    allpts = np.vstack([c.control_points[:, :2] for c in curves])
    diag = float(np.linalg.norm(allpts.max(axis=0) - allpts.min(axis=0))) or 1.0
    notes: list[str] = []
    starts = np.array([c.start for c in curves])
    ends = np.array([c.end for c in curves])
    order = [0]
    flipped = [False]
    used = np.zeros(len(curves), dtype=bool)
    used[0] = True
    current = ends[0]
    worst = 0.0
    for _ in range(len(curves) - 1):
        ds = np.where(used, np.inf, np.linalg.norm(starts - current, axis=1))
        de = np.where(used, np.inf, np.linalg.norm(ends - current, axis=1))
        i_s, i_e = int(np.argmin(ds)), int(np.argmin(de))
        if ds[i_s] <= de[i_e]:
            j, flip, gap = i_s, False, ds[i_s]
        else:
            j, flip, gap = i_e, True, de[i_e]
        if gap > MAX_JOINT_GAP * diag:
            raise FormatError(
                f"the curves do not form a closed loop: no curve starts or ends near the end "
                f"({current[0]:.6g}, {current[1]:.6g}) of curve {order[-1]}; nearest end is {gap:.3g} away "
                f"({gap / diag:.2e} of the diagonal)"
            )
        worst = max(worst, gap)
        used[j] = True
        order.append(j)
        flipped.append(flip)
        current = starts[j] if flip else ends[j]
    gap = float(np.linalg.norm(current - starts[0]))
    if gap > MAX_JOINT_GAP * diag:
        raise FormatError(
            f"the curves do not close: the loop ends at ({current[0]:.6g}, {current[1]:.6g}), "
            f"{gap:.3g} away from its start ({starts[0][0]:.6g}, {starts[0][1]:.6g})"
        )
    worst = max(worst, gap)
    if worst > tol * diag:
        notes.append(f"largest gap between curve ends: {worst:.3g} ({worst / diag:.2e} of the diagonal)")
    out = [curves[j].reversed() if f else curves[j] for j, f in zip(order, flipped)]
    if order != list(range(len(curves))) or any(flipped):
        notes.append(
            "curves chained as "
            + ", ".join(f"{j}{' (reversed)' if f else ''}" for j, f in zip(order, flipped))
        )
    return out, notes
