"""Parameterization peers on the same four boundary curves (issue 8).

Inputs: every simply connected boundary of ``../shared/fixtures/gismo/`` (paper-era and barrier-era), read by
:class:`thbcad.Boundary` (same corners and the same exact side curves for every tool).

Tools (each one a worker subprocess, so that a crash of a compiled peer on one input is recorded as a failure
of that input and the run goes on; a per-input timeout applies):

- ``thbcad:<method>`` for every name of :data:`thbcad.api.METHODS` at run time (``thbcad.parameterize``);
- ``splipy:coons``: ``surface_factory.edge_curves(..., type='coons')`` (discrete Coons patch);
- ``occ:coons``: OCC's ``GeomFill_BSplineCurves`` with ``GeomFill_CoonsStyle``;
- ``gismo:coons``, ``gismo:spring``: G+Smo's ``gsCoonsPatch`` and ``gsSpringPatch`` from the four curves
  (opposite sides made compatible first); ``gismo:barrier``: ``gsBarrierPatch2`` with its default options,
  started from the spring patch.

Every map is judged by :func:`benchmarks.peers.surfaces.map_quality` (the same dense 401 x 401 grid for all);
thbcad's maps also carry thbcad's certificate (``certified``).

    python -m benchmarks.peers.parameterize [--tools thbcad:linear,splipy:coons] [--timeout 90]
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.peers import ROOT, simply_connected_fixtures  # noqa: E402
from benchmarks.peers.surfaces import TensorPatch, load_sides, map_quality, tensor_sides  # noqa: E402

MAPS_DIR = Path(os.environ.get("THBCAD_BENCH_MAPS", Path(tempfile.gettempdir()) / "thbcad-bench-maps"))


# ------------------------------------------------------------------------------------------------ thbcad
def thbcad_tool(method: str):
    def run(path: Path) -> dict:
        from thbcad import parameterize
        from thbcad.errors import BoundaryError

        note = ""
        t0 = time.perf_counter()
        try:
            r = parameterize(path, method=method)
        except BoundaryError as exc:
            if "reflex" not in str(exc):
                raise
            note = "reflex corner: run with force=True"
            t0 = time.perf_counter()
            r = parameterize(path, method=method, force=True)
        wall = time.perf_counter() - t0
        spline = r.spline

        def grid(s, t):
            uv = np.column_stack([np.repeat(s, t.size), np.tile(t, s.size)])
            x, xu, xv = spline.derivatives(uv, ((0, 0), (1, 0), (0, 1)))
            shape = (s.size, t.size, 2)
            return x.reshape(shape), xu.reshape(shape), xv.reshape(shape)

        q = map_quality(grid, spline.evaluate, r.boundary)
        q["boundary_error"] = float(r.quality.boundary_error)  # the same measure, at the same samples
        q.update(certified=bool(r.quality.certified_regular), thbcad_regular=bool(r.quality.regular),
                 thbcad_min_scaled_jacobian=float(r.quality.min_scaled_jacobian),
                 dofs=int(r.dofs), levels=int(r.levels), seconds=wall, stopped_by=r.stopped_by, note=note)
        if method == "linear":
            MAPS_DIR.mkdir(parents=True, exist_ok=True)
            spline.save(str(MAPS_DIR / f"{path.stem}.json"))
        return q

    return run


# ------------------------------------------------------------------------------------------------ splipy
def splipy_curve(c):
    import splipy

    basis = splipy.BSplineBasis(c.degree + 1, c.knots)
    if c.is_rational:
        return splipy.Curve(basis, c.homogeneous(), rational=True)
    return splipy.Curve(basis, c.control_points)


def splipy_patch(surface) -> TensorPatch:
    cp = np.asarray(surface.controlpoints, dtype=float)
    b0, b1 = surface.bases
    if surface.rational:
        w = cp[..., -1]
        pts = cp[..., :2] / w[..., None]
    else:
        w, pts = None, cp[..., :2]
    return TensorPatch((b0.order - 1, b1.order - 1), np.asarray(b0.knots), np.asarray(b1.knots), pts, w)


def splipy_coons(path: Path) -> dict:
    from splipy import surface_factory

    b, loop = load_sides(path)
    t0 = time.perf_counter()
    surf = surface_factory.edge_curves(*[splipy_curve(c) for c in loop], type="coons")
    wall = time.perf_counter() - t0
    patch = splipy_patch(surf)
    return {**map_quality(patch.grid, patch.evaluate, b), "dofs": patch.dofs, "seconds": wall}


# --------------------------------------------------------------------------------------------------- OCC
def occ_curve(c):
    from OCP.Geom import Geom_BSplineCurve
    from OCP.gp import gp_Pnt
    from thbcad.cad.nurbs import _knot_arrays, _occ_arrays

    pnt1, _, real1, _ = _occ_arrays()
    poles = pnt1(1, c.num_control_points)
    for n, p in enumerate(c.control_points):
        poles.SetValue(n + 1, gp_Pnt(float(p[0]), float(p[1]), 0.0))
    k, m = _knot_arrays(np.asarray(c.knots, dtype=float))
    if c.is_rational:
        w = real1(1, c.num_control_points)
        for n, x in enumerate(c.weights):
            w.SetValue(n + 1, float(x))
        return Geom_BSplineCurve(poles, w, k, m, int(c.degree))
    return Geom_BSplineCurve(poles, k, m, int(c.degree))


def occ_patch(surface) -> TensorPatch:
    from OCP.Geom import Geom_BSplineSurface

    s = surface if isinstance(surface, Geom_BSplineSurface) else Geom_BSplineSurface.DownCast(surface)

    def knots(n, get_k, get_m):
        return np.repeat([get_k(i) for i in range(1, n + 1)], [get_m(i) for i in range(1, n + 1)])

    ku = knots(s.NbUKnots(), s.UKnot, s.UMultiplicity)
    kv = knots(s.NbVKnots(), s.VKnot, s.VMultiplicity)
    nu, nv = s.NbUPoles(), s.NbVPoles()
    pts = np.array([[[s.Pole(a, b).X(), s.Pole(a, b).Y()] for b in range(1, nv + 1)] for a in range(1, nu + 1)])
    w = None
    if s.IsURational() or s.IsVRational():
        w = np.array([[s.Weight(a, b) for b in range(1, nv + 1)] for a in range(1, nu + 1)])
    return TensorPatch((s.UDegree(), s.VDegree()), ku, kv, pts, w)


def occ_coons(path: Path) -> dict:
    from OCP.GeomFill import GeomFill_BSplineCurves, GeomFill_CoonsStyle

    b, loop = load_sides(path)
    t0 = time.perf_counter()
    c = [occ_curve(x) for x in loop]
    surf = GeomFill_BSplineCurves(c[0], c[1], c[2], c[3], GeomFill_CoonsStyle).Surface()
    wall = time.perf_counter() - t0
    patch = occ_patch(surf)
    # OCC may swap u and v: the grid measure is symmetric, the boundary error is checked both ways
    q = map_quality(patch.grid, patch.evaluate, b)
    swapped = TensorPatch(patch.degree[::-1], patch.knots_v, patch.knots_u,
                          np.transpose(patch.control_points, (1, 0, 2)),
                          None if patch.weights is None else patch.weights.T)
    qs = map_quality(swapped.grid, swapped.evaluate, b)
    if qs["boundary_error"] < q["boundary_error"]:
        q, q["note"] = qs, "OCC's u, v are thbcad's v, u"
    return {**q, "dofs": patch.dofs, "seconds": wall}


# ------------------------------------------------------------------------------------------------ G+Smo
def gismo_curve(c):
    import pygismo as gs

    if c.is_rational:
        raise RuntimeError("rational side curves: pygismo 26.9 exposes no gsNurbs curve to build them from")
    return gs.nurbs.gsBSpline(gs.nurbs.gsKnotVector(list(map(float, c.knots)), int(c.degree)),
                              np.ascontiguousarray(c.control_points, dtype=float))


def gismo_boundary(loop):
    """gsMultiPatch of the four curves in G+Smo's side order west, east, south, north (boxSide 1..4)."""
    import pygismo as gs

    south, east, north, west = tensor_sides(loop)
    curves = [gismo_curve(c) for c in (west, east, south, north)]
    mp = gs.core.gsMultiPatch()
    for c in curves:
        mp.addPatch(c)
    return mp, curves


