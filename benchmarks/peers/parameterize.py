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

With ``--inputs outlines`` the peers (Coons of splipy and OCC, G+Smo's Coons, spring and barrier patches, gmsh's
transfinite quad mesh: :data:`OUTLINE_TOOLS`) run on the twelve real outlines of ``../shared/fixtures/outlines/``
instead: the fixture's four corners, and the four sides the polygon itself (degree 1 B-splines through the
vertices, chord-length knots: :func:`benchmarks.peers.surfaces.polyline_sides`), the same for every tool; the
tensor maps are degree (1, 1), so besides the grid their control net decides regularity exactly
(:func:`benchmarks.peers.surfaces.bilinear_net_quality`). thbcad's figures are not re-run: the table quotes
``benchmarks/results/outlines_default_1e-05.json`` (benchmarks/bench_outlines.py).

    python -m benchmarks.peers.parameterize --inputs outlines [--timeout 300] --json benchmarks/results/peers_outlines.json
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.peers import RESULTS, ROOT, one_line, simply_connected_fixtures  # noqa: E402
from benchmarks.peers.surfaces import (  # noqa: E402
    TensorPatch, bilinear_net_quality, load_sides, map_quality, tensor_sides)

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
        MAPS_DIR.mkdir(parents=True, exist_ok=True)  # for the mesh comparison (benchmarks.peers.gmsh_mesh)
        spline.save(str(MAPS_DIR / f"{path.stem}.{method}.json"))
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
    return {**map_quality(patch.grid, patch.evaluate, b), **net_figures(patch), "dofs": patch.dofs, "seconds": wall}


def net_figures(patch: TensorPatch) -> dict:
    """The exact control-net figures of a degree (1, 1) polynomial patch (the peers' maps of a polygon's
    sides), else nothing."""
    if tuple(patch.degree) != (1, 1) or patch.weights is not None:
        return {}
    return bilinear_net_quality(patch.control_points)


# --------------------------------------------------------------------------------------------------- OCC
def occ_curve(c):
    from OCP.Geom import Geom_BSplineCurve
    from OCP.gp import gp_Pnt
    from thbcad.cad.surfaces import knot_arrays as _knot_arrays, occ_arrays as _occ_arrays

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
    return {**q, **net_figures(patch), "dofs": patch.dofs, "seconds": wall}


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
        uv = np.array([[0.3141, 0.6718]])
        _, xu, xv = m.grid(uv[:, 0], uv[:, 1])
        h = 1e-6
        fd_u = (m.evaluate(uv + [h, 0]) - m.evaluate(uv - [h, 0])) / (2 * h)
        fd_v = (m.evaluate(uv + [0, h]) - m.evaluate(uv - [0, h])) / (2 * h)
        tol = 1e-4 * (np.abs(xu).max() + np.abs(xv).max() + b.diagonal)  # a wrong layout is off by O(|S'|)
        if not (np.abs(fd_u - xu[0, 0]).max() < tol and np.abs(fd_v - xv[0, 0]).max() < tol):
            raise RuntimeError(f"pygismo derivative layout check failed: {xu[0, 0]}, {xv[0, 0]} vs "
                               f"central differences {fd_u[0]}, {fd_v[0]}")
        net = {}
        south, east, _, _ = tensor_sides(loop)
        if south.degree == east.degree == 1:  # a polygon's sides: the map is bilinear on each cell
            nu, nv = south.num_control_points, east.num_control_points
            coefs = np.asarray(geom.coefs(), dtype=float)
            if coefs.shape == (nu * nv, 2):
                net_pts = coefs.reshape(nv, nu, 2).transpose(1, 0, 2)  # G+Smo's index: i + j * nu
                if np.allclose(net_pts[:, 0], south.control_points[:, :2], rtol=0, atol=1e-9 * b.diagonal):
                    net = bilinear_net_quality(net_pts)
        return {**map_quality(m.grid, m.evaluate, b), **net, "dofs": m.dofs, "seconds": wall}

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


def _reader(stream, sink: queue.Queue | None, tail: list[str]) -> None:
    """Forward lines of a worker's pipe (stdout to ``sink``; stderr kept as a short tail), so that neither pipe
    can fill up and block the worker."""
    for line in iter(stream.readline, ""):
        if sink is not None:
            sink.put(line)
        else:
            tail.append(line)
            del tail[:-20]
    if sink is not None:
        sink.put(None)  # end of stream


def _memory_limit(mb: float | None):
    """A ``preexec_fn`` capping the worker's address space at ``mb`` MiB (None: no cap)."""
    if not mb:
        return None

    def cap() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (int(mb * 2**20), int(mb * 2**20)))

    return cap


