"""``thbcad convert``: every selected face of a CAD model parameterized, in one process, a process pool or on
a Dask cluster, with the same results whichever way it ran.

The flow:

1. :func:`prepare_faces` reads the model once (:func:`thbcad.cad.read_faces`) and serializes every selected
   face to OCC's binary BREP (``BinTools``: exact doubles, orientation and location kept). Every way of running
   -- serial, ``ProcessPoolExecutor``, ``dask.distributed`` -- hands the same bytes to the same function, so
   the results cannot depend on how the faces were scheduled (and remote workers need neither the model file
   nor a shared folder).
2. :func:`process_face` (never raises): BREP bytes -> face -> :func:`thbcad.cad.face_boundary` (refusals:
   holes, non-planar, bad samples) -> :func:`thbcad.parameterize` -> Coons-patch comparison
   (:func:`thbcad.cad.surfaces.coons_patch_quality`) -> output files written in a private temporary folder and
   returned as bytes. It returns a :class:`FaceOutcome`: a deterministic ``record`` (what goes into
   ``summary.json``), the run-dependent ``timings`` (OCP sampling, method, Coons patch, export, peak memory of
   the worker) and the files.
3. :func:`convert` runs the faces, writes the files into the output folder (atomically), ``summary.json``
   (deterministic: no times, no worker ids) and ``timings.json``; :func:`format_table` is the stdout table.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from .errors import FormatError, ParameterizationError, ThbcadError
from .methods.options import DEFAULT_MAX_LEVELS

__all__ = ["ConvertOptions", "FaceOutcome", "ConvertRun", "FORMATS", "parse_formats", "prepare_faces",
           "process_face", "convert", "format_table", "face_to_bytes", "face_from_bytes"]

#: --format names -> file ending; "json" is the lossless THB file (the report is face_<i>.report.json).
FORMATS = {"step": ".step", "stp": ".stp", "vtu": ".vtu", "vtk": ".vtk", "xdmf": ".xdmf", "msh": ".msh",
           "ply": ".ply", "obj": ".obj", "glb": ".glb", "json": ".json", "xml": ".xml"}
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

    method, degree, tol, max_levels, kinks: as :func:`thbcad.parameterize`; formats: :data:`FORMATS` names; mesh_kind/per_cell: of the
    mesh files; sample_tolerance: chord deviation of the boundary samples relative to the face size
    (:func:`thbcad.cad.face_boundary`, checked by :func:`thbcad.cad.sampling.check_sample_tolerance`); exact: keep
    side curves exactly where all four sides are single line/B-spline edges
    (:meth:`thbcad.cad.FaceBoundary.boundary_and_sides`, the paper's Remark 1); coons: compute OCC's Coons patch
    quality beside the map's.
    """

    method: str = "auto"
    degree: int = 3
    tol: float = 1e-5
    max_levels: int = DEFAULT_MAX_LEVELS
    formats: tuple[str, ...] = DEFAULT_FORMATS
    mesh_kind: str = "quad"
    per_cell: int = 4
    sample_tolerance: float = 1e-3
    exact: bool = True
    coons: bool = True
    kinks: bool = True


@dataclass
class FaceOutcome:
    """What :func:`process_face` returns: ``record`` (deterministic), ``timings`` (this run's), ``files``."""

    index: int
    record: dict
    timings: dict = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)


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


def _run_method(boundary: Any, options: ConvertOptions) -> Any:
    from .api import parameterize

    return parameterize(boundary, method=options.method, degree=options.degree, tol=options.tol,
                        max_levels=options.max_levels, kinks=options.kinks)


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


