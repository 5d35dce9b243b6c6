"""``thbcad.parameterize``: from a boundary to a THB-spline map with its quality report.

One call runs a method of Falini, Speh, Juttler (2015) inside the shared adaptive loop
(:mod:`thbcad.methods.adaptive`) and returns a :class:`Result`. Methods are dispatched by name through
:data:`METHODS`: "linear" (section 3), "nonlinear" (section 4), "indirect" (section 5) and "auto" (each in
turn until the map is certified regular).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from .errors import FormatError, ParameterizationError
from .methods.adaptive import Iteration, mark_boundary_cells, refine_loop, tensor_product_dofs

__all__ = ["Result", "parameterize", "METHODS", "DEFAULT_MAX_LEVELS", "OUTPUT_TYPES"]

DEFAULT_MAX_LEVELS = 12
#: The parameter corners (0,0), (1,0), (1,1), (0,1) of the unit square, in the Boundary's corner order.
SQUARE_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
DEFAULT_MAX_ITERATIONS = 25
#: Output file endings :meth:`Result.save` writes.
OUTPUT_TYPES = (".json", ".xml")


@dataclass
class Result:
    """A parameterization and what is known about it.

    Attributes:
        spline: the map s: [0,1]^2 -> R^2 (:class:`thbcad.THBSpline`), in the input's units.
        quality: :class:`thbcad.quality.QualityReport` of the final map (boundary error over the input samples).
        history: one :class:`~thbcad.methods.adaptive.Iteration` per solve of the adaptive loop.
        boundary: the :class:`thbcad.Boundary` that was parameterized.
        method: the method's name; ``degree``, ``tol``, ``lam``, ``functional``: the settings used.
        stopped_by: why the adaptive loop stopped ("tolerance", "max_levels", "max_iterations",
            "no_new_functions", "stalled").
        tolerance_met: the boundary error is at most ``tol``.
        seconds: wall time of the whole call; ``timings``: seconds per stage (assembly, solve, quality, ...).
        exact_boundary: the boundary coefficients were fixed from exact curves (paper's Remark 1).
    """

    spline: Any
    quality: Any
    history: list[Iteration]
    boundary: Any
    method: str
    degree: tuple[int, int]
    tol: float
    lam: float
    functional: str
    stopped_by: str
    tolerance_met: bool
    seconds: float
    box: str = "axis"
    exact_boundary: bool = False
    timings: dict = field(default_factory=dict)
    #: plane frame of a CAD face (``thbcad.cad.PlaneFrame``: 2-D map -> 3-D plane), None for 2-D input
    frame: Any = None
    #: method-specific report entries (nonlinear: Gauss-Newton iterations, functional before/after; indirect:
    #: fit error, BEM unknowns; auto: the attempts made)
    details: dict = field(default_factory=dict)

    @property
    def levels(self) -> int:
        return int(self.spline.space.num_levels)

    @property
    def dofs(self) -> int:
        return int(self.spline.space.num_functions)

    @property
    def tensor_product_dofs(self) -> int:
        return tensor_product_dofs(self.spline.space)

    @property
    def corners(self) -> list[int]:
        """Indices, in the caller's original point (or curve sample) sequence, of the four corners used."""
        b = self.boundary
        return [int(i) for i in b.source_indices[b.corners]]

    @property
    def ok(self) -> bool:
        """What the command line calls success: tolerance met and certified regular."""
        return bool(self.tolerance_met and self.quality.certified_regular)

    def report(self) -> dict:
        """The JSON-ready report with the keys of ``shared/DESIGN.md`` and more."""
        q = self.quality.to_dict()
        d = {
            "method": self.method,
            "degree": list(self.degree),
            "levels": self.levels,
            "dofs": self.dofs,
            "tensor_product_dofs": self.tensor_product_dofs,
            "boundary_error": q["boundary_error"],
            "boundary_error_absolute": q["boundary_error_absolute"],
            "boundary_error_box": self.box,
            "regular": q["regular"],
            "certified_regular": q["certified_regular"],
            "min_det_j": q["min_det_j"],
            "negative_jacobian_area_fraction": q["negative_jacobian_area_fraction"],
            "min_scaled_jacobian": q["min_scaled_jacobian"],
            "mean_scaled_jacobian": q["mean_scaled_jacobian"],
            "iterations": len(self.history),
            "seconds": float(self.seconds),
            "tolerance": float(self.tol),
            "tolerance_met": bool(self.tolerance_met),
            "stopped_by": self.stopped_by,
            "lambda": float(self.lam),
            "functional": self.functional,
            "exact_boundary": bool(self.exact_boundary),
            "corners": self.corners,
            "corners_automatic": bool(self.boundary.corners_automatic),
            "corner_angles": [float(a) for a in self.boundary.corner_angles],
            "boundary_points": int(len(self.boundary)),
            "uncertified_cells": q["uncertified_cells"],
            "proven_singular_cells": q["proven_singular_cells"],
            "orthogonality": q["orthogonality"],
            "skewness": q["skewness"],
            "eccentricity": q["eccentricity"],
            "history": [h.to_dict() for h in self.history],
            "timings": {k: float(v) for k, v in self.timings.items()},
            "notes": list(self.boundary.notes),
        }
        d["adaptive_iterations"] = d["iterations"]
        d.update(self.details)
        return d

    def save(self, path: str | os.PathLike) -> None:
        """Write the map atomically: ``.json`` (thbcad's lossless format) or ``.xml`` (G+Smo ``THBSpline2``)."""
        check_output_path(path)
        ext = os.path.splitext(os.fspath(path))[1].lower()
        if ext == ".json":
            from .splines.json_format import save

            save(self.spline, path)
        else:
            from .io.gismo import write_gismo

            write_gismo(self.spline, path)

    # --- CAD out (issue 6): delegates to thbcad.outputs; the result's frame places it in 3-D ---------
    def to_faces(self, single_patch: bool = False, tol: float = 1e-6) -> list:
        """build123d Faces of the exact B-spline patches (or one fitted patch), in the face's original plane."""
        from .outputs import result_to_faces

        return result_to_faces(self, single_patch=single_patch, tol=tol)

    def to_step(self, path: str | os.PathLike, single_patch: bool = False, tol: float = 1e-6) -> str:
        """Write the exact patches (sewn shell) or one fitted patch to a STEP file, in the original plane."""
        from .outputs import result_to_step

        return result_to_step(self, path, single_patch=single_patch, tol=tol)

    def to_mesh(self, kind: str = "quad", per_cell: int = 4, target_edge: float | None = None,
                refine_inverted: bool = True) -> Any:
        """:class:`thbcad.export.mesh.Mesh` of the map (det_J, scaled_jacobian, uv), in the original plane; leaves
        with inverted straight elements where the map is regular get finer elements unless
        ``refine_inverted`` is False (:func:`thbcad.export.mesh.mesh`)."""
        from .outputs import result_to_mesh

        return result_to_mesh(self, kind=kind, per_cell=per_cell, target_edge=target_edge,
                              refine_inverted=refine_inverted)


def check_output_path(path: str | os.PathLike) -> None:
    """Raise :class:`FormatError` for an output ending :meth:`Result.save` cannot write."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in OUTPUT_TYPES:
        raise FormatError(
            f"{os.fspath(path)}: cannot write {ext or 'files without an ending'!r} yet; use "
            + " or ".join(OUTPUT_TYPES)
        )


# ------------------------------------------------------------------------------------------ methods
def _boundary_from(obj, corners, force: bool):
    from .boundary import Boundary

    if isinstance(obj, Boundary):
        if corners is not None:
            if obj.curves is not None or obj.parameterization == "curve":
                raise ParameterizationError(
                    "corners= cannot re-corner a Boundary built from curves; pass the file path instead")
            return Boundary.from_points(obj.points, corners=corners, parameterization=obj.parameterization,
                                        force=force)
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return Boundary.from_file(obj, corners=corners, force=force)
    return Boundary.from_points(np.asarray(obj, dtype=float), corners=corners, force=force)


_CAD_SUFFIXES = (".step", ".stp", ".brep", ".brp")


def _cad_boundary(obj, corners, face, degree=None, sample_tol=None):
    """(Boundary, PlaneFrame, details) for a CAD face (``.wrapped`` / TopoDS) or a STEP/BREP path with ``face``;
    None for other input. Goes through ``thbcad.cad.face_boundary(...).boundary_and_sides(degree)``: with the
    space's ``degree``, sides that are single line/B-spline edges become exact curves (Remark 1) when all four
    are; details["cad_sides"] says which sides are exact and why the others are not."""
    from .cad.faces import is_cad_object

    is_path = isinstance(obj, (str, os.PathLike)) and os.fspath(obj).lower().endswith(_CAD_SUFFIXES)
    if not is_path and not is_cad_object(obj):
        if face is not None:
            raise ParameterizationError("face= selects a face of a STEP/BREP file or CAD model; the input is neither")
        if sample_tol is not None:
            raise ParameterizationError("sample_tol= sets the sampling of a CAD face's edges; the input is no CAD face")
        return None
    from .cad import face_boundary, read_faces

    if is_path or face is not None:
        refs = read_faces(obj, 0 if face is None else int(face))
        target, index = refs[0].face, refs[0].index
    else:
        target, index = obj, None
    extra = {} if sample_tol is None else {"tolerance": sample_tol}
    fb = face_boundary(target, corners=None if corners in (None, "auto") else corners, index=index, **extra)
    boundary, sides = fb.boundary_and_sides(degree)
    return boundary, fb.frame, ({} if degree is None else {"cad_sides": [s.to_dict() for s in sides]})


class _BoundaryFit:
    """The adaptive-loop adapter of a boundary-fitting method: error and marking over the input samples."""

    def __init__(self, problem, boundary, box: str, neighbours: int | None):
        from .quality import _box_diagonal

        self.problem = problem
        self.parameters = np.asarray(boundary.parameters, dtype=float)
        self.points = np.asarray(boundary.points, dtype=float)
        self.reference = _box_diagonal(self.points, box)
        self.corner_angles = np.asarray(boundary.corner_angles, dtype=float)
        self.neighbours = neighbours
        self.timings = {"marking": 0.0}

    def solve(self, space):
        return self.problem.solve(space)

    def mark(self, spline, tol: float):
        """Boundary error over the samples and the boundary cells to refine.

        det J at a parameter corner is fixed by the three boundary coefficients there, so only a finer boundary
        fit recovers the corner's angle (rounded corners, circles split at four points). A corner where the map
        folds (scaled Jacobian <= 0) marks its cells and keeps the error reported to the loop at 2 ``tol`` at
        least, so the loop goes on (or stalls) rather than stop there; a corner that is only much flatter than
        the input (below half the sine of its interior angle) joins the refinement whenever the samples ask
        for one.
        """
        t0 = time.perf_counter()
        err = np.linalg.norm(spline.evaluate(self.parameters) - self.points, axis=1) / self.reference
        worst = float(err.max())
        cells = mark_boundary_cells(spline.space, self.parameters, err, tol, self.neighbours) if worst > tol \
            else np.empty((0, 3), dtype=np.int64)
        scaled, expected = self._corner_scaled_jacobians(spline)
        folded = scaled <= 0.0
        flat = folded | ((scaled < 0.5 * expected) & (worst > tol))
        if flat.any():
            corner_cells = mark_boundary_cells(spline.space, SQUARE_CORNERS, flat.astype(float), 0.5,
                                               self.neighbours)
            cells = np.unique(np.vstack([cells, corner_cells]), axis=0)
        if folded.any():
            worst = max(worst, 2.0 * tol)
        self.timings["marking"] += time.perf_counter() - t0
        return worst, cells

    def _corner_scaled_jacobians(self, spline) -> tuple[np.ndarray, np.ndarray]:
        """Scaled Jacobians of the map at the four parameter corners, and the sines of the input's angles."""
        jac = spline.jacobian(SQUARE_CORNERS)
        su, sv = jac[:, :, 0], jac[:, :, 1]
        det = su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
        norms = np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1)
        scaled = np.divide(det, norms, out=np.zeros(4), where=norms > 0)
        return scaled, np.sin(np.radians(np.clip(self.corner_angles, 0.0, 180.0)))