class GismoMap:
    """A G+Smo planar geometry evaluated through pygismo (eval: (2, n); deriv: (4, n) = d/du, d/dv per coordinate)."""

    def __init__(self, geom, keep):
        self.geom, self.keep = geom, keep  # keep the owners alive: pygismo results point into them

    def evaluate(self, uv):
        return np.asarray(self.geom.eval(np.ascontiguousarray(uv.T))).T

    def grid(self, s, t):
        uv = np.column_stack([np.repeat(s, t.size), np.tile(t, s.size)])
        pts = np.ascontiguousarray(uv.T)
        x = np.asarray(self.geom.eval(pts)).T
        d = np.asarray(self.geom.deriv(pts))
        xu = np.column_stack([d[0], d[2]])
        xv = np.column_stack([d[1], d[3]])
        shape = (s.size, t.size, 2)
        return x.reshape(shape), xu.reshape(shape), xv.reshape(shape)

    @property
    def dofs(self) -> int:
        return int(self.geom.basis().size())


def gismo_tool(kind: str):
    def run(path: Path) -> dict:
        import pygismo as gs

        b, loop = load_sides(path)
        mp, curves = gismo_boundary(loop)
        t0 = time.perf_counter()
        if kind == "coons":
            gen = gs.modelling.gsCoonsPatch(mp)
            gen.compute()
            geom, keep = gen.result(), (gen, mp, curves)
        else:
            gen = gs.modelling.gsSpringPatch(mp)
            gen.compute()
            geom, keep = gen.result(), (gen, mp, curves)
            if kind == "barrier":
                init = gs.core.gsMultiPatch()
                init.addPatch(geom)
                bar = gs.modelling.gsBarrierPatch2(init)
                bar.compute()
                res = bar.result()
                geom, keep = res.patch(0), (bar, res, init, gen, mp, curves)
        wall = time.perf_counter() - t0
        m = GismoMap(geom, keep)
        # check pygismo's derivative layout against central differences (a wrong guess would show here)
        uv = np.array([[0.3, 0.6]])
        _, xu, xv = m.grid(np.array([0.3]), np.array([0.6]))
        h = 1e-6
        fd_u = (m.evaluate(uv + [h, 0]) - m.evaluate(uv - [h, 0])) / (2 * h)
        fd_v = (m.evaluate(uv + [0, h]) - m.evaluate(uv - [0, h])) / (2 * h)
        scale = b.diagonal
        if not (np.allclose(fd_u, xu[0, 0], atol=1e-5 * scale) and np.allclose(fd_v, xv[0, 0], atol=1e-5 * scale)):
            raise RuntimeError("pygismo derivative layout check failed")
        return {**map_quality(m.grid, m.evaluate, b), "dofs": m.dofs, "seconds": wall}

    return run


