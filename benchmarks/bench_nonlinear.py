"""Speed of the nonlinear direct method (issue 4): time per Gauss-Newton (LM) iteration against the DOFs.

For bicubic THB spaces from a few hundred to 10,000 functions (uniform n x n elements, and two-level spaces
with the left half of the cells refined), a smooth warp of the unit square with small random perturbations of
the inner coefficients is optimised with the paper's weights (s = 1, e = 0.001) for a few iterations.  Printed
per size: the setup (quadrature, basis blocks), one assembly of the residuals and per-cell normal equations,
one sparse LU solve (SuperLU, MMD ordering) of the damped system, the median time of one iteration per trial
step (residuals + per-cell normal equations + sparse LU solve of the damped system + the trial evaluation), the
regularity check (dense sampling and Bernstein certificate) and time / DOF; then the exponent k of a log-log fit
t ~ DOFs^k per column.  Then the paper's puzzle piece end to end.  Usage:
    python benchmarks/bench_nonlinear.py [--iters 3] [--sizes 324 1024 2500 5041 10000]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from thbcad import THBSpace, THBSpline, quality
import scipy.sparse as sp

from thbcad.methods.linalg import solve_spd
from thbcad.methods.nonlinear import certified_regular, optimize
from thbcad.methods.residuals import Residuals


def warped(space: THBSpace, seed: int = 0) -> THBSpline:
    c = THBSpline.fit_identity(space).coefficients.copy()
    u, v = c[:, 0].copy(), c[:, 1].copy()
    c[:, 0] = u + 0.08 * np.sin(np.pi * v) * np.sin(np.pi * u)
    c[:, 1] = v + 0.05 * np.sin(2 * np.pi * u) * v * (1 - v)
    inner = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    h = 1.0 / np.sqrt(space.num_functions)
    c[inner] += 0.1 * h * np.random.default_rng(seed).standard_normal((inner.size, 2))
    return THBSpline(space, c)


def spaces(target: int):
    n = int(round(np.sqrt(target))) - 3
    yield "uniform", THBSpace(degree=(3, 3), elements=(n, n))
    m = max(2, int(round(np.sqrt(target / 2.5))) - 3)
    base = THBSpace(degree=(3, 3), elements=(m, m))
    cells = [(0, i, j) for i in range(m // 2) for j in range(m)]
    yield "2-level", base.refine(cells)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[324, 1024, 2500, 5041, 10000])
    args = ap.parse_args()
    print(f"{'space':>8} {'DOFs':>6} {'cells':>6} {'setup s':>8} {'assemble s':>10} {'LU solve s':>10} "
          f"{'iter s':>8} {'check s':>8} {'assemble us/DOF':>15}")
    table: dict[str, list[tuple[int, float, float, float, float]]] = {}
    for target in args.sizes:
        for kind, space in spaces(target):
            s = warped(space)
            free = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
            t = time.perf_counter()
            res = Residuals(space, s.coefficients, free, {"s": 1.0, "e": 0.001})
            setup = time.perf_counter() - t
            t = time.perf_counter()
            _, h, g = res.normal_equations(s.coefficients[free])
            assemble = time.perf_counter() - t
            t = time.perf_counter()
            solve_spd(h + sp.diags(1e-3 * h.diagonal()), -g[:, None])
            solve = time.perf_counter() - t
            run = optimize(s, max_iter=args.iters, stop_when_regular=False)
            per = statistics.median(h["seconds"] / h["trials"] for h in run.history)
            t = time.perf_counter()
            certified_regular(run.spline)
            check = time.perf_counter() - t
            n = space.num_functions
            table.setdefault(kind, []).append((n, setup, assemble, solve, per))
            print(f"{kind:>8} {n:>6} {space.num_leaf_cells:>6} {setup:>8.3f} {assemble:>10.3f} {solve:>10.3f} "
                  f"{per:>8.3f} {check:>8.3f} {1e6 * assemble / n:>15.1f}", flush=True)
    for kind, rows in table.items():
        if len(rows) < 2:
            continue
        a = np.array(rows)
        fit = {name: np.polyfit(np.log(a[:, 0]), np.log(a[:, k]), 1)[0]
               for k, name in ((1, "setup"), (2, "assemble"), (3, "solve"), (4, "iteration"))}
        print(f"{kind}: fitted exponent t ~ DOFs^k: " + ", ".join(f"{k} {v:.2f}" for k, v in fit.items()))
    path = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gismo" / "paper-era" / "thbPuzzlePieceSingular.xml"
    if path.exists():
        from thbcad.io.gismo import read_gismo

        s = read_gismo(path)
        for unt in (None, 1.0):
            t = time.perf_counter()
            run = optimize(s, weights=dict(s=1, e=0.001), max_iter=90, untangle=unt)
            total = time.perf_counter() - t
            rep = quality.assess(run.spline)
            print(f"puzzle piece (385 DOFs), s=1 e=0.001 untangle={unt}: {run.iterations} iterations, "
                  f"{run.stopped_by}, {total:.2f} s end to end, min scaled Jacobian {rep.min_scaled_jacobian:.4f}")
    else:
        print(f"puzzle piece skipped: {path} not found")


if __name__ == "__main__":
    main()
