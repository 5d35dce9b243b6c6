"""Faces with holes: time, patches and DOFs of the multi-patch parameterization against the number of holes,
beside gmsh's unstructured triangle mesh of the same face (when the gmsh module is installed).

The face is a 10 x 6 plate with k circular holes (radius 0.35, 96 samples each) on a regular grid, its outer
boundary sampled 40 times per side. thbcad: ``parameterize(Region, method, tol)`` (layout, one map per patch,
certificates, interface checks); gmsh: the same plate built with OCC booleans and meshed with triangles of
about the size of the thbcad patches' mesh elements (``Mesh.MeshSizeMax`` = 0.1), for orientation only (a
mesh, not a spline map). Medians of ``--repeat`` runs.

    python benchmarks/bench_holes.py                      # k = 0, 1, 2, 4, 8, 12, 20; linear, tol 1e-4
    python benchmarks/bench_holes.py --holes 0 4 --tol 1e-5 --method auto
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

WIDTH, HEIGHT, RADIUS = 10.0, 6.0, 0.35


def plate(k: int):
    """The Region of the plate with k holes, and the hole centres."""
    from thbcad.layout import Region

    corners = np.array([[0, 0], [WIDTH, 0], [WIDTH, HEIGHT], [0, HEIGHT]], float)
    t = np.arange(40)[:, None] / 40
    outer = np.vstack([corners[i] + (corners[(i + 1) % 4] - corners[i]) * t for i in range(4)])
    cols = int(np.ceil(np.sqrt(k * WIDTH / HEIGHT))) if k else 0
    rows = int(np.ceil(k / cols)) if k else 0
    centres = [((i + 0.5) * WIDTH / cols, (j + 0.5) * HEIGHT / rows) for j in range(rows) for i in range(cols)][:k]
    a = 2 * np.pi * np.arange(96) / 96
    holes = [np.column_stack([x + RADIUS * np.cos(a), y + RADIUS * np.sin(a)]) for x, y in centres]
    return Region.from_rings(outer, holes), centres


def thbcad_run(k: int, method: str, tol: float) -> dict:
    import thbcad

    region, _ = plate(k)
    t0 = time.perf_counter()
    r = thbcad.parameterize(region, method=method, tol=tol, split=True)
    seconds = time.perf_counter() - t0
    return {"seconds": seconds, "patches": len(r.patches), "dofs": r.dofs, "certified": r.certified_regular,
            "min_sj": r.min_scaled_jacobian, "error": r.boundary_error}


def gmsh_run(k: int) -> float | None:
    try:
        import gmsh
    except ImportError:
        return None
    _, centres = plate(k)
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        occ = gmsh.model.occ
        body = occ.addRectangle(0, 0, 0, WIDTH, HEIGHT)
        if centres:
            occ.cut([(2, body)], [(2, occ.addDisk(x, y, 0, RADIUS, RADIUS)) for x, y in centres])
        occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.1)
        t0 = time.perf_counter()
        gmsh.model.mesh.generate(2)
        return time.perf_counter() - t0
    finally:
        gmsh.finalize()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--holes", type=int, nargs="*", default=[0, 1, 2, 4, 8, 12, 20])
    ap.add_argument("--method", default="linear")
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    print(f"| holes | patches | DOFs | certified | min SJ | boundary error | thbcad s (median of {args.repeat}) "
          "| gmsh triangles s |")
    print("|---|---|---|---|---|---|---|---|")
    for k in args.holes:
        runs = [thbcad_run(k, args.method, args.tol) for _ in range(args.repeat)]
        g = [gmsh_run(k) for _ in range(args.repeat)]
        r = runs[0]
        gs = "-" if g[0] is None else f"{statistics.median(g):.2f}"
        print(f"| {k} | {r['patches']} | {r['dofs']} | {'yes' if r['certified'] else 'NO'} | {r['min_sj']:.3f} | "
              f"{r['error']:.2e} | {statistics.median(x['seconds'] for x in runs):.1f} | {gs} |", flush=True)


if __name__ == "__main__":
    main()
