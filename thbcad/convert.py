"""``thbcad convert``: every selected face of a CAD model parameterized, each in a child process of its own (at
most ``workers`` at a time) or on a Dask cluster, with the same results whichever way it ran.

The flow:

1. :func:`prepare_faces` reads the model once (:func:`thbcad.cad.read_faces`) and serializes every selected
   face to OCC's binary BREP (``BinTools``: exact doubles, orientation and location kept). Every way of running
   -- child processes, ``dask.distributed`` -- hands the same bytes to the same function, so the results cannot
   depend on how the faces were scheduled (and remote workers need neither the model file nor a shared folder).
2. :func:`process_face` (never raises): BREP bytes -> face -> :func:`thbcad.cad.face_boundary` (refusals:
   holes, non-planar, bad samples) -> :func:`thbcad.parameterize` -> (with ``--compare coons`` only) a
   comparison with OCC's Coons patch of the same boundary (:func:`thbcad.cad.surfaces.coons_patch_quality`) ->
   output files written in a private temporary folder and returned as bytes (and, for ``--plot``, the small
   picture of the map the overview sheet shows, :func:`thbcad.plot.face_panel`). It returns a
   :class:`FaceOutcome`: a deterministic ``record`` (what goes into ``summary.json``), the run-dependent
   ``timings`` (OCP sampling, method, Coons patch, export, peak memory of the worker) and the files.
3. :func:`convert` checks everything first (options, the output folder: new or empty unless ``overwrite``,
   writable, not used by another convert), runs the faces (:class:`Child`: forked from a fork server that has
   imported the heavy modules once; a face still running after ``face_timeout`` seconds is killed and recorded
   as "timeout"; SIGINT/SIGTERM kill the children and the fork server, and the faces not done are recorded as
   "interrupted"), writes each face's files into the output folder as it is done (atomically), then the
   ParaView collection ``<model>.vtm`` of this run's VTU files (when VTU is among the formats), the overview
   sheet (``plot=``, a PNG: one small panel per face with a map), ``timings.json`` and, last, ``summary.json``
   (deterministic: no times, no worker ids; its ``files`` are exactly this run's); :func:`format_table` is the
   stdout table, its last line the counts.

The collection is a VTK multiblock file (``.vtm``), not a ``.pvd``: ParaView (and VTK's
``vtkXMLMultiBlockDataReader``, pyvista.read) opens it as one dataset with one *named* block per face
("face_3"), which the Multiblock Inspector lists, hides and colours by block; a ``.pvd`` is ParaView's
time-series collection, whose parts carry no names. Blocks must be VTK XML files, so the collection lists the
``.vtu`` files (not legacy ``.vtk``).
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from .atomic import Interrupted, interrupts_raise
from .errors import FormatError, ParameterizationError, ThbcadError
from .geometry.local import check_representable
from .methods.options import DEFAULT_MAX_LEVELS, FitOptions
from .outputs import MESH_TYPES, SPLINE_TYPES, STEP_TYPES

__all__ = ["ConvertOptions", "FaceOutcome", "ConvertRun", "FORMATS", "parse_formats", "prepare_faces",
           "process_face", "convert", "format_table", "face_to_bytes", "face_from_bytes", "Interrupted",
           "interrupts_raise", "Child", "run_in_child", "check_outdir", "check_plot_path", "write_collection",
           "DEFAULT_FACE_TIMEOUT", "STATUSES", "COMPARISONS"]

#: seconds one face may take (``--face-timeout``) unless asked otherwise
DEFAULT_FACE_TIMEOUT = 300.0
#: a face's status in the summary: "ok" (tolerance met, certified regular), "missed" (written, but misses
#: that), "refused" (not a single-patch candidate), "failed" (an error), "timeout" (no result within the
#: face timeout), "interrupted" (the run was stopped before the face was done)
STATUSES = ("ok", "missed", "refused", "failed", "timeout", "interrupted")
#: the lock file a running convert keeps in its output folder
LOCK_NAME = ".thbcad-convert.lock"
#: names of files convert writes (``--overwrite`` removes those of an earlier run that this run did not write)
_OUTPUT_NAME = re.compile(r"^(face_\d+\..+|[^/]+\.vtm|summary\.json|timings\.json)$")
#: ``--compare`` names: "coons" compares each map with OCC's Coons patch of the same four boundary curves
COMPARISONS = ("coons",)

#: --format names -> file ending: every ending :mod:`thbcad.outputs` writes; "json" is the lossless THB file
#: (the report is face_<i>.report.json).
FORMATS = {ending[1:]: ending for ending in STEP_TYPES + MESH_TYPES + SPLINE_TYPES}
DEFAULT_FORMATS = ("step", "vtu", "json")


def parse_formats(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"step,vtu,ply"`` -> ("step", "vtu", "ply"); unknown names raise :class:`FormatError`."""
    names = [t.strip().lower().lstrip(".") for t in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    bad = [n for n in names if n not in FORMATS]
    if bad or not names:
        raise FormatError(f"--format {text!r}: use comma-separated names from {', '.join(FORMATS)}")
    return tuple(dict.fromkeys(names))


@dataclass(frozen=True)
class ConvertOptions:
    """Settings of one convert run (all faces alike).

    method, degree, tol, max_levels, kinks, improve: as :func:`thbcad.parameterize`; formats: :data:`FORMATS` names; mesh_kind/per_cell: of the
    mesh files; sample_tolerance: chord deviation of the boundary samples relative to the face size
    (:func:`thbcad.cad.face_boundary`, checked by :func:`thbcad.cad.sampling.check_sample_tolerance`; None: 1e-3,
    and for a face split into patches :func:`thbcad.cad.sampling.split_sample_tolerance` of ``tol``); exact: keep
    side curves exactly where all four sides are single line/B-spline edges
    (:meth:`thbcad.cad.FaceBoundary.boundary_and_sides`, the paper's Remark 1); coons: compare each map with
    OCC's Coons patch of the same boundary curves (``--compare coons``; off by default, it can take 40 % of a
    run); split: a face with holes is split into conforming patches (:mod:`thbcad.multipatch`), and so is, with
    method auto, a face whose single patch is refused for a reflex corner or not certified (``--no-split``: one
    patch only, a face with holes is refused).
    """

    method: str = "auto"
    degree: int = 3
    tol: float = 1e-5
    max_levels: int = DEFAULT_MAX_LEVELS
    formats: tuple[str, ...] = DEFAULT_FORMATS
    mesh_kind: str = "quad"
    per_cell: int = 4
    sample_tolerance: float | None = None
    exact: bool = True
    coons: bool = False
    kinks: bool = True
    split: bool = True
    improve: bool | None = None

    def __post_init__(self) -> None:
        """The same checks as :func:`thbcad.parameterize` (:class:`~thbcad.methods.options.FitOptions`), so a
        bad setting is refused before any face is read (ParameterizationError, BoundaryError, FormatError)."""
        from .cad.sampling import check_sample_tolerance
        from .methods.registry import METHODS

        fit = FitOptions(degree=self.degree, tol=self.tol, max_levels=self.max_levels, kinks=self.kinks)
        if str(self.method).lower() not in METHODS:
            raise ParameterizationError(f"unknown method {self.method!r}; use one of {', '.join(METHODS)}")
        if self.mesh_kind not in ("quad", "triangle"):
            raise FormatError(f"mesh kind {self.mesh_kind!r}: use 'quad' or 'triangle'")
        object.__setattr__(self, "method", str(self.method).lower())
        object.__setattr__(self, "tol", fit.tol)
        object.__setattr__(self, "max_levels", fit.max_levels)
        object.__setattr__(self, "formats", parse_formats(self.formats))
        if self.sample_tolerance is not None:
            check_sample_tolerance(self.sample_tolerance, "sample_tolerance")


@dataclass
class FaceOutcome:
    """What :func:`process_face` returns: ``record`` (deterministic), ``timings`` (this run's), ``files``, and
    ``panel`` (:func:`thbcad.plot.face_panel` of the map, for the overview sheet; None unless asked)."""

    index: int
    record: dict
    timings: dict = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)
    panel: dict | None = None


