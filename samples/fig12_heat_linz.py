"""Figure 12 of Falini, Speh & Juttler (2015): heat spreading from Linz through Austria.

u_t = Delta u + f on Austria, u = 0 on the border, u(0) = 0, f = 10 on a small disc around Linz and 0
elsewhere (paper section 6); Galerkin IGA (``thbcad.iga``, implicit Euler), pictured after 10 and 1000 steps.

Where Linz is. The outline ``AustriaSmooth.xml`` has no stated coordinate system. We assume a linear map
of longitude to x and of latitude to y (an equirectangular projection with its own scale per axis) and fix
it by matching the outline's extreme points to Austria's extreme longitudes and latitudes: westernmost
9.53 E, easternmost 17.16 E, southernmost 46.37 N, northernmost 49.02 N. Linz (48.31 N, 14.29 E) is then
placed by the same map. The sample prints the two scales; their ratio should be near cos(47.7 deg) = 0.67
if the outline was drawn in an equal-scale projection.

The map. Heat needs a regular map (a folded one is refused by thbcad.iga). The sample runs the implemented
methods (indirect, auto, nonlinear, linear), then if none is certified regular the nonlinear optimiser's
schedule (``thbcad.methods.nonlinear.optimize_auto``) on the linear result, and uses the best map. If even
that map folds, the heat solve runs with ``check=False`` and every picture says "NOT regular".

    python samples/fig12_heat_linz.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.patches import Circle

from thbcad import Boundary, plot
from thbcad.demo import available_methods, quick, run_methods
from thbcad.iga import IGAProblem
from thbcad.quality import assess

GISMO = Path(os.environ.get("THBCAD_GISMO_DATA", Path(__file__).resolve().parents[2] / "shared" / "fixtures"
                            / "gismo" / "paper-era"))
LINZ = (14.29, 48.31)  # longitude E, latitude N
EXTREMES = {"west": 9.53, "east": 17.16, "south": 46.37, "north": 49.02}


def projection(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(scale, offset) with x = scale[0] * lon + offset[0], y = scale[1] * lat + offset[1], from the extremes."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    scale = np.array([(hi[0] - lo[0]) / (EXTREMES["east"] - EXTREMES["west"]),
                      (hi[1] - lo[1]) / (EXTREMES["north"] - EXTREMES["south"])])
    offset = lo - scale * np.array([EXTREMES["west"], EXTREMES["south"]])
    return scale, offset


def _rank(r) -> tuple:
    q = r.quality if hasattr(r, "quality") else r
    return (bool(q.certified_regular), bool(q.regular), -float(q.negative_jacobian_area_fraction))


def regular_map(boundary: Boundary, tol: float, max_levels: int):
    """The best map thbcad can make now (see the module docstring): (spline, quality, how it was made)."""
    methods = [m for m in ("indirect", "auto", "nonlinear", "linear") if m in available_methods()]
    results, _ = run_methods(boundary, methods, degree=3, tol=tol, max_levels=max_levels)
    name, best = max(results.items(), key=lambda kv: _rank(kv[1]))
    spline, quality = best.spline, best.quality
    if not quality.certified_regular and "linear" in results:
        from thbcad.methods.nonlinear import optimize_auto

        auto = optimize_auto(results["linear"].spline, stop_at_first=True)
        q2 = assess(auto.spline, boundary)
        if _rank(q2) > _rank(quality):
            spline, quality, name = auto.spline, q2, "linear + nonlinear optimize_auto"
    return spline, quality, name


def main(outdir: str | os.PathLike = "out/fig12_heat_linz", source: str | os.PathLike | None = None,
         steps=(10, 1000), dt: float | None = None, radius: float = 0.03, source_value: float = 10.0,
         tol: float | None = None, max_levels: int | None = None):
    """Heat from a disc of ``radius`` (times the outline's diagonal) around Linz; save the PNG."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    boundary = Boundary.from_file(source or GISMO / "AustriaSmooth.xml")
    scale, offset = projection(boundary.points)
    linz = scale * np.array(LINZ) + offset
    print(f"assumed projection: x = {scale[0]:.4f} * lon {offset[0]:+.4f}, y = {scale[1]:.4f} * lat "
          f"{offset[1]:+.4f} (scale ratio {scale[0] / scale[1]:.3f}; cos 47.7 deg = 0.673); "
          f"Linz at ({linz[0]:.3f}, {linz[1]:.3f})")
    tol = tol or (1e-3 if quick() else 1e-5)
    spline, quality, how = regular_map(boundary, tol, max_levels or (5 if quick() else 10))
    regular = bool(quality.regular or quality.certified_regular)
    diag = float(np.linalg.norm(boundary.points.max(axis=0) - boundary.points.min(axis=0)))
    r = radius * diag
    dt = dt or 2e-4 * diag**2

    def f(x, y):
        return np.where((x - linz[0]) ** 2 + (y - linz[1]) ** 2 <= r * r, source_value, 0.0)

    problem = IGAProblem(spline, check=regular)
    result = problem.solve_heat(dt, max(steps), f=f, g=0.0, initial=0.0, save=list(steps))
    warn = None if regular else (f"map NOT regular (det J <= 0 on "
                                 f"{quality.negative_jacobian_area_fraction:.2%} of the parameter area): "
                                 "solution for illustration only")
    fig, axes = plot.new_axes(len(steps), size=5.0)
    g = np.linspace(0.0, 1.0, 101)
    grid = np.column_stack([np.repeat(g, g.size), np.tile(g, g.size)])
    vmax = max(float(s.evaluate(grid).max()) for s in result.solutions)
    for k, (n, sol) in enumerate(zip(result.steps, result.solutions)):
        ax = plot.field(spline, sol, axes[k], f"after {n} steps (t = {n * dt:.3g})", name="temperature u",
                        vmin=0.0, vmax=vmax, cmap="inferno")
        ax.add_patch(Circle(tuple(linz), r, fill=False, color="c", lw=1.0))
        ax.annotate("Linz", tuple(linz), xytext=(6, 6), textcoords="offset points", color="c", fontsize=8)
        print(f"after {n:4d} steps: max u = {float(sol.evaluate(grid).max()):.4f}")
    fig.suptitle(plot.title(f"Fig. 12: heat from Linz ({LINZ[1]} N, {LINZ[0]} E), f = {source_value:g} on a "
                            f"disc of radius {r:.3g}, u = 0 on the border", f"map: {how}, implicit Euler, dt {dt:.3g}",
                            extra=warn, width=140, **plot.key_figures(spline=spline, quality=quality)),
                 fontsize=10)
    fig.tight_layout()
    plot.save(fig, out / "fig12_heat_linz.png")
    return result


if __name__ == "__main__":
    main()