def run_tool(tool: str, paths: list[Path], timeout: float, budget: float, python: str = sys.executable,
             memory_mb: float | None = None, skip_larger: bool = False) -> dict:
    """Results of one tool on every input, in worker subprocesses restarted after a crash or a timeout; inputs
    not started within ``budget`` seconds are recorded as skipped. ``memory_mb`` caps each worker's address
    space (a worker over it fails: a crash or a MemoryError is recorded). With ``skip_larger`` (``paths``
    smallest first) the inputs after one that ran out of time or memory are recorded as not run."""
    results: dict[str, dict] = {}
    todo = [str(p) for p in paths]
    t_start = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    while todo:
        if time.perf_counter() - t_start > budget:
            break
        proc = subprocess.Popen([python, "-m", "benchmarks.peers.parameterize", "--worker", tool, *todo],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT), env=env,
                                preexec_fn=_memory_limit(memory_mb))
        lines: queue.Queue = queue.Queue()
        tail: list[str] = []
        threads = [threading.Thread(target=_reader, args=(proc.stdout, lines, tail), daemon=True),
                   threading.Thread(target=_reader, args=(proc.stderr, None, tail), daemon=True)]
        for t in threads:
            t.start()
        current, deadline, why = None, time.perf_counter() + timeout + 30, None  # start-up allowance
        while True:
            try:
                line = lines.get(timeout=max(0.05, min(1.0, deadline - time.perf_counter())))
            except queue.Empty:
                if time.perf_counter() >= deadline:
                    why = f"timeout after {timeout:.0f} s"
                    proc.kill()
                    break
                continue
            if line is None:
                break
            msg = json.loads(line)
            if "start" in msg:
                if time.perf_counter() - t_start > budget:  # do not start another input
                    proc.kill()
                    break
                current, deadline = msg["start"], time.perf_counter() + timeout
            else:
                results[Path(msg["input"]).stem] = msg["result"]
                todo.remove(msg["input"])
                res_ = msg["result"]
                print(f"[peers] {tool} {Path(msg['input']).stem}: "
                      + ("ok" if res_.get("ok") else "FAIL " + one_line(res_.get("error", "?"), 60))
                      + f" ({_fmt(res_.get('wall'), '.1f')} s)", file=sys.stderr, flush=True)
                current, deadline = None, time.perf_counter() + 60  # the next start is immediate
                if skip_larger and _out_of_resources(msg["result"]):
                    proc.kill()
                    _skip_rest(results, todo, Path(msg["input"]).stem)
                    break
        proc.wait()
        for t in threads:
            t.join(timeout=5)
        if current is not None:
            if why is None:
                why = f"crash (exit code {proc.returncode}): " + " | ".join(x.strip() for x in tail[-3:])[:300]
            results[Path(current).stem] = {"ok": False, "error": why, "wall": None}
            todo.remove(current)
            if skip_larger and _out_of_resources(results[Path(current).stem]):
                _skip_rest(results, todo, Path(current).stem)
        elif todo and time.perf_counter() - t_start <= budget:  # died outside an input
            for p in todo:
                results[Path(p).stem] = {"ok": False, "error": "worker failed: " + " ".join(tail[-3:])[:300]}
            todo = []
    for p in todo:
        results[Path(p).stem] = {"ok": False, "error": f"skipped: tool budget of {budget:.0f} s used up"}
    return results


def _out_of_resources(rec: dict) -> bool:
    """A failure by the time limit or the memory cap (a crash of a worker over its address-space cap is
    usually std::bad_alloc / MemoryError)."""
    err = str(rec.get("error", "")) if not rec.get("ok") else ""
    return err.startswith("timeout") or any(k in err for k in ("MemoryError", "bad_alloc", "Cannot allocate"))


def _skip_rest(results: dict, todo: list[str], after: str) -> None:
    for p in todo:
        results[Path(p).stem] = {"ok": False, "error": f"not run: out of time or memory on the smaller {after}",
                                 "not_run": True}
    todo.clear()


def ordered(names: list[str]) -> tuple[list[str], list[str]]:
    """(fast tools, slow tools): the peers and thbcad's linear method take seconds per input, thbcad's
    nonlinear, indirect and auto methods up to minutes; the slow ones share what is left of a time budget."""
    fast = [n for n in names if not n.startswith("thbcad:") or n == "thbcad:linear"]
    return fast, [n for n in names if n not in fast]


