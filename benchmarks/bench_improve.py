"""The quality stage (issue 16) on real boundaries: before/after figures, its time against the map's, and an
analysis check.

For every G+Smo boundary of :func:`benchmarks.peers.simply_connected_fixtures` (and ``--outlines N`` of
``../shared/fixtures/outlines``): the default ``auto`` map without the stage (``improve=False``), then the
stage (:func:`thbcad.methods.improve.improve`) on each of its patches with the settings ``parameterize`` gives
it with ``improve=True`` (20 iterations at most, the safety cap from the patch's, or the single map's, time).  Recorded per input: the certified minimum scaled Jacobian bound and
the sampled minimum before and after (the smallest over the patches), max / min det J, the stage's time
against the map's, accepted patches.

Analysis check on single-patch maps (``--iga``): -Delta u = f with the manufactured solution
u = sin(2 pi x') sin(2 pi y'), (x', y') = (x - centre) / diagonal, on the map before and after (the same space,
so equal DOFs): the relative L2 and H1 errors (:meth:`thbcad.iga.IGAProblem.errors`) and the spectral condition
number of the interior stiffness block (:attr:`thbcad.iga.IGAProblem.condition_number`, scipy eigsh).

    python benchmarks/bench_improve.py [--outlines N] [--only NAME ...]

writes ``benchmarks/results/improve.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.peers import machine, simply_connected_fixtures, versions  # noqa: E402

import thbcad  # noqa: E402
from thbcad.iga import IGAProblem  # noqa: E402
from thbcad.methods.improve import improve, time_cap  # noqa: E402

RESULT = HERE / "results" / "improve.json"
OUTLINES = HERE.parent.parent / "shared" / "fixtures" / "outlines"


def manufactured(spline) -> tuple:
    """(u, grad u, f = -Delta u) of u = sin(2 pi x') sin(2 pi y') in the map's frame (see the module docstring)."""
    c = np.asarray(spline.coefficients)
    lo, hi = c.min(axis=0), c.max(axis=0)
    centre, diag = (lo + hi) / 2, float(np.hypot(*(hi - lo)))
    k = 2 * np.pi / diag

    def u(x, y):
        return np.sin(k * (x - centre[0])) * np.sin(k * (y - centre[1]))

    def grad(x, y):
        return (k * np.cos(k * (x - centre[0])) * np.sin(k * (y - centre[1])),
                k * np.sin(k * (x - centre[0])) * np.cos(k * (y - centre[1])))

    def f(x, y):
        return 2 * k * k * u(x, y)

    return u, grad, f


def analysis(spline) -> dict:
    """Relative L2 / H1 errors of the manufactured Poisson problem and cond(K_II) on one map."""
    u, grad, f = manufactured(spline)
    t0 = time.perf_counter()
    problem = IGAProblem(spline)
    sol = problem.solve_poisson(f=f, g=u)
    err = problem.errors(sol.solution, u, grad)
    zero = problem.field(np.zeros(spline.space.num_functions))
    norm = problem.errors(zero, u, grad)
    return {"dofs": int(spline.space.num_functions), "l2_relative": err.l2 / norm.l2,
            "h1_relative": err.h1_seminorm / norm.h1_seminorm, "condition_number": problem.condition_number,
            "seconds": time.perf_counter() - t0}


def one_input(name: str, source, corners=None, iga: bool = True) -> dict:
    t0 = time.perf_counter()
    r = thbcad.parameterize(source, improve=False, **({} if corners is None else {"corners": corners}))
    t_map = time.perf_counter() - t0
    patches = r.patches
    single = len(patches) == 1
    rows = []
    for p in patches:
        stage = improve(p.spline, seconds=time_cap(t_map if single else p.seconds))
        rows.append((p, stage))
    certified = [s.before is not None for _, s in rows]
    out = {"name": name, "method": r.method, "patches": len(patches), "dofs": int(r.dofs), "map_seconds": t_map,
           "certified": all(certified)}
    if not all(certified):
        out["note"] = f"{certified.count(False)} patch(es) not certified: the stage does not run there"
    done = [s for _, s in rows if s.before is not None]
    if done:
        for when in ("before", "after"):
            figs = [getattr(s, when) for s in done]
            out[when] = {"certified_min_scaled_jacobian": min(f.certified_min_scaled_jacobian for f in figs),
                         "min_scaled_jacobian": min(f.min_scaled_jacobian for f in figs),
                         "det_j_ratio": max(f.det_j_ratio for f in figs),
                         "det_j_variation": max(f.det_j_variation for f in figs)}
        out["stage_seconds"] = sum(s.seconds for s in done)
        out["accepted_patches"] = sum(s.accepted for s in done)
        out["iterations"] = sum(s.iterations for s in done)
        out["reasons"] = sorted({s.reason for s in done})
        bnd = [np.array_equal(s.spline.coefficients[s.spline.space.boundary_functions()],
                              p.spline.coefficients[p.spline.space.boundary_functions()]) for p, s in rows]
        out["boundary_bit_for_bit"] = all(bnd)
        if not single:
            out["interface_gap_before"] = float(r.interface_gap)
            from thbcad.multipatch import interface_gap

            out["interface_gap_after"] = float(interface_gap(tuple(s for _, s in rows), r.layout.interfaces))
    if iga and single and done and done[0].accepted:
        out["iga_before"] = analysis(patches[0].spline)
        out["iga_after"] = analysis(done[0].spline)
    print(json.dumps({k: out[k] for k in out if not k.startswith("iga")}), flush=True)
    if "iga_before" in out:
        print("   iga", out["iga_before"], out["iga_after"], flush=True)
    return out


def main(outlines: int = 0, only: list[str] | None = None) -> dict:
    inputs = [(p.stem, str(p), None) for p in simply_connected_fixtures()]
    for csv in sorted(OUTLINES.glob("*.csv"))[:outlines] if outlines else []:
        if csv.stem.endswith("_lonlat"):
            continue
        meta = json.loads(csv.with_suffix(".json").read_text()) if csv.with_suffix(".json").exists() else {}
        inputs.append((csv.stem, str(csv), meta.get("corners")))
    if only:
        inputs = [i for i in inputs if i[0] in only]
    results = []
    started = time.strftime("%Y-%m-%d %H:%M")
    for name, source, corners in inputs:
        try:
            results.append(one_input(name, source, corners))
        except Exception as exc:  # noqa: BLE001 -- record and go on
            results.append({"name": name, "error": f"{type(exc).__name__}: {exc}"})
            print(name, "error", exc, flush=True)
        RESULT.write_text(json.dumps({"started": started, "machine": machine(), "versions": versions(),
                                      "load_average": os.getloadavg(), "results": results}, indent=1))
    return {"results": results}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--outlines", type=int, default=0)
    ap.add_argument("--only", nargs="*")
    args = ap.parse_args()
    main(args.outlines, args.only)
