"""CAD faces: thbcad's map against OCC's Coons patch and gmsh's transfinite mesh (issue 8).

Inputs: the test faces of the CAD work (tests/test_cad_faces.py: plate with a spline side, rounded rectangle,
L shape, hexagon, quadratic B-spline plate with a kink) and every planar face of gmsh's ``as1-tu-203.stp``
that :func:`thbcad.cad.face_boundary` accepts (no holes). Faces refused by thbcad (holes, not planar) are
counted, not measured: no tool here takes them as one four-sided patch.

For each face:

- thbcad: ``thbcad.parameterize(face, method=m)`` for each method asked for (default: linear), certificate
  and a dense 201 x 201 grid of det J and the scaled Jacobian det J / (|S_u| |S_v|);
- OCC: the Coons patch of the map's four exact boundary curves (:func:`thbcad.cad.surfaces.coons_surface`,
  ``GeomFill_BSplineCurves`` with ``GeomFill_CoonsStyle``), judged on the same grid; time: building it;
- build123d: ``Face.make_surface(outer wire)`` (``BRepOffsetAPI_MakeFilling``: a plate surface through the
  wire, trimmed by it). Its untrimmed B-spline surface (``BRep_Tool.Surface_s``) is sampled on the same grid
  over its (u, v) range and judged, in the face's plane frame, on the grid points whose image lies inside the
  face: the trimmed face is what a CAD user gets (the surface's (u, v) box reaches past the face). Boundary
  deviation (relative to :func:`thbcad.cad.occ.face_size`): of the trimmed face's edges (its pcurves on the
  surface against the 3-D edges) and of the image of the (u, v) box's boundary against the face's boundary
  (both ways), which says how far the surface is from a four-sided patch of the face; time: building it;
- gmsh: the transfinite structured mesh of the same boundary samples and corners, n x n quads with
  n = ceil(sqrt(M)), M the number of quads of ``thbcad.mesh(linear map, kind="quad", per_cell=2)``;
  judged by the straight-sided quads' corner scaled Jacobian (as :mod:`benchmarks.peers.gmsh_mesh`).

    python -m benchmarks.peers.cad_faces [--methods linear,auto] [--limit 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.peers import one_line  # noqa: E402

GRID = 201


def as1_path() -> Path:
    """gmsh's example STEP file in the running environment (installed by the gmsh wheel)."""
    return Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples" / "api" / "as1-tu-203.stp"


FACE_MAKERS = ("plate_with_spline_side", "rounded_rectangle", "l_shape", "hexagon", "kinked_bspline_face")


def test_faces() -> dict:
    """name -> build123d face: the accepted faces of tests/test_cad_faces.py, built by the tests' own functions
    (their source is taken from the test file with ``ast``, so neither pytest nor hypothesis is needed here)."""
    import ast

    import build123d as bd

    src = (Path(__file__).resolve().parents[2] / "tests" / "test_cad_faces.py").read_text()
    tree = ast.parse(src)
    defs = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name in FACE_MAKERS]
    ns: dict = {"bd": bd, "np": np}
    exec(compile(ast.Module(body=defs, type_ignores=[]), "test_cad_faces.py", "exec"), ns)  # noqa: S102
    return {name: ns[name]() for name in FACE_MAKERS}


def unit_grid() -> np.ndarray:
    """The GRID x GRID uniform grid of the unit square, (GRID**2, 2)."""
    t = np.linspace(0.0, 1.0, GRID)
    return np.column_stack([np.repeat(t, GRID), np.tile(t, GRID)])


def grid_stats(derivs, keep: np.ndarray | None = None) -> dict:
    """regular / min / mean scaled Jacobian (:func:`thbcad.cad.surfaces.scaled_jacobian` of the 2-D derivatives) on the
    GRID x GRID grid, or on its points where ``keep`` is true, oriented by the mean det J there (as
    :func:`thbcad.cad.surfaces.coons_patch_quality`)."""
    from thbcad.cad.surfaces import scaled_jacobian as _sj

    su, sv = derivs(unit_grid())
    det, sj = _sj(np.asarray(su)[:, :2], np.asarray(sv)[:, :2], np.array([0.0, 0.0, 1.0]))
    if keep is not None:
        det, sj = det[keep], sj[keep]
    sign = 1.0 if det.mean() >= 0 else -1.0
    return {"regular": bool(np.all(sign * det > 0)), "min_sj": float((sign * sj).min()),
            "mean_sj": float((sign * sj).mean())}