# ------------------------------------------------------------------------------------------ face transport
def face_to_bytes(face: Any) -> bytes:
    """OCC binary BREP of a face (``BinTools.Write_s``): exact, with orientation and location."""
    import io

    from OCP.BinTools import BinTools

    buf = io.BytesIO()
    BinTools.Write_s(face, buf)
    return buf.getvalue()


def face_from_bytes(data: bytes) -> Any:
    """The ``TopoDS_Face`` back from :func:`face_to_bytes`."""
    import io

    from OCP.BinTools import BinTools
    from OCP.TopoDS import TopoDS_Shape

    from .cad.occ import as_face

    shape = TopoDS_Shape()
    BinTools.Read_s(shape, io.BytesIO(data))
    return as_face(shape)


def prepare_faces(source: str | os.PathLike | Any, select: Any = "all") -> tuple[int, list[tuple[int, bytes]]]:
    """Read the model (a STEP/BREP path or a shape) and serialize the selected faces: (faces in the model,
    [(index, BREP bytes), ...]). Raises :class:`FormatError` for unreadable input or a bad selection."""
    from .cad.occ import faces_of
    from .cad.step_io import read_faces, read_shape

    shape = read_shape(source) if isinstance(source, (str, os.PathLike)) else source
    total = len(faces_of(shape))
    refs = read_faces(shape, select)
    return total, [(ref.index, face_to_bytes(ref.face)) for ref in refs]


# ------------------------------------------------------------------------------------------ one face
def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kilobytes


def _f(x: Any) -> float | None:
    return None if x is None else float(x)


def _run_method(boundary: Any, options: ConvertOptions, **extra: Any) -> Any:
    from .api import parameterize

    return parameterize(boundary, method=options.method, degree=options.degree, tol=options.tol,
                        max_levels=options.max_levels, kinks=options.kinks,
                        split=None if options.split else False, improve=options.improve, **extra)


def _record_failure(exc: Exception, rec: dict) -> None:
    """A method's refusal (bad input) or failure, in the face's record."""
    kind = "refused" if not isinstance(exc, ParameterizationError) else "failed"
    rec.update(status=kind, reason=str(exc), error=type(exc).__name__)


def _write_outputs(result: Any, index: int, options: ConvertOptions, report: dict) -> dict[str, bytes]:
    from .atomic import write_text
    from .outputs import write_result

    files = {}
    with tempfile.TemporaryDirectory(prefix="thbcad-face-") as tmp:
        names = [f"face_{index}{FORMATS[f]}" for f in options.formats]
        for name in names:
            write_result(result, os.path.join(tmp, name), mesh_kind=options.mesh_kind, per_cell=options.per_cell)
        names.append(f"face_{index}.report.json")
        write_text(os.path.join(tmp, names[-1]), json.dumps(report, indent=2))
        for name in names:
            with open(os.path.join(tmp, name), "rb") as fh:
                files[name] = fh.read()
    return files


