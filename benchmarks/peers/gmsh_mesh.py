"""gmsh's transfinite structured quad mesh of each fixture domain against thbcad's quad mesh of the same size.

For each simply connected fixture:

- thbcad: the auto method's map (what ``thbcad parameterize`` gives by default with ``--method auto``), else the
  linear method's (as saved by the ``thbcad:auto`` / ``thbcad:linear`` runs of
  :mod:`benchmarks.peers.parameterize`; the linear map recomputed when neither is there; the row says which), meshed by ``thbcad.export.mesh.mesh(spline, kind="quad", per_cell=2)``: M quads (with
  hanging nodes between leaves of different levels: the mesh is not conforming);
- gmsh: the face bounded by the same boundary points (geo kernel: one interpolating ``Spline`` per side through
  that side's samples, the four corners of :class:`thbcad.Boundary`), ``setTransfiniteCurve`` with n x n
  elements, n = ceil(sqrt(M)), ``setTransfiniteSurface`` on the four corners, recombined into quads.

Quality of both by one formula: the scaled Jacobian of the straight-sided quads, min over the four corners of
cross(e1, e2) / (|e1| |e2|) (thbcad's ``element_quality``; for gmsh computed on its nodes), and the fraction of
elements with a value <= 0 (inverted). gmsh's own ``getElementQualities(..., "minSJ")`` is recorded beside it:
it is computed from Bezier bounds of the Jacobian and drops below -1 on inverted quads, so it is not the same
number.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from benchmarks.peers import one_line


def thbcad_map(path: Path):
    from thbcad import load, parameterize

    from benchmarks.peers.parameterize import MAPS_DIR

    for method in ("auto", "linear"):  # the map a user gets by default, else the linear one
        saved = MAPS_DIR / f"{path.stem}.{method}.json"
        if saved.exists():
            return load(str(saved)), f"saved {method} map"
    return parameterize(path, method="linear", force=True).spline, "recomputed linear map"


def gmsh_transfinite(boundary, n: int, polyline: bool = False, keep_mesh: bool = False) -> dict:
    """gmsh's transfinite n x n quad mesh of the face bounded by ``boundary`` (four sides between its corners:
    interpolating splines through the samples, or with ``polyline`` the polygon's own segments, one gmsh
    ``Polyline`` per side); with ``keep_mesh`` the record carries the nodes and quads (``_xy``, ``_quads``)."""
    import gmsh

    from thbcad.export.mesh import element_quality

    pts = np.asarray(boundary.points, dtype=float)
    corners = [int(c) for c in boundary.corners]
    t0 = time.perf_counter()
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("face")
        tags = [gmsh.model.geo.addPoint(float(x), float(y), 0.0) for x, y in pts]
        curves = []
        for k in range(4):
            a, b = corners[k], corners[(k + 1) % 4]
            idx = list(range(a, b + 1)) if b > a else list(range(a, len(pts))) + list(range(0, b + 1))
            add = gmsh.model.geo.addPolyline if polyline else gmsh.model.geo.addSpline
            curves.append(add([tags[i] for i in idx]))
        loop = gmsh.model.geo.addCurveLoop(curves)
        surf = gmsh.model.geo.addPlaneSurface([loop])
        gmsh.model.geo.synchronize()
        for c in curves:
            gmsh.model.mesh.setTransfiniteCurve(c, n + 1)
        gmsh.model.mesh.setTransfiniteSurface(surf, "Left", [tags[c] for c in corners])
        gmsh.model.mesh.setRecombine(2, surf)
        gmsh.model.mesh.generate(2)
        etypes, etags, enodes = gmsh.model.mesh.getElements(2, surf)
        quads = [i for i, t in enumerate(etypes) if t == 3]
        if not quads:
            raise RuntimeError(f"gmsh made no quads (element types {list(etypes)})")
        el_tags = np.asarray(etags[quads[0]])
        conn = np.asarray(enodes[quads[0]]).reshape(-1, 4)
        seconds = time.perf_counter() - t0
        q = np.asarray(gmsh.model.mesh.getElementQualities(el_tags.tolist(), "minSJ"))
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        xyz = np.asarray(coords).reshape(-1, 3)[:, :2]
        pos = np.empty(int(np.max(node_tags)) + 1, dtype=np.int64)
        pos[np.asarray(node_tags, dtype=np.int64)] = np.arange(len(node_tags))
        cells = pos[conn]
        own = element_quality(xyz, cells)
        if np.mean(own) < 0:  # gmsh orients elements along the surface normal: compare |orientation|-free
            own = -own
        rec = {"elements": int(len(el_tags)), "min_sj": float(own.min()), "mean_sj": float(own.mean()),
               "inverted_fraction": float(np.mean(own <= 0)), "gmsh_minSJ_min": float(q.min()),
               "gmsh_minSJ_mean": float(q.mean()), "gmsh_minSJ_inverted_fraction": float(np.mean(q <= 0)),
               "seconds": seconds, "n": int(n)}
        if keep_mesh:
            rec["_xy"], rec["_quads"] = xyz, cells
        return rec
    finally:
        gmsh.finalize()


def compare(path: Path) -> dict:
    from thbcad.export.mesh import mesh

    from benchmarks.peers.surfaces import load_sides

    boundary, _ = load_sides(path)
    spline, origin = thbcad_map(path)
    t0 = time.perf_counter()
    m = mesh(spline, kind="quad", per_cell=2)
    t_mesh = time.perf_counter() - t0
    eq = np.asarray(m.cell_data["element_quality"])
    thb = {"elements": int(m.num_cells), "min_sj": float(eq.min()), "mean_sj": float(eq.mean()),
           "inverted_fraction": float(np.mean(eq <= 0)),
           "map_min_sj": float(np.asarray(m.cell_data["min_scaled_jacobian"]).min()),
           "conforming": bool(m.conforming), "seconds": t_mesh, "map": origin}
    n = max(2, math.ceil(math.sqrt(m.num_cells)))
    try:
        g = gmsh_transfinite(boundary, n)
    except Exception as exc:  # noqa: BLE001 - recorded
        g = {"error": f"{type(exc).__name__}: {exc}"}
    return {"thbcad": thb, "gmsh": g}


def boundary_ring(xy: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """The boundary nodes of a quad mesh of a simply connected face in ring order: the edges that belong to one
    element only, chained."""
    e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    b = e[cnt[inv.ravel()] == 1]
    nxt = dict(zip(b[:, 0].tolist(), b[:, 1].tolist()))
    if len(nxt) != len(b):
        raise RuntimeError("the mesh boundary is not one simple loop")
    start = int(b[0, 0])
    ring, cur = [start], nxt[start]
    while cur != start:
        ring.append(cur)
        cur = nxt[cur]
        if len(ring) > len(b):
            raise RuntimeError("the mesh boundary is not one loop")
    if len(ring) != len(b):
        raise RuntimeError(f"the mesh boundary has more than one loop ({len(ring)} of {len(b)} edges chained)")
    return xy[np.asarray(ring)]


def ring_hausdorff(a: np.ndarray, b: np.ndarray, gap: float) -> float:
    """Two-sided Hausdorff distance between the closed polylines through ``a`` and ``b`` (shapely), both
    densified to segments of at most ``gap`` first (the distance of every densified vertex to the other
    polyline is exact; the figure is within gap / 2 of the true one)."""
    import shapely

    la, lb = shapely.LinearRing(a), shapely.LinearRing(b)
    da = shapely.get_coordinates(shapely.segmentize(la, gap))
    db = shapely.get_coordinates(shapely.segmentize(lb, gap))
    return float(max(shapely.distance(shapely.points(da), lb).max(), shapely.distance(shapely.points(db), la).max()))


#: elements per side of the transfinite mesh of an outline: 400 x 400 quads, nodes as many as the 401 x 401
#: grid on which the maps are judged
OUTLINE_MESH_N = 400


def outline_transfinite(path: Path, n: int = OUTLINE_MESH_N) -> dict:
    """gmsh's transfinite n x n quad mesh of an outline: the polygon's own segments as the four sides (one gmsh
    ``Polyline`` per side between the fixture's corners), so that every node on the boundary lies on the
    polygon. Regular: no quad with a corner scaled Jacobian <= 0 (the straight-sided elements, the corner
    formula of ``gmsh_transfinite``); boundary error: the Hausdorff distance between the mesh's boundary
    (straight edges between its boundary nodes) and the polygon, over the bounding-box diagonal."""
    from benchmarks.peers.surfaces import load_sides

    boundary, _ = load_sides(path)
    g = gmsh_transfinite(boundary, n, polyline=True, keep_mesh=True)
    xy, quads = g.pop("_xy"), g.pop("_quads")
    t0 = time.perf_counter()
    ring = boundary_ring(xy, quads)
    gap = 5e-5 * boundary.diagonal
    dev = ring_hausdorff(np.asarray(boundary.points, dtype=float), ring, gap) / boundary.diagonal
    return {"regular": g["inverted_fraction"] == 0.0, "min_scaled_jacobian": g["min_sj"],
            "mean_scaled_jacobian": g["mean_sj"], "boundary_error": dev, "boundary_error_gap": 5e-5,
            "boundary_nodes": int(len(ring)), "dofs": int(np.unique(quads).size), "deviation_seconds": time.perf_counter() - t0,
            **{k: v for k, v in g.items() if k not in ("min_sj", "mean_sj")}}


TOOLS = {"mesh:gmsh-vs-thbcad": compare, "gmsh:transfinite": outline_transfinite}


def markdown(results: dict) -> str:
    lines = ["Quad meshes of the same size: thbcad `mesh(map, kind='quad', per_cell=2)` (hanging nodes; the map: "
             "auto's where the auto run saved one, else linear's, see the `map` column) "
             "against gmsh's transfinite structured mesh (n x n, conforming); min / mean scaled Jacobian of the "
             "straight-sided quads by one corner formula for both (inverted: a value <= 0); the last column is "
             "gmsh's own `getElementQualities(..., 'minSJ')`, a Bezier bound that drops below -1.", "",
             "| input | thbcad map | thbcad elements | thbcad min SJ | thbcad mean SJ | thbcad inverted | "
             "gmsh elements | gmsh min SJ | gmsh mean SJ | gmsh inverted | gmsh's own minSJ (min) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    better = [0, 0]
    for name, r in results.items():
        if not r.get("ok"):
            lines.append(f"| {name} | FAIL: {one_line(r.get('error', '?'))} | | | | | | | | | |")
            continue
        t, g = r["thbcad"], r["gmsh"]
        if "error" in g:
            gcells = f"FAIL: {one_line(g['error'])} | | | |"
        else:
            gcells = (f"{g['elements']} | {g['min_sj']:.3f} | {g['mean_sj']:.3f} | "
                      f"{100 * g['inverted_fraction']:.1f} % | {g['gmsh_minSJ_min']:.3f}")
            better[0 if t["min_sj"] > g["min_sj"] else 1] += 1
        lines.append(f"| {name} | {t['map'].replace('saved ', '').replace(' map', '')} | {t['elements']} | "
                     f"{t['min_sj']:.3f} | {t['mean_sj']:.3f} | "
                     f"{100 * t['inverted_fraction']:.1f} % | {gcells} |")
    lines.append(f"\nHigher minimum scaled Jacobian: thbcad on {better[0]} inputs, gmsh on {better[1]}.")
    return "\n".join(lines) + "\n"