def run_tools(names: list[str], paths: list[Path], budget: float, fast_budget: float = 90.0,
              timeout: float = 90.0, reserve: float = 0.0, python: str = sys.executable) -> dict:
    """Every tool on every input within ``budget`` seconds: each fast tool gets up to ``fast_budget``, the slow
    ones share the rest (minus ``reserve``) equally; inputs not reached are recorded as not run."""
    t0 = time.perf_counter()
    fast, slow = ordered(names)
    out = {}
    for name in fast:
        t1 = time.perf_counter()
        out[name] = run_tool(name, paths, min(timeout, fast_budget), fast_budget, python)
        print(f"[peers] {name}: {time.perf_counter() - t1:.0f} s", file=sys.stderr, flush=True)
    for k, name in enumerate(slow):
        left = budget - reserve - (time.perf_counter() - t0)
        share = max(20.0, left / (len(slow) - k))
        t1 = time.perf_counter()
        per_input = min(timeout, share / 3)
        out[name] = run_tool(name, paths, per_input, share - per_input, python)  # ends within the share
        print(f"[peers] {name}: {time.perf_counter() - t1:.0f} s (share {share:.0f} s)", file=sys.stderr, flush=True)
    return out


def main(tool_names=None, timeout: float = 90.0, budget: float = 600.0, python: str = sys.executable,
         fast_budget: float = 90.0) -> dict:
    paths = simply_connected_fixtures()
    names = tool_names or list(tools())
    res = {"inputs": [p.stem for p in paths], "grid": "401 x 401"}
    res["tools"] = run_tools(names, paths, budget, fast_budget=fast_budget, timeout=timeout, python=python)
    return res


#: the peers run on the real outlines (thbcad's own outline runs are benchmarks/bench_outlines.py's)
OUTLINE_TOOLS = ["splipy:coons", "occ:coons", "gismo:coons", "gismo:spring", "gismo:barrier", "gmsh:transfinite"]
#: thbcad's figures beside them: the default auto run of benchmarks/bench_outlines.py
THBCAD_OUTLINES = RESULTS / "outlines_default_1e-05.json"


def main_outlines(tool_names=None, timeout: float = 300.0, memory_mb: float | None = 6000.0,
                  python: str = sys.executable) -> dict:
    """The peers on the twelve outlines (smallest tensor net first), one tool at a time, each input with
    ``timeout`` seconds and a worker capped at ``memory_mb``; after an input that ran out of time or memory the
    larger ones are not run for that tool."""
    from benchmarks.peers import machine, outline_fixtures, versions

    paths = outline_fixtures()
    names = tool_names or list(OUTLINE_TOOLS)
    res = {"machine": machine(), "versions": versions(), "inputs": [p.stem for p in paths], "grid": "401 x 401",
           "timeout": timeout, "memory_mb": memory_mb, "vertices": {}, "tensor_net": {}}
    for p in paths:
        b, loop = load_sides(p)
        south, east, _, _ = tensor_sides(loop)
        res["vertices"][p.stem] = len(b)
        res["tensor_net"][p.stem] = [south.num_control_points, east.num_control_points]
    res["tools"] = {}
    t0 = time.perf_counter()
    for name in names:
        t1 = time.perf_counter()
        res["tools"][name] = run_tool(name, paths, timeout, float("inf"), python, memory_mb=memory_mb,
                                      skip_larger=True)
        print(f"[peers] {name}: {time.perf_counter() - t1:.0f} s", file=sys.stderr, flush=True)
    res["seconds"] = time.perf_counter() - t0
    return res


#: column titles of the outline table
OUTLINE_LABELS = {"splipy:coons": "splipy Coons", "occ:coons": "OCC Coons", "gismo:coons": "G+Smo Coons",
                  "gismo:spring": "G+Smo spring", "gismo:barrier": "G+Smo barrier",
                  "gmsh:transfinite": "gmsh transfinite 400 x 400"}


