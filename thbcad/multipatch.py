"""Multi-patch parameterizations: a face with holes (or any face split on request) as conforming THB patches.

:func:`parameterize_region` splits a :class:`~thbcad.layout.Region` into four-sided patches
(:func:`thbcad.layout.split_region`), parameterizes every patch by the chosen single-patch method, and makes
every patch reproduce its straight sides exactly (:func:`thbcad.layout.snap_straight_sides`), so neighbouring
patches share each interface point for point whatever their refinement (C0 across interfaces). The tolerance
is the face's: a patch whose bounding box has diagonal d is fitted to ``tol * D / d``, D the face's diagonal,
so that every absolute boundary error is at most ``tol * D`` (less the simplification's bound, below). A region
whose rings are polylines (``Region.polyline``: point inputs) gives every patch points along its segments, at most
1/:data:`POLYLINE_SAMPLES_PER_PATCH` of the patch's perimeter apart and closer where needed: a fit at the
vertices alone leaves the map free between them, where it strays from a long straight segment and rounds a kink
by far more than the tolerance. Such a patch meets its tolerance by the geometric (Hausdorff) error against the
polyline; a patch of sampled curves (CAD edges, G+Smo curves) by the fit residual at the samples or, if larger,
the geometric error against the samples' polyline less how far that polyline may stray from the curves
(``Region.sampling_deviation``: a fit that meets the samples but swings out between them misses; it is fitted
again with points between the samples on a cubic Hermite interpolant of them). A polyline
region is simplified first, within :data:`~thbcad.layout.simplify.SIMPLIFICATION_SHARE` of the tolerance
(:func:`thbcad.layout.simplified`: steps and clusters of vertices smaller than that are merged, so they make no
thin patches), and its patches are fitted to the tolerance less the simplification's bound.

:class:`MultiPatchResult` is what :func:`thbcad.parameterize` returns for such a face: the patch results, the
layout, and checks of the whole: every patch certified regular, the patches' areas adding up to the face's
(shapely), and the largest distance between the two traces of every interface, measured.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

import numpy as np

from .collector import collector_paused
from .errors import BoundaryError, FormatError, ThbcadError
from .frozen import freeze_fields
from .geometry.polygon import pieces_for_max_length, subdivide_segments
from .geometry.square import interface_mismatch

__all__ = ["MultiPatchResult", "parameterize_region", "interface_gap"]

#: Samples per interface at which the two patches' traces are compared.
INTERFACE_SAMPLES = 33
#: A patch of a polyline region is fitted at points at most its perimeter over this apart, at first.
POLYLINE_SAMPLES_PER_PATCH = 256
#: While a patch's error is above the tolerance, it is fitted again with half the residual tolerance and, on a
#: polyline, points this many times closer ...
RESAMPLING_FACTOR = 4
#: ... at most this many times.
MAX_RESAMPLINGS = 2


def interface_gap(patches: tuple, interfaces: tuple, samples: int = INTERFACE_SAMPLES) -> float:
    """Largest distance between the two patches' images of an interface, over ``samples`` points of every
    interface (side parameter t on one patch, 1 - t on the other: :func:`thbcad.geometry.square.interface_mismatch`),
    and at its two ends only between two bilinear patches: a bilinear map is affine along a side (its
    coefficients are its values at the Greville abscissae, which reproduce linear functions), so the difference
    of the two traces is affine in t and its length largest at an end."""
    splines = [p.spline for p in patches]
    bilinear = [p.method == "bilinear" for p in patches]
    sides = [(f.patch_a, f.side_a, f.patch_b, f.side_b) for f in interfaces]
    both = [s for s in sides if bilinear[s[0]] and bilinear[s[2]]]
    others = [s for s in sides if not (bilinear[s[0]] and bilinear[s[2]])]
    return max(interface_mismatch(splines, both, 2), interface_mismatch(splines, others, samples))


@dataclass(frozen=True)
class MultiPatchResult:
    """A face parameterized by several conforming THB patches.

    Attributes:
        patches: one :class:`thbcad.Result` per patch (its ``boundary`` the patch's own four-sided boundary).
        layout: the :class:`thbcad.layout.PatchLayout` (patch sides, interfaces, the coarse triangulation).
        method: the single-patch methods that produced the patches' maps, joined by "+": e.g. "linear" (and
            "nonlinear" where ``requested_method`` "auto" kept different methods' maps on different patches),
            and "bilinear" for the patches whose sides are four segments of a convex quadrilateral (their
            bilinear map, :mod:`thbcad.methods.quadrilateral`);
            ``tol`` the face's tolerance (relative to ``diagonal``).
        requested_method: the method asked for ("auto"), None when it is ``method``.
        diagonal: the diagonal of the face's bounding box.
        seconds: wall time of the whole call.
        frame: plane frame of a CAD face (2-D -> 3-D), None for 2-D input.
        area_check: :meth:`thbcad.layout.PatchLayout.check` of the layout.
        interface_gap: largest distance between the two traces of an interface (:func:`interface_gap`).
    """

    patches: tuple
    layout: Any
    method: str
    tol: float
    diagonal: float
    seconds: float
    frame: Any = None
    area_check: Mapping[str, float] = field(default_factory=dict)
    interface_gap: float = 0.0
    details: Mapping[str, Any] = field(default_factory=dict)
    requested_method: str | None = None
    #: the simplification of a polyline face's rings before the split (:func:`thbcad.layout.simplified`): vertex
    #: counts before and after, and the bound of the distance moved relative to ``diagonal`` (0: none)
    simplification: Mapping[str, Any] = field(default_factory=dict)

    is_multipatch = True

    def __post_init__(self) -> None:
        freeze_fields(self, mappings=("area_check", "details", "simplification"), sequences=("patches",))

    # ------------------------------------------------------------------------------------------ figures
    @property
    def dofs(self) -> int:
        """Sum of the patches' degrees of freedom (functions on an interface counted once per patch)."""
        return int(sum(p.dofs for p in self.patches))

    @property
    def certified_regular(self) -> bool:
        return all(bool(p.quality.certified_regular) for p in self.patches)

    @property
    def boundary_error(self) -> float:
        """Largest absolute fit error at the input samples over the patches, relative to ``diagonal``."""
        return max(float(p.quality.boundary_error_absolute) for p in self.patches) / self.diagonal

    @property
    def geometric_boundary_error(self) -> float | None:
        """Bound of the geometric (Hausdorff) boundary error against the input, relative to ``diagonal``: the
        largest bound over the patches (each against its own sides) plus the simplification's
        (``simplification["hausdorff_bound"]``; the triangle inequality)."""
        values = [p.quality.geometric_boundary_error_absolute for p in self.patches]
        if any(v is None for v in values):
            return None
        return max(float(v) for v in values) / self.diagonal + float(self.simplification.get("hausdorff_bound", 0.0))

    @property
    def tolerance_met(self) -> bool:
        """Every patch within its tolerance (the face's, scaled: see :func:`_fit_patch` for the figure)."""
        return all(bool(p.tolerance_met) for p in self.patches)

    @property
    def ok(self) -> bool:
        """Tolerance met and every patch certified regular."""
        return self.tolerance_met and self.certified_regular

    @property
    def min_scaled_jacobian(self) -> float:
        return min(float(p.quality.min_scaled_jacobian) for p in self.patches)

    @property
    def analysis_warning(self) -> str | None:
        """Why the certified patches are poor for analysis (the worst patch's :attr:`thbcad.Result.analysis_warning`
        and how many patches have one), else None."""
        poor = [(float(p.quality.min_scaled_jacobian), i, w) for i, p in enumerate(self.patches)
                if (w := p.analysis_warning) is not None]
        if not poor:
            return None
        _, i, warning = min(poor)
        return f"patch {i}: {warning}" + (f" ({len(poor)} of {len(self.patches)} patches poor)" if len(poor) > 1 else "")

    @property
    def stopped_by(self) -> str:
        reasons = sorted({p.stopped_by for p in self.patches})
        return reasons[0] if len(reasons) == 1 else "+".join(reasons)

    def report(self) -> dict:
        """The JSON-ready report: the whole face's figures, then one short entry per patch."""
        patch_keys = ("method", "dofs", "levels", "boundary_error", "fit_residual", "certified_regular",
                      "min_scaled_jacobian", "tolerance", "tolerance_met", "stopped_by", "seconds",
                      "corner_angles", "analysis_warning")
        return {
            "method": self.method,
            "requested_method": self.requested_method or self.method,
            "patches": len(self.patches),
            "interfaces": len(self.layout.interfaces),
            "holes": self.layout.region.num_holes,
            "dofs": self.dofs,
            "boundary_error": self.geometric_boundary_error,
            "fit_residual": self.boundary_error,
            "certified_regular": self.certified_regular,
            "regular": all(bool(p.quality.regular) for p in self.patches),
            "min_scaled_jacobian": self.min_scaled_jacobian,
            "analysis_warning": self.analysis_warning,
            "tolerance": float(self.tol),
            "tolerance_met": self.tolerance_met,
            "stopped_by": self.stopped_by,
            "interface_gap": float(self.interface_gap),
            "interface_gap_relative": float(self.interface_gap) / self.diagonal,
            "area": dict(self.area_check),
            "simplification": dict(self.simplification),
            "seconds": float(self.seconds),
            "patch_reports": [{k: p.report()[k] for k in patch_keys}
                              | ({"improvement": p.details["improvement"]} if "improvement" in p.details else {})
                              for p in self.patches],
            **({"improvement": self.improvement} if self.improvement is not None else {}),
            **self.details,
        }

    @property
    def improvement(self) -> dict | None:
        """The quality stage over the patches (None when it did not run): patches it ran on and improved, its
        seconds, and the smallest certified minimum scaled Jacobian bound of the patches before and after
        (None when some patch has none; a bilinear patch, which the stage leaves as it is, counts with its own
        bound both times); each patch's own entry is in its ``details["improvement"]``."""
        entries = [p.details["improvement"] for p in self.patches if "improvement" in p.details]
        if not entries:
            return None

        def bound(patch: Any, when: str) -> float | None:
            entry = patch.details.get("improvement")
            if entry is None:  # the stage did not run: a bilinear patch keeps its own bound
                return patch.quality.certified_min_scaled_jacobian if patch.method == "bilinear" else None
            return None if entry[when] is None else entry[when]["certified_min_scaled_jacobian"]

        def smallest(when: str) -> float | None:
            values = [bound(p, when) for p in self.patches]
            return None if None in values else min(values)

        return {"patches": len(entries), "accepted": sum(bool(e["accepted"]) for e in entries),
                "seconds": float(sum(e["seconds"] for e in entries)),
                "certified_min_scaled_jacobian_before": smallest("before"),
                "certified_min_scaled_jacobian_after": smallest("after")}

    def _verdict(self, geometric: float | None) -> str:
        """"met" or "NOT met"; where the boundary error is above the tolerance and it is met all the same
        (samples of curves: their own deviation from the curves allowed), what met it."""
        if not self.tolerance_met:
            return "NOT met"
        if geometric is None or geometric <= self.tol:
            return "met"
        return "met, the samples' own deviation from their curves allowed"

    def summary(self) -> str:
        """One line: patches, DOFs, errors, certificate, minimum scaled Jacobian, time."""
        bad = sum(not p.quality.certified_regular for p in self.patches)
        geometric, residual = self.geometric_boundary_error, self.boundary_error
        errors = f"fit residual {residual:.3g}" if geometric is None else \
            f"{geometric:.3g} of the box diagonal (fit residual {residual:.3g})"
        return (f"{self.method}: {len(self.patches)} patches ({self.layout.region.num_holes} hole(s), "
                f"{len(self.layout.interfaces)} interfaces, gap {self.interface_gap:.1e}), dofs {self.dofs}, "
                f"boundary error {errors} (tol {self.tol:g}, {self._verdict(geometric)}), "
                + ("every patch certified regular" if not bad else f"{bad} patch(es) NOT certified")
                + f", min scaled Jacobian {self.min_scaled_jacobian:.3g}, {self.seconds:.2f} s"
                + ("" if self.analysis_warning is None else f"; {self.analysis_warning}"))

    def __repr__(self) -> str:
        return (f"MultiPatchResult({len(self.patches)} patches, {self.layout.region.num_holes} hole(s), "
                f"{self.dofs} DOFs, certified={self.certified_regular}, fit residual {self.boundary_error:.2e})")

    # --- looking at it ---------------------------------------------------------------------------------
    def plot(self, case: str | None = None) -> Any:
        """A matplotlib Figure: the parameter lines and the scaled Jacobian (:func:`thbcad.plot.result_figure`)."""
        from .plot import result_figure

        return result_figure(self, case)

    def _repr_png_(self) -> bytes:
        """Jupyter shows the result as :meth:`plot`'s figure."""
        from .plot import result_png

        return result_png(self)

    # ------------------------------------------------------------------------------------------ outputs
    @property
    def spline(self) -> Any:
        """There is none: raises AttributeError saying where the maps are (``splines``, ``patches``) and how to
        get one patch (``split=False``; auto splits a face whose single patch is poor for analysis)."""
        raise AttributeError(f"a face split into {len(self.patches)} patches has no single spline: use .splines or "
                             ".patches (one Result per patch), or parameterize(..., split=False) for one patch")

    @property
    def splines(self) -> list:
        return [p.spline for p in self.patches]

    def save(self, path: str | os.PathLike) -> None:
        """Write the patches atomically: ``.json`` (a list of thbcad THB documents with the interfaces) or
        ``.xml`` (G+Smo ``MultiPatch`` of ``THBSpline2`` patches with interfaces and boundaries)."""
        ext = os.path.splitext(os.fspath(path))[1].lower()
        if ext == ".json":
            from .splines.json_format import save_multipatch

            save_multipatch(self.splines, self._interface_tuples(), path)
        elif ext == ".xml":
            from .io.gismo import write_gismo_multipatch

            write_gismo_multipatch(self.splines, self._interface_tuples(), self.layout.boundary_sides(), path)
        else:
            raise FormatError(f"{os.fspath(path)}: a multi-patch map is written as .json or .xml")

    def _interface_tuples(self) -> list[tuple[int, int, int, int]]:
        return [(f.patch_a, f.side_a, f.patch_b, f.side_b) for f in self.layout.interfaces]

    def to_mesh(self, kind: str = "quad", per_cell: int = 4, frame: Any = None, **_: Any) -> Any:
        """One conforming :class:`thbcad.export.mesh.Mesh` of all patches (see :func:`patch_mesh`)."""
        from .export.patch_mesh import multipatch_mesh

        return multipatch_mesh(self.splines, kind=kind, per_side=4 * per_cell,
                               frame=frame if frame is not None else self.frame,
                               merge_tolerance=1e-9 * self.diagonal)

    def to_faces(self, frame: Any = None) -> list:
        """Faces of every patch's exact B-spline pieces, in the face's plane: CadQuery Faces when the input was a
        CadQuery object, build123d Faces otherwise."""
        from .cad.surfaces import to_faces
        from .outputs import face_library

        frame = frame if frame is not None else self.frame
        return [f for s in self.splines for f in to_faces(s, frame=frame, library=face_library(self))]

    def to_step(self, path: str | os.PathLike, frame: Any = None, **_: Any) -> str:
        """All patches as one sewn shell in a STEP file (atomic); returns the path."""
        from .cad.surfaces import maps_to_step

        return maps_to_step(self.splines, path, frame=frame if frame is not None else self.frame)

    def write(self, path: str | os.PathLike, *, frame: Any = None, mesh_kind: str = "quad", per_cell: int = 4,
              **_: Any) -> str:
        """Write by ending like :func:`thbcad.outputs.write_result`."""
        from .outputs import MESH_TYPES, STEP_TYPES, check_output

        check_output(path)
        ext = os.path.splitext(os.fspath(path))[1].lower()
        if ext in STEP_TYPES:
            self.to_step(path, frame=frame)
        elif ext in MESH_TYPES:
            self.to_mesh(kind=mesh_kind, per_cell=per_cell, frame=frame).write(path)
        else:
            self.save(path)
        return os.fspath(path)


def _between_samples(outline: Any, gap: float, deviation: float) -> Any:
    """The patch boundary ``outline`` (samples of curves) with points inserted wherever two consecutive samples
    are more than ``gap`` apart, on the piecewise cubic Hermite interpolant of its side's samples (scipy's
    ``PchipInterpolator`` of each coordinate against the chord length: between samples of a smooth curve it
    strays from the curve far less than their chord does, and, monotone in each coordinate between two samples,
    it does not overshoot beside a kink as a cubic spline does: lake_pd's patches) but at most ``deviation``
    (how far the curves may be from the chords, :attr:`thbcad.layout.Region.sampling_deviation`) from the
    chord, each new point's parameter interpolated between its neighbours' (the samples keep theirs): so that
    a fit has points wherever its boundary elements are, and does not swing out between far-apart samples.
    ``outline`` itself where no two samples are that far apart, or where the points would not make a valid
    patch ring."""
    from scipy.interpolate import PchipInterpolator

    from .boundary import Boundary

    points, corners = outline.points, outline.corners
    n = points.shape[0]
    pieces = pieces_for_max_length(points, gap)
    if np.all(pieces == 1):
        return outline
    # the chords' points and their parameters (the samples' own, linearly between them), then each side's
    # inserted points moved off the chord toward the interpolant
    stacked, starts = subdivide_segments(points, pieces)
    parameters = subdivide_segments(outline.parameters, pieces)[0]
    step = np.concatenate([np.arange(c) / c for c in pieces])
    ends = [*starts[corners[1:]].tolist(), stacked.shape[0]]
    for k in range(4):
        ids = np.arange(corners[k], (corners[k + 1] if k < 3 else n) + 1) % n  # side k, both corners
        side = points[ids]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(side, axis=0).T))])
        owner = np.repeat(np.arange(ids.size - 1), pieces[ids[:-1]])
        at = slice(starts[corners[k]], ends[k])
        on_side = stacked[at]  # a view: moved in place
        offset = PchipInterpolator(s, side, axis=0)(s[owner] + step[at] * np.diff(s)[owner]) - on_side
        length = np.hypot(offset[:, 0], offset[:, 1])
        moved = offset * np.minimum(1.0, deviation / np.maximum(length, np.finfo(float).tiny))[:, None]
        inserted = step[at] > 0.0  # the samples themselves stay, exactly
        on_side[inserted] += moved[inserted]
    new_corners = starts[corners].tolist()
    try:
        # force, quietly: a corner between two sides on a smooth curve is about 180 degrees, and the points
        # beside it may measure it a degree reflex (it is the samples' corner all the same)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            dense = Boundary.from_points(stacked, corners=new_corners, force=True)
    except BoundaryError:
        return outline
    if not np.array_equal(dense.points, stacked):  # reordered or thinned out: the parameters would not match
        return outline
    return replace(dense, parameters=parameters)


