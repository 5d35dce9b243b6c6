"""Figure 10 of Falini, Speh & Juttler (2015): the jigsaw puzzle piece by the indirect method.

The boundary is G+Smo's ``planarDomainPuzzle1.xml``. The indirect method (section 5: BEM harmonic map, THB
fit of its inverse, refinement in the interior) is used when thbcad has it; otherwise the sample falls back
to the linear method and says so in the title. Left: the hierarchical mesh; middle: the map drawn by
parameter lines (20 + 20 iso-lines, as in the paper); right: the scaled Jacobian. A second picture shows
G+Smo's repaired THB map of a puzzle piece (``thbPuzzlePiece.xml``) the same way, for comparison.

    python samples/fig10_puzzle_indirect.py
"""

from __future__ import annotations

import os
from pathlib import Path

from thbcad import Boundary, plot, read_gismo
from thbcad.demo import available_methods, quick, run_methods
from thbcad.quality import assess

GISMO = Path(os.environ.get("THBCAD_GISMO_DATA", Path(__file__).resolve().parents[2] / "shared" / "fixtures"
                            / "gismo" / "paper-era"))


def main(outdir: str | os.PathLike = "out/fig10_puzzle_indirect", source: str | os.PathLike | None = None,
         tol: float | None = None, max_levels: int | None = None):
    """Parameterize the puzzle piece (indirect if available, else linear); save two PNGs; return the Result."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    boundary = Boundary.from_file(source or GISMO / "planarDomainPuzzle1.xml")
    method = "indirect" if "indirect" in available_methods() else "linear"
    tol = tol or (1e-3 if quick() else 1e-5)
    results, failures = run_methods(boundary, [method], degree=3, tol=tol,
                                    max_levels=max_levels or (5 if quick() else 10))
    note = "" if method == "indirect" else " - indirect method not available yet: linear shown"
    plot.compare(results, f"Fig. 10: puzzle piece (planarDomainPuzzle1.xml), tol {tol:g}{note}",
                 out / "fig10_puzzle_indirect.png", lines=20, failures=failures)
    gismo = read_gismo(GISMO / "thbPuzzlePiece.xml")
    fig, axes = plot.new_axes(3, size=4.2)
    plot.hierarchical_mesh(gismo, axes[0], "hierarchical mesh")
    plot.parameter_lines(gismo, axes[1], "parameter lines", lines=20)
    plot.jacobian(gismo, axes[2], "scaled Jacobian")
    fig.suptitle(plot.title("G+Smo thbPuzzlePiece.xml", "nonlinear (90 Gauss-Newton steps, Q_s 1, Q_e 0.001)",
                            **plot.key_figures(spline=gismo, quality=assess(gismo))), fontsize=10)
    fig.tight_layout()
    plot.save(fig, out / "gismo_thbPuzzlePiece.png")
    return results.get(method)


if __name__ == "__main__":
    main()
