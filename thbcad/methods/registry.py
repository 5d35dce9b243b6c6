"""The methods by name: each takes a :class:`~thbcad.boundary.Boundary` and :class:`MethodSettings` and
returns a :class:`MethodOutcome` (Falini, Speh, Juttler 2015: linear section 3, nonlinear section 4, indirect
section 5; ``auto`` tries them in turn and keeps the best certified map)."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from ..errors import ParameterizationError
from ..quality import ANALYSIS_SCALED_JACOBIAN, meets_boundary_tolerance, meets_tolerance
from .adaptive import Iteration, refine_loop
from .boundary_fit import BoundaryFit
from .options import MethodSettings
from .outcome import MethodOutcome

__all__ = ["METHODS", "AUTO_SCALED_JACOBIAN_TARGET", "AUTO_INDIRECT_TIME_FACTOR", "SMOOTH_LAMBDA",
           "AutoTimeBudget", "linear", "nonlinear", "indirect", "straight_quadrilateral", "bilinear", "auto"]


def linear(boundary: Any, settings: MethodSettings) -> MethodOutcome:
    """The linear direct method (section 3) in the shared adaptive loop (:mod:`thbcad.methods.linear`)."""
    from .linear import DEFAULT_LAMBDA, LinearProblem, initial_space

    fit = settings.fit
    lam = DEFAULT_LAMBDA if fit.lam is None else float(fit.lam)
    space, use_curves, kink_report = initial_space(boundary, fit.degree, fit.elements, fit.exact, fit.kinks)
    problem = LinearProblem(boundary.parameters, boundary.points, lam=lam, functional=fit.functional,
                            curves=boundary.curves if use_curves else None, scaled_energy=fit.scaled_energy)
    adapter = BoundaryFit(problem, boundary, fit.box, fit.neighbours)
    loop = refine_loop(adapter, space, fit.tol, max_levels=fit.max_levels, max_iterations=fit.max_iterations,
                       callback=settings.callback)
    return MethodOutcome.from_loop(loop, lam, problem.exact_used, {**problem.timings, **adapter.timings},
                                   {"kink_lines": kink_report})


def nonlinear(boundary: Any, settings: MethodSettings) -> MethodOutcome:
    """The nonlinear direct method (section 4): the linear result, then Gauss-Newton on the inner control
    points (:func:`thbcad.methods.nonlinear.optimize`; ``weights="auto"``: its documented schedule)."""
    return improve_nonlinear(linear(boundary, settings), settings)


def improve_nonlinear(start: MethodOutcome, settings: MethodSettings) -> MethodOutcome:
    """Gauss-Newton from a linear outcome; the linear outcome's details are kept."""
    from .nonlinear import optimize, optimize_auto

    opts = settings.nonlinear
    t0 = time.perf_counter()
    if opts.auto_weights:
        auto_run = optimize_auto(start.spline, max_iter=opts.max_iter, stop_at_first=True)
        res, tried = auto_run.best, auto_run.tried
    else:
        res = optimize(start.spline, weights=opts.weights, max_iter=opts.max_iter, untangle=opts.untangle)
        tried = None
    details = {
        **start.details,
        "iterations": int(res.iterations),
        "nonlinear_stopped_by": res.stopped_by,
        "weights": dict(res.weights),
        "untangle": res.untangle,
        "functional_before": float(res.functional_before),
        "functional_after": float(res.functional_after),
        "terms_before": {k: float(v) for k, v in res.terms_before.items()},
        "terms_after": {k: float(v) for k, v in res.terms_after.items()},
    }
    if tried is not None:
        details["weights_tried"] = tried
    timings = {**start.timings, "nonlinear": time.perf_counter() - t0}
    return replace(start, spline=res.spline, timings=timings, details=details, quality=None)


def indirect(boundary: Any, settings: MethodSettings) -> MethodOutcome:
    """The indirect method (section 5): BEM harmonic map, THB fit of its inverse, interior refinement."""
    from .indirect import DEFAULT_LAMBDA, indirect as run_indirect

    fit = settings.fit
    lam = DEFAULT_LAMBDA if fit.lam is None else float(fit.lam)
    res = run_indirect(boundary, degree=fit.degree, tol=fit.tol, max_levels=fit.max_levels,
                       elements=fit.elements[0], max_iterations=fit.max_iterations, lam=lam,
                       bem_elements=settings.indirect.bem_elements, callback=settings.callback)
    details = {"fit_error": float(res.fit_error), "bem_unknowns": int(res.bem_unknowns),
               "fit_history": res.history}
    history = tuple(Iteration(**{k: h[k] for k in Iteration.__dataclass_fields__}) for h in res.history)
    # indirect() assessed its map on the axis-aligned box; the API asks again only for another box
    return MethodOutcome(res.spline, history, res.stopped_by, lam, False, res.timings, details,
                         quality=res.quality if fit.box == "axis" else None)


