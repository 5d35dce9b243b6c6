"""``thbcad.parameterize``: from a boundary to a THB-spline map with its quality report.

One call runs a method of Falini, Speh, Juttler (2015) by name (:data:`thbcad.methods.registry.METHODS`:
"linear", section 3; "nonlinear", section 4; "indirect", section 5; "auto", each in turn until the map is
certified regular) and returns a :class:`Result`. Settings come in typed groups
(:class:`~thbcad.methods.options.FitOptions`, :class:`~thbcad.methods.options.NonlinearOptions`,
:class:`~thbcad.methods.options.IndirectOptions`, :class:`InputOptions`) or as keywords.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .errors import FormatError, ParameterizationError, SinglePatchError
from .frozen import freeze_fields
from .geometry.local import LocalCoordinates, check_representable
from .geometry.polygon import box_diagonal
from .methods.adaptive import Iteration, tensor_product_dofs
from .methods.options import (
    DEFAULT_MAX_LEVELS,
    FitOptions,
    ImproveOptions,
    IndirectOptions,
    MethodSettings,
    NonlinearOptions,
)
from .methods.outcome import MethodOutcome
from .methods.registry import METHODS
from .quality import meets_boundary_tolerance, meets_tolerance
from .splines.knots import MAX_KINK_LINES

__all__ = ["Result", "InputOptions", "parameterize", "METHODS", "DEFAULT_MAX_LEVELS"]


@dataclass(frozen=True)
class Result:
    """A parameterization and what is known about it.

    Attributes:
        spline: the map s: [0,1]^2 -> R^2 (:class:`thbcad.THBSpline`), in the input's units.
        quality: :class:`thbcad.quality.QualityReport` of the final map (its ``boundary_error`` the fit residual
            at the input samples, ``geometric_boundary_error`` the report's ``boundary_error``).
        history: one :class:`~thbcad.methods.adaptive.Iteration` per solve of the adaptive loop.
        boundary: the :class:`thbcad.Boundary` that was parameterized.
        method: the method that produced the map ("linear", "nonlinear" or "indirect"; with "auto" the one whose
            map was kept); ``requested_method``: the method asked for ("auto" or the same as ``method``);
            ``degree``, ``tol``, ``lam``, ``functional``: the settings used.
        stopped_by: why the adaptive loop stopped ("tolerance", "max_levels", "max_iterations",
            "no_new_functions", "stalled").
        tolerance_met: :func:`thbcad.quality.tolerance_error` is at most ``tol``: on a polyline the geometric
            (Hausdorff) boundary error, on curves the fit residual or, where larger, how far the map's boundary
            certainly strays beyond the samples' own deviation from the curves.
        seconds: wall time of the whole call; ``timings``: seconds per stage (assembly, solve, quality, ...).
        exact_boundary: the boundary coefficients were fixed from exact curves (paper's Remark 1).
    """

    spline: Any
    quality: Any
    history: tuple[Iteration, ...]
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
    timings: Mapping[str, float] = field(default_factory=dict)
    #: plane frame of a CAD face (``thbcad.cad.PlaneFrame``: 2-D map -> 3-D plane), None for 2-D input
    frame: Any = None
    #: the method asked for: "auto", or None when it is ``method`` itself
    requested_method: str | None = None
    #: method-specific report entries (nonlinear: Gauss-Newton iterations, functional before/after; indirect:
    #: fit error, BEM unknowns; auto: the attempts made)
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_fields(self, mappings=("timings", "details"), sequences=("history",))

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
    def patches(self) -> tuple["Result", ...]:
        """The patches of the parameterization: this result alone (see :class:`thbcad.MultiPatchResult`)."""
        return (self,)

    @property
    def ok(self) -> bool:
        """What the command line calls success: tolerance met and certified regular."""
        return bool(self.tolerance_met and self.quality.certified_regular)

    @property
    def tolerance_verdict(self) -> str:
        """"met", or which figure missed the tolerance and by how much
        (:func:`thbcad.quality.boundary_tolerance_error`). Where the boundary error is above the tolerance and it
        is met all the same (samples of curves: the samples' own deviation from their curves is allowed), the
        figure that met it is named."""
        from .quality import boundary_tolerance_error

        error, name = boundary_tolerance_error(self.quality, self.boundary, self.box)
        if self.tolerance_met:
            geometric = self.quality.geometric_boundary_error
            if geometric is None or geometric <= self.tol or error is None:
                return "met"
            return (f"met by the {name} {error:.3g}; the boundary error includes the samples' deviation from their "
                    "curves")
        return "NOT met" if error is None else f"NOT met: {name} {error:.3g}, {error / self.tol:.3g} x tol"

    @property
    def analysis_warning(self) -> str | None:
        """Why a certified map is poor for analysis (:func:`thbcad.quality.analysis_warning`), else None."""
        from .quality import analysis_warning

        return analysis_warning(self.quality, self.spline.space, self.boundary.corner_angles)

    def report(self) -> dict:
        """The JSON-ready report: sizes, boundary errors, regularity and scaled Jacobian, the settings, the
        adaptive loop's history, timings and notes (the guide's "Report keys" page lists them)."""
        q = self.quality.to_dict()
        d = {
            "method": self.method,
            "requested_method": self.requested_method or self.method,
            "degree": list(self.degree),
            "levels": self.levels,
            "dofs": self.dofs,
            "tensor_product_dofs": self.tensor_product_dofs,
            "boundary_error": q["geometric_boundary_error"],
            "boundary_error_absolute": q["geometric_boundary_error_absolute"],
            "boundary_error_lower": q["geometric_boundary_error_lower"],
            "boundary_error_box": self.box,
            "fit_residual": q["boundary_error"],
            "fit_residual_absolute": q["boundary_error_absolute"],
            "regular": q["regular"],
            "certified_regular": q["certified_regular"],
            "min_det_j": q["min_det_j"],
            "negative_jacobian_area_fraction": q["negative_jacobian_area_fraction"],
            "min_scaled_jacobian": q["min_scaled_jacobian"],
            "certified_min_scaled_jacobian": q["certified_min_scaled_jacobian"],
            "mean_scaled_jacobian": q["mean_scaled_jacobian"],
            "analysis_warning": self.analysis_warning,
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
        """Write the map atomically: ``.json`` (thbcad's lossless format, with the method that made the map, which
        ``thbcad info`` shows) or ``.xml`` (G+Smo ``THBSpline2``)."""
        check_output_path(path)
        ext = os.path.splitext(os.fspath(path))[1].lower()
        if ext == ".json":
            from .splines.json_format import save

            save(self.spline, path, made_by={"method": self.method,
                                             "requested_method": self.requested_method or self.method})
        else:
            from .io.gismo import write_gismo

            write_gismo(self.spline, path)

    # --- looking at it ---------------------------------------------------------------------------------
    def plot(self, case: str | None = None) -> Any:
        """A matplotlib Figure: the parameter lines and the scaled Jacobian (:func:`thbcad.plot.result_figure`)."""
        from .plot import result_figure

        return result_figure(self, case)

    def _repr_png_(self) -> bytes:
        """Jupyter shows the result as :meth:`plot`'s figure."""
        from .plot import result_png

        return result_png(self)

    # --- CAD out: the result's frame places it in 3-D ------------------------------------------------
    def to_faces(self, single_patch: bool = False, tol: float = 1e-6) -> list:
        """Faces of the exact B-spline patches (or one fitted patch), in the face's original plane: CadQuery Faces
        when the input was a CadQuery object (Workplane, Face, Sketch), build123d Faces otherwise; split at the
        map's C0 knot lines, so that every face is smooth inside."""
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
    from .outputs import SPLINE_TYPES

    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in SPLINE_TYPES:
        raise FormatError(
            f"{os.fspath(path)}: cannot write {ext or 'files without an ending'!r} yet; use "
            + " or ".join(SPLINE_TYPES)
        )


# ------------------------------------------------------------------------------------------ methods
def _boundary_from(obj, corners, force: bool, samples_of_curves: bool = False):
    """The :class:`~thbcad.boundary.Boundary` of a Boundary, a point file or G+Smo file, or an array of points
    (``samples_of_curves``: points that sample curves, :meth:`~thbcad.boundary.Boundary.from_points`)."""
    from .boundary import Boundary

    if isinstance(obj, Boundary):
        if corners is not None:
            if obj.curves is not None or obj.parameterization == "curve":
                raise ParameterizationError(
                    "corners= cannot re-corner a Boundary built from curves; pass the file path instead")
            return Boundary.from_points(obj.points, corners=corners, parameterization=obj.parameterization,
                                        force=force, samples_of_curves=samples_of_curves or obj.sampled_curves)
        return obj.as_samples_of_curves() if samples_of_curves else obj
    if isinstance(obj, (str, os.PathLike)):
        return Boundary.from_file(obj, corners=corners, force=force, samples_of_curves=samples_of_curves)
    return Boundary.from_points(np.asarray(obj, dtype=float), corners=corners, force=force,
                                samples_of_curves=samples_of_curves)


_CAD_SUFFIXES = (".step", ".stp", ".brep", ".brp")
#: ``auto`` splits a face of curves (not a polyline) a second time, every boundary arc of a patch turning by at
#: most FLATTER_ARC_TURN_DEG instead of :data:`~thbcad.layout.triangulation.MAX_ARC_TURN_DEG`, when the first
#: split's certified minimum scaled Jacobian is below FLATTER_LAYOUT_BELOW, and keeps the better. Measured on
#: G+Smo's split inputs (tol 1e-5): Puzzle1 0.064 -> 0.109, Curtain 0.135 -> 0.243, heart2p 0.391 -> 0.465,
#: butterfly 0.214 -> 0.226, but lake_pd 0.403 -> 0.371, AustriaSmooth 0.377 -> 0.185, rotor 0.445 -> 0.338:
#: neither layout is better everywhere.
FLATTER_ARC_TURN_DEG = 45.0
FLATTER_LAYOUT_BELOW = 0.3


def _cad_boundary(obj, corners, face, degree=None, sample_tol=None):
    """(Boundary, PlaneFrame, details) for a CAD face (``.wrapped`` / TopoDS) or a STEP/BREP path with ``face``;
    None for other input. Goes through ``thbcad.cad.face_boundary(...).boundary_and_sides(degree)``: with the
    space's ``degree``, sides that are single line/B-spline edges become exact curves (Remark 1) when all four
    are; details["cad_sides"] says which sides are exact and why the others are not."""
    from .cad.occ import is_cad_object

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
    fb = face_boundary(target, corners=None if _automatic(corners) else corners, index=index, **extra)
    boundary, sides = fb.boundary_and_sides(degree)
    return boundary, fb.frame, ({} if degree is None else {"cad_sides": [s.to_dict() for s in sides]})


def _region_from(obj: Any, inputs: "InputOptions", tol: float) -> tuple[Any, Any] | None:
    """(Region, frame) when the input is parameterized by several patches (see ``InputOptions.split``), else
    None. Inputs with holes: a :class:`thbcad.layout.Region`, a shapely Polygon, a G+Smo file with several
    curve loops, a CAD face with inner wires (sampled at ``inputs.sample_tol``, by default as
    :func:`thbcad.cad.split_face_region` samples it for the fit tolerance ``tol``)."""
    from .layout import Region

    if isinstance(obj, Region):
        region, frame = obj, None
    elif type(obj).__module__.startswith("shapely") and getattr(obj, "geom_type", "") == "Polygon":
        region, frame = Region.from_rings(np.asarray(obj.exterior.coords)[:-1],
                                          [np.asarray(h.coords)[:-1] for h in obj.interiors]), None
    else:
        found = _holed_input(obj, inputs, tol)
        if found is None:
            return None
        region, frame = found
    if inputs.split is False and region.num_holes:
        raise ParameterizationError(
            f"the face has {region.num_holes} hole(s) and one patch was asked for (--no-split, split=False); "
            "allow the split into patches (the default) or remove the holes")
    if not inputs.automatic_corners:
        raise ParameterizationError("corners= applies to one patch; a split face gets its patch corners from "
                                    "its layout")
    return region, frame


def _holed_input(obj: Any, inputs: "InputOptions", tol: float) -> tuple[Any, Any] | None:
    """(Region, frame) of a G+Smo file or CAD face that has holes (or any, with ``split=True``), else None."""
    from .layout import Region

    if isinstance(obj, (str, os.PathLike)) and os.fspath(obj).lower().endswith(".xml"):
        from .geometry.curves import chord_deviation, loop_samples
        from .io.gismo_curves import read_curves

        cs = read_curves(obj)
        if cs.num_loops == 1 and not inputs.split:
            return None
        return Region.from_rings(loop_samples(cs.loops[0]), [loop_samples(loop) for loop in cs.loops[1:]],
                                 polyline=False,
                                 sampling_deviation=max(chord_deviation(loop) for loop in cs.loops)), None
    from .cad.occ import is_cad_object

    is_path = isinstance(obj, (str, os.PathLike)) and os.fspath(obj).lower().endswith(_CAD_SUFFIXES)
    if is_path or is_cad_object(obj):
        from .cad import count_holes, face_region, read_faces
        from .cad.occ import as_face

        if is_path or inputs.face is not None:
            target = read_faces(obj, 0 if inputs.face is None else int(inputs.face))[0].face
        else:
            target = as_face(obj)
        if not count_holes(target) and not inputs.split:
            return None
        from .cad import split_face_region

        return face_region(target, tolerance=inputs.sample_tol) if inputs.sample_tol is not None \
            else split_face_region(target, tol)
    if inputs.split:
        from .boundary import Boundary
        from .io.points import read_points

        if isinstance(obj, Boundary):  # samples of curves (a CAD face's edges) or the polyline itself
            return Region.from_rings(obj.points, polyline=obj.is_polyline,
                                     sampling_deviation=obj.sampling_deviation), None
        ring = read_points(obj) if isinstance(obj, (str, os.PathLike)) else np.asarray(obj, dtype=float)
        if not inputs.samples_of_curves:
            return Region.from_rings(ring), None
        # points said to sample curves: their estimated deviation needs the four sides of a single-patch
        # boundary; where they make none (a triangle), none is allowed (judged against the chords themselves)
        try:
            samples = Boundary.from_points(ring, force=True, samples_of_curves=True)
        except SinglePatchError:
            return Region.from_rings(ring, polyline=False), None
        return Region.from_rings(samples.points, polyline=False, sampling_deviation=samples.sampling_deviation), None
    return None


@dataclass(frozen=True)
class InputOptions:
    """How the input becomes a :class:`~thbcad.boundary.Boundary`.

    Attributes:
        corners: four indices of the points going to (0,0), (1,0), (1,1), (0,1), or None/"auto"; for CAD input
            as :func:`thbcad.cad.face_boundary` takes them (edge numbers or points).
        face: index of the face of a STEP/BREP file or multi-face CAD object (default 0 for files).
        force: accept a reflex corner with a warning instead of an error.
        sample_tol: CAD input: relative chord tolerance of the edge samples (default 1e-3; for a face split
            into patches a quarter of the tolerance where that is smaller).
        split: None (default): a face with holes is split into conforming four-sided patches
            (:mod:`thbcad.multipatch`), any other face is one patch (with method auto, split when no single
            patch is certified); True: split any face; False: one patch only (a face with holes is refused).
        samples_of_curves: points (an array, a point file, a polyline Boundary) are samples of smooth curves,
            not the polyline through them (:meth:`thbcad.Boundary.from_points`).
    """

    corners: Sequence[int] | str | None = None
    face: int | None = None
    force: bool = False
    sample_tol: float | None = None
    split: bool | None = None
    samples_of_curves: bool = False

    @property
    def automatic_corners(self) -> bool:
        """The corners are left to thbcad (None or "auto"; given ones may be any sequence, a numpy array too)."""
        return _automatic(self.corners)


def _automatic(corners: Any) -> bool:
    """``corners`` asks for automatic corners: None or the string "auto"."""
    return corners is None or (isinstance(corners, str) and corners == "auto")


#: keyword -> the option group it belongs to (the keywords of :func:`parameterize`)
_GROUPS: dict[str, type] = {
    **{f.name: FitOptions for f in fields(FitOptions)},
    **{f.name: NonlinearOptions for f in fields(NonlinearOptions)},
    **{f.name: IndirectOptions for f in fields(IndirectOptions)},
    **{f.name: ImproveOptions for f in fields(ImproveOptions)},
    **{f.name: InputOptions for f in fields(InputOptions)},
}


def _option_groups(keywords: dict[str, Any], given: dict[type, Any]) -> dict[type, Any]:
    """The five option groups: those ``given`` (or the defaults), updated by the loose ``keywords``."""
    unknown = sorted(set(keywords) - set(_GROUPS))
    if unknown:
        raise ParameterizationError(
            f"unknown setting(s) {', '.join(unknown)}; parameterize takes {', '.join(sorted(_GROUPS))}")
    out = {}
    for group in (FitOptions, NonlinearOptions, IndirectOptions, ImproveOptions, InputOptions):
        base = given.get(group) or group()
        if not isinstance(base, group):
            raise ParameterizationError(f"expected a {group.__name__}, got {type(base).__name__}")
        mine = {k: v for k, v in keywords.items() if _GROUPS[k] is group}
        out[group] = replace(base, **mine) if mine else base
    return out


def parameterize(
    boundary_or_path: Any,
    method: str = "auto",
    *,
    fit: FitOptions | None = None,
    nonlinear: NonlinearOptions | None = None,
    indirect: IndirectOptions | None = None,
    source: InputOptions | None = None,
    callback: Callable[[Iteration], None] | None = None,
    **keywords: Any,
) -> Result:
    """Parameterize a planar domain by a THB-spline map with adaptive refinement.

    Settings come as option groups (``fit``, ``nonlinear``, ``indirect``, ``source``) or as keywords, each
    keyword a field of one group (a keyword overrides the same field of a group given too).

    Args:
        boundary_or_path (Any): a :class:`thbcad.Boundary`, an (n, 2) array of boundary points, a file
            (``.csv``/``.txt`` points, G+Smo ``.xml`` curves, ``.step``/``.stp``/``.brep`` with ``face``), or a
            CAD face (build123d/CadQuery object with ``.wrapped``, a ``TopoDS_Face``, a closed planar wire); a
            CAD face is sampled by :func:`thbcad.cad.face_boundary` and ``Result.frame`` keeps its plane.
        method (str): "auto" (the default: linear (where its C0 kink lines fold it and no split follows, linear
            without them too: :func:`thbcad.methods.registry.auto`), then the nonlinear improvement and the
            indirect method only while the map is not certified with a minimum scaled Jacobian of at least 0.05,
            the indirect one on a time budget once a certified map exists; the best map is kept and
            ``Result.method`` names its method; when no single patch is certified within the tolerance, or
            every choice of corners is reflex, the face is split into patches, a
            :class:`~thbcad.multipatch.MultiPatchResult` returned when every patch is certified, unless
            ``split=False`` or ``corners`` are given), "linear" (the paper's section 3), "nonlinear" (section 4:
            the linear result improved by Gauss-Newton on quality functionals) or "indirect" (section 5: harmonic
            map by BEM, THB fit of its inverse).
        fit (FitOptions | None): the fit settings (:class:`~thbcad.methods.options.FitOptions`).
        nonlinear (NonlinearOptions | None): the nonlinear method's settings
            (:class:`~thbcad.methods.options.NonlinearOptions`).
        indirect (IndirectOptions | None): the indirect method's settings
            (:class:`~thbcad.methods.options.IndirectOptions`).
        source (InputOptions | None): how the input becomes a boundary (:class:`InputOptions`).
        callback (Callable[[Iteration], None] | None): called with each
            :class:`~thbcad.methods.adaptive.Iteration` (progress display).
        **keywords (Any): fields of the option groups, listed below.

    Keyword Args:
        degree (int | tuple[int, int]): bidegree p (or (p, q)), 1..5; default 3.
        tol (float): tolerance of the boundary error max_i |s(t_i) - b_i| / (diagonal of the input's bounding
            box); default 1e-5.
        max_levels (int): the number of levels the hierarchy may reach; default 12.
        lam (float | None): lambda of the functional, dimensionless (see :mod:`thbcad.methods.linear`; default
            1e-10).
        functional (str): "uniformity" (Q_u, thin plate, the default) or "length" (Q_l).
        corners (Sequence[int] | str | None): four indices of the points going to (0,0), (1,0), (1,1), (0,1),
            or None/"auto"; for CAD input as :func:`thbcad.cad.face_boundary` takes them (edge numbers or
            points).
        elements (tuple[int, int]): level-0 elements per direction; default (4, 4).
        max_iterations (int): at most this many solves of the adaptive loop.
        box (str): "axis" (the paper's measure, the default) or "oriented" (minimum rotated rectangle:
            rotation-invariant) for the diagonal the boundary error and the tolerance refer to.
        exact (bool): keep exact B-spline side curves exactly when the space can represent them (Remark 1 of
            the paper); default True.
        neighbours (int | None): cells marked on either side of a marked boundary cell (default
            ceil((p + 1) / 2)).
        kinks (bool): linear, nonlinear and auto methods (their linear start): C0 knot lines (knots of
            multiplicity p) through the kinks inside sides (:meth:`thbcad.Boundary.kinks`), so that the map can
            follow them; ``details["kink_lines"]`` lists the kinks found and the u and v lines inserted. False:
            the plain grid.
        scaled_energy (bool): the linear method's functional weighed by 4^-level on every leaf cell, so that the
            fit keeps converging at kinks; default False.
        weights (Mapping[str, float] | str | None): nonlinear method: omega for "u", "l", "o", "s", "e"
            (default the paper's s = 1, e = 0.001), or "auto" for the schedule of
            :func:`thbcad.methods.nonlinear.optimize_auto`.
        max_iter (int): nonlinear method: Gauss-Newton iteration limit (default 90, as in the paper).
        untangle (float | None): nonlinear method: weight of the term penalising det J below a small positive
            threshold.
        bem_elements (int | None): indirect method: boundary elements of the BEM (default from the boundary's
            size).
        improve (bool | None): run the quality stage (:func:`thbcad.methods.improve.improve`) on the method's
            certified map: the inner control points move to raise the certified minimum scaled Jacobian and the
            uniformity of det J, the boundary coefficients stay bit for bit, and the map is kept only if its
            certified bound is not lower; ``details["improvement"]`` (the report's ``improvement``) has the
            figures before and after. None (default): for a single-patch map of method "auto" only, not on the
            patches of a split face; True: after any method and on every patch of a split face too.
        improve_max_iter (int): quality stage: iterations at most (default 20); the stage stops there or at
            convergence, so its result does not depend on the machine's load.
        improve_time_factor (float): quality stage: a safety cap only, reached under pathology: stop after the
            iteration that ends past this many times the time the method took to make the map, at least 5 s
            (default 10; the report's ``reason`` is then ``"time"``).
        face (int | None): number of the face of a STEP/BREP file or multi-face CAD object, 0-based (default 0
            for files).
        force (bool): accept a reflex corner with a warning instead of an error.
        sample_tol (float | None): CAD input: the relative sampling tolerance of the face's edges
            (``tolerance`` of :func:`thbcad.cad.face_boundary`, default 1e-3; a face split into patches by default
            at :func:`thbcad.cad.sampling.split_sample_tolerance` of ``tol``, a quarter of it where that is
            smaller). With ``exact``, a CAD face whose
            four sides are each one line or polynomial B-spline edge keeps them as exact curves
            (``details["cad_sides"]``).
        split (bool | None): None (default): a face with holes is split into conforming four-sided patches
            (a :class:`thbcad.MultiPatchResult` is returned), any other face is one patch (with method auto,
            split when no single patch is certified); True: split any face; False: one patch only (a face with
            holes is refused).
        samples_of_curves (bool): points (an array, a point file) sample smooth curves, a digitised contour:
            the map is judged by the fit residual at them, and against their polyline only beyond the curves'
            estimated deviation from it (:meth:`thbcad.Boundary.from_points`). Default False: the points are
            the boundary itself, a polyline, and the map meets the tolerance when its geometric (Hausdorff)
            error against the polyline does.

    Returns:
        Result: the map and its quality (:class:`thbcad.MultiPatchResult` for a split face).

    Raises:
        BoundaryError: the boundary cannot be parameterized as given (too few points, a reflex corner, ...), or
            a ``tol`` finer than the input's doubles can represent (tol x diagonal below
            :data:`~thbcad.geometry.local.REPRESENTABLE_ULPS` units in the last place of the largest coordinate
            magnitude: :func:`~thbcad.geometry.local.check_representable`).
        FormatError: a file cannot be read.
        UnsupportedFaceError: a CAD face that is not planar, or an object that is not one face.
        ParameterizationError: an unknown method or setting, or a singular system.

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
    groups = _option_groups(keywords, {FitOptions: fit, NonlinearOptions: nonlinear, IndirectOptions: indirect,
                                       InputOptions: source})
    fit_options, inputs = groups[FitOptions], groups[InputOptions]
    settings = MethodSettings(fit_options, groups[NonlinearOptions], groups[IndirectOptions], callback,
                              groups[ImproveOptions])
    library = {"cad_library": "cadquery"} if type(boundary_or_path).__module__.startswith("cadquery") else {}
    region = _region_from(boundary_or_path, inputs, fit_options.tol)
    if region is not None:
        return _split(region, name, settings, details=library)
    may_split = name == "auto" and inputs.split is None and inputs.automatic_corners
    try:
        cad = _cad_boundary(boundary_or_path, inputs.corners, inputs.face,
                            fit_options.degree if fit_options.exact else None, inputs.sample_tol)
        boundary, frame, cad_details = cad if cad is not None else (
            _boundary_from(boundary_or_path, inputs.corners, inputs.force, inputs.samples_of_curves), None, {})
    except SinglePatchError as exc:
        if not may_split:
            raise
        return _split_after_single_patch(exc, boundary_or_path, inputs, settings, library)
    check_representable(boundary.points, fit_options.tol, box_diagonal(boundary.points, fit_options.box), frame)
    def run_single() -> Result:
        single = replace(settings, split_follows=may_split)
        return _single_patch(boundary, name, single, frame, {**cad_details, **library}, t0)

    kinks = len(boundary.kinks()) if may_split and fit_options.kinks else 0
    if kinks > 2 * MAX_KINK_LINES:
        return _split_after_single_patch(_TooManyKinks(kinks), boundary_or_path, inputs, settings, library,
                                         run_single)
    result = run_single()
    if may_split and (not result.ok or result.analysis_warning is not None):
        return _split_after_single_patch(result, boundary_or_path, inputs, settings, library)
    return result


def _scaled_jacobian_rank(result: Any) -> tuple[float, float]:
    """(certified minimum scaled Jacobian, sampled minimum) of a map or of a split face's patches (the smallest
    over them); a missing certified bound counts as -inf."""
    patches = result.patches if getattr(result, "is_multipatch", False) else (result,)
    bounds = [p.quality.certified_min_scaled_jacobian for p in patches]
    certified = -np.inf if any(b is None for b in bounds) else float(min(bounds))
    return certified, float(min(p.quality.min_scaled_jacobian for p in patches))


def _split(region: tuple[Any, Any], name: str, settings: MethodSettings, details: Mapping[str, Any] | None = None,
           first: str | None = None):
    """The :class:`~thbcad.multipatch.MultiPatchResult` of ``(Region, frame)``: every patch by method ``name``
    (with ``first``: by that method, and by ``name`` only where its map is not certified within the tolerance),
    with the face's tolerance scaled to the patch."""
    from .layout.triangulation import MAX_ARC_TURN_DEG
    from .multipatch import parameterize_region

    region, frame = region
    check_representable(region.rings[0], settings.fit.tol, region.diagonal, frame)

    def runner(method: str):
        def run_patch(patch_boundary, patch_tol):
            patch_settings = replace(settings, fit=replace(settings.fit, tol=patch_tol), patch_of_split=True)
            return _run(patch_boundary, method, patch_settings, None, {}, time.perf_counter(), assess_map=False)
        return run_patch

    def quadrilaterals(boundaries, patch_tols):
        return _bilinear_patches(boundaries, patch_tols, settings)

    def split(max_arc_turn_deg: float | None = None):
        return parameterize_region(region, runner(first or name), settings.fit.tol, name, frame=frame,
                                   details=details, retry=None if first is None else runner(name),
                                   improve=_stage(settings, name, patch=True), quadrilaterals=quadrilaterals,
                                   max_arc_turn_deg=max_arc_turn_deg)

    made = split()
    if name != "auto" or region.polyline or not made.ok or _scaled_jacobian_rank(made)[0] >= FLATTER_LAYOUT_BELOW:
        return made
    # auto on a face of curves whose split is poorer than FLATTER_LAYOUT_BELOW: a layout with flatter arcs too,
    # the better certified map within the tolerance kept, both in the report
    flatter = split(FLATTER_ARC_TURN_DEG)
    tried = [_layout_figures(m, turn) for m, turn in ((made, MAX_ARC_TURN_DEG), (flatter, FLATTER_ARC_TURN_DEG))]
    best = flatter if flatter.ok and _scaled_jacobian_rank(flatter) > _scaled_jacobian_rank(made) else made
    return replace(best, details={**best.details, "layouts_tried": tried})


def _layout_figures(made: Any, max_arc_turn_deg: float) -> dict[str, Any]:
    """What one layout of a split face gave, for the report's ``layouts_tried``."""
    certified, sampled = _scaled_jacobian_rank(made)
    return {"max_arc_turn_deg": max_arc_turn_deg, "patches": len(made.patches), "ok": bool(made.ok),
            "certified_min_scaled_jacobian": None if certified == -np.inf else certified,
            "min_scaled_jacobian": sampled, "seconds": float(made.seconds)}


def _bilinear_patches(boundaries: Sequence[Any], patch_tols: Sequence[float], settings: MethodSettings) -> list:
    """The :class:`Result` of every patch boundary of four straight sides making a convex quadrilateral
    (:func:`thbcad.methods.quadrilateral.convex_quadrilaterals` must accept each): its bilinear map
    (:func:`~thbcad.methods.quadrilateral.bilinear_maps`) and the map's closed-form report
    (:func:`~thbcad.quality_bilinear.assess_bilinear_many`; None where it does not pass, for the caller to
    assess), all patches at once; ``patch_tols``: each patch's relative tolerance. Each result's ``seconds``
    is its share of the batch's time."""
    from .boundary.batch import BoundaryBatch
    from .methods.quadrilateral import bilinear_maps
    from .quality_bilinear import assess_bilinear_many

    t0 = time.perf_counter()
    splines = bilinear_maps(BoundaryBatch.of(boundaries), settings.fit.degree, settings.fit.elements)
    reports = assess_bilinear_many(splines, boundaries)
    seconds = (time.perf_counter() - t0) / max(len(boundaries), 1)
    return [_result_of(MethodOutcome(spline, (), "tolerance", float("nan"), details={"bilinear": True}), spline,
                       report, boundary, "bilinear", settings.fit, None, seconds, tol=float(tol))
            for spline, report, boundary, tol in zip(splines, reports, boundaries, patch_tols)]


def _stage(settings: MethodSettings, name: str, patch: bool = False) -> Callable[[Any, float], Any] | None:
    """The quality stage as ``settings`` ask for it after method ``name`` (on the patches of a split face:
    ``patch``): (map, seconds the map took) -> :class:`~thbcad.methods.improve.Improvement`, or None when it does
    not run. It stops at ``improve_max_iter`` iterations or at convergence; ``improve_time_factor`` times the
    map's seconds is only its safety cap."""
    options = settings.improve
    if not options.enabled(name, patch):
        return None
    from .methods.improve import improve, time_cap

    def run(spline: Any, seconds: float) -> Any:
        return improve(spline, max_iter=options.improve_max_iter,
                       seconds=time_cap(seconds, options.improve_time_factor))

    return run


class _TooManyKinks(Exception):
    """auto skips the single patch: the boundary has more kinks inside its sides than C0 knot lines can follow
    (:data:`~thbcad.splines.knots.MAX_KINK_LINES` per direction), so one patch would have to round the others."""

    def __init__(self, count: int):
        super().__init__(f"{count} kinks inside the sides, more than the {2 * MAX_KINK_LINES} C0 knot lines one "
                         "patch follows: split without trying one patch")


def _split_after_single_patch(single: "Result | SinglePatchError | _TooManyKinks", source: Any, inputs: InputOptions,
                              settings: MethodSettings, details: Mapping[str, Any],
                              run_single: Callable[[], Result] | None = None):
    """``auto``'s split of a face without holes: when one patch gives no certified regular map within the
    tolerance, cannot be made at all (a reflex corner), is not tried (``_TooManyKinks``), or is certified within
    the tolerance but poor for analysis (:attr:`Result.analysis_warning`: its patch corners may be nearly flat
    points of the boundary, which the split does not take as corners), the face split into four-sided patches
    (:mod:`thbcad.multipatch`), each by the linear method, and by ``auto`` where that map is not certified within
    the tolerance. The split is returned when every patch is certified regular (and, against a single patch
    certified within the tolerance, when it meets the tolerance too and has the larger minimum scaled Jacobian,
    certified then sampled: auto keeps the better map); its ``details["single_patch"]`` says what one patch gave
    or why there is none. Else the single patch (made now by ``run_single`` if it was not tried; a refused one
    is raised again), its ``details["split_attempt"]`` saying what the split gave or why it failed."""
    t0 = time.perf_counter()
    if isinstance(single, Result):
        one = {"method": single.method, "certified_regular": bool(single.quality.certified_regular),
               "tolerance_met": bool(single.tolerance_met),
               "certified_min_scaled_jacobian": single.quality.certified_min_scaled_jacobian,
               "min_scaled_jacobian": float(single.quality.min_scaled_jacobian), "seconds": float(single.seconds),
               **({} if single.analysis_warning is None else {"analysis_warning": single.analysis_warning})}
    else:
        one = ({"error": f"{type(single).__name__}: {single}"} if isinstance(single, SinglePatchError)
               else {"skipped": str(single)})
    try:
        split = _split(_region_from(source, replace(inputs, split=True), settings.fit.tol), "auto", settings,
                       details={**details, "single_patch": one}, first="linear")
    except Exception as exc:  # noqa: BLE001 -- the split's failure, internal or not, must not cost the single patch
        attempt = {"error": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0}
    else:
        good_single = isinstance(single, Result) and single.ok
        if split.certified_regular and (not good_single or (
                split.ok and _scaled_jacobian_rank(split) > _scaled_jacobian_rank(single))):
            return split
        attempt = {"patches": len(split.patches),
                   "certified_patches": sum(bool(p.quality.certified_regular) for p in split.patches),
                   "tolerance_met": bool(split.tolerance_met),
                   "min_scaled_jacobian": split.min_scaled_jacobian, "seconds": split.seconds}
    if isinstance(single, SinglePatchError):
        raise single
    if isinstance(single, _TooManyKinks):
        single = run_single()
    return replace(single, details={**single.details, "split_attempt": attempt})


#: A polyline's single patch is fitted again at closer points only when its geometric error is at most this many
#: times the tolerance: a far miss is a boundary that one smooth patch cannot follow (samples of a smooth curve
#: given as the polyline through them stray from it by their chords' sagitta; a blob of 200 samples by 1.1e-3 of
#: its diagonal, 110 times a tolerance of 1e-5), which the split into patches follows, not a fit a little too
#: loose between its points (colorado at 4.4e-4 without kink lines: 5 times, 0.68 of it after one refit).
REFIT_WITHIN = 8.0
#: ... and again only while each refit has lowered it below this share of the fit before (a refit that gains
#: less would not gain more at the next, tighter one: it is the costliest of the three).
REFIT_GAIN = 0.8
#: With a split to follow (``auto``), only a miss of at most this many times the tolerance is refitted: the split
#: follows a polyline better than refits at ever tighter tolerances (the wavy outline of docs/guide/outlines.md as
#: a polyline, 5.8 times at 1e-5: three fits to 12 levels, 25 s, before its split; 5.9 s in all without them).
REFIT_BEFORE_SPLIT = 2.0


def _single_patch(boundary: Any, name: str, settings: MethodSettings, frame: Any, cad_details: dict,
                  t0: float) -> Result:
    """The :class:`Result` of method ``name`` on one patch, its map assessed. A polyline's map is fitted at
    points along its segments at most 1/:data:`~thbcad.multipatch.POLYLINE_SAMPLES_PER_PATCH` of its perimeter
    apart (a polyline is a curve: a fit at the vertices alone bulges between them, by 0.30 of the diagonal on
    colorado simplified to 33 vertices where it met them within 2.1e-4) and judged by its geometric error
    (:func:`thbcad.quality.tolerance_error`); where that misses the tolerance, by at most :data:`REFIT_WITHIN`
    times (:data:`REFIT_BEFORE_SPLIT` with a split to follow), though the fit met its own residual there, it is
    fitted again with half the residual tolerance at points :data:`~thbcad.multipatch.RESAMPLING_FACTOR` times
    closer, up to :data:`~thbcad.multipatch.MAX_RESAMPLINGS` times while each refit lowers it
    (:data:`REFIT_GAIN`), as a split's patches are: the residual at the fit's points does not bound the map
    between them (colorado simplified to 33 vertices, tol 2.2e-4: residual 2.18e-4, geometric 2.29e-4 at the
    first fit, 1.24e-4 after one refit). The best fit is kept (certified within the tolerance, then certified,
    then the smallest geometric error); ``details["refits"]`` counts the fits after the first."""
    from .multipatch import MAX_RESAMPLINGS, POLYLINE_SAMPLES_PER_PATCH, RESAMPLING_FACTOR

    tol = settings.fit.tol
    within = REFIT_BEFORE_SPLIT if settings.split_follows else REFIT_WITHIN
    gap = boundary.perimeter / POLYLINE_SAMPLES_PER_PATCH
    fits = [_run(boundary, name, settings, frame, cad_details, t0, gap=gap)]

    def error(r: Result) -> float:
        return r.quality.geometric_boundary_error

    while (boundary.is_polyline and len(fits) <= MAX_RESAMPLINGS and not fits[-1].tolerance_met
           and fits[-1].stopped_by == "tolerance" and error(fits[-1]) <= within * tol
           and (len(fits) == 1 or error(fits[-1]) < REFIT_GAIN * error(fits[-2]))):
        gap /= RESAMPLING_FACTOR
        tighter = replace(settings, fit=replace(settings.fit, tol=settings.fit.tol / 2 ** len(fits)))
        fits.append(_run(boundary, name, tighter, frame, cad_details, t0, gap=gap, tol=tol))
    best = min(fits, key=lambda r: (not r.ok, not r.quality.certified_regular, error(r)))
    return best if len(fits) == 1 else replace(best, details={**best.details, "refits": len(fits) - 1})


def _run(boundary: Any, name: str, settings: MethodSettings, frame: Any, cad_details: dict, t0: float,
         assess_map: bool = True, gap: float | None = None, tol: float | None = None) -> Result:
    """One method on one boundary: the :class:`Result`, its map assessed unless ``assess_map`` is False (then
    ``quality`` is the method's own assessment, or None, for the caller to fill in).

    The method runs in working coordinates x_hat = (x - centre) / scale (:class:`LocalCoordinates` of the
    boundary: centred, scaled by a power of two), and its map comes back as x = centre + scale * s_hat (exact on
    the coefficients: partition of unity), its own assessment by :meth:`~thbcad.quality.QualityReport.scaled`;
    ``assess`` measures the map as written, in the user's coordinates. With ``gap``, a polyline is fitted at
    points along its segments at most that far apart (:meth:`thbcad.Boundary.densified`) and assessed against
    its vertices and the polyline itself; ``tol`` (default the settings') is the tolerance the result is judged
    by. The quality stage (when
    ``settings.improve`` asks for it, :func:`_stage`) runs on the method's map in working coordinates, the
    method's time setting its safety cap only (:func:`thbcad.methods.improve.time_cap`); a map it improves is
    assessed again. It does not run where ``settings.split_follows`` and the method's map misses the tolerance
    (the split will be tried instead), nor on ``auto``'s bilinear map of a straight-sided boundary."""
    fit_options = settings.fit
    local = LocalCoordinates.of(boundary.points)
    t_method = time.perf_counter()
    method = METHODS[name]
    fitted = boundary if gap is None or not boundary.is_polyline else boundary.densified(gap)
    outcome = method(local.boundary_to_local(fitted), settings)
    timings = dict(outcome.timings)
    q = outcome.quality
    split_next = settings.split_follows and q is not None and not meets_tolerance(q, fit_options.tol)
    # a patch of a split face: after its snapping; a map a split will replace (it misses the tolerance): none
    # none on a bilinear map either: no map with its sides has a larger minimum scaled Jacobian
    stage = _stage(settings, name) if assess_map and not split_next and not outcome.details.get("bilinear") else None
    if stage is not None:
        improvement = stage(outcome.spline, time.perf_counter() - t_method)
        timings["improve"] = improvement.seconds
        outcome = replace(outcome, details={**outcome.details, "improvement": improvement.to_dict()},
                          **({"spline": improvement.spline, "quality": None} if improvement.accepted else {}))
    spline = local.spline_to_user(outcome.spline)
    quality = None if outcome.quality is None else outcome.quality.scaled(local.scale)
    if quality is None and assess_map:
        from .quality import assess

        tq = time.perf_counter()
        quality = assess(spline, boundary, box=fit_options.box, tol=fit_options.tol)
        timings["quality"] = time.perf_counter() - tq
    if outcome.boundary is not None:  # the map was made for other parameters (invariant under the similarity)
        made_for = outcome.boundary
        boundary = replace(fitted, parameters=made_for.parameters, parameterization=made_for.parameterization,
                           notes=made_for.notes)
    return _result_of(outcome, spline, quality, boundary, name, fit_options, frame, time.perf_counter() - t0,
                      timings, cad_details, tol)


def _result_of(outcome: MethodOutcome, spline: Any, quality: Any, boundary: Any, name: str, fit_options: FitOptions,
               frame: Any, seconds: float, timings: Mapping[str, float] | None = None,
               cad_details: Mapping[str, Any] | None = None, tol: float | None = None) -> Result:
    """The :class:`Result` of method ``name``'s ``outcome`` with its map ``spline`` in the user's coordinates and
    its report ``quality`` (or None); its tolerance ``tol`` (default ``fit_options.tol``)."""
    made_by = outcome.details.get("chosen_method", name)
    tol = fit_options.tol if tol is None else tol
    return Result(
        spline=spline, quality=quality, history=outcome.history, boundary=boundary, method=made_by,
        degree=fit_options.degree, tol=tol, lam=outcome.lam, functional=fit_options.functional,
        stopped_by=outcome.stopped_by, requested_method=None if made_by == name else name,
        tolerance_met=quality is not None and meets_boundary_tolerance(quality, boundary, tol, fit_options.box),
        seconds=seconds, box=fit_options.box, exact_boundary=outcome.exact_boundary,
        timings=dict(outcome.timings) if timings is None else timings, frame=frame,
        details={**outcome.details, **(cad_details or {})},
    )
