"""The quality report of a bilinear map in closed form: the patches of a split face whose sides are four segments.

Most patches of a split face are convex quadrilaterals whose map is bilinear
(:mod:`thbcad.methods.quadrilateral`): x(u, v) = c0 + a u + b v + t u v with a = c1 - c0, b = c3 - c0,
t = c2 - c3 - c1 + c0, so x_u = a + t v, x_v = b + t u and x_uu = x_vv = 0. Every figure of
:func:`thbcad.quality.assess` then has a closed form, exact where the general route bounds or samples:

* det J = a x b + u (a x t) + v (t x b) (the term uv (t x t) vanishes) is affine in u and in v, so its minimum
  over any box is at one of the box's corners: the certificate is the four corner values.
* The scaled Jacobian det J / (|x_u| |x_v|) has its minimum at a corner of the square too: at fixed v it is
  (affine in u, positive) / (|b + t u| times a constant), and a positive affine function over a positive convex
  one is quasi-concave (its superlevel sets {affine - c |b + t u| >= 0} are intervals), so the minimum over u is
  at u = 0 or 1; the same in v at those u. At corner k it is the sine of the quadrilateral's angle there.
* The image of side k is the segment between two corners; the input side runs from one to the other with its
  points in order along it (:func:`thbcad.methods.quadrilateral.convex_quadrilateral`), so the Hausdorff
  distance between them is the largest distance of the side's vertices from the segment (each vertex is that
  far from the segment, every point between two vertices no farther than the farther of the two, and every
  point of the segment has a point of the side at the same position along it, no farther across).

The map assessed is the stored spline, whose coefficients are the bilinear map at the Greville points only up
to their rounding: with e the largest difference between the coefficients and the bilinear map of its corner
coefficients there (computed, plus a bound of that computation's own rounding), the spline differs from the
bilinear map by at most e (partition of unity) and its derivatives by at most e 2p / h_u and e 2q / h_v (the sum
of |B_i'| of degree-p B-splines on knot spans of at least h is at most 2p / h). Every bound below subtracts or
adds these, and a bound of the rounding of its own formulas (a few units of round-off, stated where used).

Where the closed-form certificate does not pass its threshold (the general route's: ``rtol`` times the largest
|x_u| |x_v|) or the map is not of this kind, :func:`assess_bilinear` returns None and the caller assesses the map
by the general route.

:func:`assess_bilinear_many` computes the reports of many patches at once (one numpy call per figure over all
of them, :class:`thbcad.boundary.batch.BoundaryBatch`): a split face has thousands of such patches, and one call
per patch and figure costs more than the arithmetic. :func:`assess_bilinear` is the batch of one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .boundary.batch import BoundaryBatch, box_diagonals
from .caching import KeyedCache
from .geometry.local import power_of_two_scale
from .geometry.square import CORNERS, bilinear_points, bilinear_weights, side_points
from .quality import Certificate, QualityReport, SampleStatistics, _default_order, _leaf_cells
from .splines.quadrature import gauss_legendre
from .quality_boundary import BoundaryDistance
from .quality_scaled import ScaledJacobianBound
from .tolerances import CERTIFICATE_RTOL

__all__ = ["assess_bilinear", "assess_bilinear_many"]

EPS = float(np.finfo(float).eps)
#: The middle of every side of the square (where the report places each side's bound).
SIDE_MIDPOINTS = side_points(np.arange(4), np.full(4, 0.5))
SIDE_MIDPOINTS.setflags(write=False)
#: Bound (units of round-off times the largest corner's size) of the rounding of the bilinear formula at a point
#: of the square: four weights of at most three roundings each, four products and three sums.
FORMULA_ULPS = 16.0
#: The certificate's empty fields (no uncertified cell, no witness of a fold), shared by the reports.
_NO_CELLS, _NO_BOXES, _NO_FLAGS = np.zeros((0, 3), dtype=np.int64), np.zeros((0, 4)), np.zeros(0, dtype=bool)
_NO_POINTS, _NO_VALUES = np.zeros((0, 2)), np.zeros(0)
for _empty in (_NO_CELLS, _NO_BOXES, _NO_FLAGS, _NO_POINTS, _NO_VALUES):
    _empty.setflags(write=False)
#: Patches assessed together (bounds the memory of the per-patch arrays: the breakpoint grids, the points).
CHUNK = 256


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class _SpaceConstants:
    """What the closed form needs of a single-level space, computed once per space (the bilinear patches of a
    split face share one): the Greville points, the functions at the square's corners (None when a corner has
    none, or when the leaf cells are no full tensor grid), 2p / h_u and 2q / h_v (h the smallest knot span), the
    leaf cells, the breakpoints in u and v with every cell's first breakpoint in each, and the general route's
    Gauss rule on those cells as the tensor product of its nodes and weights in u and in v."""

    greville: np.ndarray
    corner_functions: list[int] | None
    derivative_factors: tuple[float, float]
    cells: np.ndarray
    breaks: tuple[np.ndarray, np.ndarray]
    cell_start: tuple[np.ndarray, np.ndarray]
    gauss: tuple[np.ndarray, np.ndarray]
    weights: tuple[np.ndarray, np.ndarray]


#: Spaces whose constants are kept (by signature; in use order, the oldest dropped first).
CACHE_SIZE = 16
_cache = KeyedCache(CACHE_SIZE)


def _space_constants(space: Any, order: tuple[int, int] | None) -> _SpaceConstants:
    return _cache.get((space.signature, order), lambda: _constants_of(space, order))


def _constants_of(space: Any, order: tuple[int, int] | None) -> _SpaceConstants:
    g = space.greville()
    ids = [np.flatnonzero(np.all(g == c, axis=1)) for c in CORNERS]
    spans = [float(np.diff(np.unique(k)).min()) for k in space.level_knots(0)]
    cells, box = _leaf_cells(space)
    order = _default_order(space.degree) if order is None else order
    breaks, starts, nodes, weights = [], [], [], []
    for axis in range(2):
        ends = box[:, 2 * axis:2 * axis + 2]
        intervals = np.unique(ends, axis=0)
        x, w = gauss_legendre(int(order[axis]))
        length = (intervals[:, 1] - intervals[:, 0])[:, None]
        nodes.append((intervals[:, :1] + length * (x + 1) / 2).ravel())
        weights.append((length * w / 2).ravel())
        breaks.append(np.unique(ends))
        starts.append(np.searchsorted(breaks[-1], ends[:, 0]))
    grid = len(np.unique(box[:, :2], axis=0)) * len(np.unique(box[:, 2:], axis=0)) == cells.shape[0]
    corners = None if not grid or any(i.size != 1 for i in ids) else [int(i[0]) for i in ids]
    return _SpaceConstants(g, corners, (2 * space.degree[0] / spans[0], 2 * space.degree[1] / spans[1]), cells,
                           tuple(breaks), tuple(starts), tuple(nodes), tuple(weights))


def _derivatives_at(u: np.ndarray, v: np.ndarray, xu: np.ndarray, xv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x_u at the nodes ``v`` (b, m_v, 2) and x_v at the nodes ``u`` (b, m_u, 2) of every patch, from the corner
    derivatives ``xu``, ``xv`` (b, 4, 2): a bilinear map's x_u = (1 - v) x_u(0, 0) + v x_u(0, 1) depends on v only
    and x_v = (1 - u) x_v(0, 0) + u x_v(1, 0) on u only."""
    return ((1 - v)[None, :, None] * xu[:, None, 0] + v[None, :, None] * xu[:, None, 3],
            (1 - u)[None, :, None] * xv[:, None, 0] + u[None, :, None] * xv[:, None, 1])