def process_face(index: int, data: bytes, options: ConvertOptions, panel: bool = False) -> FaceOutcome:
    """Parameterize one serialized face; never raises (a refused or failed face is a record with its reason).
    ``panel``: also draw-ready data of the map for the overview sheet (:func:`thbcad.plot.face_panel`).

    Record keys: index, status ("ok": tolerance met and certified regular; "missed": a result was written but
    misses that; "refused": the face is not a single-patch candidate, ``reason`` says why; "failed": an error),
    reason, error, corners (the kinds of the corners chosen), corner_indices, edges, edge_types,
    boundary_points, sides (per side: edges, curve type, exact or the reason why not), exact_sides (four bools),
    exact_boundary (the method kept the exact side curves), method (asked for), method_used (the method that
    made the map; "auto" keeps the best of several), degree, levels, dofs, boundary_error, tolerance_met, regular,
    certified_regular, min_det_j, min_scaled_jacobian, mean_scaled_jacobian (the map's, over the parameter
    square: its quality report), analysis_warning (a certified map poor for analysis: why, see
    :func:`thbcad.quality.analysis_warning`; else None), coons_min_scaled_jacobian, coons_mean_scaled_jacobian and
    coons_nonpositive_fraction (OCC's Coons patch on a uniform grid, with ``options.coons`` only, else None; the
    minima often agree with the map's, both at a corner where the two surfaces share the boundary tangents),
    frame (origin, x_axis, y_axis, normal), files, notes.
    """
    t_all = time.perf_counter()
    rec: dict[str, Any] = {"index": int(index), "status": "failed", "reason": None, "error": None,
                           "method": options.method, "method_used": None, "files": [], "notes": []}
    timings: dict[str, float] = {}
    files: dict[str, bytes] = {}
    picture = None
    try:
        face = face_from_bytes(data)
        if options.split and _has_holes(face):
            result = _parameterize_holed_face(face, options, rec, timings)
        else:
            fb = _sample_face(index, face, options, rec, timings)
            result = None if fb is None else _parameterize_face(fb, options, rec, timings)
        if result is not None and getattr(result, "is_multipatch", False):
            rec.update(_multipatch_record(result, options), **dict.fromkeys(_COONS_KEYS))
        elif result is not None:
            rec.update(_result_record(result, options))
            rec.update(_coons_record(result, rec["notes"], timings) if options.coons else dict.fromkeys(_COONS_KEYS))
        if result is not None:
            if panel and not getattr(result, "is_multipatch", False):
                picture = _panel(result, rec["notes"], timings)
            t0 = time.perf_counter()
            report = {**result.report(), "face": rec}
            try:
                files = _write_outputs(result, index, options, report)
            except Exception as exc:
                rec.update(status="failed", reason=f"export: {type(exc).__name__}: {exc}", error=type(exc).__name__)
                files = {}
            timings["export"] = time.perf_counter() - t0
            rec["files"] = sorted(files)
    except Exception as exc:  # anything unforeseen (OCP failures included) stays with this face
        rec.update(status="failed", reason=f"{type(exc).__name__}: {exc}", error=type(exc).__name__)
    finally:
        timings["total"] = time.perf_counter() - t_all
        timings["peak_rss_mb"] = _peak_rss_mb()
        timings["pid"] = os.getpid()
    return FaceOutcome(index, rec, timings, files, picture)


def _panel(result: Any, notes: list, timings: dict) -> dict | None:
    """The map's panel of the overview sheet (None, with a note, if it could not be made)."""
    t0 = time.perf_counter()
    try:
        from .plot import face_panel

        return face_panel(result.spline)
    except Exception as exc:  # the picture must not cost the face its result
        notes.append(f"overview panel: {type(exc).__name__}: {exc}")
        return None
    finally:
        timings["panel"] = time.perf_counter() - t0


def _has_holes(face: Any) -> bool:
    from .cad.occ import count_holes

    return count_holes(face) > 0


def _parameterize_holed_face(face: Any, options: ConvertOptions, rec: dict, timings: dict) -> Any:
    """The :class:`~thbcad.multipatch.MultiPatchResult` of a face with holes; None (reason in ``rec``) if it
    was refused or failed."""
    t0 = time.perf_counter()
    try:
        return _run_method(face, options, sample_tol=options.sample_tolerance)
    except ThbcadError as exc:
        _record_failure(exc, rec)
        return None
    finally:
        timings["method"] = time.perf_counter() - t0


def _multipatch_record(result: Any, options: ConvertOptions) -> dict:
    """The record's entries of a multi-patch result (the whole face's figures; ``patches`` their number)."""
    patches = result.patches
    mean = sum(float(p.quality.mean_scaled_jacobian) for p in patches) / len(patches)
    rec = dict(method_used=result.method, degree=[options.degree, options.degree], corners=f"{len(patches)} patches",
               patches=len(patches), holes=result.layout.region.num_holes,
               levels=max(p.levels for p in patches), dofs=result.dofs, exact_boundary=False,
               boundary_error=_f(result.geometric_boundary_error), fit_residual=_f(result.boundary_error),
               tolerance_met=bool(result.tolerance_met),
               regular=all(bool(p.quality.regular) for p in patches), certified_regular=result.certified_regular,
               min_det_j=_f(min(p.quality.min_det_j for p in patches)),
               min_scaled_jacobian=_f(result.min_scaled_jacobian), mean_scaled_jacobian=mean,
               analysis_warning=result.analysis_warning,
               stopped_by=result.stopped_by, frame={k: [float(x) for x in getattr(result.frame, k)]
                                                    for k in ("origin", "x_axis", "y_axis", "normal")},
               status="ok" if result.ok else "missed")
    if not result.ok:
        why = []
        if not result.tolerance_met:  # a patch's figure is the residual or, on sampled curves, the geometric part
            missed = sum(not p.tolerance_met for p in patches)
            geometric = result.geometric_boundary_error
            why.append(f"{missed} of {len(patches)} patches miss the tolerance {options.tol:g} (boundary error "
                       + ("" if geometric is None else f"{geometric:.3g}, ")
                       + f"fit residual {result.boundary_error:.3g})")
        bad = sum(not p.quality.certified_regular for p in patches)
        if bad:
            why.append(f"{bad} of {len(patches)} patches not certified regular")
        rec["reason"] = "; ".join(why)
    return rec


def _sample_face(index: int, face: Any, options: ConvertOptions, rec: dict, timings: dict) -> Any:
    """The face's :class:`~thbcad.cad.faces.FaceBoundary`, its facts recorded in ``rec``; None if refused."""
    from .cad.faces import face_boundary

    t0 = time.perf_counter()
    try:
        fb = face_boundary(face, index=index, **({} if options.sample_tolerance is None
                                                  else {"tolerance": options.sample_tolerance}))
    except ThbcadError as exc:
        rec.update(status="refused", reason=str(exc), error=type(exc).__name__)
        return None
    finally:
        timings["sampling"] = time.perf_counter() - t0
    rec.update(corners=fb.corner_source, corner_indices=[int(c) for c in fb.corners], edges=len(fb.edges),
               edge_types=list(fb.edge_types), boundary_points=int(len(fb.points)),
               frame={k: [float(x) for x in getattr(fb.frame, k)] for k in ("origin", "x_axis", "y_axis", "normal")},
               notes=list(fb.warnings))
    return fb


