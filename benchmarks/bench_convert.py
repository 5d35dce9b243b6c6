"""Benchmark of ``thbcad convert`` on gmsh's as1-tu-203.stp (160 faces, 58 single-patch candidates).

Prints, for 1 and 2 workers: wall time (target: under 60 s with 2), model reading, seconds per stage summed
over faces (OCP sampling, method, Coons comparison, export), peak resident memory per worker (target: under
1.5 GB), and for the parameterized faces the time per face against the boundary size (samples), with a
least-squares slope of log(time) over log(samples).

Run:  python benchmarks/bench_convert.py [--method linear] [--workers 1,2] [--faces all] [--tol 1e-5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np


def main(method: str = "linear", workers: str = "1,2", faces: str = "all", tol: float = 1e-5) -> list[dict]:
    from thbcad.convert import ConvertOptions, convert

    model = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples" / "api" / "as1-tu-203.stp"
    if not model.is_file():
        raise SystemExit(f"{model} is absent: pip install gmsh")
    rows = []
    for w in (int(x) for x in workers.split(",")):
        with tempfile.TemporaryDirectory() as out:
            run = convert(model, out, faces, ConvertOptions(method=method, tol=tol), workers=w, progress=False)
        t = run.timing_report()
        c = run.counts()
        print(f"\n== {w} worker(s), method {method}: wall {run.seconds:.1f} s (reading + serializing the model "
              f"{run.read_seconds:.1f} s); {c}")
        print("   seconds summed over faces: " + ", ".join(f"{k} {v:.1f}" for k, v in t["stage_seconds"].items()))
        print("   peak RSS per worker (MB): " + ", ".join(f"{v:.0f}" for v in t["peak_rss_mb_per_worker"].values()))
        done = [f for f in t["faces"] if f.get("boundary_points")]
        if done:
            n = np.array([f["boundary_points"] for f in done], dtype=float)
            sec = np.array([f["total"] for f in done])
            meth = np.array([f.get("method", 0.0) for f in done])
            order = np.argsort(n)
            print(f"   {len(done)} faces parameterized; boundary samples {int(n.min())}..{int(n.max())}; "
                  f"time per face median {np.median(sec):.3f} s, max {sec.max():.3f} s")
            slope = np.polyfit(np.log(n), np.log(np.maximum(meth, 1e-6)), 1)[0] if np.ptp(n) > 0 else float("nan")
            print(f"   method time ~ samples^{slope:.2f}")
            print("   samples  total s  sampling  method  coons  export")
            for k in order[:: max(1, len(order) // 10)]:
                f = done[k]
                print(f"   {int(n[k]):7d}  {f['total']:7.3f}  {f.get('sampling', 0):8.3f}  {f.get('method', 0):6.3f}"
                      f"  {f.get('coons', 0):5.3f}  {f.get('export', 0):6.3f}")
        rows.append({"workers": w, "wall": run.seconds, **t})
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="linear")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--faces", default="all")
    ap.add_argument("--tol", type=float, default=1e-5)
    a = ap.parse_args()
    main(a.method, a.workers, a.faces, a.tol)
