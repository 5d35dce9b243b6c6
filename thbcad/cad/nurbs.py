"""THB maps out as tensor-product B-spline patches, OCC ``Geom_BSplineSurface`` faces and STEP files.

Exact export (issue 6, "Splines out"). On a leaf cell every THB function is one polynomial; a THB function of
level m has its support in Omega^m, so on a rectangle R of [0, 1]^2 whose leaf cells all have representation
level <= l only functions of level <= l are non-zero there. The THB space is spanned by the hierarchical
B-splines (Giannelli, Juttler & Speleers, CAGD 29, 2012, Theorem 9), so on R the map is a tensor-product
B-spline over the level-l knots restricted to R (clamped at the sides of R). :func:`to_bspline_patches`

1. labels a grid of cells (level 0 by default) with the finest representation level of the leaves inside,
2. merges cells of equal label into maximal rectangles (greedy: widest run along u, then as many rows as fit),
3. on each rectangle computes the B-spline control points by least squares at p + 1 Gauss points per knot span
   in u and q + 1 in v (the tensor collocation matrices have full column rank by Schoenberg-Whitney, so the
   least-squares solution reproduces the map up to round-off), and checks the reproduction at other points.

Patches keep the THB parameters: the patch on [u0, u1] x [v0, v1] is evaluated at the same (u, v) as the THB
map, and so is the OCC surface made from it.

Also here: a single patch fitted to the map to a tolerance (:func:`fit_single_patch`), the exact boundary
curves (:func:`boundary_curves`) and OCC's Coons patch from them with its quality
(:func:`coons_patch_quality`). The numpy part comes first; OCP/build123d are imported inside the functions
that need them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ParameterizationError, SpaceError, ThbcadError
from ..splines.bspline import basis_derivatives

__all__ = [
    "Patch",
    "BoundaryCurve",
    "SingleFit",
    "to_bspline_patches",
    "fit_single_patch",
    "boundary_curves",
    "coons_patch_numpy",
    "make_frame",
    "patch_to_surface",
    "surface_to_patch",
    "to_faces",
    "to_shell",
    "to_step",
    "coons_surface",
    "coons_patch_quality",
]

# ---------------------------------------------------------------------------------------------------------
# 1-D B-splines on arbitrary clamped knot vectors
# ---------------------------------------------------------------------------------------------------------


def clamped_knots(level_knots: np.ndarray, degree: int, a: float, b: float) -> np.ndarray:
    """The knots of ``level_knots`` strictly inside (a, b), clamped with a and b repeated degree + 1 times."""
    t = np.asarray(level_knots, dtype=float)
    inner = t[(t > a) & (t < b)]
    return np.concatenate([np.full(degree + 1, a), inner, np.full(degree + 1, b)])


def collocation(knots: np.ndarray, degree: int, x: np.ndarray, nder: int = 0) -> np.ndarray:
    """Dense matrices (nder + 1, len(x), n) of the B-splines (and derivatives) of a clamped knot vector at x.

    Values by :func:`thbcad.splines.bspline.basis_derivatives` (de Boor-Cox); spans half-open, the last closed.
    """
    t = np.asarray(knots, dtype=float)
    x = np.asarray(x, dtype=float)
    n = t.size - degree - 1
    last = int(np.flatnonzero(t[:-1] < t[1:]).max())
    span = np.clip(np.searchsorted(t, x, side="right") - 1, degree, last)
    vals = basis_derivatives(t, degree, span, x, nder)
    out = np.zeros((nder + 1, x.size, n))
    cols = span[:, None] - degree + np.arange(degree + 1)[None, :]
    rows = np.broadcast_to(np.arange(x.size)[:, None], cols.shape)
    for d in range(nder + 1):
        out[d][rows, cols] = vals[d]
    return out


def _gauss_points(knots: np.ndarray, per_span: int) -> np.ndarray:
    """``per_span`` Gauss-Legendre points in every non-empty span of ``knots``."""
    br = np.unique(knots)
    g, _ = np.polynomial.legendre.leggauss(per_span)
    h = np.diff(br)
    return (br[:-1, None] + h[:, None] * (g[None, :] + 1.0) / 2.0).ravel()


def _grid(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Tensor grid points (len(u) * len(v), 2), u index slowest."""
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return np.column_stack([uu.ravel(), vv.ravel()])


