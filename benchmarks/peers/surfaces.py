"""Common ground for comparing planar parameterizations from different tools.

- :func:`load_sides`: the four exact boundary curves of a G+Smo fixture (via :class:`thbcad.Boundary`, so every
  tool gets the same corners and the same curves), CCW, each on [0, 1]; for a real outline (a ``.csv`` of
  ``../shared/fixtures/outlines/`` with the corners of the ``.json`` beside it) the four sides are the
  polyline itself, exactly: degree 1 B-splines with a knot at every vertex, at its chord-length parameter
  (:func:`polyline_sides`);
- :func:`tensor_sides`: the same curves as (south, east, north, west) with increasing parameters, opposite
  sides made compatible (common degree by exact elevation, common knots by exact knot insertion), as tensor
  patch builders need;
- :class:`TensorPatch`: a (rational) tensor B-spline evaluated on grids with numpy;
- :func:`map_quality`: the comparison measures, the same for every tool: det J and the scaled Jacobian
  det J / (|S_u| |S_v|) on a dense uniform grid (regular = every sample has det J > 0, with the orientation of
  the map's own mean det J), and the boundary error max |S(t_i) - b_i| / (diagonal of the bounding box) at the
  boundary samples of :class:`thbcad.Boundary` (their exact curve parameters).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

GRID = 401  # samples per direction of the dense det J grid


def load_sides(path):
    """(Boundary, four CCW side curves on [0, 1]). Reflex corners are accepted (``force``): the peers do not
    refuse them, and the table says how each tool copes. A ``.csv`` path is a real outline (:func:`load_outline`)."""
    from pathlib import Path

    from thbcad import Boundary

    if Path(path).suffix.lower() == ".csv":
        b = load_outline(path)
        return b, polyline_sides(b)
    b = Boundary.from_file(path, force=True)
    if b.curves is None:
        raise RuntimeError("no exact side curves for this boundary: " + "; ".join(b.notes))
    return b, list(b.curves)


def load_outline(path):
    """:class:`thbcad.Boundary` of an outline fixture: the points of ``NAME.csv`` (read by thbcad's point
    reader) with the four corners of ``NAME.json`` (``corners``), chord-length parameters."""
    import json
    from pathlib import Path

    from thbcad import Boundary
    from thbcad.io.points import read_points

    path = Path(path)
    meta = json.loads(path.with_suffix(".json").read_text())
    b = Boundary.from_points(read_points(path), corners=meta["corners"], force=True)
    if b.corners.tolist() != list(meta["corners"]) or len(b) != meta.get("n_vertices", len(b)):
        raise RuntimeError(f"{path.name}: the boundary's corners {b.corners.tolist()} are not the fixture's "
                           f"{meta['corners']} ({'; '.join(b.notes)})")
    return b


def polyline_sides(b):
    """The four sides of a polygon boundary as degree 1 B-spline curves on [0, 1], CCW: side k through the
    vertices from corner k to corner k+1, a simple knot at every vertex at its chord-length parameter (the
    boundary's own ``parameters``), so that side(t_i) = b_i exactly and the curve is the polyline itself."""
    from thbcad.geometry.square import side_parameter
    from thbcad.geometry.curves import BSplineCurve

    out = []
    for k in range(4):
        idx = b.side_indices(k)
        t = side_parameter(b.parameters[idx], np.full(idx.size, k))
        t[0], t[-1] = 0.0, 1.0  # the closing corner has the next side's parameter
        if np.any(np.diff(t) <= 0):
            raise RuntimeError(f"side {k}: parameters not increasing")
        out.append(BSplineCurve(1, np.concatenate([[0.0], t, [1.0]]), b.points[idx]))
    return out


def _union_knots(a: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    vals = np.unique(np.concatenate([a, b]))
    keep = np.concatenate([[True], np.diff(vals) > tol])
    vals = vals[keep]
    out = []
    for x in vals:
        m = max(int(np.sum(np.abs(a - x) <= tol)), int(np.sum(np.abs(b - x) <= tol)))
        out += [x] * m
    return np.array(out)


def make_compatible(c1, c2):
    """The two curves in one spline space (same degree, same knots), exactly."""
    p = max(c1.degree, c2.degree)
    c1, c2 = c1.clamped().elevated(p), c2.clamped().elevated(p)
    k = _union_knots(c1.knots, c2.knots)
    return c1._refit(p, k), c2._refit(p, k)


def tensor_sides(loop):
    """(south, east, north, west): v = 0 and v = 1 along increasing u, u = 1 and u = 0 along increasing v."""
    south, east, north, west = loop[0], loop[1], loop[2].reversed(), loop[3].reversed()
    south, north = make_compatible(south, north)
    east, west = make_compatible(east, west)
    return south, east, north, west


def basis_matrices(knots: np.ndarray, degree: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from thbcad.export.patches import collocation

    b = collocation(np.asarray(knots, dtype=float), int(degree), np.asarray(x, dtype=float), 1)
    return b[0], b[1]


@dataclass
class TensorPatch:
    """S(u, v) = sum w_ij P_ij N_i(u) M_j(v) / sum w_ij N_i(u) M_j(v) on [ku[p], ku[-p-1]] x [kv[q], kv[-q-1]]."""

    degree: tuple[int, int]
    knots_u: np.ndarray
    knots_v: np.ndarray
    control_points: np.ndarray  # (nu, nv, 2)
    weights: np.ndarray | None = None  # (nu, nv)

    @property
    def dofs(self) -> int:
        return int(self.control_points.shape[0] * self.control_points.shape[1])

    def grid(self, s: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Values, S_u, S_v on the grid of unit parameters s x t in [0,1] (mapped to the patch's domain);
        arrays (len(s), len(t), 2); the derivatives are with respect to the unit parameters."""
        p, q = self.degree
        ku, kv = np.asarray(self.knots_u, float), np.asarray(self.knots_v, float)
        (u0, u1), (v0, v1) = (ku[p], ku[-p - 1]), (kv[q], kv[-q - 1])
        bu, dbu = basis_matrices(ku, p, u0 + (u1 - u0) * s)
        bv, dbv = basis_matrices(kv, q, v0 + (v1 - v0) * t)
        dbu, dbv = dbu * (u1 - u0), dbv * (v1 - v0)
        w = np.ones(self.control_points.shape[:2]) if self.weights is None else self.weights
        hom = np.concatenate([self.control_points * w[..., None], w[..., None]], axis=2)

        def apply(a, b):
            t = np.tensordot(a, hom, axes=(1, 0))  # (A, nv, 3)
            return (t.transpose(0, 2, 1) @ b.T).transpose(0, 2, 1)  # (A, B, 3)

        n, nu_, nv_ = apply(bu, bv), apply(dbu, bv), apply(bu, dbv)
        x = n[..., :2] / n[..., 2:]
        xu = (nu_[..., :2] - x * nu_[..., 2:]) / n[..., 2:]
        xv = (nv_[..., :2] - x * nv_[..., 2:]) / n[..., 2:]
        return x, xu, xv

    def evaluate(self, uv: np.ndarray) -> np.ndarray:
        """Values at scattered unit parameters (n, 2)."""
        p, q = self.degree
        ku, kv = np.asarray(self.knots_u, float), np.asarray(self.knots_v, float)
        (u0, u1), (v0, v1) = (ku[p], ku[-p - 1]), (kv[q], kv[-q - 1])
        bu, _ = basis_matrices(ku, p, u0 + (u1 - u0) * uv[:, 0])
        bv, _ = basis_matrices(kv, q, v0 + (v1 - v0) * uv[:, 1])
        w = np.ones(self.control_points.shape[:2]) if self.weights is None else self.weights
        hom = np.concatenate([self.control_points * w[..., None], w[..., None]], axis=2)
        n = np.einsum("ni,ijd,nj->nd", bu, hom, bv)
        return n[:, :2] / n[:, 2:]


def map_quality(grid_fn: Callable, eval_fn: Callable, boundary, samples: int = GRID) -> dict:
    """Dense-sampling quality of a map given ``grid_fn(s, t) -> (x, x_u, x_v)`` on a grid and
    ``eval_fn(uv) -> x`` at scattered points (see the module docstring)."""
    s = np.linspace(0.0, 1.0, samples)
    _, xu, xv = grid_fn(s, s)
    det = xu[..., 0] * xv[..., 1] - xu[..., 1] * xv[..., 0]
    norm = np.linalg.norm(xu, axis=-1) * np.linalg.norm(xv, axis=-1)
    sj = np.divide(det, norm, out=np.zeros_like(det), where=norm > 0)
    sign = 1.0 if det.mean() >= 0 else -1.0
    det, sj = sign * det, sign * sj
    got = eval_fn(np.asarray(boundary.parameters, dtype=float))
    err = np.linalg.norm(got - boundary.points, axis=1).max() / boundary.diagonal
    return {
        "regular": bool(np.all(det > 0)),
        "min_scaled_jacobian": float(sj.min()),
        "mean_scaled_jacobian": float(sj.mean()),
        "nonpositive_fraction": float(np.mean(det <= 0)),
        "boundary_error": float(err),
        "orientation": "positive" if sign > 0 else "reversed",
        "samples": int(samples * samples),
    }


def bilinear_net_quality(points: np.ndarray) -> dict:
    """Exact figures of a degree (1, 1) tensor map from its control net ``points`` (nu, nv, 2): such a map is
    bilinear on every knot cell, its cells are the net's quads and det J of a bilinear map is affine in u and
    in v separately on the cell (the uv term of x_u x x_v cancels), so det J > 0 on the whole cell exactly when
    it is > 0 at the cell's four corners, where it is the cross product of the two net edges there (times the
    positive knot-span factors). ``net_regular``: every corner of every cell has a positive cross product (with
    the orientation of their sum); ``net_min_sj``: the minimum over every corner of every cell of
    cross(e1, e2) / (|e1| |e2|), the map's own scaled Jacobian there (one-sided derivatives at the knots) and
    the corner formula by which the gmsh quads are judged; ``net_nonpositive_corners``: how many corners fail."""
    p = np.asarray(points, dtype=float)
    a, b, c, d = p[:-1, :-1], p[1:, :-1], p[1:, 1:], p[:-1, 1:]  # cell corners (i, j), (i+1, j), (i+1, j+1), (i, j+1)

    def corner(here, along_u, along_v):
        eu, ev = along_u, along_v
        cross = eu[..., 0] * ev[..., 1] - eu[..., 1] * ev[..., 0]
        norm = np.linalg.norm(eu, axis=-1) * np.linalg.norm(ev, axis=-1)
        return cross, np.divide(cross, norm, out=np.zeros_like(cross), where=norm > 0)

    parts = [corner(a, b - a, d - a), corner(b, b - a, c - b), corner(c, c - d, c - b), corner(d, c - d, d - a)]
    cross = np.stack([x for x, _ in parts])
    sj = np.stack([y for _, y in parts])
    sign = 1.0 if cross.sum() >= 0 else -1.0
    return {"net_regular": bool(np.all(sign * cross > 0)), "net_min_sj": float((sign * sj).min()),
            "net_nonpositive_corners": int(np.sum(sign * cross <= 0)), "net_cells": int(cross[0].size)}
