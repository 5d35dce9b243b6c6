"""The nonlinear direct method (Falini, Speh, Juttler 2015, section 4): move the inner control points.

Minimise eq. (3), Q(c*) = omega_u Q_u + omega_l Q_l + omega_o Q_o + omega_s Q_s + omega_e Q_e (+ an optional
untangling term), over the inner coefficients c* only: with clamped knot vectors the boundary curve depends on
the boundary coefficients alone (``space.boundary_functions()``), so it does not move; those rows are copied
bit for bit from the input into the result.  The discretised functional is a sum of squares
(:mod:`thbcad.methods.residuals`), minimised by Gauss-Newton with Levenberg-Marquardt damping:

    (J^T J + mu D) delta = -J^T r,   D = diag(J^T J) (floored),

a step is accepted only if it lowers sum r^2 (so the functional decreases monotonically), mu is divided by 3
after an accepted step and multiplied by 4 after a rejected one.  Sparse assembly and a sparse direct solve
(SuperLU) per trial step.

Stopping (paper: "stops if we obtain a regular parameterization or if the maximum number of iterations is
reached"): after each iteration a dense sampling of det J (:func:`thbcad.quality.sample_jacobian`, cheap),
and when that sees no det J <= 0, the Bernstein certificate (:func:`thbcad.quality.certify_regularity`); the
run stops as soon as the map is certified regular (``stopped_by="certified_regular"``), at ``max_iter``
(``"max_iter"``), or when no step lowers the functional any more / the relative decrease falls below ``ftol``
(``"converged"``).

Scale invariance: coordinates are normalised internally, c -> (c - centre) / L with the centre and diagonal L
of the bounding box of the coefficients; reported functional values are those of the normalised map.

Agreement with the paper's implementation: ``damping="none"``, ``order=None`` (p x q Gauss nodes per leaf cell)
and ``stop_when_regular=False`` is the iteration of G+Smo's gsQualityMeasure (a full Gauss-Newton step per
iteration, a fixed number of iterations); 90 such steps from ``thbPuzzlePieceSingular.xml`` give the file
``thbPuzzlePiece.xml`` that G+Smo produced (checked by the test suite).

The paper's Austria example (section 6: folded area 4% -> 2% after 25 iterations with s = 1, e = 0.001) is not
reproduced from this package's linear result: with these weights alone the folded area grows, whatever the
damping or the number of Gauss nodes.  The Gauss-Newton, Levenberg-Marquardt and steepest-descent directions
of Q_s + 0.001 Q_e all increase the folded area from the smallest step on while the functional falls, so no
step acceptance, line search or best-iterate rule can lower it: Q_s ignores orientation, and it falls when the
thin folded sliver of the linear map (nearly parallel s_u, s_v) opens into a larger reversed region with nearly
orthogonal derivatives.  The untangling term below does lower it, to a tiny fraction of the area.

Beyond the paper: ``untangle`` adds int max(0, delta - det J / mean det J)^2 (see residuals), and
:func:`optimize_auto` tries a short schedule of weights (:data:`AUTO_SCHEDULE`) and keeps the best regular
result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from .. import quality
from ..errors import ParameterizationError
from ..splines import THBSpline
from ..tolerances import TINY
from .linalg import solve_spd
from .residuals import DEFAULT_EPS, TERMS, Residuals

__all__ = ["NonlinearResult", "AutoResult", "AUTO_SCHEDULE", "PAPER_WEIGHTS", "optimize", "optimize_auto",
           "certified_regular"]

#: The paper's weights for the puzzle piece (section 4.2): skewness 1, eccentricity 0.001.
PAPER_WEIGHTS = {"u": 0.0, "l": 0.0, "o": 0.0, "s": 1.0, "e": 0.001}
#: Default ``ftol``: stop when an accepted step lowers the functional by less than this fraction of its value
#: (further steps change the map by far less than any boundary tolerance).
DEFAULT_FTOL = 1e-10
#: Default initial Levenberg-Marquardt damping mu (relative to diag(J^T J)): close to a Gauss-Newton step.
DEFAULT_MU0 = 1e-3
#: Smallest mu reached by dividing it by 3 after accepted steps: keeps J^T J + mu D positive definite.
MU_MIN = 1e-15
#: The shift mu of the undamped (``damping="none"``) Gauss-Newton step: only keeps J^T J + mu D solvable,
#: about 1e4 unit round-offs, so the step is the Gauss-Newton step to round-off.
GAUSS_NEWTON_SHIFT = 1e-12
#: D = diag(J^T J) is floored at this fraction of its largest entry, so that rows of functions no residual
#: sees (a zero diagonal) still get damping.
DIAGONAL_FLOOR = 1e-12


@dataclass
class NonlinearResult:
    """Outcome of :func:`optimize`.

    Attributes:
        spline: the optimised map (boundary coefficients identical to the input's).
        iterations: accepted Gauss-Newton iterations.
        stopped_by: ``"certified_regular"``, ``"max_iter"`` or ``"converged"``.
        functional_before, functional_after: weighted functional sum r^2 of the normalised map.
        terms_before, terms_after: unweighted value of each active term.
        history: per iteration dict(iteration, functional, mu, trials, step, min_det_sample (when checking
            regularity), seconds (wall time of the iteration, regularity check included)).
        certified_regular: the final map carries a regularity certificate.
        weights, untangle: the settings used.
        folded_area_before: with ``track_folded``, the input's fraction of parameter area with det J <= 0
            (:func:`thbcad.quality.negative_jacobian_area_fraction`); every history entry then carries the
            iterate's value as ``negative_area_fraction``.  None otherwise.
    """

    spline: THBSpline
    iterations: int
    stopped_by: str
    functional_before: float
    functional_after: float
    terms_before: dict[str, float]
    terms_after: dict[str, float]
    history: list[dict[str, float]]
    certified_regular: bool
    weights: dict[str, float]
    untangle: float | None
    folded_area_before: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "iterations": self.iterations,
            "stopped_by": self.stopped_by,
            "functional_before": self.functional_before,
            "functional_after": self.functional_after,
            "terms_before": self.terms_before,
            "terms_after": self.terms_after,
            "certified_regular": self.certified_regular,
            "weights": self.weights,
            "untangle": self.untangle,
        }


def certified_regular(spline: THBSpline) -> tuple[bool, float]:
    """(certified regular, smallest sampled det J): dense sampling first, the certificate only if it passes."""
    poly = quality.CellPolynomials(spline)
    dense = quality.sample_jacobian(spline, poly=poly)
    if not dense.regular:
        return False, dense.min_det_j
    return bool(quality.certify_regularity(spline, poly=poly).certified_regular), dense.min_det_j




def optimize(
    spline: THBSpline,
    weights: Mapping[str, float] | None = None,
    max_iter: int = 90,
    untangle: float | None = None,
    untangle_threshold: float = 0.1,
    stop_when_regular: bool = True,
    order: tuple[int, int] | None = None,
    ftol: float = DEFAULT_FTOL,
    mu0: float = DEFAULT_MU0,
    eps: float = DEFAULT_EPS,
    damping: str = "lm",
    untangle_order: tuple[int, int] | None = None,
    track_folded: bool = False,
) -> NonlinearResult:
    """Gauss-Newton / Levenberg-Marquardt on eq. (3) of the paper over the inner coefficients of ``spline``.

    Args:
        spline: any planar :class:`THBSpline` (e.g. the linear method's result).
        weights: omega for ``"u" "l" "o" "s" "e"`` (default :data:`PAPER_WEIGHTS`: s = 1, e = 0.001).
        max_iter: iteration limit (the paper used 90).
        untangle: weight of the untangling term max(0, delta - det J / mean det J)^2 (None: off).
        untangle_threshold: delta.
        untangle_order: Gauss nodes per direction and cell of the untangling term (default (p + 1, q + 1)).
        stop_when_regular: stop as soon as the map is certified regular (checked before the first iteration
            too); False runs until ``max_iter`` or convergence.
        order: Gauss nodes per direction and leaf cell (default (p, q) as in G+Smo's gsQualityMeasure; on the
            paper's puzzle piece the s = 1, e = 0.001 run untangles with (3, 3) nodes but not with (4, 4)).
        ftol: stop (``"converged"``) when an accepted step lowers the functional by less than ftol * value.
        mu0: initial damping; eps: denominator guard (see :mod:`thbcad.methods.residuals`).
        damping: ``"lm"`` (Levenberg-Marquardt, monotone decrease) or ``"none"`` (full Gauss-Newton steps
            as G+Smo's gsQualityMeasure takes them: every step accepted, the functional may go up; a tiny
            :data:`GAUSS_NEWTON_SHIFT` diag(J^T J) shift keeps the system solvable).  With ``order=None`` and
            ``stop_when_regular=False`` this is G+Smo's gsQualityMeasure iteration: 90 such steps from
            ``thbPuzzlePieceSingular.xml`` give ``thbPuzzlePiece.xml`` (see the module docstring).
        track_folded: record the fraction of parameter area with det J <= 0 of the input
            (``folded_area_before``) and of every iterate (``history[k]["negative_area_fraction"]``); costs one
            Gauss-node evaluation of det J per iteration.

    Returns:
        A :class:`NonlinearResult`.
    """
    if spline.dim != 2:
        raise ParameterizationError(f"the nonlinear method needs a planar map (d = 2); got d = {spline.dim}")
    if damping not in ("lm", "none"):
        raise ParameterizationError(f"damping must be 'lm' or 'none'; got {damping!r}")
    if max_iter < 0:
        raise ParameterizationError(f"max_iter must be >= 0; got {max_iter}")
    weights = dict(PAPER_WEIGHTS if weights is None else weights)
    space = spline.space
    c = np.asarray(spline.coefficients, dtype=float)
    lo, hi = c.min(axis=0), c.max(axis=0)
    centre, scale = (lo + hi) / 2, float(np.hypot(*(hi - lo))) or 1.0
    cn = (c - centre) / scale
    free = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    if free.size == 0:
        raise ParameterizationError("the space has no inner coefficients to move; refine it first")
    res = Residuals(space, cn, free, weights, untangle, untangle_threshold, order, eps, untangle_order)

    def to_spline(x: np.ndarray) -> THBSpline:
        out = c.copy()
        out[free] = res.unpack(x) * scale + centre
        return THBSpline(space, out)

    x = res.pack(cn[free])
    r, h, g = res.normal_equations(res.unpack(x))
    f = float(r @ r)
    f0, terms0 = f, res.terms(res.unpack(x))
    history: list[dict[str, float]] = []
    folded0 = quality.negative_jacobian_area_fraction(spline) if track_folded else None
    certified, _ = certified_regular(spline) if stop_when_regular else (False, 0.0)
    stopped_by = "certified_regular" if certified else "max_iter"
    mu = mu0 if damping == "lm" else GAUSS_NEWTON_SHIFT
    it = 0
    current = spline
    while not certified and it < max_iter:
        t_start = time.perf_counter()
        d = h.diagonal()
        d = np.maximum(d, DIAGONAL_FLOOR * max(float(d.max()), TINY))
        accepted = False
        for trial in range(1, 31):
            step = solve_spd(h + sp.diags(mu * d), -g[:, None])[:, 0]
            x_new = x + step
            r_new = res.values(res.unpack(x_new))
            f_new = float(r_new @ r_new)
            if damping == "none" and np.isfinite(f_new):
                accepted = True
                break
            if np.isfinite(f_new) and f_new < f:
                accepted = True
                break
            mu *= 4.0
        if not accepted:
            stopped_by = "converged"
            break
        it += 1
        decrease = f - f_new
        x, f = x_new, f_new
        mu = max(mu / 3.0, MU_MIN) if damping == "lm" else GAUSS_NEWTON_SHIFT
        r, h, g = res.normal_equations(res.unpack(x))
        current = to_spline(x)
        entry = {"iteration": it, "functional": f, "mu": mu, "trials": trial, "step": float(np.abs(step).max())}
        if stop_when_regular:
            certified, min_det = certified_regular(current)
            entry["min_det_sample"] = float(min_det)
        if track_folded:
            entry["negative_area_fraction"] = quality.negative_jacobian_area_fraction(current)
        entry["seconds"] = time.perf_counter() - t_start
        history.append(entry)
        if certified:
            stopped_by = "certified_regular"
            break
        if damping == "lm" and decrease <= ftol * f:
            stopped_by = "converged"
            break
    if not stop_when_regular:
        certified, _ = certified_regular(current)
    return NonlinearResult(
        spline=current,
        iterations=it,
        stopped_by=stopped_by,
        functional_before=f0,
        functional_after=f,
        terms_before=terms0,
        terms_after=res.terms(res.unpack(x)),
        history=history,
        certified_regular=bool(certified),
        weights={k: float(weights.get(k, 0.0)) for k in TERMS},
        untangle=untangle,
        folded_area_before=folded0,
    )


#: The ``auto`` schedule, tried in order, each run starting from the input map:
#: 1. the paper's weights (s = 1, e = 0.001);
#: 2. the same plus a strong untangling term (weight 100, delta = 0.3): the folded linear result on the paper's
#:    puzzle domain becomes certified regular;
#: 3. the same with delta = 0.1 (the term acts only where det J falls below a tenth of its mean);
#: 4. thin-plate uniformity with a strong untangling term (u = 0.01, untangle 100).
#: Weaker untangling terms (weight 1 or 10) leave folds within 90 iterations, and a stronger one (1000) stalls
#: before the map is regular.
AUTO_SCHEDULE: tuple[dict[str, Any], ...] = (
    {"weights": {"s": 1.0, "e": 0.001}, "untangle": None},
    {"weights": {"s": 1.0, "e": 0.001}, "untangle": 100.0, "untangle_threshold": 0.3},
    {"weights": {"s": 1.0, "e": 0.001}, "untangle": 100.0, "untangle_threshold": 0.1},
    {"weights": {"u": 0.01}, "untangle": 100.0},
)


@dataclass
class AutoResult:
    """Outcome of :func:`optimize_auto`: the best run and a summary of every run tried."""

    best: NonlinearResult | None
    tried: list[dict[str, Any]] = field(default_factory=list)

    @property
    def spline(self) -> THBSpline | None:
        return None if self.best is None else self.best.spline


def optimize_auto(
    spline: THBSpline,
    schedule: Sequence[Mapping[str, Any]] = AUTO_SCHEDULE,
    max_iter: int = 90,
    stop_at_first: bool = False,
    **kwargs: Any,
) -> AutoResult:
    """Try each entry of ``schedule`` (dicts with ``weights``, ``untangle``, ``untangle_threshold``) and keep the best regular map.

    "Best" is the certified-regular result with the largest minimum scaled Jacobian
    (:func:`thbcad.quality.assess`); if none is certified, the one with the smallest fraction of parameter
    area with det J <= 0.  ``stop_at_first`` stops after the first certified-regular run.  ``tried`` lists,
    per run: weights, untangle, iterations, stopped_by, certified_regular, min_scaled_jacobian,
    negative_jacobian_area_fraction.  Extra keyword arguments go to :func:`optimize`.
    """
    best: NonlinearResult | None = None
    best_key: tuple[float, float] | None = None
    tried: list[dict[str, Any]] = []
    for entry in schedule:
        run = optimize(spline, weights=entry["weights"], untangle=entry.get("untangle"), max_iter=max_iter,
                       untangle_threshold=entry.get("untangle_threshold", 0.1), **kwargs)
        rep = quality.assess(run.spline)
        info = {
            "weights": dict(entry["weights"]),
            "untangle": entry.get("untangle"),
            "untangle_threshold": entry.get("untangle_threshold", 0.1),
            "iterations": run.iterations,
            "stopped_by": run.stopped_by,
            "certified_regular": rep.certified_regular,
            "min_scaled_jacobian": rep.min_scaled_jacobian,
            "negative_jacobian_area_fraction": rep.negative_jacobian_area_fraction,
        }
        tried.append(info)
        key = (
            (1.0, rep.min_scaled_jacobian) if rep.certified_regular else (0.0, -rep.negative_jacobian_area_fraction)
        )
        if best_key is None or key > best_key:
            best, best_key = run, key
        if stop_at_first and rep.certified_regular:
            break
    return AutoResult(best=best, tried=tried)