def _edge_deviation(ms_face, size: float, per_edge: int = 64) -> float:
    """Largest distance, relative to ``size``, between each edge of a face and its pcurve mapped by the face's
    surface (``per_edge`` parameters per edge): how far the trimmed face's boundary is from its edges."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d, BRepAdaptor_Surface

    from thbcad.cad.occ import sub_shapes as _sub_shapes

    surf = BRepAdaptor_Surface(ms_face)
    worst = 0.0
    for edge in _sub_shapes(ms_face, "Edge"):
        c3, c2 = BRepAdaptor_Curve(edge), BRepAdaptor_Curve2d(edge, ms_face)
        for t in np.linspace(c3.FirstParameter(), c3.LastParameter(), per_edge):
            uv = c2.Value(float(t))
            worst = max(worst, surf.Value(uv.X(), uv.Y()).Distance(c3.Value(float(t))))
    return worst / size


def make_surface_stats(face, fb) -> dict:
    """build123d's ``Face.make_surface`` fill of the face's outer wire, judged as the module docstring says;
    ``fb``: the face's :class:`thbcad.cad.FaceBoundary` (plane frame, boundary polygon, size)."""
    import build123d as bd
    import shapely
    from OCP.BRep import BRep_Tool
    from OCP.BRepTools import BRepTools
    from OCP.gp import gp_Pnt, gp_Vec

    from thbcad.cad.occ import as_face
    from thbcad.cad.surfaces import surface_to_patch

    wire = bd.Wire(BRepTools.OuterWire_s(as_face(face)))
    t0 = time.perf_counter()
    ms = bd.Face.make_surface(wire)
    seconds = time.perf_counter() - t0
    surf = BRep_Tool.Surface_s(ms.wrapped)
    patch = surface_to_patch(surf)
    (u0, u1), (v0, v1) = patch.u_range, patch.v_range

    def box(uv):
        return np.column_stack([u0 + (u1 - u0) * uv[:, 0], v0 + (v1 - v0) * uv[:, 1]])

    uv = box(unit_grid())
    s, su, sv = patch.derivatives(uv, ((0, 0), (1, 0), (0, 1)))
    for k in np.linspace(0, len(uv) - 1, 5).astype(int):  # numpy evaluation against OCC's own D1
        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        surf.D1(float(uv[k, 0]), float(uv[k, 1]), p, du, dv)
        got = np.array([du.X(), du.Y(), du.Z(), dv.X(), dv.Y(), dv.Z()])
        if not np.allclose(got, np.r_[su[k], sv[k]], rtol=1e-8, atol=1e-8 * fb.size):
            raise RuntimeError("numpy evaluation of make_surface's surface disagrees with OCC's D1")
    xy = fb.frame.to_2d(s)
    poly = shapely.Polygon(fb.points)
    inside = shapely.contains_xy(poly, xy[:, 0], xy[:, 1])
    if not inside.any():
        raise RuntimeError("no grid point of make_surface's surface lies inside the face")
    derivs = lambda _uv: (fb.frame.vectors_to_2d(su), fb.frame.vectors_to_2d(sv))  # noqa: E731
    g = grid_stats(derivs, inside)
    whole = grid_stats(derivs)
    bt, zero, one = np.linspace(0.0, 1.0, 401), np.zeros(401), np.ones(401)
    loop = np.vstack([np.column_stack(c) for c in ((bt, zero), (one, bt), (bt[::-1], one), (zero, bt[::-1]))])
    rim = fb.frame.to_2d(patch.evaluate(box(loop)))  # image of the (u, v) box's boundary, as a closed loop
    rect_dev = max(float(shapely.distance(shapely.points(rim), poly.exterior).max()),
                   float(shapely.distance(shapely.points(fb.points), shapely.LinearRing(rim)).max())) / fb.size
    return {**g, "seconds": seconds, "inside_fraction": float(inside.mean()),
            "untrimmed": {**whole}, "edge_deviation": _edge_deviation(ms.wrapped, fb.size),
            "box_boundary_deviation": rect_dev, "out_of_plane": float(np.abs(fb.frame.offset(s)).max()) / fb.size,
            "dofs": int(np.prod(patch.shape)), "degree": [int(d) for d in patch.degree]}


