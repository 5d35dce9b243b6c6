"""THB evaluation and fitting: thbcad against G+Smo (pygismo) and nutils on the same space and points.

The space: the paper's Table 1 (Falini, Speh, Juttler 2015), bicubic on 4 x 4 elements, refined three times at
every finest-level cell touching the boundary of [0,1]^2: 385 functions (25 + 32 + 64 + 264 per level).
The same leaf cells are given to each peer:

- pygismo: ``gsTHBSplineBasis2`` of a ``gsTensorBSplineBasis2``, ``refineElements`` with one box
  ``[l, i, j, i+1, j+1]`` (level-l span indices) per leaf cell of level l >= 1;
- nutils: ``mesh.rectilinear`` 4 x 4, ``refined_by`` the finest boundary elements three times,
  ``basis('th-spline', degree=3)``; points are handed to nutils by element and local coordinates found with
  thbcad's cell lookup (``topology._sample``): nutils' own ``locate`` is timed on a subset and extrapolated.

Measured (medians on the same 200,000 random points): values, first derivatives, the sparse collocation
matrix, and a least-squares fit of f(u, v) = sin(2 pi u) cos(pi v) + u v^2 (normal equations, scipy's
sparse LU for thbcad and nutils, G+Smo's own ``gsFitting``). Agreement checks are basis-independent:
the dimension, partition of unity, zero-sum derivatives, and the fitted function's values on 10,000 other
points (the fits of the same space agree whatever the function order).

    python -m benchmarks.peers.thb_eval [--points 200000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.peers import importable, median_time  # noqa: E402


def table1_space():
    """The 385-function space, built as benchmarks/bench_thb.py builds it."""
    from thbcad import THBSpace

    space = THBSpace((3, 3), (4, 4))
    for _ in range(3):
        space = space.refine(space.finest_boundary_cells())
    return space


def target(uv: np.ndarray) -> np.ndarray:
    return np.sin(2 * np.pi * uv[:, 0]) * np.cos(np.pi * uv[:, 1]) + uv[:, 0] * uv[:, 1] ** 2


def lsq(A: sp.spmatrix, f: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations A^T A c = A^T f (sparse LU)."""
    A = A.tocsr()
    return spla.spsolve((A.T @ A).tocsc(), A.T @ f)


def tensor_reference(uv: np.ndarray, n_elements: int = 32, p: int = 3) -> float:
    """scipy ``BSpline.design_matrix`` per direction and a row-wise Kronecker product (35 x 35 cubic): the
    values-only reference of issue 2, timed in the same run."""
    from scipy.interpolate import BSpline

    knots = np.concatenate([np.zeros(p), np.linspace(0, 1, n_elements + 1), np.ones(p)])
    u = np.minimum(uv[:, 0], 1 - 1e-15)
    v = np.minimum(uv[:, 1], 1 - 1e-15)
    Bu = BSpline.design_matrix(u, knots, p).tocsr()
    Bv = BSpline.design_matrix(v, knots, p).tocsr()
    n = uv.shape[0]
    da, db = Bu.data.reshape(n, -1), Bv.data.reshape(n, -1)
    ia, ib = Bu.indices.reshape(n, -1), Bv.indices.reshape(n, -1)
    data = (da[:, :, None] * db[:, None, :]).reshape(n, -1)
    cols = (ib[:, None, :] * Bu.shape[1] + ia[:, :, None]).reshape(n, -1)
    return sp.csr_matrix((data.ravel(), cols.ravel(), np.arange(0, data.size + 1, data.shape[1])),
                         shape=(n, Bu.shape[1] * Bv.shape[1]))


