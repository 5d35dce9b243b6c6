"""THB maps out as tensor-product B-spline patches (numpy): exact, by rectangles of equal level.

On a leaf cell every THB function is one polynomial; a THB function of
level m has its support in Omega^m, so on a rectangle R of [0, 1]^2 whose leaf cells all have representation
level <= l only functions of level <= l are non-zero there. The THB space is spanned by the hierarchical
B-splines (Giannelli, Juttler & Speleers, CAGD 29, 2012, Theorem 9), so on R the map is a tensor-product
B-spline over the level-l knots restricted to R (clamped at the sides of R). :func:`to_bspline_patches`

1. labels a grid of cells (level 0 by default) with the finest representation level of the leaves inside,
2. merges cells of equal label into maximal rectangles (greedy: widest run along u, then as many rows as fit),
3. cuts the rectangles at the C0 knot lines of the map (interior knots of multiplicity >= the degree, e.g. the
   kink lines of :mod:`thbcad.methods.linear`), so that every patch is smooth inside: CAD kernels integrate a
   surface across a C0 knot poorly (OCC's default area of such a face can be off by 0.3 %),
4. on each rectangle computes the B-spline control points by least squares at p + 1 Gauss points per knot span
   in u and q + 1 in v (the tensor collocation matrices have full column rank by Schoenberg-Whitney, so the
   least-squares solution reproduces the map up to round-off), and checks the reproduction at other points.

Patches keep the THB parameters: the patch on [u0, u1] x [v0, v1] is evaluated at the same (u, v) as the THB
map, and so is the OCC surface made from it.

Also here: a single patch fitted to the map to a tolerance (:func:`fit_single_patch`), the exact boundary
curves (:func:`boundary_curves`) and the bilinear Coons patch of them (:func:`coons_patch_numpy`).
:mod:`thbcad.cad.surfaces` turns the patches into OCC surfaces, faces and STEP files.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ParameterizationError, SpaceError
from ..geometry.square import edge_points, grid
from ..splines.bspline import basis_derivatives
from ..tolerances import EXACT_RTOL, FIT_RTOL, TINY

__all__ = [
    "Patch",
    "BoundaryCurve",
    "SingleFit",
    "to_bspline_patches",
    "fit_single_patch",
    "boundary_curves",
    "coons_patch_numpy",
    "clamped_knots",
    "collocation",
    "coefficient_scale",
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


def _tensor_lstsq(au: np.ndarray, av: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Control points C (nu, nv, d) minimising ||A_u C A_v^T - F|| for grid values F (mu, mv, d)."""
    mu, mv, d = values.shape
    x = np.linalg.lstsq(au, values.reshape(mu, mv * d), rcond=None)[0]  # (nu, mv*d)
    x = x.reshape(-1, mv, d).transpose(1, 0, 2).reshape(mv, -1)  # (mv, nu*d)
    y = np.linalg.lstsq(av, x, rcond=None)[0]  # (nv, nu*d)
    return y.reshape(av.shape[1], au.shape[1], d).transpose(1, 0, 2)


def coefficient_scale(spline: Any) -> float:
    """The size of a map's coefficients (largest extent or magnitude): the unit of the patches' reproduction
    checks."""
    c = np.asarray(spline.coefficients, dtype=float)
    return float(max(np.ptp(c, axis=0).max(), np.abs(c).max(), TINY))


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


def _c0_cuts(knots: np.ndarray, degree: int, breaks: np.ndarray) -> np.ndarray:
    """Indices into ``breaks`` of the interior knots of multiplicity >= ``degree`` (the map is C0 there)."""
    values, mult = np.unique(knots, return_counts=True)
    c0 = values[1:-1][mult[1:-1] >= degree]
    return np.flatnonzero(np.isin(breaks, c0))


def _pieces(i0: int, i1: int, cuts: np.ndarray) -> list[tuple[int, int]]:
    """[i0, i1) cut at the ``cuts`` strictly inside it, as consecutive (start, end) pairs."""
    ends = [i0, *(int(c) for c in cuts if i0 < c < i1), i1]
    return list(zip(ends[:-1], ends[1:]))