def _initial_space(boundary, degree, elements, exact: bool, kinks: bool = True):
    """(level-0 THBSpace, exact curves usable, kink report): the uniform grid of ``elements``, with the knots of
    exact side curves (Remark 1) and, with ``kinks``, C0 knot lines through the kinks inside sides
    (:mod:`thbcad.methods.linear`, "Kinks inside sides")."""
    from .splines.knots import MAX_KINK_LINES, curve_base_knots, kink_lines, level0_knots
    from .splines.thb import THBSpace

    found = boundary.kinks() if kinks else []
    u_lines, v_lines, dropped = kink_lines(found)
    report = {"enabled": bool(kinks), "found": [k.to_dict() for k in found], "u": u_lines.tolist(),
              "v": v_lines.tolist(), "dropped": int(dropped), "max_lines": MAX_KINK_LINES}
    if exact and boundary.curves is not None:
        knots = curve_base_knots(boundary.curves, degree, elements, lines=(u_lines, v_lines))
        if knots is not None:
            return THBSpace(degree=degree, knots=knots), True, report
    if u_lines.size or v_lines.size:
        knots = [level0_knots(d, ne, ln) for d, ne, ln in zip(degree, elements, (u_lines, v_lines))]
        if all(k is not None for k in knots):
            return THBSpace(degree=degree, knots=tuple(knots)), False, report
        report.update(u=[], v=[], dropped=int(u_lines.size + v_lines.size + dropped))
    return THBSpace(degree=degree, elements=elements), False, report