#: ``auto`` gives a certified linear map the nonlinear step when the map's certified minimum scaled Jacobian
#: is below this, or below half the sine of the boundary's smallest corner angle when that is lower (at a
#: corner the scaled Jacobian cannot exceed the sine of its angle): the threshold below which a certified map
#: is reported as poor for analysis (:data:`thbcad.quality.ANALYSIS_SCALED_JACOBIAN`).
AUTO_SCALED_JACOBIAN_TARGET = ANALYSIS_SCALED_JACOBIAN


#: After a certified map below the target, ``auto`` still tries the indirect method, stopped after the adaptive
#: iteration that ends more than this many times the time auto had spent before it.  Indirect's time is not
#: known in advance: on puzzle3 it takes 53 s after auto's 17 s and lifts the certified bound from 0.031 to
#: 0.173; on the L-shaped polygon of tests/test_kinks.py it takes 195 s after 1.6 s, and folds.
AUTO_INDIRECT_TIME_FACTOR = 4.0
#: With a split to follow (``settings.split_follows``) the indirect method is on a budget even without a
#: certified map: AUTO_INDIRECT_TIME_FACTOR x auto's time so far, at least this many seconds (G+Smo's Curtain:
#: 410 s of single-patch attempts, all folded, before its split certified 517 patches).
SPLIT_FOLLOWS_INDIRECT_SECONDS = 30.0


#: When the linear map with C0 kink lines is not good enough and no split follows, ``auto`` tries the linear
#: method without kink lines (the kinks rounded within the tolerance) at this lambda, unless the user set one.
#: The kink lines of a map run across the whole square, and on a boundary with kinks in every side they fold
#: it: colorado (501 vertices, the fixture's corners, tol 4.4e-4, gmsh's transfinite mesh's boundary error)
#: folds with them in every method (linear, nonlinear, indirect: 13 s), and without them is certified with a
#: minimum scaled Jacobian of 0.980 after the quality stage at this lambda (178 DOFs, 0.5 s), 0.882 at the
#: default 1e-10 (whose boundary coefficients the stage cannot move follow the kinks more tightly). On the
#: other eleven outlines a single patch without kink lines folds at either lambda.
SMOOTH_LAMBDA = 1e-8
#: ... on a time budget of AUTO_INDIRECT_TIME_FACTOR x auto's time so far, at least this many seconds (it
#: stalls where the tolerance is finer than a smooth map can round the kinks to: colorado at 1e-4, 1.6 s).
SMOOTH_MIN_SECONDS = 5.0


class AutoTimeBudget(ParameterizationError):
    """An attempt of ``auto`` stopped because its time budget was spent (listed as that attempt's error)."""


def _with_deadline(settings: MethodSettings, seconds: float, why: str) -> MethodSettings:
    """The settings with a progress callback that raises :class:`AutoTimeBudget` after the adaptive iteration
    that ends past ``seconds`` from now (the caller's own callback still sees every iteration); ``why`` says
    how the budget was set."""
    deadline, user = time.perf_counter() + seconds, settings.callback

    def callback(entry: Any) -> None:
        if user is not None:
            user(entry)
        if time.perf_counter() > deadline:
            raise AutoTimeBudget(f"stopped after iteration {entry.iteration + 1}: its time budget of {seconds:.1f} s "
                                 f"({why}) was spent")

    return replace(settings, callback=callback)


def straight_quadrilateral(boundary: Any, settings: MethodSettings) -> bool:
    """The boundary's four sides stray from their chords by at most
    :data:`~thbcad.methods.quadrilateral.CHORD_SHARE` of the tolerance and its corners make a strictly convex
    quadrilateral (:func:`~thbcad.methods.quadrilateral.convex_quadrilaterals`): :func:`bilinear` applies.
    Not where the settings' space keeps exact side curves exactly (Remark 1, ``exact``): the user's curves,
    parameterization included, stay the map's sides then."""
    from ..boundary.batch import BoundaryBatch
    from ..geometry.polygon import box_diagonal
    from .linear import initial_space
    from .quadrilateral import chord_limits, convex_quadrilaterals

    fit = settings.fit
    if fit.exact and boundary.curves is not None and initial_space(boundary, fit.degree, fit.elements, fit.exact,
                                                                   fit.kinks)[1]:
        return False  # the linear method's space keeps the curves
    batch = BoundaryBatch.of([boundary])
    tol_absolute = fit.tol * box_diagonal(boundary.points, fit.box)
    return bool(convex_quadrilaterals(batch, chord_limits(batch, tol_absolute))[0])


