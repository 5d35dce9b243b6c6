"""Figure 11 of Falini, Speh & Juttler (2015): Austria by the linear, nonlinear and indirect methods.

The boundary is G+Smo's ``AustriaSmooth.xml`` (one closed quadratic B-spline; the four corners are chosen
automatically). Bidegree (3, 3), tolerance 1e-5 as in the paper (1e-3 with THBCAD_QUICK=1). Every
implemented method is run; one row per method shows its hierarchical mesh, its parameter lines and its
scaled Jacobian. The paper reports both direct maps singular (negative det J on 4 % and 2 % of the parameter
domain) and the indirect one regular.

    python samples/fig11_austria.py
"""

from __future__ import annotations

import os
from pathlib import Path

from thbcad import Boundary, plot
from thbcad.demo import available_methods, quick, run_methods

GISMO = Path(os.environ.get("THBCAD_GISMO_DATA", Path(__file__).resolve().parents[2] / "shared" / "fixtures"
                            / "gismo" / "paper-era"))


def main(outdir: str | os.PathLike = "out/fig11_austria", source: str | os.PathLike | None = None,
         methods: list[str] | None = None, tol: float | None = None, max_levels: int | None = None):
    """Parameterize Austria with ``methods`` (default: the implemented ones but "auto"); save the PNG."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    boundary = Boundary.from_file(source or GISMO / "AustriaSmooth.xml")
    methods = methods or [m for m in available_methods() if m != "auto"]
    tol = tol or (1e-3 if quick() else 1e-5)
    results, failures = run_methods(boundary, methods, degree=3, tol=tol,
                                    max_levels=max_levels or (5 if quick() else 10))
    plot.compare(results, f"Fig. 11: Austria (AustriaSmooth.xml), tol {tol:g}", out / "fig11_austria.png",
                 failures=failures)
    return results


if __name__ == "__main__":
    main()