def process_face(index: int, data: bytes, options: ConvertOptions) -> FaceOutcome:
    """Parameterize one serialized face; never raises (a refused or failed face is a record with its reason).

    Record keys: index, status ("ok": tolerance met and certified regular; "missed": a result was written but
    misses that; "refused": the face is not a single-patch candidate, ``reason`` says why; "failed": an error),
    reason, error, corners (the kinds of the corners chosen), corner_indices, edges, edge_types,
    boundary_points, sides (per side: edges, curve type, exact or the reason why not), exact_sides (four bools),
    exact_boundary (the method kept the exact side curves), method, method_used, degree, levels, dofs,
    boundary_error, tolerance_met, regular,
    certified_regular, min_det_j, min_scaled_jacobian, coons_min_scaled_jacobian, coons_nonpositive_fraction,
    mean_scaled_jacobian and coons_mean_scaled_jacobian (on the Coons comparison's grid; the minima often agree,
    both at a corner where the two surfaces share the boundary tangents), frame (origin, x_axis, y_axis, normal), files, notes.
    """
    t_all = time.perf_counter()
    rec: dict[str, Any] = {"index": int(index), "status": "failed", "reason": None, "error": None,
                           "method": options.method, "method_used": None, "files": [], "notes": []}
    timings: dict[str, float] = {}
    files: dict[str, bytes] = {}
    try:
        fb = _sample_face(index, data, options, rec, timings)
        result = None if fb is None else _parameterize_face(fb, options, rec, timings)
        if result is not None:
            rec.update(_result_record(result, options))
            rec.update(_coons_record(result, rec["notes"], timings) if options.coons
                       else dict.fromkeys((*_COONS_KEYS, "mean_scaled_jacobian")))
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
    return FaceOutcome(index, rec, timings, files)


def _sample_face(index: int, data: bytes, options: ConvertOptions, rec: dict, timings: dict) -> Any:
    """The face's :class:`~thbcad.cad.faces.FaceBoundary`, its facts recorded in ``rec``; None if refused."""
    from .cad.faces import face_boundary

    t0 = time.perf_counter()
    try:
        fb = face_boundary(face_from_bytes(data), tolerance=options.sample_tolerance, index=index)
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
        result = _run_method(boundary, options)
    except ThbcadError as exc:
        kind = "refused" if not isinstance(exc, ParameterizationError) else "failed"
        rec.update(status=kind, reason=str(exc), error=type(exc).__name__)
        return None
    finally:
        timings["method"] = time.perf_counter() - t0
    return replace(result, frame=fb.frame)


def _result_record(result: Any, options: ConvertOptions) -> dict:
    """The record's entries of a result: sizes, errors, regularity, and why it missed if it did."""
    q = result.quality
    rec = dict(method_used=result.method, degree=list(result.degree), levels=result.levels, dofs=result.dofs,
               exact_boundary=bool(result.exact_boundary), boundary_error=_f(q.boundary_error),
               tolerance_met=bool(result.tolerance_met), regular=bool(q.regular),
               certified_regular=bool(q.certified_regular), min_det_j=_f(q.min_det_j),
               min_scaled_jacobian=_f(q.min_scaled_jacobian), stopped_by=result.stopped_by,
               status="ok" if result.ok else "missed")
    if not result.ok:
        why = []
        if not result.tolerance_met:
            why.append(f"boundary error {q.boundary_error:.3g} above tol {options.tol:g}")
        if not q.certified_regular:
            why.append("not certified regular" + ("" if q.regular else " (det J <= 0 found)"))
        rec["reason"] = "; ".join(why)
    return rec


_COONS_KEYS = ("coons_min_scaled_jacobian", "coons_nonpositive_fraction", "coons_mean_scaled_jacobian")


def _coons_record(result: Any, notes: list, timings: dict) -> dict:
    """OCC's Coons patch of the map's boundary curves against the map (None where it could not be made)."""
    rec: dict[str, Any] = {key: None for key in (*_COONS_KEYS, "mean_scaled_jacobian")}
    t0 = time.perf_counter()
    try:
        from .cad.surfaces import coons_patch_quality

        cq = coons_patch_quality(result.spline)
        rec.update({key: cq[key] for key in _COONS_KEYS}, mean_scaled_jacobian=cq["thb_mean_scaled_jacobian"])
    except Exception as exc:  # the comparison must not cost the face its result
        notes.append(f"Coons patch: {type(exc).__name__}: {exc}")
    timings["coons"] = time.perf_counter() - t0
    return rec


