"""A build123d part in, an analysis-suitable spline patch of one of its planar faces out.

Builds a small bracket plate (a box with one side replaced by a spline and a chamfered corner), takes its top
face, parameterizes it with thbcad (the map s: [0,1]^2 -> face, in the face's own 3-D plane), exports the exact
B-spline patches as STEP and a quad mesh with det_J / scaled_jacobian / uv as VTU, and prints the quality
beside that of the Coons patch OCC would build from the same four boundary curves.

Run:  python samples/cad_face.py [--out OUTDIR] [--method auto] [--tol 1e-5] [--quick]
"""

from __future__ import annotations

import argparse
from pathlib import Path


def build_part():
    """An extruded plate whose outline has three lines, a spline side and a chamfer-like kink (5 corners)."""
    import build123d as bd

    with bd.BuildPart() as part:
        with bd.BuildSketch():
            with bd.BuildLine():
                bd.Polyline((0, 0), (60, 0), (60, 25), (52, 35))
                bd.Spline((52, 35), (30, 42), (0, 30))
                bd.Line((0, 30), (0, 0))
            bd.make_face()
        bd.extrude(amount=8)
    return part.part


def main(out: str = "cad_face_out", method: str = "auto", tol: float = 1e-5, quick: bool = False) -> dict:
    """Parameterize the top face of :func:`build_part`; write OUT/top.step and OUT/top.vtu; return the report.

    Expected: boundary error below ``tol``, certified regular, min scaled Jacobian about 0.6 or more.
    """
    import build123d as bd

    import thbcad
    from thbcad.cad.surfaces import coons_patch_quality

    part = build_part()
    top = part.faces().sort_by(bd.Axis.Z)[-1]  # the planar top face (z = 8)
    result = thbcad.parameterize(top, method=method, tol=1e-3 if quick else tol)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    result.to_step(folder / "top.step")
    result.to_mesh(per_cell=2 if quick else 4).write(folder / "top.vtu")
    q = result.quality
    coons = coons_patch_quality(result.spline, samples=41 if quick else 101)
    print(f"method {result.method}: {result.levels} levels, {result.dofs} DOFs "
          f"(tensor product {result.tensor_product_dofs})")
    print(f"boundary error {q.boundary_figures()} (tol {result.tol:g}), certified regular: {q.certified_regular}")
    print(f"min scaled Jacobian: THB map {q.min_scaled_jacobian:.3f}, OCC Coons patch "
          f"{coons['coons_min_scaled_jacobian']:.3f}")
    print(f"wrote {folder / 'top.step'} and {folder / 'top.vtu'}")
    return result.report()


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="cad_face_out")
    ap.add_argument("--method", default="auto")
    ap.add_argument("--tol", type=float, default=1e-5)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    main(a.out, a.method, a.tol, a.quick)
