"""The quality stage: raise the minimum scaled Jacobian and the uniformity of a certified map, boundary fixed.

Input: a planar THB map s certified regular (:func:`thbcad.quality.certify_regularity`).  Only the inner
coefficients move (the complement of ``space.boundary_functions()``): with clamped knot vectors the boundary
curve depends on the boundary coefficients alone, which are copied bit for bit into the result, so the boundary
error is the input's and neighbouring patches stay conforming.  The functional, by tensor Gauss-Lobatto
quadrature with (p + 1) x (q + 1) nodes x_i, weights w_i on every leaf cell
(:func:`thbcad.splines.quadrature.lobatto_rule`), in coordinates normalised by the bounding box of the
coefficients (c -> (c - centre) / L), is, with d = det J, a = |s_u|^2, b = |s_v|^2,

    E(c*) = sum_i w_i [ (a + b) / d  +  (mu / U0) (d / A - 1)^2  +  kappa (sqrt(a b) / d)^k ](x_i)   if every d_i > 0,
    E = +inf otherwise,

with A = int det J du dv the area of the domain (fixed by the boundary: det J is a polynomial of degree 2p - 1
that the rule integrates exactly, up to its end nodes' inset of 1e-9, so A is computed once),
U0 = max(:data:`UNIFORMITY_FLOOR`, sum_i w_i (d_i / A - 1)^2) of the input map (so the uniformity term starts at
mu whatever the input's spread of det J), mu =
:data:`DEFAULT_UNIFORMITY`, kappa = :data:`DEFAULT_SKEW`, k = :data:`DEFAULT_POWER`.

* The first term is Winslow's functional (A. M. Winslow, "Numerical solution of the quasilinear Poisson equation
  in a nonuniform triangle mesh", J. Comput. Phys. 1 (1966) 149-172; for spline maps J. Gravesen, A. Evgrafov,
  D.-M. Nguyen, P. Nortoft, "Planar parametrization in isogeometric analysis", LNCS 8177 (2014) 189-212): scale
  invariant, >= 2 / SJ pointwise (a + b >= 2 sqrt(a b)), so it is a barrier that grows where the scaled Jacobian
  SJ = d / sqrt(a b) falls and is infinite on a fold.
* The second is the uniformity term of the quality improvement in G+Smo's gsBarrierPatch (Y. Ji, Y.-Y. Yu,
  M.-Y. Wang, C.-G. Zhu, "Constructing high-quality planar NURBS parameterization for isogeometric analysis by
  adjustment control points and weights", J. Comput. Appl. Math. 396 (2021) 113615), which minimises Winslow
  plus uniformity with HLBFGS after its foldover elimination.
* The third, beyond gsBarrierPatch, is the k-th power of 1 / SJ: Winslow's term lowers the average of 1 / SJ,
  not its maximum (on G+Smo's ``male`` its minimiser has a lower minimum SJ than the map it starts from), and a
  power mean of 1 / SJ approaches its maximum as k grows (the p-norm objectives of P. M. Knupp, "Achieving
  finite element mesh quality via optimization of the Jacobian matrix norm and associated quantities",
  Int. J. Numer. Meth. Engng 48 (2000) 1165-1185).  k = 4 already reaches the corner-limited minimum on
  ``male``; higher powers only make the problem stiffer.

Why Lobatto nodes: the barrier terms only see the map at the nodes, and the minimum of SJ often sits on a cell's
edge or at a corner of the domain, where Gauss-Legendre nodes never look.  On G+Smo's ``curvedL`` (an L whose
reflex vertex lies on a side, a C0 kink line through it) the Gauss-rule iterates turn s_v at that vertex toward
the boundary while E falls: the certified bound goes 0.52 -> 0.34 -> 0.005 -> 0.000 and no iterate is kept; with
the Lobatto nodes, which include the vertex, it rises to 0.65 in 20 iterations (BENCHMARKS.md, "Quality stage").

The gradient is analytic and sparse: with W = (a + b) / d, r = sqrt(a b) / d and adj_u = d d / d s_u =
(s_v,y, -s_v,x), adj_v = (-s_u,y, s_u,x),

    dE/ds_u = w [2 s_u / d + kappa k r^(k-1) sqrt(b / a) s_u / d + (2 mu (d / A - 1) / A - W / d - kappa k r^k / d) adj_u]

(s_v alike), pulled back to the inner coefficients through the basis derivatives (:meth:`Residuals.pull_back`).

Minimiser: L-BFGS (Nocedal & Wright, "Numerical Optimization", 2nd ed. 2006, algorithm 7.4) preconditioned by
the stiffness matrix K = int grad B grad B^T of the inner functions (the Gauss-Newton matrix of Q_l,
:class:`~thbcad.methods.residuals.Residuals`; factorised once): H0 = gamma K^-1.  K is the Hessian of the
Winslow term's numerator and carries the hierarchy's scales (functions of fine levels have large entries), so
the preconditioned iteration does not slow down with the levels as plain L-BFGS does; a Newton method would
need the Hessian of the rational barrier and a factorisation per step, this one factorisation in all.
scipy's L-BFGS-B is not used because its line search cannot be told that a step is inadmissible for a reason
other than the value: here a step is accepted only if

1. E is finite (d > 0 at every node of the rule) and it satisfies Armijo's condition E(c + t p) <= E + 1e-4 t g.p;
2. the map passes a dense sampling of det J (:func:`thbcad.quality.sample_jacobian`, cheap) and then the
   certificate (:func:`thbcad.quality.certify_regularity`);

else t is halved (at most :data:`MAX_HALVINGS` times; the stage stops when no step passes).  So every accepted
iterate is certified regular.  For each one the certified lower bound of the scaled Jacobian is computed
(:func:`thbcad.quality_scaled.certified_scaled_jacobian`).  The stage returns the last iterate whose
(certified bound, sampled minimum SJ) is at least the input's and whose bound is within :data:`BOUND_RTOL` of
the best bound seen (a later iterate has a lower E: more uniform at the same minimum), and the input itself
when no iterate is at least as good as the input.

Stop: the stage stops at ``max_iter`` iterations, or when an iteration lowers E (or the quasi-Newton model
predicts it to lower E, -g.p) by less than ``ftol`` E (an affine map, whose J is constant, is stationary:
int phi(J) has the gradient int phi'(J) : grad B = 0 for inner functions B), or when no step passes the
certificate.  These stops depend on the arithmetic only, so the result is the same on any machine at any load.
``seconds`` is only a safety cap against pathology (line searches refused by the certificate over and over on
a large map): the stage stops after the iteration that ends past it, with the reason ``"time"``, and only then
may the result depend on the load.  :func:`thbcad.parameterize` passes :data:`DEFAULT_TIME_FACTOR` times the
time of the method that made the map, at least :data:`MIN_CAP_SECONDS`; the iteration count
(:data:`DEFAULT_MAX_ITER`) keeps the stage's time about the map's in the normal case (BENCHMARKS.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import quality
from ..errors import ParameterizationError
from ..quality_scaled import certified_scaled_jacobian
from ..splines import THBSpline
from .linalg import factor_spd
from .residuals import Residuals

__all__ = ["DEFAULT_UNIFORMITY", "DEFAULT_SKEW", "DEFAULT_POWER", "DEFAULT_MAX_ITER", "DEFAULT_TIME_FACTOR",
           "MIN_CAP_SECONDS", "Improvement", "MapFigures", "describe", "improve", "time_cap"]

#: Weight mu of the uniformity term (det J / A - 1)^2 / U0 beside Winslow's term (>= 2).  Fixed weights did not
#: serve both maps tried: on auto's ``male`` map (U0 = 0.068) a weight 10 of (det J / A - 1)^2 lowers max / min
#: det J from 4.1 to 2.3 at the same minimum SJ, a weight 1 raises it to 5.7; on auto's ``puzzle3`` map
#: (U0 = 2.3) a weight 10 ends at a certified minimum SJ of 0.178 after 120 s, a weight 1 at 0.220.
DEFAULT_UNIFORMITY = 1.0
#: Floor of U0: a map whose det J is nearly uniform already is not pushed to be more uniform at any price.
UNIFORMITY_FLOOR = 0.01
#: Weight kappa of the power of 1 / SJ.
DEFAULT_SKEW = 1.0
#: Power k of 1 / SJ.
DEFAULT_POWER = 4
#: An iterate may replace the best one when its certified bound is within this fraction of the best bound seen.
BOUND_RTOL = 1e-4
#: Quasi-Newton iterations at most, unless asked otherwise: the normal stop.  On G+Smo's ``male`` (auto's map,
#: 676 DOFs) the certified bound reaches the corner's limit 0.664 within 8 iterations and the stage takes about
#: the map's time at 20; on ``amoeba0_pdomain`` 20 iterations take about the map's time and 100 six times it for
#: no higher bound.
DEFAULT_MAX_ITER = 20
#: The safety cap of :func:`thbcad.parameterize`: this many times the map's own time (reached under pathology
#: only: the normal stage takes about 1 times it) ...
DEFAULT_TIME_FACTOR = 10.0
#: ... and at least this many seconds, so that a map made in milliseconds does not let the load decide where
#: the stage stops.
MIN_CAP_SECONDS = 5.0
#: Stop when an iteration lowers E by less than this fraction of E.
DEFAULT_FTOL = 1e-7
#: L-BFGS memory (pairs of steps and gradient changes).
MEMORY = 8
#: Halvings of the step before the line search gives up.
MAX_HALVINGS = 30
#: Armijo's sufficient decrease constant.
ARMIJO = 1e-4


def describe(entry: dict[str, Any] | None) -> str | None:
    """The stage's part of a summary line, from a report's ``improvement`` entry (:meth:`Improvement.to_dict`,
    or :attr:`thbcad.multipatch.MultiPatchResult.improvement` over the patches); None when it did not run.

    Example:
        >>> describe({"accepted": True, "reason": "max_iter", "iterations": 20, "seconds": 0.5,
        ...           "before": {"certified_min_scaled_jacobian": 0.544}, "after": {"certified_min_scaled_jacobian": 0.664}})
        'improved: certified min SJ 0.544 -> 0.664 in 0.50 s (20 iterations, max_iter)'
    """
    if not entry:
        return None
    if "patches" in entry:  # over the patches of a split face
        lo, hi = entry["certified_min_scaled_jacobian_before"], entry["certified_min_scaled_jacobian_after"]
        bound = "" if lo is None or hi is None else f", smallest certified min SJ {lo:.3g} -> {hi:.3g}"
        return (f"quality stage: {entry['accepted']} of {entry['patches']} patches improved{bound} in "
                f"{entry['seconds']:.2f} s")
    if entry["before"] is None:
        return f"quality stage not run ({entry['reason']})"
    lo, hi = entry["before"]["certified_min_scaled_jacobian"], entry["after"]["certified_min_scaled_jacobian"]
    how = f"{entry['iterations']} iterations, {entry['reason']}"
    if entry["accepted"]:
        return f"improved: certified min SJ {lo:.3g} -> {hi:.3g} in {entry['seconds']:.2f} s ({how})"
    return f"quality stage: no better map (certified min SJ {lo:.3g}) in {entry['seconds']:.2f} s ({how})"


def time_cap(map_seconds: float, factor: float = DEFAULT_TIME_FACTOR) -> float:
    """The stage's safety cap in seconds after a map made in ``map_seconds``: ``factor`` times it, at least
    :data:`MIN_CAP_SECONDS` (a factor 0 gives 0: no iteration runs)."""
    return 0.0 if factor == 0 else max(float(factor) * float(map_seconds), MIN_CAP_SECONDS)


@dataclass(frozen=True)
class MapFigures:
    """What the stage compares, of one certified map.

    Attributes:
        certified_min_scaled_jacobian: the certified lower bound of min SJ
            (:func:`~thbcad.quality_scaled.certified_scaled_jacobian`).
        min_scaled_jacobian: the smallest SJ on the dense sample (:func:`thbcad.quality.sample_jacobian`).
        det_j_ratio: max / min det J on the dense sample.
        det_j_variation: the coefficient of variation of det J over [0,1]^2,
            sqrt(int (det J / A - 1)^2 du dv) (the stage's Lobatto rule), 0 for a uniform map.
    """

    certified_min_scaled_jacobian: float
    min_scaled_jacobian: float
    det_j_ratio: float
    det_j_variation: float

    @property
    def rank(self) -> tuple[float, float]:
        return (self.certified_min_scaled_jacobian, self.min_scaled_jacobian)

    def to_dict(self) -> dict[str, float]:
        return {"certified_min_scaled_jacobian": self.certified_min_scaled_jacobian,
                "min_scaled_jacobian": self.min_scaled_jacobian, "det_j_ratio": self.det_j_ratio,
                "det_j_variation": self.det_j_variation}


@dataclass(frozen=True)
class Improvement:
    """Outcome of :func:`improve`.

    Attributes:
        spline: the improved map, or the input itself when not ``accepted``.
        accepted: the stage returns a new map (its certified bound, or the bound kept and the sampled minimum,
            higher than the input's).
        reason: why the stage stopped (``"max_iter"``, ``"converged"``, ``"no_certified_step"``, or ``"time"``:
            the safety cap, reached under pathology only)
            or why it did not run (``"input not certified regular"``, ``"no inner coefficients"``).
        before, after: :class:`MapFigures` of the input and of ``spline`` (None when the input is not
            certified; ``after`` is ``before`` when not accepted).
        iterations: accepted iterations; best_iteration: the one returned (0: the input).
        functional_before, functional_after: E of the input and of the returned map.
        rejected_steps: trial steps refused by the sampling or the certificate (not by E).
        seconds: wall time of the stage.
    """

    spline: THBSpline
    accepted: bool
    reason: str
    before: MapFigures | None
    after: MapFigures | None
    iterations: int = 0
    best_iteration: int = 0
    functional_before: float = float("nan")
    functional_after: float = float("nan")
    rejected_steps: int = 0
    seconds: float = 0.0
    history: list[dict[str, float]] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The report's ``improvement`` entry."""
        return {"accepted": bool(self.accepted), "reason": self.reason,
                "before": None if self.before is None else self.before.to_dict(),
                "after": None if self.after is None else self.after.to_dict(),
                "iterations": int(self.iterations), "best_iteration": int(self.best_iteration),
                "functional_before": float(self.functional_before), "functional_after": float(self.functional_after),
                "rejected_steps": int(self.rejected_steps), "seconds": float(self.seconds)}


class _Functional:
    """E of the module docstring on the inner coefficients X (normalised coordinates) and its gradient."""

    def __init__(self, res: Residuals, uniformity: float, skew: float, power: int):
        self.res, self.mu, self.kappa, self.k = res, float(uniformity), float(skew), int(power)
        self.area, self.w = res.area, res.w

    def evaluate(self, X: np.ndarray, grad: bool):
        """(E, its gradient or None); (inf, None) where some det J <= 0."""
        su, sv = self.res.first_derivatives(X)
        d = su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
        if not np.all(d > 0):
            return np.inf, None
        a, b = np.einsum("ij,ij->i", su, su), np.einsum("ij,ij->i", sv, sv)
        winslow = (a + b) / d
        nu, nv = np.sqrt(a), np.sqrt(b)
        r = nu * nv / d
        value = float(self.w @ (winslow + self.mu * (d / self.area - 1.0) ** 2 + self.kappa * r**self.k))
        if not grad:
            return value, None
        kr = self.kappa * self.k * r ** (self.k - 1)
        c = self.w * (2.0 * self.mu * (d / self.area - 1.0) / self.area - winslow / d - kr * r / d)
        adj_u = np.column_stack([sv[:, 1], -sv[:, 0]])  # d det / d s_u
        adj_v = np.column_stack([-su[:, 1], su[:, 0]])  # d det / d s_v
        with np.errstate(divide="ignore", invalid="ignore"):
            gu = np.where(a[:, None] > 0, su * (nv / (nu * d))[:, None], 0.0)
            gv = np.where(b[:, None] > 0, sv * (nu / (nv * d))[:, None], 0.0)
        alpha_u = (2.0 * self.w / d)[:, None] * su + (self.w * kr)[:, None] * gu + c[:, None] * adj_u
        alpha_v = (2.0 * self.w / d)[:, None] * sv + (self.w * kr)[:, None] * gv + c[:, None] * adj_v
        return value, self.res.pull_back(alpha_u, alpha_v)

    def value(self, X: np.ndarray) -> float:
        return self.evaluate(X, False)[0]

    def gradient(self, X: np.ndarray) -> np.ndarray:
        return self.evaluate(X, True)[1]



def _variation(res: Residuals, X: np.ndarray) -> float:
    """sqrt(sum_i w_i (det J / A - 1)^2 / sum_i w_i): the coefficient of variation of det J over [0,1]^2."""
    su, sv = res.first_derivatives(X)
    d = su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
    return float(np.sqrt(res.w @ (d / res.area - 1.0) ** 2 / res.w.sum()))


def _judge(spline: THBSpline, variation: float) -> MapFigures | None:
    """The map's figures when it is certified regular (dense sampling first, then the certificate), else None."""
    poly = quality.CellPolynomials(spline)
    dense = quality.sample_jacobian(spline, poly=poly)
    if not dense.regular or not quality.certify_regularity(spline, poly=poly).certified_regular:
        return None
    bound = certified_scaled_jacobian(poly, True, sampled=dense.min_scaled_jacobian)
    return MapFigures(float(bound.value), float(dense.min_scaled_jacobian), float(dense.max_det_j / dense.min_det_j),
                      variation)


def _two_loop(g: np.ndarray, pairs: list[tuple[np.ndarray, np.ndarray, float]], h0: Any, gamma: float
              ) -> np.ndarray:
    """H g for the L-BFGS inverse Hessian H with H0 = gamma K^-1 (Nocedal & Wright, algorithm 7.4)."""
    q = g.copy()
    alphas = []
    for s, y, rho in reversed(pairs):
        alpha = rho * (s @ q)
        q -= alpha * y
        alphas.append(alpha)
    r = gamma * h0(q)
    for (s, y, rho), alpha in zip(pairs, reversed(alphas)):
        r += s * (alpha - rho * (y @ r))
    return r


def improve(
    spline: THBSpline,
    *,
    max_iter: int = DEFAULT_MAX_ITER,
    seconds: float | None = None,
    uniformity: float = DEFAULT_UNIFORMITY,
    skew: float = DEFAULT_SKEW,
    power: int = DEFAULT_POWER,
    ftol: float = DEFAULT_FTOL,
) -> Improvement:
    """Raise the minimum scaled Jacobian and the uniformity of a certified map, boundary coefficients fixed.

    Minimises the Winslow plus uniformity functional E of the module docstring by preconditioned L-BFGS with a
    line search that accepts only certified regular maps, and returns the best certified iterate by (certified
    bound of min SJ, sampled min SJ), the input if none is better.

    Args:
        spline: a planar THB map, certified regular (else it is returned unchanged, ``reason`` saying so).
        max_iter: iterations at most.
        seconds: safety cap: stop after the iteration that ends past this many seconds from the call (None: no
            limit; :func:`time_cap` is what :func:`thbcad.parameterize` passes).
        uniformity: weight mu of the uniformity term.
        skew, power: weight kappa and power k of the term (1 / SJ)^k.
        ftol: stop when an iteration lowers E by less than ftol * E.

    Returns:
        An :class:`Improvement`; its ``spline`` has the input's boundary coefficients bit for bit.

    Raises:
        ParameterizationError: a map that is not planar, or bad settings.

    Example:
        >>> import numpy as np
        >>> from thbcad.splines import THBSpace, THBSpline
        >>> space = THBSpace(degree=(2, 2), elements=(3, 3))
        >>> c = THBSpline.fit_identity(space).coefficients
        >>> bent = THBSpline(space, c + 0.1 * np.sin(3 * c[:, ::-1]) * c * (1 - c))
        >>> out = improve(bent, max_iter=20)
        >>> out.accepted, out.after.min_scaled_jacobian > out.before.min_scaled_jacobian
        (True, True)
    """
    t0 = time.perf_counter()
    if spline.dim != 2:
        raise ParameterizationError(f"the quality stage needs a planar map (d = 2); got d = {spline.dim}")
    weights = np.array([uniformity, skew], dtype=float)
    if int(max_iter) < 0 or not np.all((weights >= 0) & np.isfinite(weights)) or int(power) < 1 or not ftol >= 0:
        raise ParameterizationError(f"improve: need max_iter >= 0, finite uniformity and skew >= 0, power >= 1 and "
                                    f"ftol >= 0; got {max_iter}, {uniformity}, {skew}, {power}, {ftol}")
    deadline = np.inf if seconds is None else t0 + float(seconds)
    space = spline.space
    c = np.asarray(spline.coefficients, dtype=float)
    free = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    lo, hi = c.min(axis=0), c.max(axis=0)
    centre, scale = (lo + hi) / 2, float(np.hypot(*(hi - lo))) or 1.0

    def unchanged(reason: str, before: MapFigures | None) -> Improvement:
        return Improvement(spline, False, reason, before, before, seconds=time.perf_counter() - t0)

    if free.size == 0:
        return unchanged("no inner coefficients", None)
    p, q = space.degree
    res = Residuals(space, (c - centre) / scale, free, {"l": 1.0}, order=(p + 1, q + 1), lobatto=True)
    x = res.pack((c[free] - centre) / scale)
    spread = _variation(res, res.unpack(x))
    energy = _Functional(res, uniformity / max(UNIFORMITY_FLOOR, spread**2), skew, power)
    before = _judge(spline, spread)
    if before is None:
        return unchanged("input not certified regular", None)

    def to_spline(xk: np.ndarray) -> THBSpline:
        out = c.copy()
        out[free] = res.unpack(xk) * scale + centre
        return THBSpline(space, out)

    _, stiffness, _ = res.normal_equations(res.unpack(x))
    h0 = factor_spd(stiffness)
    f, g = energy.evaluate(res.unpack(x), grad=True)
    f0 = f
    gamma = res.area / 2.0  # the Hessian of sum w (a + b) / d is about (2 / A) K where d is near its mean A
    pairs: list[tuple[np.ndarray, np.ndarray, float]] = []
    best, best_x, best_it, f_best, top = before, x, 0, f, before.certified_min_scaled_jacobian
    it = rejected = 0
    reason = "max_iter"
    history: list[dict[str, float]] = []
    while it < max_iter:
        if time.perf_counter() > deadline:
            reason = "time"
            break
        direction = -_two_loop(g, pairs, h0, gamma)
        slope = float(g @ direction)
        if not slope < 0:  # not a descent direction (round-off): restart from the preconditioned gradient
            pairs.clear()
            direction = -gamma * h0(g)
            slope = float(g @ direction)
        if not -slope > ftol * abs(f):  # the predicted decrease is below ftol E: a stationary point
            reason = "converged"
            break
        t, figures = 1.0, None
        for _ in range(MAX_HALVINGS):
            x_new = x + t * direction
            f_new = energy.value(res.unpack(x_new))
            if np.isfinite(f_new) and f_new <= f + ARMIJO * t * slope:
                figures = _judge(to_spline(x_new), _variation(res, res.unpack(x_new)))
                if figures is not None:
                    break
                rejected += 1
            t /= 2.0
            if time.perf_counter() > deadline:
                break
        if figures is None:
            reason = "time" if time.perf_counter() > deadline else "no_certified_step"
            break
        it += 1
        g_new = energy.gradient(res.unpack(x_new))
        s, y = x_new - x, g_new - g
        sy = float(s @ y)
        if sy > 1e-12 * float(np.sqrt((s @ s) * (y @ y))):
            pairs = (pairs + [(s, y, 1.0 / sy)])[-MEMORY:]
            gamma = sy / float(y @ h0(y))
        decrease = f - f_new
        x, f, g = x_new, f_new, g_new
        history.append({"iteration": it, "functional": f, "step": t,
                        **figures.to_dict(), "seconds": time.perf_counter() - t0})
        top = max(top, figures.certified_min_scaled_jacobian)
        if figures.rank >= before.rank and figures.certified_min_scaled_jacobian >= top - BOUND_RTOL * abs(top):
            best, best_x, best_it, f_best = figures, x, it, f
        if decrease <= ftol * abs(f):
            reason = "converged"
            break
    accepted = best_it > 0
    return Improvement(to_spline(best_x) if accepted else spline, accepted, reason, before, best, it, best_it, f0,
                       f_best, rejected, time.perf_counter() - t0, history)