def _fit_patch(patch: Any, polyline: bool, tol_absolute: float, run_patch: Callable[[Any, float], Any],
               retry: Callable[[Any, float], Any] | None = None,
               improve: Callable[[Any, float], Any] | None = None, deviation: float = 0.0) -> Any:
    """One patch's :class:`thbcad.Result`, its straight sides snapped, assessed, and ``tolerance_met`` by
    :func:`thbcad.quality.tolerance_error`, fitted again with half the residual tolerance, up to
    :data:`MAX_RESAMPLINGS` times, while that error is above the tolerance: for a polyline at its points along
    every segment, each time :data:`RESAMPLING_FACTOR` times closer (between its points a fit can round a kink
    or stray from a long segment); for samples of curves (``deviation``:
    :attr:`thbcad.layout.Region.sampling_deviation`) at the same samples while the geometric error is within the
    tolerance, and only when the fit met its own residual tolerance (snapping the straight sides moves the
    corners they share with a curved side: on heart2p a fit at 3.07e-5 of a patch's tolerance 3.49e-5 was at
    3.61e-5 after it), else with points between the samples (:func:`_between_samples`; a fit at the samples
    alone swung out between them by 3 % of the patch's size on a face of gmsh's as1-tu-203, its residual 2e-6),
    the residual still measured at the samples. Of the fits
    the best is kept (certified within the tolerance, then certified, then the smallest error). Where that map
    is not certified regular within the tolerance, ``retry`` (if given) fits the patch the same way
    (:func:`_better`); where the last fit was
    certified but its snapped map is not, its untangling with the snapped boundary kept (:func:`_untangle`)
    takes its place when that is certified. ``improve(map, seconds)`` (the quality stage,
    :func:`thbcad.methods.improve.improve`, if given: by default not, ``improve=True`` asks for it) runs on the
    snapped certified map (not on a bilinear one: no map with its sides has a larger minimum scaled Jacobian),
    the patch's time setting its safety cap only; it keeps the boundary coefficients bit for bit, so the
    interfaces stay as conforming as before. Its entry is the patch's ``details["improvement"]``, the number of
    fits after the first ``details["refits"]``.
    """
    from .layout import snap_straight_sides
    from .quality import assess, beyond_samples, certify_regularity, tolerance_error

    outline = patch.boundary()
    patch_tol, allowance = tol_absolute / outline.diagonal, deviation / outline.diagonal
    gap, fit_tol = outline.perimeter / POLYLINE_SAMPLES_PER_PATCH, patch_tol
    fits = []
    between = False  # sampled curves: points between the samples too
    for _ in range(MAX_RESAMPLINGS + 1):
        # the geometric error is measured against the polyline's own vertices (the same curve: the collinear
        # pieces of the fit's points would only slow its bisection down)
        boundary = patch.boundary(max_gap=gap) if polyline else _between_samples(outline, gap, deviation) \
            if between else outline
        r = run_patch(boundary, fit_tol)
        snapped = snap_straight_sides(r.spline, patch.straight_sides())
        measured = boundary if polyline else outline  # a sampled curve's residual: at its samples
        quality = assess(snapped, measured.parameters, measured.points, boundary=outline, tol=patch_tol)
        error = tolerance_error(quality, polyline, allowance)
        fits.append((r, measured, snapped, quality, error))
        if error <= patch_tol:
            break
        swings = not polyline and beyond_samples(quality, allowance) > patch_tol
        # a fit of sampled curves that stopped short of its own tolerance would stop short again
        if not (polyline or swings or r.stopped_by == "tolerance"):
            break
        between |= swings
        gap, fit_tol = gap / RESAMPLING_FACTOR, fit_tol / 2
    # the best fit: certified within the tolerance, then certified, then the smallest error
    r, boundary, snapped, quality, error = min(fits, key=lambda f: (
        not (f[3].certified_regular and f[4] <= patch_tol), not f[3].certified_regular, f[4]))
    details = {**r.details, **({"refits": len(fits) - 1} if len(fits) > 1 else {})}
    # the last fit of the patch, certified before its snapping and folded by it
    if not quality.certified_regular and retry is None and certify_regularity(r.spline).certified_regular:
        untangled = _untangle(snapped)
        if untangled is not None:
            snapped, details = untangled, {**details, "untangled_after_snapping": True}
            quality = assess(snapped, boundary.parameters, boundary.points, boundary=outline, tol=patch_tol)
    if improve is not None and quality.certified_regular and not r.details.get("bilinear"):
        stage = improve(snapped, r.seconds)
        details = {**details, "improvement": stage.to_dict()}
        if stage.accepted:
            snapped = stage.spline
            quality = assess(snapped, boundary.parameters, boundary.points, boundary=outline, tol=patch_tol)
    # the boundary the map was measured against (a sampled curve's samples, not the points between them)
    result = replace(r, spline=snapped, quality=quality, boundary=boundary, tolerance_met=bool(error <= patch_tol),
                     details=details)
    if retry is not None and not result.ok:
        return _better(result, _fit_patch(patch, polyline, tol_absolute, retry, improve=improve,
                                          deviation=deviation))
    return result


