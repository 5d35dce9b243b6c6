"""Figure 3 of Falini, Speh & Juttler (2015): heat on the jigsaw puzzle piece.

u_t = Delta u on the puzzle piece, u = 1 on the boundary, u = 0 inside at t = 0 (paper section 6), solved by
Galerkin IGA in the THB space of the map (``thbcad.iga``, implicit Euler), pictured after 10, 100 and 1000
time steps. The map is G+Smo's regular puzzle-piece parameterization ``thbPuzzlePiece.xml`` (pass
``geometry=`` any regular THB map of your own instead). The time step is dt = 3e-5 * diagonal^2, so the
pictures do not depend on the units.

    python samples/fig3_heat_puzzle.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from thbcad import plot, read_gismo
from thbcad.iga import heat
from thbcad.quality import assess

GISMO = Path(os.environ.get("THBCAD_GISMO_DATA", Path(__file__).resolve().parents[2] / "shared" / "fixtures"
                            / "gismo" / "paper-era"))


def main(outdir: str | os.PathLike = "out/fig3_heat_puzzle", geometry=None, steps=(10, 100, 1000),
         dt: float | None = None):
    """Heat with boundary temperature 1 on ``geometry`` (default thbPuzzlePiece.xml); save the PNG; return the
    :class:`thbcad.iga.HeatResult`."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    case = "thbPuzzlePiece.xml" if geometry is None else "given map"
    geometry = geometry if geometry is not None else read_gismo(GISMO / "thbPuzzlePiece.xml")
    corners = geometry.evaluate(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0], [0.5, 1], [0, 0.5], [1, 0.5]]))
    diag = float(np.linalg.norm(corners.max(axis=0) - corners.min(axis=0)))
    dt = dt or 3e-5 * diag**2
    result = heat(geometry, dt, max(steps), g=1.0, initial=0.0, save=list(steps))
    q = assess(geometry)
    fig, axes = plot.new_axes(len(steps), size=4.2)
    for k, (n, sol) in enumerate(zip(result.steps, result.solutions)):
        plot.field(geometry, sol, axes[k], f"after {n} steps (t = {n * dt:.3g})", name="temperature u",
                   vmin=0.0, vmax=1.0, contours=np.linspace(0.1, 0.9, 9))
        print(f"after {n:4d} steps: u at the centre s(0.5, 0.5) = {sol.evaluate(np.array([[0.5, 0.5]]))[0, 0]:.4f}")
    fig.suptitle(plot.title(f"Fig. 3: heat on the puzzle piece ({case}), u = 1 on the boundary, u(0) = 0",
                            f"implicit Euler, dt {dt:.3g}", **plot.key_figures(spline=geometry, quality=q),
                            width=120), fontsize=10)
    fig.tight_layout()
    plot.save(fig, out / "fig3_heat_puzzle.png")
    return result


if __name__ == "__main__":
    main()
