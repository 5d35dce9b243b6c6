"""Benchmark of the linear direct method: a 2,000-point outline to 1e-5 relative boundary error, end to end.

Target (issue 3): under 2 s on one core. Prints where the time goes: assembly (basis evaluation, functional
matrix, normal equations), solve (sparse factorisation), marking, quality (assess: certificate, sampling).

    python benchmarks/bench_linear.py [--points 2000] [--tol 1e-5] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def outlines(n: int):
    """Two 2,000-point outlines: the wiggly rectangle (Fig. 6) and a smooth star-like closed curve."""
    from thbcad import Boundary, domains

    wig = domains.wiggly_rectangle(n=n)
    t = np.arange(n) / n * 2 * np.pi
    r = 1.0 + 0.15 * np.cos(5 * t) + 0.05 * np.sin(3 * t)
    blob = Boundary.from_points(np.column_stack([r * np.cos(t), 0.7 * r * np.sin(t)]), corners="auto")
    return {"wiggly_rectangle": wig, "smooth_blob": blob}


def main(points: int = 2000, tol: float = 1e-5, repeat: int = 3) -> None:
    from thbcad import parameterize

    for name, b in outlines(points).items():
        best = None
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = parameterize(b, method="linear", tol=tol)
            wall = time.perf_counter() - t0
            if best is None or wall < best[0]:
                best = (wall, r)
        wall, r = best
        tm = r.timings
        print(
            f"{name}: {len(b)} points, tol {tol:g}: {wall:.2f} s (best of {repeat}); levels {r.levels}, dofs {r.dofs}, "
            f"iterations {len(r.history)}, boundary error {r.quality.boundary_error:.2e}, "
            f"certified regular {r.quality.certified_regular}\n"
            f"    assembly {tm['assembly']:.2f} s, solve {tm['solve']:.2f} s, marking {tm['marking']:.2f} s, "
            f"quality {tm['quality']:.2f} s, other {wall - sum(tm.values()):.2f} s"
        )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--tol", type=float, default=1e-5)
    ap.add_argument("--repeat", type=int, default=3)
    main(**vars(ap.parse_args()))