def _fit_patch(spline: Any, level: int, u_range, v_range, check: int, rng: np.random.Generator) -> Patch:
    space = spline.space
    p, q = space.degree
    ku_l, kv_l = space.level_knots(level)
    ku = clamped_knots(ku_l, p, *u_range)
    kv = clamped_knots(kv_l, q, *v_range)
    xu, xv = _gauss_points(ku, p + 1), _gauss_points(kv, q + 1)
    values = spline.evaluate(grid(xu, xv)).reshape(xu.size, xv.size, -1)
    c = _tensor_lstsq(collocation(ku, p, xu)[0], collocation(kv, q, xv)[0], values)
    patch = Patch((float(u_range[0]), float(u_range[1])), (float(v_range[0]), float(v_range[1])), (p, q),
                  ku, kv, c, level)
    # check at random points and the rectangle's corners (not the fitting points)
    uv = np.column_stack([rng.uniform(*u_range, check), rng.uniform(*v_range, check)])
    uv = np.vstack([uv, grid(np.array(u_range), np.array(v_range))])
    dev = float(np.abs(patch.evaluate(uv) - spline.evaluate(uv)).max()) / coefficient_scale(spline)
    return Patch(patch.u_range, patch.v_range, patch.degree, ku, kv, c, level, dev)


def to_bspline_patches(spline: Any, grid_level: int = 0, check_points: int = 200,
                       max_deviation: float = EXACT_RTOL, seed: int = 0) -> list[Patch]:
    """The THB map as tensor B-spline patches that reproduce it to round-off (see the module docstring).

    Args:
        spline: a :class:`thbcad.THBSpline`.
        grid_level: level of the grid whose cells are labelled and merged (0: the base cells; a finer grid can
            give fewer control points on maps refined in small spots).
        check_points: random points per patch at which reproduction is checked.
        max_deviation: relative deviation above which :class:`ParameterizationError` is raised (a bug guard:
            the construction is exact, so only the round-off of evaluating both maps remains; default
            :data:`thbcad.tolerances.EXACT_RTOL`).

    Returns: patches covering [0, 1]^2 without overlap, in the THB parameters, none across a C0 knot line.
    """
    space = spline.space
    if grid_level < 0 or grid_level >= max(space.num_levels, 1) + 8:
        raise SpaceError(f"grid_level {grid_level} out of range: use 0..{space.num_levels - 1}")
    labels = _grid_labels(space, grid_level)
    bu, bv = space.hierarchy.u.breaks(grid_level), space.hierarchy.v.breaks(grid_level)
    (p, q), (ku, kv) = space.degree, space.knots
    cuts_u, cuts_v = _c0_cuts(ku, p, bu), _c0_cuts(kv, q, bv)
    rng = np.random.default_rng(seed)
    patches = []
    for r0, r1, s0, s1, lab in merge_rectangles(labels):
        for (i0, i1), (j0, j1) in ((a, b) for a in _pieces(r0, r1, cuts_u) for b in _pieces(s0, s1, cuts_v)):
            patch = _fit_patch(spline, lab, (bu[i0], bu[i1]), (bv[j0], bv[j1]), check_points, rng)
            if not patch.deviation <= max_deviation:
                raise ParameterizationError(
                    f"patch [{bu[i0]}, {bu[i1]}] x [{bv[j0]}, {bv[j1]}] at level {lab} deviates "
                    f"{patch.deviation:.3g} (relative) from the THB map; this is a bug in the export, please "
                    "report it with the map")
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


def fit_single_patch(spline: Any, tol: float = FIT_RTOL, max_samples: int = 600) -> SingleFit:
    """One tensor B-spline on [0, 1]^2 within ``tol`` (relative to the map's size) of the THB map.

    Least squares at Gauss points on the knots of level k = 0, 1, ... of the space (uniform when the base
    knots are), stopping at the first k whose deviation, sampled on a grid of up to ``max_samples`` points per
    direction through all finest-level knot lines, is below ``tol``; at the finest level the fit is exact.
    """
    space = spline.space
    p, q = space.degree
    scale = coefficient_scale(spline)
    top = space.num_levels - 1
    ku_top, kv_top = space.level_knots(top)
    su = _sample_axis(ku_top, p + 1, max_samples)
    sv = _sample_axis(kv_top, q + 1, max_samples)
    check = grid(su, sv)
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
        values = spline.evaluate(grid(fu, fv)).reshape(fu.size, fv.size, -1)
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
        c = np.linalg.lstsq(a, spline.evaluate(edge_points(side, x)), rcond=None)[0]
        curve = BoundaryCurve(side, d, knots, c, level)
        t = np.concatenate([rng.uniform(0, 1, 100), [0.0, 1.0]])
        dev = float(np.abs(curve.evaluate(t) - spline.evaluate(edge_points(side, t))).max()) / coefficient_scale(spline)
        if dev > EXACT_RTOL:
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