# --------------------------------------------------------------------------------------------- thbcad
def run_thbcad(space, uv, check, f, repeat):
    from thbcad import THBSpline

    space.evaluate(uv[:10])  # the extraction is built once per space (not timed, as for the peers' setup)
    out = {}
    out["values"], V = median_time(lambda: space.evaluate(uv), repeat)
    out["derivatives"], (Du, Dv) = median_time(lambda: space.basis(uv, ((1, 0), (0, 1))), repeat)
    out["values+derivatives"], _ = median_time(lambda: space.basis(uv, ((0, 0), (1, 0), (0, 1))), repeat)
    out["collocation"] = out["values"]  # the values matrix is the (sparse CSR) collocation matrix
    out["fit"], c = median_time(lambda: lsq(space.evaluate(uv), f), repeat)
    fitted = THBSpline(space, c[:, None]).evaluate(check)[:, 0]
    checks = {
        "dimension": int(space.num_functions),
        "partition_of_unity_error": float(np.abs(np.asarray(V.sum(axis=1)).ravel() - 1).max()),
        "derivative_sum_error": float(max(np.abs(Du.sum(axis=1)).max(), np.abs(Dv.sum(axis=1)).max())),
        "fit_rms_error": float(np.sqrt(np.mean((fitted - target(check)) ** 2))),
        "nnz_values": int(V.nnz),
    }
    return out, checks, fitted


# -------------------------------------------------------------------------------------------- pygismo
def gismo_basis(space):
    import pygismo as gs

    kv = gs.nurbs.gsKnotVector([0.0] * 3 + list(np.linspace(0, 1, 5)) + [1.0] * 3, 3)
    thb = gs.hsplines.gsTHBSplineBasis2(gs.nurbs.gsTensorBSplineBasis2(kv, kv))
    boxes = []
    for lev, i, j in space.leaf_cells():
        if lev > 0:
            boxes += [int(lev), int(i), int(j), int(i) + 1, int(j) + 1]
    thb.refineElements(boxes)
    return thb


def run_pygismo(space, uv, check, f, repeat):
    import pygismo as gs

    t0 = time.perf_counter()
    thb = gismo_basis(space)
    setup = time.perf_counter() - t0
    pts = np.ascontiguousarray(uv.T)
    out = {"setup": setup}
    out["values"], vals = median_time(lambda: (thb.eval(pts), thb.active(pts)), repeat)
    out["derivatives"], ders = median_time(lambda: (thb.deriv(pts), thb.active(pts)), repeat)
    out["values+derivatives"], _ = median_time(lambda: (thb.evalAllDers(pts, 1, False), thb.active(pts)), repeat)
    out["collocation"], C = median_time(lambda: thb.collocationMatrix(pts), repeat)

    values_row = np.ascontiguousarray(f[None, :])

    def fit():
        # gsFitting keeps references to its inputs and owns its result: keep all of them alive together
        fitter = gs.modelling.gsFitting(pts, values_row, thb)
        fitter.compute(0.0)
        return fitter, fitter.result()

    out["fit"], (fitter, geo) = median_time(fit, repeat)
    fitted = np.asarray(geo.eval(np.ascontiguousarray(check.T))).ravel()
    v, act = vals
    d, _ = ders
    checks = {
        "dimension": int(thb.size()),
        "partition_of_unity_error": float(np.abs(v.sum(axis=0) - 1).max()),
        "derivative_sum_error": float(np.abs(d.reshape(-1, 2, d.shape[1]).sum(axis=0)).max()),
        "collocation_partition_of_unity_error": float(np.abs(np.asarray(C.sum(axis=1)).ravel() - 1).max()),
        "fit_rms_error": float(np.sqrt(np.mean((fitted - target(check)) ** 2))),
        "eval_layout": f"dense {v.shape[0]} actives x points, plus active(): {act.shape}",
    }
    return out, checks, fitted


# --------------------------------------------------------------------------------------------- nutils
def nutils_space(levels: int = 3):
    from nutils import mesh

    topo, geom = mesh.rectilinear([np.linspace(0, 1, 5)] * 2)
    for _ in range(levels):
        lo, hi = element_boxes(topo, geom)
        size = hi[:, 0] - lo[:, 0]
        fine = np.isclose(size, size.min())
        touch = (lo.min(axis=1) < 1e-12) | (hi.max(axis=1) > 1 - 1e-12)
        topo = topo.refined_by(np.flatnonzero(fine & touch))
    return topo, geom, topo.basis("th-spline", degree=3)


def element_boxes(topo, geom):
    c = topo.sample("bezier", 2).eval(geom).reshape(len(topo), 4, 2)
    return c.min(axis=1), c.max(axis=1)