def measure(name: str, face, methods: list[str]) -> dict:
    from thbcad import parameterize
    from thbcad.cad import face_boundary
    from thbcad.cad.surfaces import coons_surface, surface_to_patch
    from thbcad.export.mesh import mesh

    from benchmarks.peers.gmsh_mesh import gmsh_transfinite

    rec: dict = {"input": name}
    fb = face_boundary(face)
    boundary = fb.to_boundary()
    rec["samples"] = int(len(boundary.points))
    linear_spline = None
    for m in methods:
        t0 = time.perf_counter()
        try:
            r = parameterize(face, method=m)
        except Exception as exc:  # noqa: BLE001 - recorded
            rec[m] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        wall = time.perf_counter() - t0
        sp = r.spline
        g = grid_stats(lambda uv: sp.derivatives(uv, ((1, 0), (0, 1))))
        rec[m] = {**g, "certified": bool(r.quality.certified_regular), "thbcad_regular": bool(r.quality.regular),
                  "boundary_error": float(r.quality.boundary_error), "dofs": int(r.dofs), "seconds": wall,
                  "stopped_by": r.stopped_by}
        if m == "linear" or linear_spline is None:
            linear_spline = sp if m == "linear" else linear_spline
        if "coons" not in rec:  # Coons from the first map's exact boundary curves
            try:
                t0 = time.perf_counter()
                surf = coons_surface(sp)
                tc = time.perf_counter() - t0
                patch = surface_to_patch(surf)
                (u0, u1), (v0, v1) = patch.u_range, patch.v_range

                def cd(uv, patch=patch, u0=u0, u1=u1, v0=v0, v1=v1):
                    x = np.column_stack([u0 + (u1 - u0) * uv[:, 0], v0 + (v1 - v0) * uv[:, 1]])
                    su, sv = patch.derivatives(x, ((1, 0), (0, 1)))
                    return su, sv

                rec["coons"] = {**grid_stats(cd), "dofs": int(np.prod(patch.shape)), "seconds": tc}
            except Exception as exc:  # noqa: BLE001 - recorded
                rec["coons"] = {"error": f"{type(exc).__name__}: {exc}"}
    try:
        rec["make_surface"] = make_surface_stats(face, fb)
    except Exception as exc:  # noqa: BLE001 - recorded
        rec["make_surface"] = {"error": f"{type(exc).__name__}: {one_line(str(exc), 200)}"}
    if linear_spline is None:
        linear_spline = parameterize(face, method="linear").spline
    try:
        t0 = time.perf_counter()
        mq = mesh(linear_spline, kind="quad", per_cell=2)
        eq = np.asarray(mq.cell_data["element_quality"])
        rec["thbcad_mesh"] = {"elements": int(mq.num_cells), "min_sj": float(eq.min()), "mean_sj": float(eq.mean()),
                              "inverted_fraction": float(np.mean(eq <= 0)), "seconds": time.perf_counter() - t0}
        n = max(2, math.ceil(math.sqrt(mq.num_cells)))
        rec["gmsh"] = gmsh_transfinite(boundary, n)
    except Exception as exc:  # noqa: BLE001 - recorded
        rec["gmsh"] = {"error": f"{type(exc).__name__}: {exc}"}
    return rec


def inputs(limit: int | None = None) -> tuple[list[tuple[str, object]], dict]:
    """[(name, face)], and the counts of as1-tu-203's faces by outcome."""
    from thbcad.cad import face_boundaries, read_faces
    from thbcad.cad.faces import FaceBoundary

    out = list(test_faces().items())
    counts: dict = {}
    p = as1_path()
    if p.is_file():
        refs = {r.index: r for r in read_faces(p, "planar")}
        res = face_boundaries(p, "planar")
        good = [r.index for r in res if isinstance(r, FaceBoundary)]
        refused: dict = {}
        for r in res:
            if not isinstance(r, FaceBoundary):
                why = "holes" if "hole" in str(r.reason) else one_line(r.reason, 40)
                refused[why] = refused.get(why, 0) + 1
        counts = {"faces_planar": len(refs), "accepted": len(good), "refused": refused}
        out += [(f"as1-tu-203#{i}", refs[i].face) for i in good[:limit]]
    else:
        counts = {"error": f"{p} absent (pip install gmsh)"}
    return out, counts