def _tensor_lstsq(au: np.ndarray, av: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Control points C (nu, nv, d) minimising ||A_u C A_v^T - F|| for grid values F (mu, mv, d)."""
    mu, mv, d = values.shape
    x = np.linalg.lstsq(au, values.reshape(mu, mv * d), rcond=None)[0]  # (nu, mv*d)
    x = x.reshape(-1, mv, d).transpose(1, 0, 2).reshape(mv, -1)  # (mv, nu*d)
    y = np.linalg.lstsq(av, x, rcond=None)[0]  # (nv, nu*d)
    return y.reshape(av.shape[1], au.shape[1], d).transpose(1, 0, 2)


def _scale(spline: Any) -> float:
    c = np.asarray(spline.coefficients, dtype=float)
    return float(max(np.ptp(c, axis=0).max(), np.abs(c).max(), 1e-300))


# ---------------------------------------------------------------------------------------------------------
# patches
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Patch:
    """A tensor-product B-spline s(u, v) = sum_ij P_ij N_i(u) M_j(v) on [u0, u1] x [v0, v1].

    ``knots_u``/``knots_v`` are full clamped knot vectors (ends repeated degree + 1 times) in the THB
    parameters; ``control_points`` is (nu, nv, d). ``level``: the THB level whose knots the patch uses (-1 for
    a fitted patch); ``deviation``: largest distance to the THB map found when checking, relative to the map's
    size.
    """

    u_range: tuple[float, float]
    v_range: tuple[float, float]
    degree: tuple[int, int]
    knots_u: np.ndarray
    knots_v: np.ndarray
    control_points: np.ndarray
    level: int = -1
    deviation: float = float("nan")

    @property
    def shape(self) -> tuple[int, int]:
        return self.control_points.shape[0], self.control_points.shape[1]

    @staticmethod
    def distinct(knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distinct knot values, multiplicities): the form OCC's Geom_BSplineSurface takes."""
        vals, mult = np.unique(knots, return_counts=True)
        return vals, mult

    def derivatives(self, uv: np.ndarray, orders: Sequence[tuple[int, int]] = ((0, 0),)) -> list[np.ndarray]:
        """Values / partial derivatives (n, d) at points of the patch's own rectangle (same (u, v) as the map)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        p, q = self.degree
        nu_d = max(o[0] for o in orders)
        nv_d = max(o[1] for o in orders)
        bu = collocation(self.knots_u, p, uv[:, 0], nu_d)
        bv = collocation(self.knots_v, q, uv[:, 1], nv_d)
        c = self.control_points
        out = []
        for du, dv in orders:
            tmp = np.einsum("ni,ijd->njd", bu[du], c)
            out.append(np.einsum("njd,nj->nd", tmp, bv[dv]))
        return out

    def evaluate(self, uv: np.ndarray) -> np.ndarray:
        return self.derivatives(uv)[0]

    def mapped(self, to_3d: Callable[[np.ndarray], np.ndarray]) -> "Patch":
        """The patch with its control points mapped by an affine map (exact: B-splines are affine invariant)."""
        nu, nv, d = self.control_points.shape
        pts = np.asarray(to_3d(self.control_points.reshape(-1, d)), dtype=float)
        return Patch(self.u_range, self.v_range, self.degree, self.knots_u, self.knots_v,
                     pts.reshape(nu, nv, -1), self.level, self.deviation)


def _grid_labels(space: Any, grid_level: int) -> np.ndarray:
    """(nu_g, nv_g) array: finest representation level of the leaves meeting each level-g grid cell."""
    g, i, j, rep = space.hierarchy.leaves
    nu, nv = space.level_shape(grid_level)
    labels = np.zeros((nu, nv), dtype=np.int64)
    for lev in np.unique(g):
        sel = g == lev
        li, lj, lr = i[sel], j[sel], rep[sel]
        if lev >= grid_level:
            s = int(lev - grid_level)
            np.maximum.at(labels, (li >> s, lj >> s), lr)
        else:
            s = int(grid_level - lev)
            k = 1 << s
            off = np.arange(k)
            ii = ((li << s)[:, None, None] + off[None, :, None]) + 0 * off[None, None, :]
            jj = ((lj << s)[:, None, None] + off[None, None, :]) + 0 * off[None, :, None]
            rr = np.broadcast_to(lr[:, None, None], ii.shape)
            np.maximum.at(labels, (ii.ravel(), jj.ravel()), rr.ravel())
    return labels


def merge_rectangles(labels: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """Greedy decomposition of a label grid into rectangles of equal label: (i0, i1, j0, j1, label), ends
    exclusive. Scanning cells in order, each free cell starts a rectangle grown along u while the label
    matches, then along v while the whole run matches. Loops over grid cells (few: the level-0 grid)."""
    nu, nv = labels.shape
    free = np.ones_like(labels, dtype=bool)
    out = []
    for j0 in range(nv):
        for i0 in range(nu):
            if not free[i0, j0]:
                continue
            lab = labels[i0, j0]
            i1 = i0 + 1
            while i1 < nu and free[i1, j0] and labels[i1, j0] == lab:
                i1 += 1
            j1 = j0 + 1
            while j1 < nv and np.all(free[i0:i1, j1]) and np.all(labels[i0:i1, j1] == lab):
                j1 += 1
            free[i0:i1, j0:j1] = False
            out.append((i0, i1, j0, j1, int(lab)))
    return out


def _fit_patch(spline: Any, level: int, u_range, v_range, check: int, rng: np.random.Generator) -> Patch:
    space = spline.space
    p, q = space.degree
    ku_l, kv_l = space.level_knots(level)
    ku = clamped_knots(ku_l, p, *u_range)
    kv = clamped_knots(kv_l, q, *v_range)
    xu, xv = _gauss_points(ku, p + 1), _gauss_points(kv, q + 1)
    values = spline.evaluate(_grid(xu, xv)).reshape(xu.size, xv.size, -1)
    c = _tensor_lstsq(collocation(ku, p, xu)[0], collocation(kv, q, xv)[0], values)
    patch = Patch((float(u_range[0]), float(u_range[1])), (float(v_range[0]), float(v_range[1])), (p, q),
                  ku, kv, c, level)
    # check at random points and the rectangle's corners (not the fitting points)
    uv = np.column_stack([rng.uniform(*u_range, check), rng.uniform(*v_range, check)])
    uv = np.vstack([uv, _grid(np.array(u_range), np.array(v_range))])
    dev = float(np.abs(patch.evaluate(uv) - spline.evaluate(uv)).max()) / _scale(spline)
    return Patch(patch.u_range, patch.v_range, patch.degree, ku, kv, c, level, dev)


def to_bspline_patches(spline: Any, grid_level: int = 0, check_points: int = 200,
                       max_deviation: float = 1e-10, seed: int = 0) -> list[Patch]:
    """The THB map as tensor B-spline patches that reproduce it to round-off (see the module docstring).

    Args:
        spline: a :class:`thbcad.THBSpline`.
        grid_level: level of the grid whose cells are labelled and merged (0: the base cells; a finer grid can
            give fewer control points on maps refined in small spots).
        check_points: random points per patch at which reproduction is checked.
        max_deviation: relative deviation above which :class:`ParameterizationError` is raised (a bug guard:
            the construction is exact, measured deviations are about 1e-15).

    Returns: patches covering [0, 1]^2 without overlap, in the THB parameters.
    """
    space = spline.space
    if grid_level < 0 or grid_level >= max(space.num_levels, 1) + 8:
        raise SpaceError(f"grid_level {grid_level} out of range: use 0..{space.num_levels - 1}")
    labels = _grid_labels(space, grid_level)
    bu, bv = space.hierarchy.u.breaks(grid_level), space.hierarchy.v.breaks(grid_level)
    rng = np.random.default_rng(seed)
    patches = []
    for i0, i1, j0, j1, lab in merge_rectangles(labels):
        patch = _fit_patch(spline, lab, (bu[i0], bu[i1]), (bv[j0], bv[j1]), check_points, rng)
        if not patch.deviation <= max_deviation:
            raise ParameterizationError(
                f"patch [{bu[i0]}, {bu[i1]}] x [{bv[j0]}, {bv[j1]}] at level {lab} deviates {patch.deviation:.3g} "
                "(relative) from the THB map; this is a bug in the export, please report it with the map")
        patches.append(patch)
    return patches


# ---------------------------------------------------------------------------------------------------------
# single patch fitted to a tolerance
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SingleFit:
    """A single patch approximating the map: ``deviation`` (max distance over a dense grid) and
    ``boundary_deviation`` (on the four sides), both absolute and in the map's units; ``relative`` divides by
    the map's size; ``exact`` says the fit used the finest level's knots everywhere (reproduction)."""

    patch: Patch
    deviation: float
    boundary_deviation: float
    relative: float
    tolerance: float
    level: int
    samples: int
    exact: bool


def _sample_axis(knots: np.ndarray, per_span: int, limit: int) -> np.ndarray:
    br = np.unique(knots)
    per = max(1, min(per_span, limit // max(br.size - 1, 1)))
    x = (br[:-1, None] + np.diff(br)[:, None] * (np.arange(per) / per)[None, :]).ravel()
    return np.append(x, br[-1])


def fit_single_patch(spline: Any, tol: float = 1e-6, max_samples: int = 600) -> SingleFit:
    """One tensor B-spline on [0, 1]^2 within ``tol`` (relative to the map's size) of the THB map.

    Least squares at Gauss points on the knots of level k = 0, 1, ... of the space (uniform when the base
    knots are), stopping at the first k whose deviation, sampled on a grid of up to ``max_samples`` points per
    direction through all finest-level knot lines, is below ``tol``; at the finest level the fit is exact.
    """
    space = spline.space
    p, q = space.degree
    scale = _scale(spline)
    top = space.num_levels - 1
    ku_top, kv_top = space.level_knots(top)
    su = _sample_axis(ku_top, p + 1, max_samples)
    sv = _sample_axis(kv_top, q + 1, max_samples)
    check = _grid(su, sv)
    target = spline.evaluate(check)
    sides = [np.column_stack([su, np.zeros_like(su)]), np.column_stack([su, np.ones_like(su)]),
             np.column_stack([np.zeros_like(sv), sv]), np.column_stack([np.ones_like(sv), sv])]
    side_uv = np.vstack(sides)
    side_target = spline.evaluate(side_uv)
    for level in range(top + 1):
        ku, kv = (clamped_knots(k, d, 0.0, 1.0) for k, d in zip(space.level_knots(level), (p, q)))
        # fit points: Gauss points of the fitting knots (full rank) and a capped sample through the finest knots
        fu = np.union1d(_gauss_points(ku, p + 1), _sample_axis(ku_top, p + 1, 2 * max_samples))
        fv = np.union1d(_gauss_points(kv, q + 1), _sample_axis(kv_top, q + 1, 2 * max_samples))
        values = spline.evaluate(_grid(fu, fv)).reshape(fu.size, fv.size, -1)
        c = _tensor_lstsq(collocation(ku, p, fu)[0], collocation(kv, q, fv)[0], values)
        patch = Patch((0.0, 1.0), (0.0, 1.0), (p, q), ku, kv, c, level)
        dev = float(np.linalg.norm(patch.evaluate(check) - target, axis=1).max())
        bdev = float(np.linalg.norm(patch.evaluate(side_uv) - side_target, axis=1).max())
        worst = max(dev, bdev)
        if worst <= tol * scale or level == top:
            patch = Patch(patch.u_range, patch.v_range, patch.degree, ku, kv, c, level, worst / scale)
            return SingleFit(patch, dev, bdev, worst / scale, tol, level, int(check.shape[0] + side_uv.shape[0]),
                             level == top)
    raise AssertionError("unreachable")  # pragma: no cover


# ---------------------------------------------------------------------------------------------------------
# boundary curves and the Coons patch (numpy)
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoundaryCurve:
    """A clamped B-spline curve c(t) = sum_i P_i N_i(t), t in [0, 1]: one side of the map, exactly.

    ``side``: 0 (v = 0, t = u), 1 (u = 1, t = v), 2 (v = 1, t = u), 3 (u = 0, t = v)."""

    side: int
    degree: int
    knots: np.ndarray
    control_points: np.ndarray
    level: int

    def evaluate(self, t: np.ndarray, nder: int = 0) -> np.ndarray:
        return collocation(self.knots, self.degree, np.asarray(t, dtype=float), nder)[nder] @ self.control_points


def _side_uv(side: int, t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if side in (0, 2):
        return np.column_stack([t, np.full(t.size, 0.0 if side == 0 else 1.0)])
    return np.column_stack([np.full(t.size, 1.0 if side == 1 else 0.0), t])


def boundary_curves(spline: Any) -> list[BoundaryCurve]:
    """The four sides of the map as B-spline curves, exact: side k is a spline over the knots of the finest
    representation level among the leaves on that side (the 1-D version of the argument in the module
    docstring); control points by least squares at Gauss points, checked at other points."""
    space = spline.space
    g, i, j, rep = space.hierarchy.leaves
    bounds = space.cell_bounds(space.leaf_cells())
    on = [bounds[:, 2] == 0.0, bounds[:, 1] == 1.0, bounds[:, 3] == 1.0, bounds[:, 0] == 0.0]
    out = []
    rng = np.random.default_rng(1)
    for side in range(4):
        level = int(rep[on[side]].max())
        axis = 0 if side in (0, 2) else 1
        d = space.degree[axis]
        knots = clamped_knots(space.level_knots(level)[axis], d, 0.0, 1.0)
        x = _gauss_points(knots, d + 1)
        a = collocation(knots, d, x)[0]
        c = np.linalg.lstsq(a, spline.evaluate(_side_uv(side, x)), rcond=None)[0]
        curve = BoundaryCurve(side, d, knots, c, level)
        t = np.concatenate([rng.uniform(0, 1, 100), [0.0, 1.0]])
        dev = float(np.abs(curve.evaluate(t) - spline.evaluate(_side_uv(side, t))).max()) / _scale(spline)
        if dev > 1e-10:
            raise ParameterizationError(f"boundary curve {side} deviates {dev:.3g} from the map; this is a bug")
        out.append(curve)
    return out


def coons_patch_numpy(curves: Sequence[BoundaryCurve], uv: np.ndarray) -> np.ndarray:
    """The bilinearly blended Coons patch of four boundary curves (Coons 1967; Farin, *Curves and Surfaces
    for CAGD*, section 22.2), an independent reference for OCC's construction."""
    uv = np.asarray(uv, dtype=float)
    u, v = uv[:, :1], uv[:, 1:]
    c0, c1, c2, c3 = (c.evaluate(uv[:, 0] if c.side in (0, 2) else uv[:, 1]) for c in curves)
    p00 = curves[0].evaluate(np.array([0.0]))
    p10 = curves[0].evaluate(np.array([1.0]))
    p01 = curves[2].evaluate(np.array([0.0]))
    p11 = curves[2].evaluate(np.array([1.0]))
    ruled = (1 - v) * c0 + v * c2 + (1 - u) * c3 + u * c1
    bilinear = (1 - u) * (1 - v) * p00 + u * (1 - v) * p10 + (1 - u) * v * p01 + u * v * p11
    return ruled - bilinear


# ---------------------------------------------------------------------------------------------------------
# frames
# ---------------------------------------------------------------------------------------------------------


def make_frame(frame: Any = None) -> Callable[[np.ndarray], np.ndarray]:
    """An affine map (n, 2) -> (n, 3) from: None (z = 0), an object with ``to_3d`` (e.g.
    :class:`thbcad.cad.faces.PlaneFrame`), a callable, or (origin, x_dir, y_dir). Non-affine maps are refused
    (mapping control points is exact only for affine maps)."""
    if frame is None:
        def f(xy):
            xy = np.asarray(xy, dtype=float)
            return np.column_stack([xy[:, 0], xy[:, 1], np.zeros(xy.shape[0])])
        return f
    if hasattr(frame, "to_3d"):
        fn = frame.to_3d
    elif callable(frame):
        fn = frame
    else:
        try:
            origin, xd, yd = (np.asarray(a, dtype=float).reshape(3) for a in frame)
        except (TypeError, ValueError) as exc:
            raise ThbcadError("frame must be None, a PlaneFrame, a callable xy -> xyz or (origin, x_dir, y_dir) "
                              "with 3-vectors") from exc

        def fn(xy):
            xy = np.asarray(xy, dtype=float)
            return origin + xy[:, :1] * xd + xy[:, 1:2] * yd

    def wrapped(xy):
        return np.asarray(fn(np.asarray(xy, dtype=float).reshape(-1, 2)), dtype=float).reshape(-1, 3)

    probe = np.random.default_rng(7).normal(size=(6, 2))
    base = wrapped(np.zeros((1, 2)))
    lin = wrapped(np.eye(2)) - base
    expect = base + probe @ lin
    got = wrapped(probe)
    if not np.allclose(got, expect, rtol=1e-9, atol=1e-9 * max(1.0, float(np.abs(got).max()))):
        raise ThbcadError("frame.to_3d is not affine: exact export needs an affine placement (origin + x e1 + y e2)")
    return wrapped


# ---------------------------------------------------------------------------------------------------------
# OCP
# ---------------------------------------------------------------------------------------------------------


def _occ_arrays() -> tuple[Any, Any, Any, Any]:
    """(Array1 of gp_Pnt, Array2 of gp_Pnt, Array1 of real, Array1 of int): OCP 7.x names them TColgp_/TColStd_,
    OCP 8 moved them to ``OCP.collections``."""
    try:
        from OCP.TColgp import TColgp_Array1OfPnt, TColgp_Array2OfPnt
        from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal

        return TColgp_Array1OfPnt, TColgp_Array2OfPnt, TColStd_Array1OfReal, TColStd_Array1OfInteger
    except ImportError:
        from OCP.collections import Array1_double, Array1_gp_Pnt, Array1_int, Array2_gp_Pnt

        return Array1_gp_Pnt, Array2_gp_Pnt, Array1_double, Array1_int


def _knot_arrays(knots: np.ndarray) -> tuple[Any, Any]:
    """OCC arrays (distinct knots, multiplicities), 1-based."""
    _, _, real1, int1 = _occ_arrays()
    vals, mult = Patch.distinct(knots)
    k, m = real1(1, vals.size), int1(1, vals.size)
    for n, (x, r) in enumerate(zip(vals, mult)):
        k.SetValue(n + 1, float(x))
        m.SetValue(n + 1, int(r))
    return k, m


def patch_to_surface(patch: Patch) -> Any:
    """An OCC ``Geom_BSplineSurface`` with the patch's degrees, knots, multiplicities and (3-D) poles."""
    from OCP.Geom import Geom_BSplineSurface
    from OCP.gp import gp_Pnt

    _, array2_pnt, _, _ = _occ_arrays()
    c = patch.control_points
    if c.shape[2] == 2:
        c = np.concatenate([c, np.zeros(c.shape[:2] + (1,))], axis=2)
    nu, nv, _ = c.shape
    poles = array2_pnt(1, nu, 1, nv)
    for a in range(nu):
        for b in range(nv):
            poles.SetValue(a + 1, b + 1, gp_Pnt(*map(float, c[a, b])))

    uk, um = _knot_arrays(patch.knots_u)
    vk, vm = _knot_arrays(patch.knots_v)
    return Geom_BSplineSurface(poles, uk, vk, um, vm, int(patch.degree[0]), int(patch.degree[1]))


def surface_to_patch(surface: Any) -> Patch:
    """A non-rational OCC B-spline surface (``Geom_BSplineSurface`` or a ``Geom_Surface`` handle of one) as a
    numpy :class:`Patch` with 3-D control points (for vectorised evaluation and checks)."""
    from OCP.Geom import Geom_BSplineSurface

    s = surface if isinstance(surface, Geom_BSplineSurface) else Geom_BSplineSurface.DownCast(surface)
    if s is None:
        raise ThbcadError(f"surface is a {type(surface).__name__}, not a B-spline surface")
    if s.IsURational() or s.IsVRational():
        raise ThbcadError("rational surfaces are not supported here")

    def knots(n, get_k, get_m):
        return np.repeat([get_k(i) for i in range(1, n + 1)], [get_m(i) for i in range(1, n + 1)])

    ku = knots(s.NbUKnots(), s.UKnot, s.UMultiplicity)
    kv = knots(s.NbVKnots(), s.VKnot, s.VMultiplicity)
    nu, nv = s.NbUPoles(), s.NbVPoles()
    c = np.array([[[s.Pole(a, b).X(), s.Pole(a, b).Y(), s.Pole(a, b).Z()] for b in range(1, nv + 1)]
                  for a in range(1, nu + 1)])
    return Patch((float(ku[0]), float(ku[-1])), (float(kv[0]), float(kv[-1])), (s.UDegree(), s.VDegree()),
                 ku, kv, c)


def to_faces(spline: Any, frame: Any = None, single_patch: bool = False, tol: float = 1e-6,
             grid_level: int = 0) -> list:
    """build123d Faces of the exact patches (or of one fitted patch, ``single_patch=True``), placed by
    ``frame`` (see :func:`make_frame`)."""
    from build123d import Face
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace

    to3 = make_frame(frame)
    patches = [fit_single_patch(spline, tol).patch] if single_patch else to_bspline_patches(spline, grid_level)
    faces = []
    for patch in patches:
        maker = BRepBuilderAPI_MakeFace(patch_to_surface(patch.mapped(to3)), 1e-6)
        if not maker.IsDone():
            raise ParameterizationError("OCC could not make a face from a B-spline patch")
        faces.append(Face(maker.Face()))
    return faces


def to_shell(spline: Any, frame: Any = None, single_patch: bool = False, tol: float = 1e-6,
             grid_level: int = 0, sewing_tolerance: float | None = None) -> Any:
    """The patch faces sewn into one build123d Shell (``BRepBuilderAPI_Sewing``, tolerance 1e-7 of the map's
    size by default)."""
    from build123d import Shell
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Sewing
    from OCP.TopAbs import TopAbs_SHELL
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    faces = to_faces(spline, frame, single_patch, tol, grid_level)
    if len(faces) == 1:
        return Shell(faces)
    tol_s = sewing_tolerance if sewing_tolerance is not None else 1e-7 * _scale(spline)
    sew = BRepBuilderAPI_Sewing(tol_s)
    for f in faces:
        sew.Add(f.wrapped)
    sew.Perform()
    shape = sew.SewedShape()
    exp = TopExp_Explorer(shape, TopAbs_SHELL)
    to_shell_cast = getattr(TopoDS, "Shell_s", None) or TopoDS.Shell  # OCP 7.x / OCP 8
    shells = []
    while exp.More():
        shells.append(to_shell_cast(exp.Current()))
        exp.Next()
    if len(shells) != 1:
        raise ParameterizationError(f"sewing the {len(faces)} patches gave {len(shells)} shells, not one")
    return Shell(shells[0])


def to_step(spline: Any, path: str | os.PathLike, frame: Any = None, single_patch: bool = False,
            tol: float = 1e-6, grid_level: int = 0) -> str:
    """Write the sewn shell (exact patches, or one fitted patch) to a STEP file atomically; returns the path."""
    from build123d import export_step

    from ..io.atomic import atomic_path

    shell = to_shell(spline, frame, single_patch, tol, grid_level)
    with atomic_path(path) as tmp:
        if not export_step(shell, tmp):
            raise ThbcadError(f"STEP export to {path} failed")
    return os.fspath(path)


def _curve_to_occ(curve: BoundaryCurve, to3: Callable, reverse: bool = False) -> Any:
    from OCP.Geom import Geom_BSplineCurve
    from OCP.gp import gp_Pnt

    array1_pnt = _occ_arrays()[0]
    pts = to3(curve.control_points)
    knots = curve.knots
    if reverse:
        pts, knots = pts[::-1], 1.0 - knots[::-1]
    poles = array1_pnt(1, pts.shape[0])
    for n, pnt in enumerate(pts):
        poles.SetValue(n + 1, gp_Pnt(*map(float, pnt)))
    k, m = _knot_arrays(knots)
    return Geom_BSplineCurve(poles, k, m, int(curve.degree))


def coons_surface(spline: Any, frame: Any = None) -> Any:
    """OCC's Coons patch (``GeomFill_BSplineCurves`` with ``GeomFill_CoonsStyle``) from the map's four exact
    boundary curves, given as a closed loop (sides 0, 1, then 2 and 3 reversed); a ``Geom_BSplineSurface``."""
    from OCP.GeomFill import GeomFill_BSplineCurves, GeomFill_CoonsStyle

    to3 = make_frame(frame)
    c = boundary_curves(spline)
    occ = [_curve_to_occ(c[0], to3), _curve_to_occ(c[1], to3), _curve_to_occ(c[2], to3, True),
           _curve_to_occ(c[3], to3, True)]
    fill = GeomFill_BSplineCurves(occ[0], occ[1], occ[2], occ[3], GeomFill_CoonsStyle)
    return fill.Surface()


def _sj(su: np.ndarray, sv: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    det = np.cross(su, sv) @ normal if su.shape[1] == 3 else su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
    norm = np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1)
    sj = np.zeros_like(det)
    np.divide(det, norm, out=sj, where=norm > 0)
    return det, sj


def coons_patch_quality(spline: Any, samples: int = 101) -> dict:
    """Quality of OCC's Coons patch beside the THB map's, on the same uniform samples x samples grid.

    The scaled Jacobian det J / (|S_u| |S_v|) is taken with the orientation of each surface's own boundary
    loop (the sign of its mean det J), so a regular patch has positive values whichever way OCC orients it.
    Returns min and mean scaled Jacobian and min det J of both, their fraction of non-positive samples (the
    minimum is often at a corner, where both surfaces have the boundary curves' tangents and so the same value;
    the mean tells them apart), the Coons patch's
    deviation from the map's boundary (relative), its pole grid shape, and the deviation of OCC's patch from
    the bilinearly blended Coons patch of the same curves (relative).
    """
    surf = coons_surface(spline)  # in the z = 0 plane: 2-D quality is frame independent
    occ_patch = surface_to_patch(surf)
    t = np.linspace(0.0, 1.0, samples)
    uv = _grid(t, t)
    (u0, u1), (v0, v1) = occ_patch.u_range, occ_patch.v_range
    ouv = np.column_stack([u0 + (u1 - u0) * uv[:, 0], v0 + (v1 - v0) * uv[:, 1]])
    s, su, sv = occ_patch.derivatives(ouv, ((0, 0), (1, 0), (0, 1)))
    # cross-check the numpy evaluation against OCC's own D1 at a few points
    from OCP.gp import gp_Pnt, gp_Vec

    for k in np.linspace(0, uv.shape[0] - 1, 5).astype(int):
        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        surf.D1(float(ouv[k, 0]), float(ouv[k, 1]), p, du, dv)
        if not np.allclose([du.X(), du.Y(), dv.X(), dv.Y()], [*su[k, :2], *sv[k, :2]], rtol=1e-8,
                           atol=1e-8 * _scale(spline)):
            raise ThbcadError("numpy evaluation of OCC's Coons surface disagrees with OCC's D1")
    z = np.array([0.0, 0.0, 1.0])
    det_c, sj_c = _sj(su, sv, z)
    sign_c = 1.0 if det_c.mean() >= 0 else -1.0
    su_t, sv_t = (x for x in spline.derivatives(uv, ((1, 0), (0, 1))))
    det_t, sj_t = _sj(su_t, sv_t, z)
    sign_t = 1.0 if det_t.mean() >= 0 else -1.0
    scale = _scale(spline)
    # boundary of the Coons patch against the map: find the surface's image of the square's boundary
    bt = np.linspace(0.0, 1.0, 401)
    target = np.vstack([spline.evaluate(_side_uv(k, bt)) for k in range(4)])
    got = np.vstack([occ_patch.evaluate(np.column_stack([u0 + (u1 - u0) * x[:, 0], v0 + (v1 - v0) * x[:, 1]]))
                     for x in (_side_uv(k, bt) for k in range(4))])[:, :2]
    from scipy.spatial import cKDTree

    bdev = float(cKDTree(target).query(got)[0].max()) / scale
    ref = coons_patch_numpy(boundary_curves(spline), uv)
    ref_dev = float(cKDTree(ref).query(s[:, :2])[0].max()) / scale
    return {
        "coons_min_scaled_jacobian": float((sign_c * sj_c).min()),
        "coons_mean_scaled_jacobian": float((sign_c * sj_c).mean()),
        "coons_min_det_j": float((sign_c * det_c).min()),
        "coons_nonpositive_fraction": float(np.mean(sign_c * det_c <= 0)),
        "thb_min_scaled_jacobian": float((sign_t * sj_t).min()),
        "thb_mean_scaled_jacobian": float((sign_t * sj_t).mean()),
        "thb_min_det_j": float((sign_t * det_t).min()),
        "thb_nonpositive_fraction": float(np.mean(sign_t * det_t <= 0)),
        "coons_boundary_deviation": bdev,
        "coons_vs_bilinear_coons": ref_dev,
        "coons_poles": [int(x) for x in occ_patch.shape],
        "samples": int(uv.shape[0]),
    }
