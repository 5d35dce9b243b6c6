"""The real outlines of ``../shared/fixtures/outlines`` (US states, countries; 500-3,900 vertices, kinks nearly
everywhere) through the methods: what each reaches, in how long, with how much memory.

Every run is one child process (``--one``) with a time limit, so a method that does not finish costs only its
limit; the child's peak resident memory is read from ``resource.getrusage``. Per outline and setting the table
gives the vertices, stop reason, DOFs, levels, the fit residual at the vertices and the geometric (Hausdorff)
boundary error where the report has it, certification, the sampled minimum scaled Jacobian, seconds and peak MB.

    python benchmarks/bench_outlines.py                                   # every outline, tol 1e-5, 120 s limit
    python benchmarks/bench_outlines.py --tol 1e-4 --limit 60 --outlines colorado hungary
    python benchmarks/bench_outlines.py --settings linear linear-scaled   # some settings only
    python benchmarks/bench_outlines.py --settings split-linear --limit 600  # split into patches
    python benchmarks/bench_outlines.py --settings default --outlines pennsylvania \
        --vertices 100 300 1000 3000 10000 20000                          # growth with the vertices

With ``--vertices``, each outline is run at each of those vertex counts (:func:`resampled`): fewer than its own
by shapely's topology-preserving simplification (a coarser outline), more by points inserted along its
segments by arc length (the same curve with more vertices).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUTLINES = ROOT.parent / "shared" / "fixtures" / "outlines"
RESULTS = ROOT / "benchmarks" / "results"

#: setting -> keywords of thbcad.parameterize
SETTINGS = {
    "linear": {"method": "linear"},
    "linear-scaled": {"method": "linear", "scaled_energy": True},
    "indirect": {"method": "indirect"},
    "auto": {"method": "auto"},
    # split into conforming four-sided patches (thbcad.multipatch), each by the linear method / by auto
    "split-linear": {"method": "linear", "split": True},
    "split-auto": {"method": "auto", "split": True},
    # what a user gets by default: auto with its own corners, which splits when one patch is not certified
    "default": {"method": "auto", "corners": None},
}


def resampled(points, vertices: int):
    """The closed outline with about ``vertices`` vertices: simplified (shapely, topology preserved, the
    smallest tolerance found by bisection that leaves at most that many) when fewer than it has, else with
    points inserted along its segments in proportion to their length (the same curve)."""
    import numpy as np
    import shapely

    from thbcad.geometry.polygon import pieces_for_max_length, subdivide_segments

    ring = points[:-1] if np.array_equal(points[0], points[-1]) else points
    if vertices >= len(ring):
        perimeter = float(np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1).sum())
        length = perimeter / max(vertices - len(ring), 1)
        return subdivide_segments(ring, pieces_for_max_length(ring, length))[0]
    polygon = shapely.Polygon(ring)
    lo, hi = 0.0, float(np.ptp(ring, axis=0).max())
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if len(polygon.simplify(mid, preserve_topology=True).exterior.coords) - 1 > vertices:
            lo = mid
        else:
            hi = mid
    return np.asarray(polygon.simplify(hi, preserve_topology=True).exterior.coords)[:-1]


def run_one(name: str, setting: str, tol: float, vertices: int | None = None) -> dict:
    """One parameterization in this process; the record of the table."""
    import numpy as np

    from thbcad import parameterize

    meta = json.loads((OUTLINES / f"{name}.json").read_text())
    points = np.loadtxt(OUTLINES / f"{name}.csv", delimiter=",")
    if vertices is not None:
        points = resampled(points, vertices)
    t0 = time.perf_counter()
    keywords = dict(SETTINGS[setting])
    if not keywords.get("split") and vertices is None:  # a split chooses its patches' corners itself
        keywords.setdefault("corners", meta["corners"])
    r = parameterize(points, tol=tol, **keywords)
    seconds = time.perf_counter() - t0
    rep = r.report()
    return {"outline": name, "setting": setting, "vertices": int(len(points)), "stopped_by": r.stopped_by,
            "patches": len(r.patches), "dofs": r.dofs, "levels": max(p.levels for p in r.patches),
            "fit_residual": rep["fit_residual"], "geometric_error": rep["boundary_error"], "certified": rep["certified_regular"],
            "min_sj": rep["min_scaled_jacobian"], "seconds": seconds, "chosen": rep.get("chosen_method"),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def run_limited(name: str, setting: str, tol: float, limit: float, vertices: int | None = None) -> dict:
    """``run_one`` in a child process, killed after ``limit`` seconds."""
    t0 = time.perf_counter()
    extra = [] if vertices is None else ["--vertices", str(vertices)]
    try:
        out = subprocess.run([sys.executable, __file__, "--one", name, setting, str(tol), *extra],
                             capture_output=True, text=True, timeout=limit, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"outline": name, "setting": setting, "error": f"not finished in {limit:g} s",
                "seconds": time.perf_counter() - t0}
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return {"outline": name, "setting": setting, "error": last[:160], "seconds": time.perf_counter() - t0}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _g(x, fmt=".1e") -> str:
    return "-" if x is None else format(x, fmt)


def table(rows: list[dict]) -> str:
    lines = ["| outline | vertices | setting | stop | DOFs | levels | fit residual | geometric error | certified | "
             "min SJ | s | peak MB |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['outline']} | | {r['setting']} | {r['error']} | | | | | | | {r['seconds']:.0f} | |")
            continue
        setting = (r["setting"] + (f" ({r['chosen']})" if r.get("chosen") else "")
                   + (f", {r['patches']} patches" if r.get("patches", 1) > 1 else ""))
        lines.append(f"| {r['outline']} | {r['vertices']} | {setting} | {r['stopped_by']} | {r['dofs']} | "
                     f"{r['levels']} | {_g(r['fit_residual'])} | {_g(r['geometric_error'])} | "
                     f"{'yes' if r['certified'] else 'no'} | {_g(r['min_sj'], '.3f')} | {r['seconds']:.1f} | "
                     f"{r['peak_mb']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--one", nargs=3, metavar=("OUTLINE", "SETTING", "TOL"), help=argparse.SUPPRESS)
    ap.add_argument("--tol", type=float, default=1e-5)
    ap.add_argument("--limit", type=float, default=120.0, help="seconds per run before it is stopped")
    ap.add_argument("--outlines", nargs="*", help="names (default: every outline of the fixtures)")
    ap.add_argument("--settings", nargs="*", choices=list(SETTINGS), default=list(SETTINGS))
    ap.add_argument("--vertices", nargs="*", type=int, help="run each outline resampled to these vertex counts")
    args = ap.parse_args()
    if args.one:
        vertices = args.vertices[0] if args.vertices else None
        print(json.dumps(run_one(args.one[0], args.one[1], float(args.one[2]), vertices)))
        return
    if not OUTLINES.is_dir():
        sys.exit(f"the outlines are not at {OUTLINES} (../shared/fixtures/outlines beside the checkout)")
    names = args.outlines or sorted(p.stem for p in OUTLINES.glob("*.json") if p.stem != "manifest")
    rows = []
    for name in names:
        for setting in args.settings:
            for vertices in args.vertices or [None]:
                rows.append(run_limited(name, setting, args.tol, args.limit, vertices))
                print(table(rows[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = "_vertices" if args.vertices else ""
    (RESULTS / f"outlines_{'_'.join(args.settings)}_{args.tol:g}{suffix}.json").write_text(json.dumps(rows, indent=1))
    print(table(rows))


if __name__ == "__main__":
    main()