def bilinear(boundary: Any, settings: MethodSettings) -> MethodOutcome:
    """The bilinear map of the corners of a boundary that :func:`straight_quadrilateral` accepts
    (:func:`~thbcad.methods.quadrilateral.bilinear_maps`), in the level-0 space of the settings: no fit.  It runs
    every side at constant speed whatever parameters the input's samples had (a side with a non-uniform
    parameterization is the same segment), so it is made for the input's samples at their chord-length
    parameters (the outcome's ``boundary``; exact side curves kept for the geometric error) and assessed against
    them.  Its scaled Jacobian is smallest at a corner, where it is the sine of the corner's angle for any map
    with these sides (:mod:`thbcad.quality_bilinear`), so no map of the boundary has a larger minimum and the
    quality stage does not run on it (``details["bilinear"]``)."""
    from ..boundary import Boundary
    from ..boundary.batch import BoundaryBatch
    from ..quality import assess
    from .quadrilateral import bilinear_maps

    spline = bilinear_maps(BoundaryBatch.of([boundary]), settings.fit.degree, settings.fit.elements)[0]
    chords = replace(boundary, parameters=Boundary.of_patch_ring(boundary.points, boundary.corners).parameters,
                     parameterization="chord",
                     notes=(*boundary.notes, "chord-length parameters: the bilinear map of the corners"))
    quality = assess(spline, chords, box=settings.fit.box, tol=settings.fit.tol, boundary=chords)
    return MethodOutcome(spline, (), "tolerance", float("nan"), details={"bilinear": True}, quality=quality,
                         boundary=chords)


def _has_kink_lines(outcome: MethodOutcome | None) -> bool:
    """The outcome's space has C0 kink lines (its ``details["kink_lines"]``)."""
    report = (outcome.details.get("kink_lines") if outcome is not None else None) or {}
    return bool(report.get("u") or report.get("v"))


def _corner_limit(boundary: Any) -> float:
    """The sine of the boundary's worst corner angle, 0 for a corner at 0 or 180+ degrees: no map's scaled
    Jacobian exceeds it there."""
    angles = np.radians(np.asarray(boundary.corner_angles, dtype=float))
    return max(0.0, float(np.sin(angles).min()))


def _scaled_jacobian_target(boundary: Any) -> float:
    """min(AUTO_SCALED_JACOBIAN_TARGET, :func:`_corner_limit` / 2)."""
    return float(min(AUTO_SCALED_JACOBIAN_TARGET, 0.5 * _corner_limit(boundary)))


def _rank(outcome: MethodOutcome, tol: float) -> tuple[float, float, float, float]:
    """What ``auto`` maximises: certified first, then the tolerance met, then the certified minimum scaled
    Jacobian, then the sampled one; among uncertified maps the least folded parameter area."""
    q = outcome.quality
    if q.certified_regular:
        met = meets_tolerance(q, tol)
        return (1.0, float(met), float(q.certified_min_scaled_jacobian), float(q.min_scaled_jacobian))
    return (0.0, 0.0, -float(q.negative_jacobian_area_fraction), float(q.min_scaled_jacobian))