def main(methods: list[str], limit: int | None = None) -> dict:
    faces, counts = inputs(limit)
    res = {"methods": methods, "grid": f"{GRID} x {GRID}", "as1": counts, "rows": []}
    for name, face in faces:
        t0 = time.perf_counter()
        try:
            rec = measure(name, face, methods)
        except Exception as exc:  # noqa: BLE001 - recorded
            rec = {"input": name, "error": f"{type(exc).__name__}: {exc}"}
        print(f"[cad] {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
        res["rows"].append(rec)
    return res


def _cell(r: dict | None, keys=("min_sj", "mean_sj")) -> str:
    if not r:
        return "-"
    if "error" in r:
        return "FAIL: " + one_line(r["error"], 50)
    reg = "yes" if r.get("regular") else "no"
    if "certified" in r and r["certified"]:
        reg += " (cert)"
    if "inverted_fraction" in r:
        reg = "no inverted" if r["inverted_fraction"] == 0 else f"{100 * r['inverted_fraction']:.1f} % inv."
    out = f"{reg} / {r['min_sj']:.2f} / {r['mean_sj']:.2f} / {r['seconds']:.2f}"
    if "box_boundary_deviation" in r:
        out += f" / {r['box_boundary_deviation']:.2g}"
    return out


def markdown(res: dict) -> str:
    ms = res["methods"]
    head = [f"thbcad {m}" for m in ms] + ["OCC Coons", "build123d make_surface", "thbcad quad mesh",
                                          "gmsh transfinite"]
    lines = [f"CAD faces. Maps (thbcad, OCC Coons): regular on the {res['grid']} grid (`cert`: thbcad's "
             "certificate) / min SJ / mean SJ / seconds. make_surface: the same on the grid points inside the "
             "face, then the deviation of its (u, v) box's boundary from the face's (relative). Meshes (thbcad `mesh(linear map, quad, per_cell=2)`, "
             "gmsh transfinite n x n of the same size): inverted quads / min SJ / mean SJ of the straight-sided "
             "quads / seconds.", "", "| face | samples | " + " | ".join(head) + " |", "|---|---|" + "---|" * len(head)]
    rows = res["rows"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['input']} | FAIL: {one_line(r['error'])} |" + " |" * len(head))
            continue
        cells = [_cell(r.get(m)) for m in ms] + [_cell(r.get("coons")), _cell(r.get("make_surface")),
                                                 _cell(r.get("thbcad_mesh")), _cell(r.get("gmsh"))]
        lines.append(f"| {r['input']} | {r['samples']} | " + " | ".join(cells) + " |")
    summ = []
    for key in ms + ["coons", "make_surface"]:
        ok = [r.get(key, {}) for r in rows]
        reg = sum(1 for x in ok if x.get("regular"))
        cert = sum(1 for x in ok if x.get("certified"))
        summ.append(f"**{reg} / {len(rows)} regular**" + (f" ({cert} certified)" if key in ms else ""))
    for key in ("thbcad_mesh", "gmsh"):
        ok = [r.get(key, {}) for r in rows]
        summ.append(f"**{sum(1 for x in ok if x.get('inverted_fraction') == 0)} / {len(rows)} without inverted quads**")
    lines.append("| **summary** | | " + " | ".join(summ) + " |")
    a = res.get("as1", {})
    if "accepted" in a:
        lines.append(f"\nas1-tu-203.stp: {a['faces_planar']} planar faces, {a['accepted']} accepted by "
                     "face_boundary and measured above; refused: "
                     + ", ".join(f"{n} ({k})" for k, n in a["refused"].items()) + ".")
    elif a:
        lines.append(f"\nas1-tu-203.stp: {a.get('error')}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", default="linear")
    ap.add_argument("--limit", type=int, default=None, help="at most this many as1-tu-203 faces")
    ap.add_argument("--json")
    a = ap.parse_args()
    r = main(a.methods.split(","), a.limit)
    print(markdown(r))
    if a.json:
        Path(a.json).write_text(json.dumps(r, indent=1))
