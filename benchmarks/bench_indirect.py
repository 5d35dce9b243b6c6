"""Benchmark of the indirect method: AustriaSmooth end to end, bidegree 3 (target: 1e-5 in < 10 s).

Run: python benchmarks/bench_indirect.py [tol] [max_iterations]. Prints the adaptive history and the time
split (BEM, sampling = inside tests and candidate generation, h evaluation, fitting, marking, quality).
"""

import sys
import time
from pathlib import Path

from thbcad.boundary import Boundary
from thbcad.methods.indirect import indirect

PATH = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gismo" / "paper-era" / "AustriaSmooth.xml"


def main() -> None:
    tol = float(sys.argv[1]) if len(sys.argv) > 1 else 1e-5
    its = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    if not PATH.exists():
        print(f"fixture {PATH} absent; nothing to benchmark")
        return
    t0 = time.perf_counter()
    b = Boundary.from_file(PATH)
    r = indirect(b, degree=3, tol=tol, max_iterations=its)
    total = time.perf_counter() - t0
    for h in r.history:
        print(f"it {h['iteration']:2d} dofs {h['dofs']:6d} levels {h['levels']:2d} cells {h['leaf_cells']:6d} "
              f"fit {h['fit_error']:.2e} (interior {h['interior_fit_error']:.2e}, boundary {h['boundary_fit_error']:.2e}) "
              f"samples {h['interior_samples']:7d} {h['seconds']:.2f} s")
    t = r.timings
    print(f"stopped_by={r.stopped_by} tolerance_met={r.tolerance_met} certified={r.certified} "
          f"boundary_error={r.quality.boundary_error:.2e} min_scaled_jacobian={r.quality.min_scaled_jacobian:.3f}")
    print(f"total {total:.2f} s: BEM {t['bem']:.2f}, sampling {t['sampling']:.2f}, h {t['h_evaluation']:.2f} "
          f"({t['h_points']} points), fitting {t['fitting']:.2f}, marking {t['marking']:.2f}, quality {t['quality']:.2f}")


if __name__ == "__main__":
    main()