def _process_star(args: tuple[int, bytes, ConvertOptions]) -> FaceOutcome:
    return process_face(*args)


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

    @property
    def records(self) -> list[dict]:
        return [o.record for o in self.outcomes]

    def counts(self) -> dict[str, int]:
        out = {k: 0 for k in ("ok", "missed", "refused", "failed")}
        for r in self.records:
            out[r["status"]] += 1
        return out

    def summary(self) -> dict:
        """Deterministic: the same whichever way (and however fast) the faces ran."""
        return {"source": os.path.basename(self.source), "faces_total": self.faces_total,
                "faces_selected": len(self.outcomes), "options": asdict(self.options), "counts": self.counts(),
                "faces": self.records}

    def timing_report(self) -> dict:
        per_worker: dict[str, float] = {}
        for o in self.outcomes:
            pid = str(o.timings.get("pid"))
            per_worker[pid] = max(per_worker.get(pid, 0.0), float(o.timings.get("peak_rss_mb", 0.0)))
        stages = ("sampling", "method", "coons", "export", "total")
        return {"workers": self.workers, "scheduler": self.scheduler, "wall_seconds": self.seconds,
                "read_seconds": self.read_seconds,
                "stage_seconds": {s: float(sum(o.timings.get(s, 0.0) for o in self.outcomes)) for s in stages},
                "peak_rss_mb_per_worker": per_worker,
                "faces": [{"index": o.index, "boundary_points": o.record.get("boundary_points"), **o.timings}
                          for o in self.outcomes]}


def _serial(jobs: list, progress: Callable) -> Iterable[FaceOutcome]:
    for job in jobs:
        out = _process_star(job)
        progress(out)
        yield out


#: imported once by the fork server (missing ones are skipped by multiprocessing)
_PRELOAD = ("thbcad.convert", "thbcad.api", "thbcad.cad.faces", "thbcad.cad.occ", "thbcad.cad.sampling", "thbcad.cad.surfaces", "thbcad.outputs",
            "thbcad.export.mesh", "thbcad.quality", "thbcad.methods.linear", "OCP.BinTools", "build123d", "meshio",
            "trimesh")


def _pool(jobs: list, workers: int, progress: Callable) -> Iterable[FaceOutcome]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # forkserver: workers fork from a clean server process (no threads of this one: tqdm, BLAS) that has
    # imported the heavy modules once (build123d alone takes 3-7 s), instead of each worker importing them
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(_PRELOAD))
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        futures = [ex.submit(_process_star, job) for job in jobs]
        for fut in as_completed(futures):
            out = fut.result()
            progress(out)
            yield out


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


def _write_files(outdir: Path, outcome: FaceOutcome) -> None:
    from .atomic import atomic_path

    for name, blob in outcome.files.items():
        with atomic_path(outdir / name) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(blob)


