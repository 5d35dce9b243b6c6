"""Scaling of thbcad's methods (issue 8): wall time and memory against boundary samples and against DOFs.

Two sweeps, each method run by ``thbcad.parameterize`` (default settings, tol 1e-5 unless --tol):

1. **samples**: the wiggly rectangle (3 waves, ``domains.wiggly_rectangle``) sampled at n points, n from 1e2
   to 1e5 (log-spaced). The geometry is fixed, so the space (DOFs) stays about the same once the wiggle is
   resolved: the slope shows the per-sample costs (boundary fit, error, marking, BEM).
2. **DOFs**: the wiggly rectangle with a growing number of waves (2, 4, 8, ... with n = 300 waves samples),
   so the adaptive loop needs more and more functions; time and memory against the DOFs reached.

Memory is the peak of ``tracemalloc`` during the call (numpy's buffers are traced; memory held by compiled
libraries outside numpy's allocator, e.g. SuperLU's factors, is not). tracemalloc runs during the timed call, so
the times include its overhead (small for numpy-heavy code). A method whose run exceeds ``--cap`` seconds is
not run at larger sizes. Writes ``benchmarks/results/scaling.png`` (log-log, the fitted exponent of each line
in the legend: least squares of log y on log x over the sizes run) and ``scaling.json``; prints the table.

    python benchmarks/bench_scaling.py                      # full size: n up to 1e5, waves up to 32
    python benchmarks/bench_scaling.py --max-samples 10000 --max-waves 8 --cap 30     # reduced (run.py)
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results"


def run_once(boundary, method: str, tol: float) -> dict:
    from thbcad import parameterize

    gc.collect()
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        r = parameterize(boundary, method=method, tol=tol)
        err = None
    except Exception as exc:  # noqa: BLE001 - recorded
        r, err = None, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    out = {"seconds": wall, "peak_mb": peak / 2**20}
    if r is None:
        return {**out, "error": err}
    q = r.quality
    return {**out, "dofs": int(r.dofs), "levels": int(r.levels), "boundary_error": float(q.boundary_error),
            "tolerance_met": bool(r.tolerance_met), "certified": bool(q.certified_regular),
            "stopped_by": r.stopped_by}


def sweep(kind: str, sizes: list[int], methods: dict[str, int | None], tol: float, cap: float) -> list[dict]:
    """kind 'samples': size = n; kind 'dofs': size = waves. methods: name -> largest size to run (None: all)."""
    from thbcad import domains

    rows = []
    stopped: set[str] = set()
    for size in sizes:
        b = (domains.wiggly_rectangle(n=size) if kind == "samples"
             else domains.wiggly_rectangle(waves=size, amplitude=0.08, n=300 * size))
        for m, largest in methods.items():
            if m in stopped or (largest is not None and size > largest):
                continue
            rec = run_once(b, m, tol)
            rec.update(method=m, sweep=kind, size=int(size), samples=int(len(b.points)))
            rows.append(rec)
            tag = rec.get("error") or (f"dofs {rec['dofs']}, err {rec['boundary_error']:.1e}, "
                                       f"{'cert' if rec['certified'] else 'not cert'}")
            print(f"[scaling] {kind} {size:>6} {m:<9} {rec['seconds']:8.2f} s {rec['peak_mb']:8.1f} MB  {tag}",
                  file=sys.stderr, flush=True)
            if rec["seconds"] > cap:
                stopped.add(m)
    return rows


def fit_exponent(x: np.ndarray, y: np.ndarray) -> float | None:
    """Slope of the least-squares line of log y on log x (None with fewer than 3 distinct x)."""
    ok = (x > 0) & (y > 0)
    if np.unique(x[ok]).size < 3:
        return None
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def series(rows: list[dict], kind: str, method: str, xkey: str, ykey: str) -> tuple[np.ndarray, np.ndarray]:
    r = sorted((x for x in rows if x["sweep"] == kind and x["method"] == method and "error" not in x),
               key=lambda x: x[xkey])
    return np.array([x[xkey] for x in r], dtype=float), np.array([x[ykey] for x in r], dtype=float)


def plot(rows: list[dict], methods: list[str], path: Path) -> dict:
    """2 x 2 log-log panels (time, memory) x (samples, DOFs); returns the fitted exponents."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    exps: dict = {}
    panels = [("samples", "samples", "seconds", "wall time [s]"), ("samples", "samples", "peak_mb", "peak memory [MB]"),
              ("dofs", "dofs", "seconds", "wall time [s]"), ("dofs", "dofs", "peak_mb", "peak memory [MB]")]
    colors = {"linear": "C0", "indirect": "C1", "nonlinear": "C2", "auto": "C3"}
    for ax, (kind, xkey, ykey, ylabel) in zip(axes.T.ravel(), panels):
        for m in methods:
            x, y = series(rows, kind, m, xkey, ykey)
            if x.size == 0:
                continue
            e = fit_exponent(x, y)
            exps[f"{kind}:{m}:{ykey}"] = e
            lab = f"{m}: slope {e:.2f}" if e is not None else f"{m} ({x.size} sizes)"
            ax.loglog(x, y, "o-", color=colors.get(m), label=lab)
            if e is not None:  # the fitted line, dashed
                c = np.exp(np.polyfit(np.log(x), np.log(y), 1)[1])
                xx = np.geomspace(x.min(), x.max(), 20)
                ax.loglog(xx, c * xx ** e, "--", color=colors.get(m), alpha=0.5, lw=1)
        ax.set_xlabel("boundary samples n (wiggly rectangle, 3 waves)" if kind == "samples"
                      else "DOFs reached (wiggly rectangle, 2..W waves, 300 samples per wave)")
        ax.set_ylabel(ylabel)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # minor labels overlap on short ranges
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("thbcad scaling (tol 1e-5; fitted exponents: least squares of log y on log x)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return exps


def table(rows: list[dict]) -> str:
    lines = ["| sweep | size | samples | method | seconds | peak MB | DOFs | levels | boundary error | certified |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['sweep']} | {r['size']} | {r['samples']} | {r['method']} | {r['seconds']:.2f} | "
                         f"{r['peak_mb']:.1f} | FAIL: {' '.join(r['error'].split())[:80]} | | | |")
            continue
        lines.append(f"| {r['sweep']} | {r['size']} | {r['samples']} | {r['method']} | {r['seconds']:.2f} | "
                     f"{r['peak_mb']:.1f} | {r['dofs']} | {r['levels']} | {r['boundary_error']:.1e} | "
                     f"{'yes' if r['certified'] else 'no'} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-samples", type=int, default=100_000)
    ap.add_argument("--max-waves", type=int, default=32)
    ap.add_argument("--nonlinear-max-samples", type=int, default=3_000, help="nonlinear runs up to this n")
    ap.add_argument("--nonlinear-max-waves", type=int, default=4)
    ap.add_argument("--tol", type=float, default=1e-5)
    ap.add_argument("--cap", type=float, default=120.0, help="a method slower than this is not run larger")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--replot", action="store_true", help="redraw scaling.png from scaling.json, no runs")
    a = ap.parse_args()
    if a.replot:
        old = json.loads((a.out / "scaling.json").read_text())
        exps = plot(old["rows"], ["linear", "indirect", "nonlinear"], a.out / "scaling.png")
        print(table(old["rows"]))
        return
    k = int(np.floor(2 * np.log10(a.max_samples) + 1e-9))
    n_sizes = sorted({int(round(10 ** (e / 2))) for e in range(4, k + 1)})  # 100, 316, 1000, ...
    w_sizes = [w for w in (2, 4, 8, 16, 32, 64) if w <= a.max_waves]
    methods = ["linear", "indirect", "nonlinear"]
    from thbcad import domains, parameterize

    parameterize(domains.unit_square(n=100), method="linear")  # warm-up: imports and caches out of the timings
    t0 = time.perf_counter()
    rows = sweep("samples", n_sizes, {"linear": None, "indirect": None, "nonlinear": a.nonlinear_max_samples},
                 a.tol, a.cap)
    rows += sweep("dofs", w_sizes, {"linear": None, "indirect": None, "nonlinear": a.nonlinear_max_waves},
                  a.tol, a.cap)
    exps = plot(rows, methods, a.out / "scaling.png")
    (a.out / "scaling.json").write_text(json.dumps({"rows": rows, "exponents": exps, "args": vars(a) | {
        "out": str(a.out)}}, indent=1))
    print(table(rows))
    print()
    print("Fitted exponents (log-log least squares over the sizes run):")
    for key, e in exps.items():
        print(f"  {key}: {'-' if e is None else f'{e:.2f}'}")
    print(f"\nscaling.png written to {a.out}; {time.perf_counter() - t0:.0f} s in all")


if __name__ == "__main__":
    main()
