"""The indirect method on the G+Smo boundaries it must solve (issue 5): a markdown table.

Run: python benchmarks/bench_indirect_fixtures.py [tol] [max_iterations]
For every file: adaptive iterations, DOFs, levels, relative boundary error, certified regular, minimum scaled
Jacobian, wall time; files that must be refused (a hole, a reflex corner) print their message.
"""

import sys
import time
from pathlib import Path

from thbcad.errors import ThbcadError
from thbcad.methods.indirect import indirect

GISMO = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gismo"
FILES = [
    "paper-era/AustriaSmooth.xml", "paper-era/austria0_pdomain.xml", "paper-era/jigsaw01.xml",
    "paper-era/planarDomainPuzzle1.xml", "paper-era/planarDomainPuzzle2.xml",
    "barrier-era/puzzle3_bdry.xml", "barrier-era/puzzle4_bdry.xml", "barrier-era/rotor_bdry.xml",
    "barrier-era/male_bdry.xml", "barrier-era/duck_BRep.xml", "barrier-era/butterfly_bdry.xml",
    "paper-era/austria1_pdomain.xml",
]


def main() -> None:
    tol = float(sys.argv[1]) if len(sys.argv) > 1 else 1e-5
    its = int(sys.argv[2]) if len(sys.argv) > 2 else 14
    if not GISMO.exists():
        print(f"fixtures {GISMO} absent; nothing to benchmark")
        return
    print(f"indirect method, bidegree 3, tol {tol:g}, at most {its} adaptive iterations\n")
    print("| input | iterations | DOFs | levels | boundary error | certified | min scaled Jacobian | seconds |")
    print("|---|---|---|---|---|---|---|---|")
    for name in FILES:
        t0 = time.perf_counter()
        try:
            r = indirect(GISMO / name, degree=3, tol=tol, max_iterations=its)
        except ThbcadError as exc:
            print(f"| {Path(name).stem} | refused: {exc} | | | | | | {time.perf_counter() - t0:.1f} |", flush=True)
            continue
        q = r.quality
        print(f"| {Path(name).stem} | {r.iterations} ({r.stopped_by}) | {r.spline.space.num_functions} | "
              f"{r.spline.space.num_levels} | {q.boundary_error:.2e} | {'yes' if q.certified_regular else 'no'} | "
              f"{q.min_scaled_jacobian:.3f} | {time.perf_counter() - t0:.1f} |", flush=True)


if __name__ == "__main__":
    main()