def convert(source: str | os.PathLike, outdir: str | os.PathLike, select: Any = "all",
            options: ConvertOptions | None = None, workers: int = 1, scheduler: Any = None,
            progress: bool = True) -> ConvertRun:
    """Run every selected face of a STEP/BREP model and write OUTDIR/face_<i>.* , summary.json, timings.json.

    Args:
        source: the model file; select: "all", "planar", "largest", an index or "i,j,k" (see
            :func:`thbcad.cad.read_faces`); options: :class:`ConvertOptions`.
        workers: processes (1: in this process; N > 1: a spawn ``ProcessPoolExecutor``).
        scheduler: a dask.distributed scheduler address (or a ``distributed.Client``): run the faces there.
        progress: a tqdm bar over the faces on stderr.

    Raises:
        FormatError: unreadable model or bad selection. BoundaryError: a sample tolerance outside
        :data:`thbcad.cad.sampling.SAMPLE_TOLERANCE_RANGE`. Single faces never raise (their records say why).
    """
    from .cad.sampling import check_sample_tolerance

    options = options or ConvertOptions()
    check_sample_tolerance(options.sample_tolerance, "sample_tolerance")
    if int(workers) < 1:
        raise FormatError(f"--workers {workers}: give a positive number")
    out = Path(outdir)
    t0 = time.perf_counter()
    total, faces = prepare_faces(source, select)
    read_seconds = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(i, blob, options) for i, blob in faces]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="thbcad convert", unit="face", file=sys.stderr, dynamic_ncols=True)

    def tick(outcome: FaceOutcome) -> None:
        _write_files(out, outcome)
        outcome.files = {}  # written: keep the memory of the run small
        if bar is not None:
            bar.set_postfix_str(f"face {outcome.index}: {outcome.record['status']}", refresh=False)
            bar.update(1)

    try:
        if scheduler is not None:
            outcomes = list(_dask(jobs, scheduler, tick))
        elif int(workers) > 1 and len(jobs) > 1:
            outcomes = list(_pool(jobs, min(int(workers), len(jobs)), tick))
        else:
            outcomes = list(_serial(jobs, tick))
    finally:
        if bar is not None:
            bar.close()
    outcomes.sort(key=lambda o: o.index)
    run = ConvertRun(os.fspath(source), os.fspath(out), total, outcomes, options, int(workers),
                     None if scheduler is None else str(getattr(getattr(scheduler, "scheduler", None), "address",
                                                                 scheduler)),
                     time.perf_counter() - t0, read_seconds)
    from .atomic import write_text

    write_text(out / "summary.json", json.dumps(run.summary(), indent=2))
    write_text(out / "timings.json", json.dumps(run.timing_report(), indent=2))
    return run


def _g(x: Any, fmt: str = ".2e") -> str:
    return "-" if x is None else format(x, fmt)


def format_table(run: ConvertRun) -> str:
    """The stdout table: face, corners, method, DOFs, boundary error, certified, min scaled Jacobian of the map
    and of OCC's Coons patch, status; then the refused and failed faces with their reasons."""
    head = f"{'face':>5} {'corners':<13} {'method':<8} {'dofs':>6} {'bnd err':>9} {'certified':<9} " \
           f"{'min SJ':>9} {'Coons SJ':>9} {'mean SJ':>9} {'Coons':>9}  status"
    lines = [head, "-" * len(head)]
    for r in run.records:
        if r["status"] in ("refused", "failed") and r.get("dofs") is None:
            continue
        cert = "-" if r.get("certified_regular") is None else ("yes" if r["certified_regular"] else "NO")
        lines.append(f"{r['index']:>5} {str(r.get('corners', '-')):<13} {str(r.get('method_used') or '-'):<8} "
                     f"{r.get('dofs', 0) or 0:>6} {_g(r.get('boundary_error')):>9} {cert:<9} "
                     f"{_g(r.get('min_scaled_jacobian'), '.3f'):>9} {_g(r.get('coons_min_scaled_jacobian'), '.3f'):>9}"
                     f" {_g(r.get('mean_scaled_jacobian'), '.3f'):>9} {_g(r.get('coons_mean_scaled_jacobian'), '.3f'):>9}"
                     f"  {r['status']}" + (f" ({r['reason']})" if r["status"] == "missed" else ""))
    others = [r for r in run.records if r["status"] in ("refused", "failed") and r.get("dofs") is None]
    for r in others:
        lines.append(f"face {r['index']}: {r['status']}: {r['reason']}")
    c = run.counts()
    lines.append(f"{len(run.records)} faces of {run.faces_total}: {c['ok']} ok, {c['missed']} missed, "
                 f"{c['refused']} refused, {c['failed']} failed; {run.seconds:.1f} s "
                 f"({run.workers} worker{'s' if run.workers != 1 else ''}"
                 f"{', dask ' + str(run.scheduler) if run.scheduler else ''})")
    return "\n".join(lines)
