"""Figure 1 of Falini, Speh & Juttler (2015): the hierarchical mesh and the parameterization of Indiana.

The outline of Indiana is sampled from the boundary of G+Smo's THB parameterization ``indiana_thb.xml``
(its four sides s(u, 0), s(1, v), s(u, 1), s(0, v); the map's corners are the four parameter corners), then
parameterized again by the linear direct method (section 3, bidegree (3, 3), Q_u with lambda = 1e-12, the
paper's settings). The picture shows thbcad's mesh, map and scaled Jacobian, and G+Smo's map for comparison.

With THBCAD_QUICK=1 the outline has fewer samples and the tolerance is 1e-4 instead of 1e-6.

    python samples/fig1_indiana.py [path/to/indiana_thb.xml]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from thbcad import Boundary, parameterize, plot, read_gismo
from thbcad.demo import quick
from thbcad.quality import assess

GISMO = Path(os.environ.get("THBCAD_GISMO_DATA", Path(__file__).resolve().parents[2] / "shared" / "fixtures"
                            / "gismo" / "paper-era"))


def outline_of(spline, per_side: int) -> Boundary:
    """The image of the boundary of [0, 1]^2 under ``spline``, counter-clockwise, corners at the map's corners."""
    t = np.linspace(0.0, 1.0, per_side, endpoint=False)
    one, zero = np.ones_like(t), np.zeros_like(t)
    uv = np.concatenate([np.column_stack([t, zero]), np.column_stack([one, t]),
                         np.column_stack([1 - t, one]), np.column_stack([zero, 1 - t])])
    return Boundary.from_points(spline.evaluate(uv), corners=[0, per_side, 2 * per_side, 3 * per_side],
                                samples_of_curves=True)  # samples of the map's smooth boundary, not a polyline


def main(outdir: str | os.PathLike = "out/fig1_indiana", source: str | os.PathLike | None = None,
         tol: float | None = None, per_side: int | None = None, lam: float = 1e-12, max_levels: int = 10):
    """Parameterize Indiana's outline with the linear method and save fig1_indiana.png; returns the Result."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    gismo_map = read_gismo(source or GISMO / "indiana_thb.xml")
    per_side = per_side or (150 if quick() else 500)
    tol = tol or (1e-4 if quick() else 1e-6)
    boundary = outline_of(gismo_map, per_side)
    result = parameterize(boundary, method="linear", degree=3, tol=tol, lam=lam, max_levels=max_levels)
    print(f"Indiana, linear method: {result.levels} levels, {result.dofs} DOFs, boundary error "
          f"{result.quality.boundary_figures()} (tol {tol:g}, {'met' if result.tolerance_met else 'NOT met'}), "
          f"certified regular {result.quality.certified_regular}")

    fig, axes = plot.new_axes(2, 2, size=5.0)
    plot.hierarchical_mesh(result.spline, axes[0], "thbcad: hierarchical mesh")
    plot.parameter_lines(result.spline, axes[1], "thbcad: parameterization", points=boundary.points)
    plot.jacobian(result.spline, axes[2], "thbcad: scaled Jacobian")
    g = plot.key_figures(spline=gismo_map, quality=assess(gismo_map))  # its own outline: no boundary error
    plot.parameter_lines(gismo_map, axes[3], plot.title("G+Smo indiana_thb.xml", None, width=40, **g))
    fig.suptitle(plot.title(f"Fig. 1: Indiana ({len(boundary)} outline points from indiana_thb.xml)",
                            "linear, lambda 1e-12", result), fontsize=10)
    fig.tight_layout()
    plot.save(fig, out / "fig1_indiana.png")
    return result


if __name__ == "__main__":
    main(source=sys.argv[1] if len(sys.argv) > 1 else None)