def _untangle(spline: Any) -> Any:
    """The nonlinear method's untangling (:func:`thbcad.methods.nonlinear.optimize_auto`, to its first certified
    map) of a patch's map whose snapping folded it, boundary coefficients kept: None where it is not certified
    either.  Snapping moves the boundary coefficients of nearly straight sides onto the segment; a map certified
    with little margin can fold next to a corner then (a butterfly patch with an 8-degree turn four samples
    from its corner: certified min SJ 0.034 before snapping, min SJ -0.20 after, certified again by this)."""
    from .methods.nonlinear import optimize_auto

    try:
        run = optimize_auto(spline, stop_at_first=True)
    except ThbcadError:  # e.g. a space without inner coefficients: nothing to move
        return None
    # the best run is a certified one whenever any is (optimize_auto's order)
    return run.best.spline if any(t["certified_regular"] for t in run.tried) else None


def _better(first: Any, again: Any) -> Any:
    """The retry's map ``again`` where it is certified regular within the tolerance, or certified and
    ``first`` is not; else ``first``."""
    if again.ok or (again.quality.certified_regular and not first.quality.certified_regular):
        return again
    return first


def _quadrilateral_patches(patches: list, polyline: bool, tol_absolute: float,
                           quadrilaterals: Callable[[list, list], list], deviation: float = 0.0) -> dict[int, Any]:
    """patch index -> :class:`thbcad.Result` of every patch whose sides are four straight segments of a
    convex quadrilateral (:func:`thbcad.methods.quadrilateral.convex_quadrilaterals`), or whose sides on the
    region's boundary stray from their chords by at most :data:`~thbcad.methods.quadrilateral.CHORD_SHARE` of
    the tolerance (a border with small turns between two features: the chord is within the tolerance of it),
    all made at once by
    ``quadrilaterals(boundaries, patch_tols)`` (their bilinear maps: their sides are the chords, the cuts as
    snapping makes them), assessed in closed form or, where that does not pass, by the general route, with
    ``tolerance_met`` by :func:`thbcad.quality.tolerance_error`. The quality stage does not run on them: the
    scaled Jacobian of a map at a corner is the sine of the corner's angle whatever the map, and the bilinear
    map's minimum is the smallest of those (:mod:`thbcad.quality_bilinear`), so no map with these sides has a
    larger one."""
    from .boundary.batch import BoundaryBatch
    from .layout import patch_boundaries
    from .methods.quadrilateral import chord_limits, convex_quadrilaterals
    from .quality import assess, tolerance_error

    outlines = patch_boundaries(patches)
    batch = BoundaryBatch.of(outlines)
    chosen = np.flatnonzero(convex_quadrilaterals(batch, chord_limits(batch, tol_absolute)))
    if chosen.size == 0:
        return {}
    boundaries = [outlines[i] for i in chosen]
    tols = [tol_absolute / b.diagonal for b in boundaries]
    made = {}
    for i, r, patch_tol in zip(chosen.tolist(), quadrilaterals(boundaries, tols), tols):
        quality = r.quality if r.quality is not None else assess(
            r.spline, r.boundary.parameters, r.boundary.points, boundary=r.boundary, tol=patch_tol)
        met = bool(tolerance_error(quality, polyline, deviation / r.boundary.diagonal) <= patch_tol)
        made[i] = r if (quality is r.quality and met == r.tolerance_met) else \
            replace(r, quality=quality, tolerance_met=met)
    return made