def tools() -> dict:
    """name -> callable(path) -> record; thbcad's methods as present at run time."""
    from thbcad.api import METHODS

    out = {f"thbcad:{m}": thbcad_tool(m) for m in METHODS}
    out.update({"splipy:coons": splipy_coons, "occ:coons": occ_coons, "gismo:coons": gismo_tool("coons"),
                "gismo:spring": gismo_tool("spring"), "gismo:barrier": gismo_tool("barrier")})
    return out


# ------------------------------------------------------------------------------------------------ runner
def worker(tool: str, paths: list[str]) -> None:
    """Run one tool on the inputs, one JSON line per input on stdout (stdout of the tools goes to stderr)."""
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # peers print to stdout: keep the protocol channel clean
    from benchmarks.peers.gmsh_mesh import TOOLS as MESH_TOOLS

    fn = MESH_TOOLS[tool] if tool in MESH_TOOLS else tools()[tool]
    for p in paths:
        out.write(json.dumps({"start": p}) + "\n")
        t0 = time.perf_counter()
        try:
            rec = {"ok": True, **fn(Path(p))}
        except Exception as exc:  # noqa: BLE001 - a failure is a result
            tb = traceback.extract_tb(exc.__traceback__)
            where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
            rec = {"ok": False, "error": f"{type(exc).__name__}: {str(exc)[:300]}{where}"}
        rec["wall"] = time.perf_counter() - t0
        out.write(json.dumps({"input": p, "result": rec}) + "\n")