def _parameterize_face(fb: Any, options: ConvertOptions, rec: dict, timings: dict) -> Any:
    """The face's :class:`~thbcad.api.Result` placed in its plane; None (reason in ``rec``) if the method
    refused or failed."""
    t0 = time.perf_counter()
    try:
        boundary, sides = fb.boundary_and_sides((options.degree, options.degree) if options.exact else None)
        rec.update(sides=[sd.to_dict() for sd in sides] if options.exact else None,
                   exact_sides=[sd.exact for sd in sides] if options.exact else None)
        # the face's 3-D coordinates are the input's doubles (parameterize sees only its 2-D ones)
        check_representable(boundary.points, options.tol, boundary.diagonal, fb.frame)
        # the face itself (sampled alike, the same boundary): one that auto splits is sampled again for its
        # patches, closer (thbcad.cad.sampling.split_sample_tolerance) unless a sample tolerance is given
        result = _run_method(fb.face, options, sample_tol=options.sample_tolerance, exact=options.exact)
    except ThbcadError as exc:
        _record_failure(exc, rec)
        return None
    finally:
        timings["method"] = time.perf_counter() - t0
    return replace(result, frame=fb.frame)


def _result_record(result: Any, options: ConvertOptions) -> dict:
    """The record's entries of a result: sizes, errors, regularity, and why it missed if it did."""
    q = result.quality
    rec = dict(method_used=result.method, degree=list(result.degree), levels=result.levels, dofs=result.dofs,
               exact_boundary=bool(result.exact_boundary), boundary_error=_f(q.geometric_boundary_error),
               fit_residual=_f(q.boundary_error),
               tolerance_met=bool(result.tolerance_met), regular=bool(q.regular),
               certified_regular=bool(q.certified_regular), min_det_j=_f(q.min_det_j),
               min_scaled_jacobian=_f(q.min_scaled_jacobian), mean_scaled_jacobian=_f(q.mean_scaled_jacobian),
               analysis_warning=result.analysis_warning, stopped_by=result.stopped_by,
               status="ok" if result.ok else "missed")
    if not result.ok:
        why = []
        if not result.tolerance_met:
            why.append(f"boundary error {q.boundary_figures()} above tol {options.tol:g}")
        if not q.certified_regular:
            why.append("not certified regular" + ("" if q.regular else " (det J <= 0 found)"))
        rec["reason"] = "; ".join(why)
    return rec


_COONS_KEYS = ("coons_min_scaled_jacobian", "coons_nonpositive_fraction", "coons_mean_scaled_jacobian")


def _coons_record(result: Any, notes: list, timings: dict) -> dict:
    """OCC's Coons patch of the map's boundary curves: its scaled Jacobian (None where it could not be made)."""
    rec: dict[str, Any] = dict.fromkeys(_COONS_KEYS)
    t0 = time.perf_counter()
    try:
        from .cad.surfaces import coons_patch_quality

        cq = coons_patch_quality(result.spline)
        rec.update({key: cq[key] for key in _COONS_KEYS})
    except Exception as exc:  # the comparison must not cost the face its result
        notes.append(f"Coons patch: {type(exc).__name__}: {exc}")
    timings["coons"] = time.perf_counter() - t0
    return rec


def _process_star(args: tuple[int, bytes, ConvertOptions, bool]) -> FaceOutcome:
    return process_face(*args)


def _stub_record(index: int, options: ConvertOptions, status: str, reason: str, error: str | None) -> dict:
    """The record of a face without a result (timed out, interrupted, its worker died)."""
    return {"index": int(index), "status": status, "reason": reason, "error": error, "method": options.method,
            "method_used": None, "files": [], "notes": []}


# ------------------------------------------------------------------------------------------ interrupts
def _ignore_interrupts() -> None:
    """While cleaning up after an interrupt a second Ctrl-C must not break the cleanup (restored by
    :func:`interrupts_raise` on its way out)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


# ------------------------------------------------------------------------------------------ child processes
#: imported once by the fork server (missing ones are skipped by multiprocessing)
_PRELOAD = ("thbcad.convert", "thbcad.api", "thbcad.cad.faces", "thbcad.cad.occ", "thbcad.cad.sampling", "thbcad.cad.surfaces", "thbcad.outputs",
            "thbcad.export.mesh", "thbcad.quality", "thbcad.methods.linear", "OCP.BinTools", "build123d", "meshio",
            "trimesh")


def _context(preload: Sequence[str] = _PRELOAD) -> Any:
    """The forkserver context: children fork from a clean server process (no threads of this one: tqdm, BLAS)
    that has imported the heavy modules once (build123d alone takes 3-7 s), instead of each child importing
    them."""
    import multiprocessing

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    return ctx


def _child_main(conn: Any, fn: Callable, args: tuple, tmpdir: str | None) -> None:
    """A child's body: ``fn(*args)`` sent back as ("ok", value), ("error", ThbcadError) or ("crash", text)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the parent decides
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if tmpdir is not None:
        tempfile.tempdir = tmpdir  # the parent removes this folder, whatever happens to the child
    try:
        message: tuple = ("ok", fn(*args))
    except ThbcadError as exc:
        message = ("error", exc)
    except BaseException as exc:  # noqa: BLE001 -- reported to the parent, which decides
        message = ("crash", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    try:
        conn.send(message)
    except Exception as exc:  # e.g. a value that cannot be pickled
        conn.send(("crash", f"the child's result could not be sent back: {type(exc).__name__}: {exc}"))
    conn.close()


class Child:
    """``fn(*args)`` in a child process of ``ctx`` that can be killed (a timeout, an interrupt): ``conn`` is
    readable (for :func:`multiprocessing.connection.wait`) when the child has answered or died."""

    def __init__(self, ctx: Any, fn: Callable, args: tuple, timeout: float | None = None,
                 tmpdir: str | None = None, tag: Any = None) -> None:
        reader, writer = ctx.Pipe(duplex=False)
        self.tag, self.conn, self.timeout = tag, reader, timeout
        self.process = ctx.Process(target=_child_main, args=(writer, fn, args, tmpdir), daemon=True)
        self.process.start()
        writer.close()
        self.started = time.monotonic()
        self.slot: int | None = None
        self.deadline = None if timeout is None else self.started + float(timeout)

    def answer(self) -> tuple[str, Any]:
        """("ok", value) / ("error", ThbcadError) / ("crash", text), or ("died", text) if it died silently."""
        try:
            message = self.conn.recv()
        except (EOFError, OSError):
            self.process.join()
            code = self.process.exitcode
            how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
            message = ("died", f"the worker process died ({how}) without a result")
        self.close()
        return message

    def close(self) -> None:
        """Kill the child if it still runs, reap it, close the pipe."""
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT/SIGTERM held back inside the block (delivered after it): a child is either started and known to
    the caller, or not started; never started and lost to an interrupt (it would run on, orphaned, or read an
    empty pipe and print a traceback).

    The deferral is at the level of Python's handlers: a signal mask would hold back the main thread only,
    and a process-directed signal then reaches another thread (BLAS workers), whose flag makes the main
    thread run the handler anyway."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = {sig: signal.signal(sig, lambda signum, frame: caught.append(signum))
           for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)


