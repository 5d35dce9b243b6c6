"""Benchmark of the Laplace BEM (thbcad.methods.bem): assembly + LU solve, h at 100,000 interior points,
peak traced memory (tracemalloc; a fifth of the points within 1e-3 of the boundary), for n = 250, 500, 1000, 2000 (and optionally 4000) flux unknowns.

Domain: the ellipse x^2 + (y/0.6)^2 < 1, degree 2, data of h = (x^2 - y^2, e^x cos y); prints medians of
``--reps`` repetitions and the maximum error of h at the points.  Usage:
    python benchmarks/bench_bem.py [--reps 3] [--sizes 250 500 1000 2000] [--points 100000]
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

from thbcad.methods.bem import LaplaceBEM


def ellipse(u):
    return np.stack([np.cos(2 * np.pi * u), 0.6 * np.sin(2 * np.pi * u)], axis=1)


def exact(x):
    return np.stack([x[:, 0] ** 2 - x[:, 1] ** 2, np.exp(x[:, 0]) * np.cos(x[:, 1])], axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000])
    ap.add_argument("--points", type=int, default=100_000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    m = args.points
    r = np.sqrt(rng.random(m)) * 0.999
    # a fifth of the points within 1e-3 of the boundary (distance log-uniform in [1e-7, 1e-3]), as the indirect
    # method's samples are
    k = m // 5
    r[:k] = 1.0 - 10.0 ** rng.uniform(-7, -3, k)
    th = rng.random(m) * 2 * np.pi
    Y = np.stack([r * np.cos(th), 0.6 * r * np.sin(th)], axis=1)
    ye = exact(Y)
    print(f"{'n':>6} {'assembly+solve s':>17} {'h at %d pts s' % m:>18} {'peak MB':>9} {'max err':>9}")
    for n in args.sizes:
        t_solve, t_eval, peaks = [], [], []
        err = np.nan
        for rep in range(args.reps):
            tracemalloc.start()
            t0 = time.perf_counter()
            bem = LaplaceBEM.from_functions(ellipse, lambda u: exact(ellipse(u)), elements=n, degree=2).solve()
            t1 = time.perf_counter()
            h = bem.evaluate(Y)
            t2 = time.perf_counter()
            peaks.append(tracemalloc.get_traced_memory()[1] / 2 ** 20)
            tracemalloc.stop()
            t_solve.append(t1 - t0)
            t_eval.append(t2 - t1)
            err = float(np.max(np.abs(h - ye)))
        print(f"{bem.num_unknowns:>6} {np.median(t_solve):>17.3f} {np.median(t_eval):>18.3f} "
              f"{np.median(peaks):>9.1f} {err:>9.2e}")


if __name__ == "__main__":
    main()