def run_tool(tool: str, paths: list[Path], timeout: float, budget: float, python: str = sys.executable) -> dict:
    """Results of one tool on every input, in worker subprocesses restarted after a crash or a timeout."""
    results: dict[str, dict] = {}
    todo = [str(p) for p in paths]
    t_start = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    while todo:
        if time.perf_counter() - t_start > budget:
            for p in todo:
                results[Path(p).stem] = {"ok": False, "error": f"skipped: tool budget of {budget:.0f} s used up"}
            break
        proc = subprocess.Popen([python, "-m", "benchmarks.peers.parameterize", "--worker", tool, *todo],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT), env=env)
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        current, deadline = None, time.perf_counter() + timeout + 30  # start-up allowance
        buf = ""
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                proc.kill()
                break
            if not sel.select(timeout=min(left, 1.0)):
                if proc.poll() is not None and not proc.stdout.readable():
                    break
                continue
            line = proc.stdout.readline()
            if not line:
                break
            buf = line
            msg = json.loads(buf)
            if "start" in msg:
                current, deadline = msg["start"], time.perf_counter() + timeout
            else:
                results[Path(msg["input"]).stem] = msg["result"]
                todo.remove(msg["input"])
                current = None
        proc.wait()
        stderr = proc.stderr.read()
        if current is not None:
            if time.perf_counter() >= deadline:
                why = f"timeout after {timeout:.0f} s"
            else:
                tail = stderr.strip().splitlines()[-3:]
                why = f"crash (exit code {proc.returncode}): " + " | ".join(tail)[:300]
            results[Path(current).stem] = {"ok": False, "error": why, "wall": None}
            todo.remove(current)
        elif todo:  # the worker died before starting an input
            for p in todo:
                results[Path(p).stem] = {"ok": False, "error": f"worker failed to start: {stderr[-300:]}"}
            break
    return results


def main(tool_names=None, timeout: float = 90.0, budget: float = 300.0, python: str = sys.executable) -> dict:
    paths = simply_connected_fixtures()
    names = tool_names or list(tools())
    res = {"inputs": [p.stem for p in paths], "grid": "401 x 401", "tools": {}}
    for name in names:
        t0 = time.perf_counter()
        res["tools"][name] = run_tool(name, paths, timeout, budget, python)
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return res


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def markdown(res: dict) -> str:
    names = list(res["tools"])
    lines = ["Parameterizations of the same four boundary curves (dense 401 x 401 grid for det J and the scaled "
             "Jacobian; boundary error relative to the bounding-box diagonal; `reg` regular on the grid, "
             "`cert` thbcad's certificate). Each cell: reg / min SJ / mean SJ / boundary error / DOFs / seconds.",
             "", "| input | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for inp in res["inputs"]:
        row = []
        for n in names:
            r = res["tools"][n].get(inp, {})
            if not r.get("ok"):
                row.append("FAIL: " + r.get("error", "?")[:80].replace("|", "/"))
                continue
            reg = "yes" if r["regular"] else "no"
            if "certified" in r:
                reg += " (cert)" if r["certified"] else ""
            row.append(f"{reg} / {r['min_scaled_jacobian']:.2f} / {r['mean_scaled_jacobian']:.2f} / "
                       f"{r['boundary_error']:.1e} / {r['dofs']} / {_fmt(r.get('seconds'), '.2f')}")
        lines.append(f"| {inp} | " + " | ".join(row) + " |")
    summ = []
    for n in names:
        rs = [res["tools"][n].get(i, {}) for i in res["inputs"]]
        reg = sum(1 for r in rs if r.get("ok") and r["regular"])
        fail = sum(1 for r in rs if not r.get("ok"))
        cert = sum(1 for r in rs if r.get("ok") and r.get("certified"))
        s = f"**{reg} / {len(rs)} regular**"
        if any("certified" in r for r in rs):
            s += f" ({cert} certified)"
        summ.append(s + (f", {fail} failed" if fail else ""))
    lines.append("| **regular maps** | " + " | ".join(summ) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--tools", help="comma-separated tool names (default: all)")
    ap.add_argument("--timeout", type=float, default=90.0, help="seconds per input")
    ap.add_argument("--budget", type=float, default=300.0, help="seconds per tool")
    ap.add_argument("--json")
    ap.add_argument("paths", nargs="*")
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, a.paths)
    else:
        r = main(a.tools.split(",") if a.tools else None, a.timeout, a.budget)
        print(markdown(r))
        if a.json:
            Path(a.json).write_text(json.dumps(r, indent=1))