def _stop_helper_processes(grace: float = 1.0) -> None:
    """Stop multiprocessing's fork server and resource tracker (after an interrupt: no process may be left; a
    later run starts them afresh). The fork server is asked to stop (it has reaped the children killed before)
    and killed if it has not within ``grace`` seconds (it may still be importing its preload)."""
    from multiprocessing import forkserver, resource_tracker

    server = forkserver._forkserver
    pid = server._forkserver_pid
    if pid is not None:
        try:
            os.close(server._forkserver_alive_fd)  # EOF on its "alive" pipe: it exits
        except OSError:
            pass
        end = time.monotonic() + grace
        while os.waitpid(pid, os.WNOHANG)[0] == 0:
            if time.monotonic() > end:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                break
            time.sleep(0.01)
        address = server._forkserver_address
        server._forkserver_pid = server._forkserver_address = server._forkserver_alive_fd = None
        if address and os.path.exists(address):
            os.unlink(address)
    try:
        resource_tracker._resource_tracker._stop()
    except OSError:
        pass


def run_in_child(fn: Callable, args: tuple, timeout: float | None, preload: Sequence[str] = _PRELOAD) -> Any:
    """``fn(*args)`` in a child process, killed after ``timeout`` seconds (None: no limit). Returns its value;
    re-raises its :class:`~thbcad.errors.ThbcadError`; raises :class:`TimeoutError` when the time is up and
    RuntimeError when it crashed. An interrupt (SIGINT/SIGTERM) kills the child and propagates."""
    from multiprocessing.connection import wait

    child = None
    try:
        with _signals_deferred():  # an interrupt while the child starts must not leave it running, unknown
            child = Child(_context(preload), fn, args, timeout)
        if not wait([child.conn], timeout=timeout):
            raise TimeoutError(f"no result within {timeout:g} s")
        kind, value = child.answer()
    except (Interrupted, KeyboardInterrupt):
        _ignore_interrupts()
        if child is not None:
            child.close()
        _stop_helper_processes()
        raise
    finally:
        if child is not None:
            child.close()
    if kind == "ok":
        return value
    if kind == "error":
        raise value
    raise RuntimeError(value)


def _children(jobs: list, workers: int, timeout: float | None, tmpdir: str | None, options: ConvertOptions) -> Iterator[FaceOutcome]:
    """Each face in its own child process (at most ``workers`` at a time), killed after ``timeout`` seconds:
    a face that runs too long is recorded as "timeout", one whose process dies as "failed", and the others go
    on. Closing the generator (an interrupt) kills the children still running."""
    from multiprocessing.connection import wait

    ctx = _context()
    pending = list(jobs)
    running: dict[Any, Child] = {}
    free = list(range(workers))  # worker slots: a face's timings say which slot ran it
    try:
        while pending or running:
            while pending and len(running) < workers:
                job = pending.pop(0)
                with _signals_deferred():
                    child = Child(ctx, process_face, job, timeout, tmpdir, tag=job[0])
                    child.slot = free.pop(0)
                    running[child.conn] = child
            deadlines = [c.deadline for c in running.values() if c.deadline is not None]
            wait_for = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            finished = []
            for conn in wait(list(running), timeout=wait_for):
                child = running.pop(conn)
                free.append(child.slot)
                kind, value = child.answer()
                if kind == "ok":
                    value.timings["worker"] = child.slot
                    finished.append(value)
                else:
                    finished.append(FaceOutcome(child.tag, _stub_record(child.tag, options, "failed", str(value),
                                                                        "WorkerError")))
            now = time.monotonic()
            for conn, child in list(running.items()):
                if child.deadline is not None and now >= child.deadline:
                    del running[conn]
                    free.append(child.slot)
                    child.close()
                    finished.append(FaceOutcome(child.tag, _stub_record(
                        child.tag, options, "timeout", f"no result within the face timeout of {timeout:g} s (the "
                        "face's process was stopped; raise --face-timeout or lower --max-levels)", "Timeout"),
                        {"total": now - child.started, "worker": child.slot}))
            yield from finished
    finally:
        for child in running.values():
            child.close()


