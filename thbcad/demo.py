"""``thbcad demo [OUTDIR]``: the whole pipeline on a built-in CAD face, with no input file.

1. build a planar build123d ``Face`` of a catalog domain (:func:`thbcad.domains.face`; default the rounded
   rectangle, placed in a tilted plane so that the 3-D placement is exercised);
2. sample its outer wire and choose the four corners (:func:`thbcad.cad.face_boundary`);
3. parameterize it (:func:`thbcad.parameterize`, method "auto");
4. write ``demo.step`` (exact B-spline patches, :func:`thbcad.cad.surfaces.to_step`), ``demo.vtu`` (triangle
   mesh with det_J / scaled_jacobian, :func:`thbcad.export.mesh.mesh`), ``demo.png`` (:func:`thbcad.plot.overview`),
   ``demo.json`` (the map) and ``report.json`` (the parameterization report, :meth:`thbcad.Result.report`);
5. print a short summary.

Helpers shared with the samples: :func:`available_methods` (the methods of :data:`thbcad.api.METHODS` that are
implemented now) and :func:`quick` (the ``THBCAD_QUICK=1`` switch).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

__all__ = ["available_methods", "best_method", "quick", "run_methods", "run_demo", "DEMO_DOMAIN", "DEMO_PLANE"]

DEMO_DOMAIN = "rounded_rectangle"
#: origin and normal of the demo face's plane
DEMO_PLANE = ((0.0, 0.0, 5.0), (0.0, -1.0, 2.0))


def quick() -> bool:
    """True when the environment asks for reduced resolution (``THBCAD_QUICK=1``)."""
    return os.environ.get("THBCAD_QUICK", "").strip() not in ("", "0", "false", "no")


def available_methods() -> list[str]:
    """The method names of :data:`thbcad.api.METHODS`, in the table's order."""
    from .api import METHODS

    return list(METHODS)


def best_method() -> str:
    """The method a user should try first: "auto"."""
    return "auto"


def run_methods(boundary: Any, methods: list[str], verbose: bool = True, **settings) -> tuple[dict, dict]:
    """Run :func:`thbcad.parameterize` with each method and ``settings`` (one patch each: ``split=False``
    unless ``settings`` say otherwise); prints one line per method.

    Returns ({name: Result}, {name: why it failed}) -- a method raising a ThbcadError is a failure.
    """
    from .api import parameterize
    from .errors import ThbcadError

    results, failures = {}, {}
    for name in methods:
        try:
            results[name] = r = parameterize(boundary, method=name, **{"split": False, **settings})  # one patch
            q = r.quality
            if verbose:
                print(f"{name:9s}: {r.levels} levels, {r.dofs} DOFs, boundary error {q.boundary_figures()}, "
                      f"certified regular {q.certified_regular}, min scaled Jacobian {q.min_scaled_jacobian:.3f}, "
                      f"negative det J area {q.negative_jacobian_area_fraction:.1%}, {r.seconds:.1f} s")
        except ThbcadError as exc:
            failures[name] = str(exc)
            if verbose:
                print(f"{name:9s}: failed: {exc}")
    return results, failures


def run_demo(outdir: str | os.PathLike = "thbcad-demo", domain: str = DEMO_DOMAIN, method: str | None = None,
             tol: float | None = None, verbose: bool = True) -> dict[str, Any]:
    """Run the demo pipeline (see the module docstring) and write its files into ``outdir``.

    Returns a dict: ``files`` (name -> path), ``method``, ``report`` (the JSON report), ``summary`` (the
    printed lines) and ``seconds``.
    """
    t0 = time.perf_counter()
    from .api import parameterize
    from .cad import face_boundary
    from .cad.surfaces import to_step
    from .domains import face as make_face
    from .atomic import write_text
    from .export.mesh import mesh
    from .plot import overview

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    method = method or best_method()
    tol = tol if tol is not None else (1e-4 if quick() else 1e-5)
    face = make_face(domain, plane=DEMO_PLANE)
    fb = face_boundary(face)
    # one patch, the pipeline this demo shows (auto alone would split the face: its single patch is poor for
    # analysis at a corner of 174 degrees; `thbcad parameterize` and `convert` do)
    result = parameterize(fb.to_boundary(), method=method, tol=tol, split=False)
    files = {
        "step": to_step(result.spline, out / "demo.step", frame=fb.frame),
        "vtu": mesh(result.spline, kind="triangle", frame=fb.frame).write(out / "demo.vtu"),
    }
    overview(result, f"demo: build123d face '{domain}'", out / "demo.png")
    files["png"] = str(out / "demo.png")
    result.save(out / "demo.json")
    files["json"] = str(out / "demo.json")
    report = result.report()
    report["face"] = {"domain": domain, "plane_origin": list(DEMO_PLANE[0]), "plane_normal": list(DEMO_PLANE[1]),
                      "area": float(fb.face_area), "edges": list(fb.edge_types)}
    write_text(out / "report.json", json.dumps(report, indent=2))
    files["report"] = str(out / "report.json")
    q = result.quality
    summary = [
        f"thbcad demo: face '{domain}' ({len(fb.edges)} edges, area {fb.face_area:.4g}) in a tilted plane",
        f"  method {result.method}: {result.levels} levels, {result.dofs} DOFs (tensor product "
        f"{result.tensor_product_dofs}), boundary error {q.boundary_figures()} (tol {tol:g}, "
        f"{result.tolerance_verdict})",
        f"  {'certified regular' if q.certified_regular else ('regular by sampling' if q.regular else 'NOT regular')}"
        f", min scaled Jacobian {q.min_scaled_jacobian:.3f}",
        *([] if result.analysis_warning is None else [f"  {result.analysis_warning}"]),
        "  wrote " + ", ".join(str(Path(p).name) for p in files.values()) + f" into {out}",
    ]
    if verbose:
        print("\n".join(summary))
    return {"files": files, "method": result.method, "report": report, "summary": summary,
            "seconds": time.perf_counter() - t0, "ok": bool(result.ok)}
