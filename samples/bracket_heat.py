"""A CAD bracket end to end: build123d solid -> THB maps of its planar faces -> heat on one -> STEP, VTU, PNG.

The bracket is an L profile (legs ``length`` and ``height``, thickness ``thickness``, inner corner filleted
with ``fillet``) extruded by ``width``. Every planar face without holes is sampled
(:func:`thbcad.cad.face_boundary`: four corners chosen among the profile's convex corners) and parameterized
(:func:`thbcad.parameterize`, "auto" when available, else "linear"); faces that cannot be done are listed with
the reason. On the L-shaped end face the heat equation u_t = Delta u runs with u = 1 on the boundary
(``thbcad.iga``). Written into ``outdir`` (default ./out/bracket_heat): ``bracket.step`` (the solid),
``end_face.step`` (the end face's THB map as exact B-spline patches), ``end_face.vtu`` (its triangle mesh with
the temperature, det_J and scaled_jacobian as point data), ``bracket_heat.png``.

    python samples/bracket_heat.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from thbcad import ThbcadError, parameterize, plot
from thbcad.cad import face_boundary, faces_of, is_planar
from thbcad.cad.surfaces import to_step
from thbcad.demo import best_method, quick
from thbcad.iga import IGAProblem
from thbcad.export.mesh import mesh


def make_bracket(length: float = 60.0, height: float = 40.0, thickness: float = 8.0, width: float = 30.0,
                 fillet: float = 6.0):
    """The L bracket as a build123d Part."""
    from build123d import Axis, BuildLine, BuildPart, BuildSketch, Plane, Polyline, extrude, make_face
    from build123d import fillet as bd_fillet

    pts = [(0, 0), (length, 0), (length, thickness), (thickness, thickness), (thickness, height), (0, height)]
    with BuildPart() as part:
        with BuildSketch(Plane.XZ):
            with BuildLine():
                Polyline(*pts, close=True)
            make_face()
        extrude(amount=-width)
        inner = part.edges().filter_by(Axis.Y).sort_by_distance((thickness, 0, thickness))[0]
        bd_fillet(inner, radius=fillet)
    return part.part


def main(outdir: str | os.PathLike = "out/bracket_heat", fillet: float = 6.0, tol: float | None = None,
         steps: int = 200):
    """Build, parameterize, solve and save (see the module docstring); returns {face index: Result}."""
    from build123d import export_step

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    solid = make_bracket(fillet=fillet)
    export_step(solid, str(out / "bracket.step"))
    tol = tol or (1e-3 if quick() else 1e-5)
    method = best_method()
    results, boundaries = {}, {}
    for k, face in enumerate(faces_of(solid)):
        if not is_planar(face):
            print(f"face {k}: not planar, skipped")
            continue
        try:
            fb = face_boundary(face, index=k)
            # one patch per face: the heat solve below runs on a single-patch map
            results[k] = r = parameterize(fb.to_boundary(), method=method, tol=tol, max_levels=6 if quick() else 10,
                                          split=False)
            boundaries[k] = fb
            print(f"face {k}: {len(fb.edges)} edges, {r.dofs} DOFs, boundary error {r.quality.boundary_figures()}, "
                  f"certified regular {r.quality.certified_regular}")
        except ThbcadError as exc:
            print(f"face {k}: {type(exc).__name__}: {exc}")
    # the heat face: the L-shaped end face (most edges) if its map is regular, else the largest regular face
    good = [k for k, r in results.items() if r.quality.regular] or list(results)
    end = max(good, key=lambda k: (len(boundaries[k].edges), boundaries[k].face_area))
    r, fb = results[end], boundaries[end]
    diag = float(np.linalg.norm(r.boundary.points.max(axis=0) - r.boundary.points.min(axis=0)))
    dt = 2e-5 * diag**2
    heat = IGAProblem(r.spline, check=bool(r.quality.regular)).solve_heat(dt, steps, g=1.0, initial=0.0)
    to_step(r.spline, out / "end_face.step", frame=fb.frame)
    msh = mesh(r.spline, kind="triangle", frame=fb.frame)
    msh.point_data["temperature"] = heat.final.evaluate(msh.uv)[:, 0]
    msh.write(out / "end_face.vtu")

    fig, axes = plot.new_axes(3, size=4.4)
    plot.hierarchical_mesh(r.spline, axes[0], "hierarchical mesh")
    plot.parameter_lines(r.spline, axes[1], "parameterization", points=r.boundary.points)
    plot.field(r.spline, heat.final, axes[2], f"temperature after {steps} steps (t = {steps * dt:.3g})",
               name="temperature u", vmin=0.0, vmax=1.0, contours=np.linspace(0.1, 0.9, 9))
    fig.suptitle(plot.title(f"bracket: face {end} of {len(faces_of(solid))} ({len(results)} parameterized)",
                            r.method, r, width=120), fontsize=10)
    fig.tight_layout()
    plot.save(fig, out / "bracket_heat.png")
    return results


if __name__ == "__main__":
    main()