# ------------------------------------------------------------------------------------------ the run
@dataclass
class ConvertRun:
    """A finished run: the per-face outcomes (model order) and the run's figures."""

    source: str
    outdir: str
    faces_total: int
    outcomes: list[FaceOutcome]
    options: ConvertOptions
    workers: int
    scheduler: str | None
    seconds: float
    read_seconds: float
    #: seconds a face may take (None: no limit)
    face_timeout: float | None = None
    #: the signal's name ("SIGINT", "SIGTERM") when the run was interrupted, else None
    interrupted: str | None = None
    #: every file this run wrote into the output folder (summary.json and timings.json included), sorted
    files: list[str] = field(default_factory=list)
    #: the ParaView collection of this run's VTU files (its name in the output folder), None if none written
    collection: str | None = None
    #: the overview sheet's path (``plot=``), None if none was asked for or written (interrupted)
    plot: str | None = None
    #: seconds spent drawing the overview sheet
    plot_seconds: float = 0.0

    @property
    def records(self) -> list[dict]:
        return [o.record for o in self.outcomes]

    def counts(self) -> dict[str, int]:
        out = {k: 0 for k in STATUSES}
        for r in self.records:
            out[r["status"]] += 1
        return out

    @property
    def ok(self) -> bool:
        """Every selected face met what was asked (status "ok") and the run was not interrupted."""
        return self.interrupted is None and all(r["status"] == "ok" for r in self.records)

    def summary(self) -> dict:
        """Deterministic: the same whichever way (and however fast) the faces ran."""
        return {"source": os.path.basename(self.source), "faces_total": self.faces_total,
                "faces_selected": len(self.outcomes), "options": asdict(self.options),
                "face_timeout": self.face_timeout, "interrupted": self.interrupted, "counts": self.counts(),
                "collection": self.collection, "files": list(self.files), "faces": self.records}

    def timing_report(self) -> dict:
        per_worker: dict[str, float] = {}
        for o in self.outcomes:  # by worker slot (each face has a process of its own), dask: by process
            key = str(o.timings.get("worker", o.timings.get("pid")))
            per_worker[key] = max(per_worker.get(key, 0.0), float(o.timings.get("peak_rss_mb", 0.0)))
        stages = ("sampling", "method", "coons", "panel", "export", "total")
        return {"workers": self.workers, "scheduler": self.scheduler, "wall_seconds": self.seconds,
                "read_seconds": self.read_seconds, "plot_seconds": self.plot_seconds,
                "stage_seconds": {s: float(sum(o.timings.get(s, 0.0) for o in self.outcomes)) for s in stages},
                "peak_rss_mb_per_worker": per_worker,
                "faces": [{"index": o.index, "boundary_points": o.record.get("boundary_points"), **o.timings}
                          for o in self.outcomes]}


def _dask(jobs: list, scheduler: Any, progress: Callable) -> Iterable[FaceOutcome]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise ThbcadError('--scheduler needs dask.distributed: pip install "thbcad[dask]" '
                          '(or pip install "dask[distributed]")') from exc
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = client.map(_process_star, jobs, pure=False)
        for fut in as_completed(futures):
            out = fut.result()
            progress(out)
            yield out
    finally:
        if own:
            client.close()


def _write_files(outdir: Path, outcome: FaceOutcome, written: list[str]) -> None:
    from .atomic import atomic_path

    for name, blob in outcome.files.items():
        with atomic_path(outdir / name) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(blob)
        written.append(name)


def check_outdir(outdir: str | os.PathLike, overwrite: bool = False) -> Path:
    """The output folder of a convert, checked before any computing (:class:`FormatError`): it must be a folder
    (or not exist yet, under a folder that can be written into), writable, and empty unless ``overwrite``."""
    from .atomic import check_folder_writable

    out = Path(outdir)
    what = f"-o {os.fspath(outdir)}"
    if out.exists() and not out.is_dir():
        raise FormatError(f"{what}: is a file; convert writes into a folder: give a new or empty folder")
    if out.is_dir():
        check_folder_writable(out, what)
        entries = sorted(p.name for p in out.iterdir() if p.name != LOCK_NAME)
        if entries and not overwrite:
            raise FormatError(f"{what}: the folder is not empty ({len(entries)} entries, e.g. {entries[0]}); give a "
                              "new or empty folder, or --overwrite to replace thbcad's files in it")
        return out
    parent = out.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    check_folder_writable(parent, what)
    return out


def check_plot_path(plot: str | os.PathLike, outdir: str | os.PathLike) -> str:
    """The overview sheet's path, checked before any computing (:class:`FormatError`): a ``.png`` file that can
    be written (inside OUTDIR, which convert creates, or in an existing writable folder). Returns it."""
    from .atomic import check_writable

    path = os.fspath(plot)
    what = f"--plot {path}"
    if not path.lower().endswith(".png"):
        raise FormatError(f"{what}: the overview sheet is a PNG; give a .png path")
    if os.path.isdir(path):
        raise FormatError(f"{what}: is an existing folder; give a file name")
    if os.path.realpath(os.path.dirname(os.path.abspath(path))) == os.path.realpath(outdir):
        if _OUTPUT_NAME.match(os.path.basename(path)):
            raise FormatError(f"{what}: convert writes a file of this name itself; give another name")
        return path  # the output folder is checked (and made) by check_outdir / convert
    check_writable(path, what)
    return path


def write_collection(path: str | os.PathLike, blocks: Sequence[tuple[str, str]]) -> str:
    """A VTK multiblock collection (``.vtm``, ParaView opens it as one dataset) of ``blocks`` (name, file
    relative to the collection's folder), written atomically; returns the path."""
    from xml.sax.saxutils import quoteattr

    from .atomic import write_text

    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="vtkMultiBlockDataSet" version="1.0" byte_order="LittleEndian">',
             "  <vtkMultiBlockDataSet>"]
    lines += [f"    <DataSet index={quoteattr(str(i))} name={quoteattr(name)} file={quoteattr(file)}/>"
              for i, (name, file) in enumerate(blocks)]
    lines += ["  </vtkMultiBlockDataSet>", "</VTKFile>", ""]
    write_text(path, "\n".join(lines))
    return os.fspath(path)


def _collection_name(source: Any) -> str:
    """``<model>.vtm`` for a model file ``<model>.step``; ``model.vtm`` for a shape given in Python."""
    if isinstance(source, (str, os.PathLike)):
        stem = Path(os.fspath(source)).stem
        if stem and stem not in (".", ".."):
            return f"{stem}.vtm"
    return "model.vtm"