def auto(boundary: Any, settings: MethodSettings) -> MethodOutcome:
    """The bilinear map where the boundary is a convex quadrilateral of straight sides
    (:func:`straight_quadrilateral`; it ends auto when certified within the tolerance: no map has a larger
    minimum scaled Jacobian), else linear, then (where the linear map has C0 kink lines, is not good enough, no
    split follows and the boundary is not a patch of one) linear without kink lines at :data:`SMOOTH_LAMBDA`
    on a time budget (at least :data:`SMOOTH_MIN_SECONDS`; it ends the search only within the tolerance), then
    the nonlinear improvement of the linear map with kink lines (the ``auto`` weight schedule), then indirect,
    keeping the best map found (:func:`_rank`: certified regular, then the tolerance met, then the certified
    minimum scaled Jacobian of :mod:`thbcad.quality_scaled`, then the sampled minimum;
    if none is certified, the one folding on the least parameter area).

    Which methods run: each in turn until one gives a map that is good enough, certified with a certified
    minimum scaled Jacobian of at least :data:`AUTO_SCALED_JACOBIAN_TARGET` (or half the sine of the smallest
    corner angle, when lower): a certified linear map of good quality ends auto at once (the common case).
    When the linear or nonlinear map is certified (but below the target), the indirect method gets a
    time budget of :data:`AUTO_INDIRECT_TIME_FACTOR` times the time auto has spent so far: it is stopped
    after the adaptive iteration that ends past it (:class:`AutoTimeBudget`, listed as its error), so auto
    takes at most about 5 times as long as the certified map it already has, plus one indirect iteration;
    with no certified map it runs to its end, unless a split into patches follows (``settings.split_follows``:
    then at least :data:`SPLIT_FOLLOWS_INDIRECT_SECONDS`).  With a split to follow, a linear map that misses the
    tolerance gets no nonlinear step either (it keeps the boundary, so the map would miss it still), and neither
    step follows a polyline's linear map that is not good enough, nor a certified linear map within the tolerance
    of a boundary with a corner whose sine is below :data:`~thbcad.quality.ANALYSIS_SCALED_JACOBIAN` (every map is
    poor for analysis there, and is split): the split's patches follow its kinks (the quick test of random polygons
    in tests/test_polygon_properties.py: 46 s, 38 of them in the nonlinear steps of single patches, and 13 s
    without them). On a patch of a split face (``settings.patch_of_split``) a certified map within the tolerance
    is good enough (hungary: one patch's indirect attempts after a certified nonlinear map took 33 of the face's
    72 s). ``details["tried"]`` lists every attempt with its figures (method, the variant where there is one,
    certified_regular, certified_min_scaled_jacobian, min_scaled_jacobian, boundary_error (geometric),
    fit_residual, negative_jacobian_area_fraction, dofs, seconds: the method's own time plus its
    assessment, the nonlinear step's without the linear map it starts from), ``details["chosen_method"]``
    the one returned.  An attempt that fails (a :class:`~thbcad.errors.ThbcadError` or any internal error of
    the method) is an entry with its ``error`` and its ``seconds``, and the next method is tried.

    Raises:
        ParameterizationError: no attempt gave a result (the message lists every attempt's reason).
    """
    from ..quality import assess

    fit = settings.fit
    started = time.perf_counter()
    target = _scaled_jacobian_target(boundary)
    attempts: list[dict] = []
    candidates: list[tuple[str, MethodOutcome]] = []

    def attempt(name: str, run: Callable[[], MethodOutcome], variant: str | None = None) -> MethodOutcome | None:
        t0 = time.perf_counter()
        labels = {"method": name} if variant is None else {"method": name, "variant": variant}
        try:
            outcome = run()
            # an outcome assessed already (indirect's, on the same box) is not assessed again
            q = outcome.quality or assess(outcome.spline, boundary, box=fit.box, tol=fit.tol)
        except Exception as exc:  # noqa: BLE001 -- one method's failure must not cost the others' results
            attempts.append({**labels, "error": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0})
            return None
        attempts.append({**labels, "certified_regular": bool(q.certified_regular),
                         "certified_min_scaled_jacobian": q.certified_min_scaled_jacobian,
                         "min_scaled_jacobian": q.min_scaled_jacobian,
                         "boundary_error": q.geometric_boundary_error, "fit_residual": q.boundary_error,
                         "negative_jacobian_area_fraction": q.negative_jacobian_area_fraction,
                         "dofs": int(outcome.spline.space.num_functions), "seconds": time.perf_counter() - t0})
        judged = replace(outcome, quality=q)
        candidates.append((name, judged))
        return judged

    def finish(chosen: str, best: MethodOutcome, kink_lines: Any) -> MethodOutcome:
        return replace(best, details={**best.details, "tried": attempts, "chosen_method": chosen,
                                      "kink_lines": kink_lines, "auto_scaled_jacobian_target": target})

    # maps that end the search only within the tolerance (the map without kink lines rounds the kinks: it is
    # certified and smooth where it misses, and the maps with kink lines may meet it)
    within_tolerance_only: set[int] = set()  # their ids

    def good() -> bool:
        return any(c.quality.certified_regular and (c.quality.certified_min_scaled_jacobian >= target or (
            settings.patch_of_split and meets_tolerance(c.quality, fit.tol)))
            and (id(c) not in within_tolerance_only or meets_tolerance(c.quality, fit.tol)) for _, c in candidates)

    quad = attempt("bilinear", lambda: bilinear(boundary, settings)) if straight_quadrilateral(boundary, settings) \
        else None
    fallback = []
    if quad is not None:
        # a bilinear map is no fit: its residual says how its constant speed differs from the samples'
        # parameters, and the tolerance is the geometric figure's (the sides stray from their chords by less)
        if quad.quality.certified_regular and meets_boundary_tolerance(quad.quality, boundary, fit.tol, fit.box):
            return finish("bilinear", quad, None)
        # listed among the attempts, but the fitted maps compete without it (its certified bound, a corner's
        # sine, would end the search below although it misses the tolerance); kept only if none is made
        fallback.append(candidates.pop())
    first = attempt("linear", lambda: linear(boundary, settings))
    first_met = first is not None and meets_tolerance(first.quality, fit.tol)
    # with a split to follow, a polyline's single patch ends with its linear map (the split's patches follow
    # the kinks at its vertices), and so does one whose corner keeps every map's scaled Jacobian below the
    # analysis threshold once its linear map is certified within the tolerance: it is split anyway, as poor for
    # analysis whatever the map (as1-tu-203's disks, four corners of 178.5 degrees: 3.2 s of attempts each)
    ends_with_linear = settings.split_follows and (boundary.is_polyline or (
        first is not None and first.quality.certified_regular and first_met
        and _corner_limit(boundary) < ANALYSIS_SCALED_JACOBIAN))
    if not good() and not (settings.split_follows or settings.patch_of_split) and _has_kink_lines(first):
        lam = SMOOTH_LAMBDA if fit.lam is None else fit.lam
        smooth = replace(settings, fit=replace(fit, kinks=False, lam=lam))
        budget = max(AUTO_INDIRECT_TIME_FACTOR * (time.perf_counter() - started), SMOOTH_MIN_SECONDS)
        why = f"{AUTO_INDIRECT_TIME_FACTOR:g} x auto's time before it, at least {SMOOTH_MIN_SECONDS:g} s"
        smooth_first = attempt("linear", lambda: linear(boundary, _with_deadline(smooth, budget, why)),
                               variant=f"without kink lines, lambda {lam:g}")
        if smooth_first is not None:
            within_tolerance_only.add(id(smooth_first))
    if first is not None and not good() and (first_met or not settings.split_follows) and not ends_with_linear:
        schedule = replace(settings, nonlinear=replace(settings.nonlinear, weights="auto"))
        attempt("nonlinear", lambda: improve_nonlinear(first, schedule))
    if not good() and not ends_with_linear:
        # after a certified map the indirect method gets a time budget; without one, all the time it needs,
        # unless a split follows
        certified = any(c.quality.certified_regular for _, c in candidates)
        budget = AUTO_INDIRECT_TIME_FACTOR * (time.perf_counter() - started)
        why = f"{AUTO_INDIRECT_TIME_FACTOR:g} x auto's time before it"
        if settings.split_follows and not certified and budget < SPLIT_FOLLOWS_INDIRECT_SECONDS:
            budget, why = SPLIT_FOLLOWS_INDIRECT_SECONDS, "the least time before a split"
        bounded = certified or settings.split_follows
        attempt("indirect", lambda: indirect(boundary, _with_deadline(settings, budget, why) if bounded else settings))
    pool = candidates or fallback
    if not pool:
        reasons = "; ".join(f"{a['method']}: {a['error']}" for a in attempts)
        raise ParameterizationError(f"method auto: no method gave a map ({reasons}); check the boundary "
                                    "(corners, kinks, narrow parts) or try another --method with other settings")
    chosen, best = max(pool, key=lambda c: _rank(c[1], fit.tol))
    # the kink lines are those of the chosen map's linear start (the indirect map's: the first linear attempt's)
    return finish(chosen, best, best.details.get("kink_lines", (first or best).details.get("kink_lines")))


#: name -> callable(boundary, settings) -> MethodOutcome
METHODS: dict[str, Callable[[Any, MethodSettings], MethodOutcome]] = {
    "linear": linear,
    "nonlinear": nonlinear,
    "indirect": indirect,
    "auto": auto,
}
