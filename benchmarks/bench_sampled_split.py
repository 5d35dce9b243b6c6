"""Split faces of sampled curves, measured between their samples: the planar faces of gmsh's as1-tu-203 and the
glyph faces of a build123d text, by ``thbcad.parameterize(face, tol)`` (default auto).

Per face: the patches, the fit residual at the samples, the geometric error against the samples' polyline (the
report's), the sampling allowance (``Region.sampling_deviation`` relative to the face's diagonal), an
independent dense check (the largest distance of every patch's map boundary, at 4 x 2,001 points, from its own
boundary polyline, shapely, relative to the face's diagonal), the distance from the CAD edges themselves (every
patch side on the face's boundary, at 2,001 points, from the face's wires sampled with a chord tolerance of 1e-7
of the face size), whether the tolerance is met, the min scaled Jacobian and the seconds. Faces that are one patch are listed by their count only (not what this measures).

    python benchmarks/bench_sampled_split.py --tol 1e-4 --out benchmarks/results/sampled_split.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

AS1 = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples" / "api" / "as1-tu-203.stp"


def dense_distance(result) -> float:
    """Largest distance of a patch's map boundary from its patch's boundary polyline, over the patches,
    relative to the face's diagonal."""
    import shapely

    s = np.linspace(0.0, 1.0, 2001)
    uv = np.vstack([np.c_[s, 0 * s], np.c_[1 + 0 * s, s], np.c_[s[::-1], 1 + 0 * s], np.c_[0 * s, s[::-1]]])
    worst = 0.0
    for patch in result.patches:
        d = shapely.distance(shapely.points(patch.spline.evaluate(uv)), shapely.LinearRing(patch.boundary.points))
        worst = max(worst, float(d.max()))
    return worst / result.diagonal


def edge_distance(result, face) -> float:
    """Largest distance of the map's boundary sides on the face's boundary from the face's edges (sampled
    with a chord tolerance of 1e-7 of the face size), relative to the face's diagonal."""
    import shapely

    from thbcad.cad import face_region
    from thbcad.geometry.square import side_points

    region, _ = face_region(face, tolerance=1e-7)
    edges = shapely.MultiLineString([np.vstack([r, r[:1]]) for r in region.rings])
    s = np.linspace(0.0, 1.0, 2001)
    worst = 0.0
    for patch, sides in zip(result.patches, result.layout.patches):
        for k, side in enumerate(sides.sides):
            if not side.straight:
                worst = max(worst, float(shapely.distance(shapely.points(patch.spline.evaluate(side_points(k, s))),
                                                          edges).max()))
    return worst / result.diagonal


def faces():
    """(name, face) of every face measured."""
    from build123d import Text

    from thbcad.cad import read_faces

    if AS1.is_file():
        for i, found in enumerate(read_faces(str(AS1), "planar")):
            yield f"as1-tu-203 planar face {i}", found.face
    for i, face in enumerate(Text("Bag8", 10.0).faces()):
        yield f"text 'Bag8' face {i}", face


def main() -> None:
    import thbcad

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows, single = [], 0
    for name, face in faces():
        t0 = time.perf_counter()
        result = thbcad.parameterize(face, tol=args.tol)
        seconds = time.perf_counter() - t0
        if not getattr(result, "is_multipatch", False):
            single += 1
            continue
        report = result.report()
        rows.append(dict(face=name, patches=len(result.patches), residual=report["fit_residual"],
                         geometric=report["boundary_error"],
                         allowance=result.layout.region.sampling_deviation / result.diagonal,
                         dense=dense_distance(result), to_edges=edge_distance(result, face),
                         tolerance_met=bool(result.tolerance_met), ok=bool(result.ok),
                         min_scaled_jacobian=report["min_scaled_jacobian"], seconds=seconds))
        r = rows[-1]
        print(f"{name:28s} {r['patches']:4d} patches  residual {r['residual']:.2e}  geometric {r['geometric']:.2e}  "
              f"allowance {r['allowance']:.2e}  dense {r['dense']:.2e}  edges {r['to_edges']:.2e}  met {r['tolerance_met']}  "
              f"min SJ {r['min_scaled_jacobian']:.3f}  {seconds:.1f} s", flush=True)
    beyond = [r for r in rows if r["tolerance_met"] and r["dense"] > args.tol + r["allowance"]]
    print(f"{len(rows)} split faces ({single} single patches); met but farther than tol + allowance: {len(beyond)}")
    if args.out:
        Path(args.out).write_text(json.dumps(dict(tol=args.tol, single_patch_faces=single, faces=rows), indent=1))


if __name__ == "__main__":
    main()