def _sheet(run: "ConvertRun", outcomes: list[FaceOutcome]) -> Any:
    """The overview sheet of a run: a panel per face with a map (:func:`thbcad.plot.overview_sheet`)."""
    from .plot import overview_sheet

    panels = []
    for o in outcomes:
        if o.panel is None:
            continue
        r = o.record
        panels.append({**o.panel, "label": f"face {o.index}", "min_scaled_jacobian": r.get("min_scaled_jacobian"),
                       "ok": r["status"] == "ok"})
    c = run.counts()
    without = len(outcomes) - len(panels)
    missing = ", ".join(f"{c[k]} {name}" for k, name in (("refused", "refused"), ("failed", "failed"),
                                                          ("timeout", "timed out")) if c[k])
    heading = (f"{os.path.basename(run.source)}: scaled Jacobian of {len(panels)} face map"
               f"{'s' if len(panels) != 1 else ''} ({c['ok']} ok, {c['missed']} missed: red title), one colour "
               "scale; each panel in its face plane's local coordinates"
               + (f"; {without} selected face{'s' if without != 1 else ''} without a map ({missing}): see "
                  "summary.json" if without else ""))
    return overview_sheet(panels, heading)


def _write_sheet(run: "ConvertRun", outcomes: list[FaceOutcome], plot: str, out: Path,
                 written: list[str]) -> int | None:
    """Draw and write the overview sheet (atomically); an interrupt while drawing skips it (the run's
    interrupted, the summary still written): returns that signal, else None."""
    from .plot import save

    t0 = time.perf_counter()
    try:
        with interrupts_raise():
            save(_sheet(run, outcomes), plot, dpi=100)
    except (Interrupted, KeyboardInterrupt) as exc:
        signum = int(getattr(exc, "signum", signal.SIGINT))
        run.interrupted = signal.Signals(signum).name
        return signum
    finally:
        for o in outcomes:
            o.panel = None  # drawn: keep the memory of the run small
    run.plot, run.plot_seconds = plot, time.perf_counter() - t0
    if os.path.realpath(os.path.dirname(os.path.abspath(plot))) == os.path.realpath(out):
        written.append(os.path.basename(plot))
    return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock(out: Path) -> Path:
    """Take the folder's lock file (one convert at a time writes into a folder); a lock whose process is gone
    is taken over."""
    path = out / LOCK_NAME
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and pid != os.getpid() and _pid_alive(pid):
                raise FormatError(f"-o {out}: another thbcad convert (process {pid}) is writing into this folder; "
                                  "wait for it or choose another folder") from None
            path.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return path
    raise FormatError(f"-o {out}: could not take the folder's lock {path}")


def _remove_stale(out: Path, written: list[str]) -> None:
    """``--overwrite``: remove the files of an earlier run that this run did not write."""
    mine = set(written) | {"summary.json", "timings.json"}
    for p in out.iterdir():
        if p.is_file() and _OUTPUT_NAME.match(p.name) and p.name not in mine:
            p.unlink()


def convert(source: str | os.PathLike, outdir: str | os.PathLike, select: Any = "all",
            options: ConvertOptions | None = None, workers: int = 1, scheduler: Any = None,
            progress: bool = True, face_timeout: float | None = DEFAULT_FACE_TIMEOUT,
            overwrite: bool = False, plot: str | os.PathLike | None = None) -> ConvertRun:
    """Run every selected face of a STEP/BREP model and write OUTDIR/face_<i>.* , the ParaView collection
    OUTDIR/<model>.vtm of the VTU files (when "vtu" is among the formats), the overview sheet ``plot`` (if
    given), timings.json and, last, summary.json (which lists exactly the files of this run in OUTDIR).

    Args:
        source: the model file; select: "all", "planar", "largest", an index or "i,j,k" (see
            :func:`thbcad.cad.read_faces`); options: :class:`ConvertOptions` (checked when made).
        workers: faces computed at a time, each in its own child process (forkserver), so that a face can be
            stopped: after ``face_timeout`` seconds (None: no limit) it is recorded as "timeout" and the run
            goes on.
        scheduler: a dask.distributed scheduler address (or a ``distributed.Client``): run the faces there
            (no face timeout there).
        progress: a tqdm bar over the faces on stderr.
        overwrite: write into a folder that is not empty, replacing the files of an earlier convert.
        plot: a .png path: one overview sheet of all faces with a map (a small panel per face: its scaled
            Jacobian, face number and min SJ), written atomically after the faces; not drawn when the run is
            interrupted.

    Raises:
        FormatError: unreadable model, bad selection, an output folder that is a file, cannot be written, is
            not empty (without ``overwrite``) or is being written by another convert, a ``plot`` path that is
            not a .png or cannot be written.
        BoundaryError: a sample tolerance outside :data:`thbcad.cad.sampling.SAMPLE_TOLERANCE_RANGE`.
        Interrupted: SIGINT/SIGTERM stopped the run; its ``run`` holds the faces done (the summary is written,
            no child process is left). Single faces never raise (their records say why).
    """
    options = options or ConvertOptions()
    if not isinstance(workers, int) or workers < 1:
        raise FormatError(f"--workers {workers}: give a positive number")
    if face_timeout is not None and not (float(face_timeout) > 0):  # NaN refused too
        raise FormatError(f"--face-timeout {face_timeout}: give a positive number of seconds")
    out = check_outdir(outdir, overwrite)
    if plot is not None:
        plot = check_plot_path(plot, out)
    if scheduler is None:  # the fork server imports its preload while the model is read
        from multiprocessing import forkserver

        _context()
        forkserver.ensure_running()
    t0 = time.perf_counter()
    total, faces = prepare_faces(source, select)
    read_seconds = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    try:
        check_outdir(out, overwrite)  # another run may have written into it meanwhile
        jobs = [(i, blob, options, plot is not None) for i, blob in faces]
        written: list[str] = []
        done, signum = _run_faces(jobs, out, options, workers, scheduler, progress, face_timeout, written)
        outcomes = [done.get(i) or FaceOutcome(i, _stub_record(
            i, options, "interrupted", f"not finished: the run was interrupted by {signal.Signals(signum).name}",
            "Interrupted")) for i, _ in faces]
        collection = None
        if "vtu" in options.formats:  # the faces' VTU files of this run, in model order
            blocks = [(f"face_{o.index}", f"face_{o.index}.vtu") for o in outcomes
                      if f"face_{o.index}.vtu" in o.record.get("files", ())]
            collection = _collection_name(source)
            write_collection(out / collection, blocks)
            written.append(collection)
        if overwrite:
            _remove_stale(out, written)
        run = ConvertRun(os.fspath(source), os.fspath(out), total, outcomes, options, int(workers),
                         None if scheduler is None else str(getattr(getattr(scheduler, "scheduler", None),
                                                                     "address", scheduler)),
                         time.perf_counter() - t0, read_seconds, face_timeout,
                         None if signum is None else signal.Signals(signum).name, [], collection)
        if plot is not None and signum is None:
            signum = _write_sheet(run, outcomes, plot, out, written)
            run.seconds = time.perf_counter() - t0
        run.files = sorted({*written, "summary.json", "timings.json"})
        from .atomic import write_text

        write_text(out / "timings.json", json.dumps(run.timing_report(), indent=2))
        write_text(out / "summary.json", json.dumps(run.summary(), indent=2))  # last
    finally:
        lock.unlink(missing_ok=True)
    if signum is not None:
        raise Interrupted(signum, run)
    return run