@collector_paused()
def parameterize_region(region: Any, run_patch: Callable[[Any, float], Any], tol: float, method: str,
                        frame: Any = None, progress: Callable[[int, int], None] | None = None,
                        details: Mapping[str, Any] | None = None,
                        retry: Callable[[Any, float], Any] | None = None,
                        improve: Callable[[Any, float], Any] | None = None,
                        quadrilaterals: Callable[[list, list], list] | None = None,
                        max_arc_turn_deg: float | None = None) -> MultiPatchResult:
    """Split ``region`` and parameterize every patch (see the module docstring).

    ``run_patch(boundary, patch_tol)`` returns the :class:`thbcad.Result` of one patch boundary, ``method`` is
    the method asked for; ``retry``, the same for a patch whose first map is not certified regular within its
    tolerance (:func:`_fit_patch`); ``improve``, the quality stage run on every fitted patch's map
    (:func:`_fit_patch`); ``quadrilaterals(boundaries, patch_tols)``, the results of the patches of four
    straight sides, made together (:func:`_quadrilateral_patches`), the others by ``run_patch``;
    ``progress(done, total)`` is called after the quadrilaterals and after every other patch;
    ``max_arc_turn_deg``: the layout's bound on the turn of a patch's boundary arc (None: the default,
    :data:`thbcad.layout.triangulation.MAX_ARC_TURN_DEG`).
    """
    from .layout import SIMPLIFICATION_SHARE, Simplification, simplified, split_region
    from .layout.triangulation import MAX_ARC_TURN_DEG

    t0 = time.perf_counter()
    turn = MAX_ARC_TURN_DEG if max_arc_turn_deg is None else max_arc_turn_deg
    diagonal = region.diagonal
    simple = simplified(region, SIMPLIFICATION_SHARE * tol * diagonal)
    try:
        layout = split_region(simple.region, turn)
    except BoundaryError:
        if simple.region is region:
            raise
        # the simplified rings may come closer to each other or to themselves than the layout can cut between
        # (west_virginia at 1e-5): the rings as given
        simple = Simplification.none(region)
        layout = split_region(region, turn)
    tol_absolute = tol * diagonal - simple.bound
    deviation = region.sampling_deviation
    patches = list(layout.patches)
    made = {} if quadrilaterals is None or not patches else \
        _quadrilateral_patches(patches, region.polyline, tol_absolute, quadrilaterals, deviation)
    done = len(made)
    if progress is not None and done:
        progress(done, len(patches))
    results = []
    for i, patch in enumerate(patches):
        if i not in made:
            results.append(_fit_patch(patch, region.polyline, tol_absolute, run_patch, retry, improve, deviation))
            done += 1
            if progress is not None:
                progress(done, len(patches))
        elif retry is not None and not made[i].ok:
            results.append(_better(made[i], _fit_patch(patch, region.polyline, tol_absolute, retry,
                                                       improve=improve, deviation=deviation)))
        else:
            results.append(made[i])
    gap = interface_gap(tuple(results), layout.interfaces)
    made_by = "+".join(sorted(dict.fromkeys(r.method for r in results), key=lambda m: m == "bilinear"))
    return MultiPatchResult(tuple(results), layout, made_by, tol, diagonal, time.perf_counter() - t0, frame,
                            layout.check(), gap, dict(details or {}),
                            requested_method=None if made_by == method else method,
                            simplification=simple.to_dict(diagonal))