def run_nutils(space, uv, check, f, repeat, locate_subset: int = 1000):
    from nutils import function
    from scipy.spatial import cKDTree

    t0 = time.perf_counter()
    topo, geom, basis = nutils_space()
    lo, hi = element_boxes(topo, geom)
    bounds = space.cell_bounds(space.leaf_cells())
    dist, elem_of_leaf = cKDTree((lo + hi) / 2).query(
        np.column_stack([bounds[:, :2].mean(axis=1), bounds[:, 2:].mean(axis=1)]))
    if dist.max() > 1e-12 or len(topo) != space.num_leaf_cells:
        raise RuntimeError("nutils' elements are not thbcad's leaf cells")
    setup = time.perf_counter() - t0

    def lookup(points):
        ie = elem_of_leaf[space.locate(points)]
        return topo._sample(ie, (points - lo[ie]) / (hi[ie] - lo[ie]))

    out = {"setup": setup}
    out["lookup"], smp = median_time(lambda: lookup(uv), repeat)
    geom_error = float(np.abs(smp.eval(geom) - uv).max())
    # nutils' own locate, on a subset (linear in the number of points: one Newton search per point)
    m = min(locate_subset, uv.shape[0])
    t0 = time.perf_counter()
    topo.locate(geom, uv[:m], eps=1e-10)
    out["locate_own_extrapolated"] = (time.perf_counter() - t0) * uv.shape[0] / m
    out["locate_own_points_timed"] = m

    grad = basis.grad(geom)
    out["values"], V = median_time(lambda: function.eval(function.as_csr(smp.bind(basis))), repeat)
    out["derivatives"], D = median_time(
        lambda: function.eval([function.as_csr(smp.bind(grad[:, 0])), function.as_csr(smp.bind(grad[:, 1]))]),
        repeat)
    out["values+derivatives"], _ = median_time(
        lambda: function.eval([function.as_csr(smp.bind(basis)), function.as_csr(smp.bind(grad[:, 0])),
                               function.as_csr(smp.bind(grad[:, 1]))]), repeat)

    def csr(t):
        data, indptr, indices = t  # nutils' as_csr order: values, row pointers, column indices
        return sp.csr_matrix((data, indices, indptr), shape=(uv.shape[0], len(basis)))

    out["collocation"], C = median_time(lambda: csr(function.eval(function.as_csr(smp.bind(basis)))), repeat)
    out["fit"], c = median_time(lambda: lsq(csr(function.eval(function.as_csr(smp.bind(basis)))), f), repeat)
    fitted = lookup(check).eval(basis @ c)
    Du, Dv = csr(D[0]), csr(D[1])
    checks = {
        "dimension": int(len(basis)),
        "elements": int(len(topo)),
        "lookup_geometry_error": geom_error,
        "partition_of_unity_error": float(np.abs(np.asarray(C.sum(axis=1)).ravel() - 1).max()),
        "derivative_sum_error": float(max(np.abs(Du.sum(axis=1)).max(), np.abs(Dv.sum(axis=1)).max())),
        "fit_rms_error": float(np.sqrt(np.mean((fitted - target(check)) ** 2))),
        "nnz_values": int(C.nnz),
    }
    return out, checks, fitted


PEERS = {"pygismo": ("pygismo", run_pygismo), "nutils": ("nutils", run_nutils)}
#: repetitions per peer: one pygismo pass over 200,000 points takes 4-20 s here, so it runs once
PEER_REPEAT = {"pygismo": 1}
KEYS = ("values", "derivatives", "values+derivatives", "collocation", "fit")