def _scaled_jacobians_at(u: np.ndarray, v: np.ndarray, xu: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """det J / (|x_u| |x_v|) of every patch at the tensor points (u_i, v_j): (b, m_u, m_v), the products on the
    grid outer products of :func:`_derivatives_at`'s values; 0 where |x_u| |x_v| = 0 (as
    :func:`thbcad.quality._scaled_jacobian`)."""
    su, sv = _derivatives_at(u, v, xu, xv)
    sx, sy = su[:, None, :, 0], su[:, None, :, 1]  # x_u at (i, j): the same for every i
    vx, vy = sv[:, :, None, 0], sv[:, :, None, 1]  # x_v at (i, j): the same for every j
    det, den = sx * vy - sy * vx, (vx * vx + vy * vy) * (sx * sx + sy * sy)
    out = np.zeros_like(det)
    np.divide(det, np.sqrt(den), out=out, where=den > 0)
    return out


def assess_bilinear(spline: Any, boundary: Any, rtol: float = CERTIFICATE_RTOL,
                    order: tuple[int, int] | None = None) -> QualityReport | None:
    """The :class:`~thbcad.quality.QualityReport` of a bilinear ``spline`` (a single-level THB map equal to the
    bilinear map of its corner coefficients, up to rounding) against its four-sided polyline ``boundary``, in
    closed form (the module docstring), or None when the map is not of that kind or its certificate does not
    pass: then :func:`thbcad.quality.assess` is the answer.

    The figures are those of :func:`thbcad.quality.assess` with its defaults: the fit residual at the boundary's
    samples, the geometric (Hausdorff) boundary error, the certificate (det J > rtol max |x_u| |x_v| after the
    rounding bounds), the certified minimum scaled Jacobian (the smallest corner sine less the rounding's share)
    per leaf cell, the extremes of det J (at the corners), and the area-weighted figures by the same Gauss rule
    on the same leaf cells (default ``order``: 2p + 2 nodes per direction).
    """
    return assess_bilinear_many([spline], [boundary], rtol, order)[0]


def assess_bilinear_many(splines: Sequence[Any], boundaries: Sequence[Any], rtol: float = CERTIFICATE_RTOL,
                         order: tuple[int, int] | None = None) -> list[QualityReport | None]:
    """:func:`assess_bilinear` of every ``splines[i]`` against ``boundaries[i]``, computed together per space
    (in chunks of :data:`CHUNK` patches)."""
    out: list[QualityReport | None] = [None] * len(splines)
    by_space: dict[int, list[int]] = {}
    for i, (spline, boundary) in enumerate(zip(splines, boundaries)):
        c = spline.coefficients
        if spline.space.num_levels == 1 and c.ndim == 2 and c.shape[1] == 2 and boundary.curves is None:
            by_space.setdefault(id(spline.space), []).append(i)
    for members in by_space.values():
        known = _space_constants(splines[members[0]].space, order)
        if known.corner_functions is None:
            continue
        for k in range(0, len(members), CHUNK):
            chunk = members[k:k + CHUNK]
            reports = _assess_chunk([splines[i].coefficients for i in chunk], [boundaries[i] for i in chunk],
                                    known, rtol)
            for i, report in zip(chunk, reports):
                out[i] = report
    return out


def _assess_chunk(coefficients: list[np.ndarray], boundaries: list[Any], known: _SpaceConstants,
                  rtol: float) -> list[QualityReport | None]:
    """The closed-form reports of patches of one space (the module docstring; every array has the patches
    first)."""
    batch = BoundaryBatch.of(boundaries)
    owner = batch.owner
    # the working coordinates of every boundary (thbcad.geometry.local.LocalCoordinates.of, per patch)
    lo, hi = batch.boxes()
    centre, scale = (lo + hi) / 2.0, power_of_two_scale(np.hypot(*(hi - lo).T))
    coef = (np.stack(coefficients) - centre[:, None]) / scale[:, None, None]
    points = (batch.points - centre[owner]) / scale[owner, None]
    q = coef[:, known.corner_functions]
    size = np.abs(q).max(axis=(1, 2))
    e = np.abs(coef - bilinear_points(q, known.greville)).max(axis=(1, 2)) + 2 * FORMULA_ULPS * EPS * size
    eta_u, eta_v = e * known.derivative_factors[0], e * known.derivative_factors[1]

    # x_u and x_v at the corners (0,0), (1,0), (1,1), (0,1); det J and its rounding there
    xu = q[:, [1, 1, 2, 2]] - q[:, [0, 0, 3, 3]]
    xv = q[:, [3, 2, 2, 3]] - q[:, [0, 1, 1, 0]]
    nu, nv = np.hypot(xu[..., 0], xu[..., 1]), np.hypot(xv[..., 0], xv[..., 1])
    det = _cross(xu, xv)
    mu, mv = nu.max(axis=1), nv.max(axis=1)  # the largest |x_u|, |x_v| (norms of affine maps: at the ends)
    det_low = (det - 8 * EPS * nu * nv).min(axis=1) - (eta_u * mv + mu * eta_v + eta_u * eta_v)
    tau = rtol * mu * mv
    passed = det_low > tau
    det_low = np.where(passed, det_low, 1.0)  # the patches that do not pass get None below

    # the scaled Jacobian: exact minimum at the corners (at leaf-cell corners on every cell), less the share
    # of the coefficients' offset e (rho: the derivatives' offsets over the smallest |x_u|, |x_v|, which are at
    # least det J / max |x_v| and det J / max |x_u|) and of rounding: x_u, x_v at a point carry 3 round-offs of
    # max |x_u|, max |x_v|, which is at most mu mv / det_low times their size; 16 round-offs of that, relative
    rho_u, rho_v = (eta_u * mv / det_low)[:, None], (eta_v * mu / det_low)[:, None]
    rounding = (16 * EPS * mu * mv / det_low)[:, None]
    corner_sj = det / (nu * nv)
    (bu, bv), (iu, iv) = known.breaks, known.cell_start
    at_breaks = _scaled_jacobians_at(bu, bv, xu, xv)
    cell_sj = np.minimum.reduce([at_breaks[:, iu + a, iv + c] for a in (0, 1) for c in (0, 1)])
    cell_bounds = (cell_sj - rounding - rho_u - rho_v - rho_u * rho_v) / ((1 + rho_u) * (1 + rho_v))
    sampled_sj = corner_sj.min(axis=1)

    # area-weighted figures: the general route's Gauss rule on the tensor grid of its nodes (u_i, v_j), whose
    # sums separate, as x_u = a_j depends on v only and x_v = c_i on u only (thbcad.quality.functionals):
    # Q_o = sum w_i w_j (a_j . c_i)^2 and Q_s = sum w_i w_j (^a_j . ^c_i)^4 (unit vectors; |x_u|, |x_v| > 0 on a
    # convex quadrilateral) separate (:func:`_separated_power_sum`); mean SJ = sum w_i w_j (^a_j x ^c_i) /
    # sum w_i w_j; Q_e = 0 as x_uu = x_vv = 0
    (gu, gv), (wu, wv) = known.gauss, known.weights
    a, c = _derivatives_at(gu, gv, xu, xv)  # (b, m_v, 2), (b, m_u, 2)
    orthogonality = _separated_power_sum(wv, a, wu, c, 2)
    a_hat = a / np.hypot(a[..., 0], a[..., 1])[..., None]
    c_hat = c / np.hypot(c[..., 0], c[..., 1])[..., None]
    skewness = _separated_power_sum(wv, a_hat, wu, c_hat, 4)
    a_mean, c_mean = np.einsum("j,bjp->bp", wv, a_hat), np.einsum("i,bip->bp", wu, c_hat)
    mean_sj = _cross(a_mean, c_mean) / (wu.sum() * wv.sum())
    # det J is affine in u and in v: its least value on the grid is at one of the extreme nodes' four products
    ends_u, ends_v = [int(np.argmin(gu)), int(np.argmax(gu))], [int(np.argmin(gv)), int(np.argmax(gv))]
    grid_det_min = _cross(a[:, ends_v][:, None, :, :], c[:, ends_u][:, :, None, :]).min(axis=(1, 2))

    diagonals = box_diagonals(points, batch.starts)  # of the working coordinates' points
    geometric = _geometric_distances(batch, points, q, e, scale, diagonals)
    residual = np.hypot(*(np.einsum("nk,nkd->nd", bilinear_weights(batch.parameters), q[owner]) - points).T) \
        + (e + FORMULA_ULPS * EPS * size)[owner]
    worst_sample = batch.per_boundary(np.maximum, residual)
    worst_index = np.minimum.reduceat(np.where(residual == worst_sample[owner], np.arange(owner.size), owner.size),
                                      batch.starts)

    # every patch's figures as Python numbers, the reports then made one by one; the sampled minimum scaled
    # Jacobian is the corners' (the module docstring: no point of the square, a Gauss node neither, is lower).
    # The reports are of the map in the user's units (thbcad.quality.QualityReport.scaled: lengths times the
    # working unit s, det J times s^2, Q_o times s^4; s a power of two, so exactly), the relative figures as
    # they are
    rows = np.arange(len(batch))
    worst = cell_bounds.argmin(axis=1)
    value, sampled = cell_bounds[rows, worst], sampled_sj
    s2 = scale**2
    # every cell's round-off threshold, the patch's tau (a row per patch, read-only views of one array)
    thresholds = np.repeat((tau * s2)[:, None], known.cells.shape[0], axis=1)
    thresholds.setflags(write=False)
    figures = zip(
        passed.tolist(), geometric, value.tolist(), sampled.tolist(), worst.tolist(),
        ((sampled - value) / np.maximum(np.abs(sampled), EPS)).tolist(), det.argmin(axis=1).tolist(),
        (det.min(axis=1) * s2).tolist(), (det.max(axis=1) * s2).tolist(), np.count_nonzero(det <= 0, axis=1).tolist(),
        (np.minimum(det.min(axis=1), grid_det_min) * s2).tolist(), sampled.tolist(), mean_sj.tolist(),
        (orthogonality * s2**2).tolist(), skewness.tolist(), (residual[worst_index] * scale).tolist(),
        (residual[worst_index] / diagonals).tolist(), (worst_index - batch.starts).tolist(), thresholds,
        cell_bounds)
    cells = [tuple(c) for c in known.cells.tolist()]
    out: list[QualityReport | None] = []
    for (ok, geo, value, sampled, worst, roundoff, lowest, det_min, det_max, nonpositive, min_det, min_sj, mean,
         ortho, skew, residual_max, relative, argmax, threshold, bounds) in figures:
        if not ok or geo is None:
            out.append(None)
            continue
        bound = ScaledJacobianBound(value=value, reason=None, cell_bounds=bounds, sampled=sampled,
                                    worst_cell=cells[worst], rounds=0, subcells=0, roundoff=roundoff)
        cert = Certificate(True, _NO_CELLS, _NO_BOXES, _NO_FLAGS, _NO_POINTS, _NO_VALUES, det_min, 0, threshold)
        samples = SampleStatistics(min_det_j=det_min, max_det_j=det_max, min_scaled_jacobian=sampled,
                                   argmin=CORNERS[lowest].copy(), num_samples=4, num_nonpositive=nonpositive)
        out.append(QualityReport(
            boundary_error=relative, boundary_error_absolute=residual_max, boundary_error_argmax=argmax,
            geometric_boundary_error=geo.error, geometric_boundary_error_absolute=geo.error_absolute, regular=True,
            certified_regular=True, min_det_j=min_det, min_scaled_jacobian=min_sj, mean_scaled_jacobian=mean,
            negative_jacobian_area_fraction=0.0, orthogonality=ortho, skewness=skew, eccentricity=0.0,
            uncertified_cells=0, certificate=cert, samples=samples, boundary_distance=geo,
            scaled_jacobian_bound=bound))
    return out


def _separated_power_sum(wa: np.ndarray, a: np.ndarray, wc: np.ndarray, c: np.ndarray, k: int) -> np.ndarray:
    """sum_j sum_i wa_j wc_i (a_j . c_i)^k per patch, for a (b, m, 2), c (b, n, 2): by the binomial theorem
    (a . c)^k = sum_r C(k, r) (a_x c_x)^(k-r) (a_y c_y)^r, so the double sum is
    sum_r C(k, r) (sum_j wa_j a_jx^(k-r) a_jy^r) (sum_i wc_i c_ix^(k-r) c_iy^r): k + 1 products of single sums."""
    def moments(w: np.ndarray, v: np.ndarray) -> np.ndarray:  # (b, k + 1): sum_j w_j v_jx^(k-r) v_jy^r
        x, y = [np.ones(v.shape[:-1])], [np.ones(v.shape[:-1])]
        for _ in range(k):  # powers by products (np.power with an array of exponents is far slower)
            x.append(x[-1] * v[..., 0])
            y.append(y[-1] * v[..., 1])
        return np.stack([(x[k - r] * y[r]) @ w for r in range(k + 1)], axis=-1)

    return (moments(wa, a) * moments(wc, c)) @ np.array([math.comb(k, r) for r in range(k + 1)], dtype=float)


def _geometric_distances(batch: BoundaryBatch, points: np.ndarray, q: np.ndarray, e: np.ndarray,
                         scale: np.ndarray, diagonals: np.ndarray) -> list[BoundaryDistance | None]:
    """Per patch, the Hausdorff distance between the map's boundary (four segments between the corners ``q``
    (b, 4, 2), up to e) and the boundary's sides (the module docstring), or None when a side's points do not run
    in order along its chord between its corners. ``points``: the boundaries' points in the working coordinates
    of ``q``, whose unit is ``scale``; ``diagonals``: their boxes' diagonals."""
    owner, groups = batch.owner, batch.groups
    # the chord coordinates of the boundaries as given, in working units (the similarity scales them by
    # 1 / scale; differences of the given points are rounded once, as in working coordinates)
    along, across, length = batch.chord_coordinates()
    along, across, length = along / scale[owner], across / scale[owner], length / scale[:, None]
    chord = length.ravel()[groups]
    # in order along the chord, up to the rounding of ``along`` (8 round-offs of the length, which moves a
    # point that far at most: added to the bound)
    slack_along = 8 * EPS * chord
    same = np.diff(groups) == 0
    backwards = same & (np.diff(along) < -slack_along[1:])
    outside = (along < -slack_along) | (along > chord + slack_along)
    with np.errstate(invalid="ignore"):
        refused = (np.bincount(owner[:-1][backwards], minlength=len(batch)) > 0) \
            | (np.bincount(owner[outside], minlength=len(batch)) > 0) | ~np.all(length > 0.0, axis=1)
    # the map's side is the segment q_k q_k+1; the input side's chord joins the boundary's corners: they differ
    # by the corners' offsets (a few round-offs), added to the bound and taken from the lower estimate
    offset = np.hypot(*np.moveaxis(points[batch.corners] - q, -1, 0))
    slack = np.maximum(offset, offset[:, [1, 2, 3, 0]]) + e[:, None] + 16 * EPS * length
    farthest = batch.per_side_argmax(np.nan_to_num(across, nan=np.inf))
    widest = across[farthest]
    bounds, lows = widest + slack, np.maximum(widest - slack, 0.0)
    rows = np.arange(len(batch))
    k = bounds.argmax(axis=1)
    error, lower = bounds[rows, k], lows.max(axis=1)
    counts = np.diff(np.append(batch.starts, owner.size))
    out: list[BoundaryDistance | None] = []
    # in the user's units: lengths times the working unit, a power of two (exact; the relative figures as they are)
    for refuse, rel, low_rel, err, low, diagonal, at, n, side_bounds in zip(
            refused.tolist(), (error / diagonals).tolist(), (lower / diagonals).tolist(), (error * scale).tolist(),
            (lower * scale).tolist(), (diagonals * scale).tolist(), farthest[rows, k].tolist(), counts.tolist(),
            bounds * scale[:, None]):
        out.append(None if refuse else BoundaryDistance(
            error=rel, error_absolute=err, lower=low_rel, lower_absolute=low, map_to_input=err, input_to_map=err,
            worst_parameter=np.asarray(batch.parameters[at], dtype=float), diagonal=diagonal, converged=True,
            exact_curves=False, map_pieces=4, input_pieces=n, _map_bound=side_bounds, _map_uv=SIDE_MIDPOINTS,
            _input_bound=_NO_VALUES, _input_uv=_NO_POINTS))
    return out