def _linear(boundary, *, degree, tol, max_levels, max_iterations, lam, functional, elements, box, exact,
            neighbours, callback, options):
    """The linear direct method (paper section 3) in the shared adaptive loop."""
    from .methods.linear import DEFAULT_LAMBDA, LinearProblem

    lam = DEFAULT_LAMBDA if lam is None else float(lam)
    space, use_curves, kink_report = _initial_space(boundary, degree, elements, exact, options.get("kinks", True))
    problem = LinearProblem(boundary.parameters, boundary.points, lam=lam, functional=functional,
                            curves=boundary.curves if use_curves else None)
    fit = _BoundaryFit(problem, boundary, box, neighbours)
    loop = refine_loop(fit, space, tol, max_levels=max_levels, max_iterations=max_iterations, callback=callback)
    timings = {**problem.timings, **fit.timings}
    return loop, lam, problem.exact_used, timings, {"kink_lines": kink_report}


def _nonlinear(boundary, **settings):
    """The nonlinear direct method (paper section 4): the linear result, then Gauss-Newton on the inner
    control points (:func:`thbcad.methods.nonlinear.optimize`; ``weights="auto"``: its documented schedule)."""
    return _nonlinear_from(_linear(boundary, **settings), settings)


def _nonlinear_from(linear, settings):
    """Gauss-Newton from a linear result (the 5-tuple of :data:`METHODS`); its details are kept."""
    from dataclasses import replace

    from .methods.nonlinear import optimize, optimize_auto

    loop, lam, exact, linear_timings, linear_details = linear
    timings = dict(linear_timings)
    opts = settings["options"]
    t0 = time.perf_counter()
    weights = opts.get("weights")
    if isinstance(weights, str) and weights.lower() == "auto":
        auto = optimize_auto(loop.spline, max_iter=opts["max_iter"], stop_at_first=True)
        res, tried = auto.best, auto.tried
    else:
        res = optimize(loop.spline, weights=weights, max_iter=opts["max_iter"], untangle=opts.get("untangle"))
        tried = None
    timings["nonlinear"] = time.perf_counter() - t0
    details = {
        **linear_details,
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
        details["tried"] = tried
    return replace(loop, spline=res.spline), lam, exact, timings, details


def _indirect(boundary, *, degree, tol, max_levels, max_iterations, lam, functional, elements, box, exact,
              neighbours, callback, options):
    """The indirect method (paper section 5): BEM harmonic map, THB fit of its inverse, interior refinement."""
    from .methods.adaptive import Iteration, LoopResult
    from .methods.indirect import indirect

    kwargs = dict(degree=degree, tol=tol, max_levels=max_levels, elements=elements[0],
                  max_iterations=max_iterations, bem_elements=options.get("bem_elements"), callback=callback)
    if lam is not None:
        kwargs["lam"] = float(lam)
    res = indirect(boundary, **kwargs)
    fields = Iteration.__dataclass_fields__
    history = [Iteration(**{k: (h["fit_error"] if k == "boundary_error" else h[k]) for k in fields})
               for h in res.history]
    loop = LoopResult(spline=res.spline, history=history, stopped_by=res.stopped_by,
                      tolerance_met=res.tolerance_met, error=res.fit_error)
    details = {"fit_error": float(res.fit_error), "bem_unknowns": int(res.bem_unknowns),
               "fit_history": res.history}
    return loop, kwargs.get("lam", float("nan")), False, dict(res.timings), details


def _auto(boundary, **settings):
    """Linear, then nonlinear (the ``auto`` weight schedule) if the map is not certified regular, then indirect
    if it still is not; keeps the first certified result, else the one folding on the least parameter area."""
    from .quality import assess

    attempts = []

    def judge(name, out):
        q = assess(out[0].spline, boundary.parameters, boundary.points, box=settings["box"])
        attempts.append({"method": name, "certified_regular": bool(q.certified_regular),
                         "boundary_error": q.boundary_error, "min_scaled_jacobian": q.min_scaled_jacobian,
                         "negative_jacobian_area_fraction": q.negative_jacobian_area_fraction,
                         "dofs": int(out[0].spline.space.num_functions)})
        return q

    candidates = []
    linear = _linear(boundary, **settings)
    q = judge("linear", linear)
    candidates.append((q, linear))
    if not q.certified_regular:
        opts = {**settings["options"], "weights": "auto"}
        nonlinear = _nonlinear_from(linear, {**settings, "options": opts})
        q = judge("nonlinear", nonlinear)
        candidates.append((q, nonlinear))
    if not q.certified_regular:
        try:
            indirect = _indirect(boundary, **settings)
        except ParameterizationError as exc:
            attempts.append({"method": "indirect", "error": str(exc)})
        else:
            q = judge("indirect", indirect)
            candidates.append((q, indirect))
    certified = [c for c in candidates if c[0].certified_regular and c[0].boundary_error <= settings["tol"]]
    certified = certified or [c for c in candidates if c[0].certified_regular]
    _, best = certified[0] if certified else min(candidates, key=lambda c: c[0].negative_jacobian_area_fraction)
    loop, lam, exact, timings, details = best
    chosen = attempts[[c[1] for c in candidates].index(best)]["method"]
    # the kink lines are those of the linear (and nonlinear) attempts' space, whichever attempt was chosen
    return loop, lam, exact, timings, {**details, "attempts": attempts, "chosen_method": chosen,
                                       "kink_lines": linear[4]["kink_lines"]}


#: name -> callable(boundary, **settings) -> (LoopResult, lambda used, exact boundary used, timings, details)
METHODS: dict[str, Callable] = {
    "linear": _linear,
    "nonlinear": _nonlinear,
    "indirect": _indirect,
    "auto": _auto,
}


def parameterize(
    boundary_or_path,
    method: str = "linear",
    degree: int | Sequence[int] = 3,
    tol: float = 1e-5,
    max_levels: int = DEFAULT_MAX_LEVELS,
    lam: float | None = None,
    functional: str = "uniformity",
    corners: Sequence[int] | str | None = None,
    *,
    elements: int | Sequence[int] = 4,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    box: str = "axis",
    exact: bool = True,
    neighbours: int | None = None,
    force: bool = False,
    callback: Callable[[Iteration], None] | None = None,
    face: int | None = None,
    weights: dict | str | None = None,
    max_iter: int = 90,
    untangle: float | None = None,
    bem_elements: int | None = None,
    sample_tol: float | None = None,
    kinks: bool = True,
) -> Result:
    """Parameterize a planar domain by a THB-spline map with adaptive boundary refinement.

    Args:
        boundary_or_path: a :class:`thbcad.Boundary`, an (n, 2) array of boundary points, a file
            (``.csv``/``.txt`` points, G+Smo ``.xml`` curves, ``.step``/``.stp``/``.brep`` with ``face``), or a
            CAD face (build123d/CadQuery object with ``.wrapped``, a ``TopoDS_Face``); a CAD face is sampled by
            :func:`thbcad.cad.face_boundary` and ``Result.frame`` keeps its plane.
        method: "linear" (the paper's section 3), "nonlinear" (section 4: the linear result improved by
            Gauss-Newton on quality functionals), "indirect" (section 5: harmonic map by BEM, THB fit of its
            inverse) or "auto" (linear, then nonlinear if the map is not certified regular, then indirect).
        degree: bidegree p (or (p, q)).
        tol: tolerance of the boundary error max_i |s(t_i) - b_i| / (diagonal of the input's bounding box).
        max_levels: the number of levels the hierarchy may reach.
        lam: lambda of the functional, dimensionless (see :mod:`thbcad.methods.linear`; default 1e-10).
        functional: "uniformity" (Q_u, thin plate) or "length" (Q_l).
        corners: four indices of the points going to (0,0), (1,0), (1,1), (0,1), or None/"auto".
        elements: level-0 elements per direction.
        max_iterations: at most this many solves of the adaptive loop.
        box: "axis" (the paper's measure) or "oriented" (minimum rotated rectangle: rotation-invariant) for the
            diagonal the boundary error and the tolerance refer to.
        exact: keep exact B-spline side curves exactly when the space can represent them (Remark 1).
        neighbours: cells marked on either side of a marked boundary cell (default ceil((p + 1) / 2)).
        force: accept a reflex corner with a warning instead of an error.
        callback: called with each :class:`~thbcad.methods.adaptive.Iteration` (progress display).
        face: index of the face of a STEP/BREP file or multi-face CAD object (default 0 for files); for CAD
            input ``corners`` are as :func:`thbcad.cad.face_boundary` takes them (edge numbers or points).
        weights: nonlinear method: omega for "u", "l", "o", "s", "e" (default the paper's s = 1, e = 0.001), or
            "auto" for the schedule of :func:`thbcad.methods.nonlinear.optimize_auto`.
        max_iter: nonlinear method: Gauss-Newton iteration limit (the paper used 90).
        untangle: nonlinear method: weight of the term penalising det J below a small positive threshold.
        bem_elements: indirect method: boundary elements of the BEM (default from the boundary's size).
        sample_tol: CAD input: the relative sampling tolerance of the face's edges (``tolerance`` of
            :func:`thbcad.cad.face_boundary`, default 1e-3). With ``exact``, a CAD face whose four sides are each
            one line or polynomial B-spline edge keeps them as exact curves (``details["cad_sides"]``).
        kinks: linear, nonlinear and auto methods (their linear start): C0 knot lines (knots of multiplicity
            p) through the kinks inside sides (:meth:`thbcad.Boundary.kinks`), so that the map can follow them;
            ``details["kink_lines"]`` lists the kinks found and the u and v lines inserted. False: the plain
            grid (the behaviour before kink lines).

    Returns:
        :class:`Result`.

    Raises:
        BoundaryError, FormatError: bad input. ParameterizationError: unknown method or settings, singular system.

    Example:
        >>> from thbcad import domains, parameterize
        >>> r = parameterize(domains.wiggly_rectangle(), tol=1e-4)
        >>> r.tolerance_met, r.dofs < r.tensor_product_dofs
        (True, True)
    """
    t0 = time.perf_counter()
    name = str(method).lower()
    if name not in METHODS:
        raise ParameterizationError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    deg = tuple(int(d) for d in np.broadcast_to(np.atleast_1d(degree), (2,)))
    el = tuple(int(e) for e in np.broadcast_to(np.atleast_1d(elements), (2,)))
    if not (np.isfinite(tol) and tol > 0):
        raise ParameterizationError(f"tol must be a positive number, got {tol!r}")
    if int(max_levels) < 1:
        raise ParameterizationError(f"max_levels must be at least 1, got {max_levels!r}")
    if box not in ("axis", "oriented"):
        raise ParameterizationError(f"box must be 'axis' or 'oriented', not {box!r}")
    if name == "linear":  # reject settings early, before the boundary work
        from .methods.functionals import FUNCTIONALS

        if str(functional).lower() not in FUNCTIONALS:
            raise ParameterizationError(f"unknown functional {functional!r}; use 'length' or 'uniformity'")
    cad = _cad_boundary(boundary_or_path, corners, face, deg if exact else None, sample_tol)
    boundary, frame, cad_details = cad if cad is not None else (_boundary_from(boundary_or_path, corners, force),
                                                                None, {})
    if int(max_iter) < 0:
        raise ParameterizationError(f"max_iter must be non-negative, got {max_iter!r}")
    options = {"weights": weights, "max_iter": int(max_iter), "untangle": untangle, "bem_elements": bem_elements,
               "kinks": bool(kinks)}
    loop, lam_used, exact_used, timings, details = METHODS[name](
        boundary, degree=deg, tol=float(tol), max_levels=int(max_levels), max_iterations=int(max_iterations),
        lam=lam, functional=str(functional).lower(), elements=el, box=box, exact=exact, neighbours=neighbours,
        callback=callback, options=options)
    details = {**details, **cad_details}
    from .quality import assess

    tq = time.perf_counter()
    quality = assess(loop.spline, boundary.parameters, boundary.points, box=box)
    timings["quality"] = time.perf_counter() - tq
    return Result(
        spline=loop.spline, quality=quality, history=loop.history, boundary=boundary, method=name, degree=deg,
        tol=float(tol), lam=lam_used, functional=str(functional).lower(), stopped_by=loop.stopped_by,
        tolerance_met=bool(quality.boundary_error is not None and quality.boundary_error <= tol),
        seconds=time.perf_counter() - t0, box=box, exact_boundary=exact_used, timings=timings, frame=frame,
        details=details,
    )
