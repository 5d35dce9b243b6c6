"""Figure 2 of Falini, Speh & Juttler (2015): the jigsaw puzzle boundary piece by the three methods.

The boundary is G+Smo's ``jigsaw01.xml`` (four exact B-spline sides). Every method of thbcad that is
implemented (``thbcad.demo.available_methods()``: linear, nonlinear, indirect, auto when they exist) is run
with bidegree (3, 3); one row per method shows the hierarchical mesh, the parameter lines and the scaled
Jacobian. The paper finds the linear result singular and the nonlinear (skewness 1, eccentricity 0.001) and
indirect ones regular.

    python samples/fig2_jigsaw_methods.py
"""

from __future__ import annotations

import os
from pathlib import Path

from thbcad import Boundary, plot
from thbcad.demo import available_methods, quick, run_methods

GISMO = Path(os.environ.get("THBCAD_GISMO_DATA", Path(__file__).resolve().parents[2] / "shared" / "fixtures"
                            / "gismo" / "paper-era"))


def main(outdir: str | os.PathLike = "out/fig2_jigsaw_methods", source: str | os.PathLike | None = None,
         methods: list[str] | None = None, tol: float | None = None, max_levels: int | None = None):
    """Parameterize jigsaw01.xml with ``methods`` (default: all implemented but "auto"); save the PNG."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    boundary = Boundary.from_file(source or GISMO / "jigsaw01.xml")
    methods = methods or [m for m in available_methods() if m != "auto"]
    tol = tol or (1e-3 if quick() else 1e-5)
    results, failures = run_methods(boundary, methods, degree=3, tol=tol,
                                    max_levels=max_levels or (5 if quick() else 10))
    plot.compare(results, f"Fig. 2: jigsaw boundary piece (jigsaw01.xml), tol {tol:g}",
                 out / "fig2_jigsaw_methods.png", failures=failures)
    return results


if __name__ == "__main__":
    main()