def main(points: int = 200_000, repeat: int = 3) -> dict:
    rng = np.random.default_rng(0)
    uv = rng.random((points, 2))
    check = rng.random((10_000, 2))
    f = target(uv)
    space = table1_space()
    result: dict = {"points": points, "repeat": repeat, "functions": int(space.num_functions),
                    "functions_per_level": [int(x) for x in space.functions_per_level]}
    ref_t, _ = median_time(lambda: tensor_reference(uv), repeat + 2)
    from thbcad import THBSpace

    tp = THBSpace((3, 3), (32, 32))
    tp.evaluate(uv[:10])
    tp_t, _ = median_time(lambda: tp.basis(uv, ((0, 0), (1, 0), (0, 1))), repeat + 2)
    result["reference"] = {"scipy_35x35_values": ref_t, "thbcad_35x35_values+derivatives": tp_t}
    times, checks, fitted = run_thbcad(space, uv, check, f, repeat + 2)
    result["thbcad"] = {"times": times, "checks": checks}
    for name, (module, fn) in PEERS.items():
        err = importable(module)
        if err:
            result[name] = {"error": f"not importable: {err}"}
            continue
        try:
            t, c, peer_fit = fn(space, uv, check, f, min(repeat, PEER_REPEAT.get(name, repeat)))
            t["repeat"] = min(repeat, PEER_REPEAT.get(name, repeat))
            c["fit_difference_to_thbcad"] = float(np.abs(peer_fit - fitted).max())
            result[name] = {"times": t, "checks": c,
                            "ratio_thbcad_over_peer": {k: times[k] / t[k] for k in KEYS if t.get(k)}}
        except Exception as exc:  # noqa: BLE001 - a failing peer is a recorded result
            result[name] = {"error": f"{type(exc).__name__}: {exc}"}
    return result


def markdown(r: dict) -> str:
    reps = ", ".join(f"{t} {r[t]['times']['repeat']}" for t in ("pygismo", "nutils") if "times" in r.get(t, {}))
    lines = [f"THB evaluation on the Table 1 space ({r['functions']} functions, per level "
             f"{r['functions_per_level']}), {r['points']:,} random points, seconds; medians of {r['repeat'] + 2} runs for "
             f"thbcad and the references, peers: {reps}:", "",
             "| operation | thbcad | pygismo | nutils | thbcad / pygismo | thbcad / nutils |",
             "|---|---|---|---|---|---|"]
    tools = ("thbcad", "pygismo", "nutils")

    def cell(tool, key):
        t = r.get(tool, {}).get("times", {}).get(key)
        return f"{t:.3f}" if t is not None else "-"

    def ratio(tool, key):
        x = r.get(tool, {}).get("ratio_thbcad_over_peer", {}).get(key)
        return f"{x:.3g}" if x is not None else "-"

    names = {"values": "values (sparse matrix; pygismo: eval + active)",
             "derivatives": "first derivatives (pygismo: deriv + active)",
             "values+derivatives": "values + first derivatives (pygismo: evalAllDers)",
             "collocation": "collocation matrix, scipy sparse (pygismo: collocationMatrix)",
             "fit": "least-squares fit (pygismo: gsFitting)"}
    for key in KEYS:
        lines.append(f"| {names[key]} | " + " | ".join(cell(t, key) for t in tools)
                     + f" | {ratio('pygismo', key)} | {ratio('nutils', key)} |")
    nt = r.get("nutils", {}).get("times", {})
    if nt:
        lines.append(f"| point lookup (nutils: thbcad's cell lookup + `_sample`) | - | - | {nt['lookup']:.3f} | | |")
        lines.append(f"| nutils' own `locate` (timed on {nt['locate_own_points_timed']} points, extrapolated) "
                     f"| - | - | {nt['locate_own_extrapolated']:.1f} | | |")
    ref = r["reference"]
    lines += ["", f"Reference in the same run: scipy 35x35 tensor-product values {ref['scipy_35x35_values']:.3f} s; "
              f"thbcad single-level 35x35 values + derivatives {ref['thbcad_35x35_values+derivatives']:.3f} s.", "",
              "Agreement (basis-independent):", "",
              "| check | " + " | ".join(tools) + " |", "|---|---|---|---|"]
    keys = ["dimension", "partition_of_unity_error", "derivative_sum_error", "fit_rms_error",
            "fit_difference_to_thbcad"]
    for k in keys:
        row = []
        for t in tools:
            v = r.get(t, {}).get("checks", {}).get(k)
            row.append("-" if v is None else (str(v) if isinstance(v, int) else f"{v:.2e}"))
        lines.append(f"| {k} | " + " | ".join(row) + " |")
    for t in ("pygismo", "nutils"):
        if "error" in r.get(t, {}):
            lines.append(f"\n{t}: {r[t]['error']}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the results here")
    a = ap.parse_args()
    res = main(a.points, a.repeat)
    print(markdown(res))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