def _run_faces(jobs: list, out: Path, options: ConvertOptions, workers: int, scheduler: Any, progress: bool,
               face_timeout: float | None, written: list[str]) -> tuple[dict[int, FaceOutcome], int | None]:
    """Run the faces, writing each face's files as it is done: ({index: outcome}, the signal that stopped
    the run or None)."""
    done: dict[int, FaceOutcome] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="thbcad convert", unit="face", file=sys.stderr, dynamic_ncols=True)
    tmpdir = tempfile.mkdtemp(prefix="thbcad-convert-")
    signum = None
    with interrupts_raise():
        if scheduler is not None:
            faces = _dask(jobs, scheduler, lambda outcome: None)
        else:
            faces = _children(jobs, min(int(workers), max(len(jobs), 1)), face_timeout, tmpdir, options)
        try:
            for outcome in faces:
                _write_files(out, outcome, written)
                outcome.files = {}  # written: keep the memory of the run small
                done[outcome.index] = outcome
                if bar is not None:
                    bar.set_postfix_str(f"face {outcome.index}: {outcome.record['status']}", refresh=False)
                    bar.update(1)
        except (Interrupted, KeyboardInterrupt) as exc:
            signum = getattr(exc, "signum", signal.SIGINT)
            _ignore_interrupts()
            faces.close()  # kills the children still running
            if scheduler is None:
                _stop_helper_processes()
        finally:
            faces.close()
            if bar is not None:
                bar.close()
            shutil.rmtree(tmpdir, ignore_errors=True)
    return done, signum


_NO_RESULT = ("refused", "failed", "timeout", "interrupted")


def _g(x: Any, fmt: str = ".2e") -> str:
    return "-" if x is None else format(x, fmt)


def format_table(run: ConvertRun) -> str:
    """The stdout table: face, corners, method, DOFs, boundary error, certified, min and mean scaled Jacobian of
    the map (and, with ``--compare coons``, of OCC's Coons patch of the same boundary), status; then the
    refused and failed faces with their reasons."""
    coons = bool(run.options.coons)
    head = f"{'face':>5} {'corners':<13} {'method':<8} {'dofs':>6} {'bnd err':>9} {'certified':<9} " \
           f"{'min SJ':>9} {'mean SJ':>9}" + (f" {'Coons min SJ':>12} {'Coons mean SJ':>13}" if coons else "") \
           + "  status"
    lines = [head, "-" * len(head)]
    for r in run.records:
        if r["status"] in _NO_RESULT and r.get("dofs") is None:
            continue
        cert = "-" if r.get("certified_regular") is None else ("yes" if r["certified_regular"] else "NO")
        lines.append(f"{r['index']:>5} {str(r.get('corners', '-')):<13} {str(r.get('method_used') or '-'):<8} "
                     f"{r.get('dofs', 0) or 0:>6} {_g(r.get('boundary_error')):>9} {cert:<9} "
                     f"{_g(r.get('min_scaled_jacobian'), '.3f'):>9} {_g(r.get('mean_scaled_jacobian'), '.3f'):>9}"
                     + (f" {_g(r.get('coons_min_scaled_jacobian'), '.3f'):>12}"
                        f" {_g(r.get('coons_mean_scaled_jacobian'), '.3f'):>13}" if coons else "")
                     + f"  {r['status']}" + (f" ({r['reason']})" if r["status"] == "missed" else "")
                     + (", poor for analysis" if r["status"] == "ok" and r.get("analysis_warning") else ""))
    others = [r for r in run.records if r["status"] in _NO_RESULT[:3] and r.get("dofs") is None]
    for r in others:
        lines.append(f"face {r['index']}: {r['status']}: {r['reason']}")
    poor = [r for r in run.records if r.get("analysis_warning")]
    for r in poor:
        lines.append(f"face {r['index']}: {r['analysis_warning']}")
    c = run.counts()
    lines.append(f"{len(run.records)} faces of {run.faces_total}: {c['ok']} ok, {c['missed']} missed, "
                 f"{c['refused']} refused, {c['failed']} failed, {c['timeout']} timed out"
                 + (f", {c['interrupted']} interrupted ({run.interrupted})" if run.interrupted else "")
                 + (f", {len(poor)} certified but poor for analysis" if poor else "")
                 + f"; {run.seconds:.1f} s "
                 f"({run.workers} worker{'s' if run.workers != 1 else ''}"
                 f"{', dask ' + str(run.scheduler) if run.scheduler else ''})")
    return "\n".join(lines)