def markdown_outlines(res: dict, thbcad_json: Path = THBCAD_OUTLINES, tol: float = 1e-5) -> str:
    """One row per outline: thbcad's default auto (from ``thbcad_json``: certified / patches / sampled min SJ /
    seconds) and per peer: regular / min SJ / seconds. For the degree (1, 1) tensor maps "regular" and "min SJ"
    are exact at the control net (:func:`benchmarks.peers.surfaces.bilinear_net_quality`: every corner of every
    cell) and the 401 x 401 grid together, for gmsh's mesh the elements' corner figures; where the grid alone
    finds no fold the cell says so with the grid's minimum (the grid misses folds in cells narrower than its
    spacing). Seconds: the tool's own call, not the judging."""
    thb = {}
    if Path(thbcad_json).exists():
        thb = {r["outline"]: r for r in json.loads(Path(thbcad_json).read_text()) if r.get("setting") == "default"}
    names = list(res["tools"])
    lines = ["| outline | vertices | tensor net | thbcad auto (earlier run) | "
             + " | ".join(OUTLINE_LABELS.get(n, n) for n in names) + " |", "|---|---|---|---|" + "---|" * len(names)]
    for inp in res["inputs"]:
        t = thb.get(inp)
        tc = "-" if t is None else (f"{'certified' if t['certified'] else 'not certified'} / {t['patches']:,} / "
                                     f"{t['min_sj']:.4f} / {t['seconds']:.0f}")
        row = []
        for n in names:
            r = res["tools"][n].get(inp, {})
            if not r.get("ok"):
                err = str(r.get("error", "?"))
                row.append("not run" if r.get("not_run") else err if err.startswith("timeout")
                           else "FAIL: " + one_line(err, 40))
                continue
            exact = _exact(r)
            reg = "**yes**" if exact["regular"] else "no"
            if r["regular"] and not exact["regular"]:
                reg += f" (grid: yes, {r['min_scaled_jacobian']:.3f})"
            row.append(f"{reg} / {exact['min_sj']:.3f} / {_fmt(r.get('seconds'), '.1f')}")
        nu, nv = res["tensor_net"][inp]
        lines.append(f"| {inp} | {res['vertices'][inp]:,} | {nu} x {nv} | {tc} | " + " | ".join(row) + " |")
    summ = []
    for n in names:
        rs = [res["tools"][n].get(i, {}) for i in res["inputs"]]
        reg = sum(1 for r in rs if r.get("ok") and _exact(r)["regular"])
        ran = sum(1 for r in rs if r.get("ok"))
        notrun = sum(1 for r in rs if r.get("not_run"))
        fail = len(rs) - ran - notrun
        summ.append(f"**{reg}** of {ran} run" + (f", {fail} failed" if fail else "")
                    + (f", {notrun} not run" if notrun else ""))
    ts = [thb[i] for i in res["inputs"] if i in thb]
    nc = sum(1 for t in ts if t["certified"])
    nt = sum(1 for t in ts if t["certified"] and t.get("geometric_error") is not None and t["geometric_error"] <= tol)
    lines.append(f"| **regular** | | | **{nc}** certified ({nt} within {tol:g}) | " + " | ".join(summ) + " |")
    return "\n".join(lines) + "\n"


def _exact(r: dict) -> dict:
    """Regular and min SJ of a record: the control net's exact figures where the record has them (degree (1, 1)
    maps), else the record's own (gmsh's elements; the grid for other maps); a map is regular only if the grid
    finds no fold either."""
    if "net_regular" in r:
        return {"regular": bool(r["net_regular"] and r["regular"]),
                "min_sj": min(r["net_min_sj"], r["min_scaled_jacobian"])}
    return {"regular": bool(r["regular"]), "min_sj": r["min_scaled_jacobian"]}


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
                row.append("FAIL: " + one_line(r.get("error", "?")))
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
        skipped = sum(1 for r in rs if str(r.get("error", "")).startswith("skipped"))
        fail = sum(1 for r in rs if not r.get("ok")) - skipped
        cert = sum(1 for r in rs if r.get("ok") and r.get("certified"))
        s = f"**{reg} / {len(rs)} regular**"
        if any("certified" in r for r in rs):
            s += f" ({cert} certified)"
        summ.append(s + (f", {fail} failed" if fail else "") + (f", {skipped} not run (time budget)" if skipped else ""))
    lines.append("| **regular maps** | " + " | ".join(summ) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--tools", help="comma-separated tool names (default: all)")
    ap.add_argument("--timeout", type=float, default=90.0, help="seconds per input")
    ap.add_argument("--budget", type=float, default=600.0, help="seconds for all tools")
    ap.add_argument("--fast-budget", type=float, default=90.0,
                    help="seconds for each fast tool (the peers, thbcad linear) on all inputs")
    ap.add_argument("--json")
    ap.add_argument("--inputs", choices=("gismo", "outlines"), default="gismo",
                    help="the 18 G+Smo boundaries (default) or the twelve real outlines of ../shared/fixtures/outlines "
                         "(the peers only: --timeout per outline and tool, default there 300 s)")
    ap.add_argument("--memory-mb", type=float, default=6000.0, help="address-space cap per worker (outlines only)")
    ap.add_argument("paths", nargs="*")
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, a.paths)
    elif a.inputs == "outlines":
        timeout = a.timeout if "--timeout" in sys.argv else 300.0
        r = main_outlines(a.tools.split(",") if a.tools else None, timeout, a.memory_mb)
        print(markdown_outlines(r))
        if a.json:
            Path(a.json).write_text(json.dumps(r, indent=1))
    else:
        r = main(a.tools.split(",") if a.tools else None, a.timeout, a.budget, fast_budget=a.fast_budget)
        print(markdown(r))
        if a.json:
            Path(a.json).write_text(json.dumps(r, indent=1))
