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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .caching import KeyedCache
from .geometry.local import LocalCoordinates
from .geometry.polygon import box_diagonal
from .geometry.square import CORNERS, bilinear_points, side_points
from .quality import (Certificate, QualityReport, SampleStatistics, _cell_points, _default_order, _det,
                      _functionals_from, _leaf_cells, _scaled_jacobian, gauss_nodes)
from .quality_boundary import BoundaryDistance
from .quality_scaled import ScaledJacobianBound
from .tolerances import CERTIFICATE_RTOL

__all__ = ["assess_bilinear"]

EPS = float(np.finfo(float).eps)
#: The middle of every side of the square (where the report places each side's bound).
SIDE_MIDPOINTS = side_points(np.arange(4), np.full(4, 0.5))
SIDE_MIDPOINTS.setflags(write=False)
#: Bound (units of round-off times the largest corner's size) of the rounding of the bilinear formula at a point
#: of the square: four weights of at most three roundings each, four products and three sums.
FORMULA_ULPS = 16.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class _SpaceConstants:
    """What the closed form needs of a single-level space, computed once per space (the bilinear patches of a
    split face share one): the Greville points, the functions at the square's corners (None when a corner has
    none: open knot vectors interpolate there), 2p / h_u and 2q / h_v (h the smallest knot span), the leaf
    cells with their boxes and corners, and the Gauss points and weights of the general route's rule."""

    greville: np.ndarray
    corner_functions: list[int] | None
    derivative_factors: tuple[float, float]
    cells: np.ndarray
    cell_corners: np.ndarray
    gauss_points: np.ndarray
    gauss_weights: np.ndarray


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
    gu, gv, w = gauss_nodes(box, _default_order(space.degree) if order is None else order)
    return _SpaceConstants(g, None if any(i.size != 1 for i in ids) else [int(i[0]) for i in ids],
                           (2 * space.degree[0] / spans[0], 2 * space.degree[1] / spans[1]), cells,
                           _cell_points(box, np.array([0.0, 1.0]), np.array([0.0, 1.0])), _cell_points(box, gu, gv),
                           w)


def _geometric_distance(points: np.ndarray, parameters: np.ndarray, boundary: Any, q: np.ndarray, e: float,
                        scale: float) -> BoundaryDistance | None:
    """The Hausdorff distance between the map's boundary (four segments between the corners ``q``, up to e) and
    the boundary's sides (the module docstring), or None when a side's points do not run in order along its
    chord between its corners. ``points``: the boundary's points in the working coordinates of ``q``, whose unit
    is ``scale``."""
    # the chord coordinates of the boundary as given, in working units (the similarity scales them by 1 / scale;
    # differences of the given points are rounded once, as in working coordinates)
    side, along, across, length = (x if k == 0 else x / scale for k, x in enumerate(boundary.chord_coordinates()))
    if not np.all(length > 0.0):
        return None
    # in order along the chord, up to the rounding of ``along`` (8 round-offs of the length, which moves a
    # point that far at most: added to the bound)
    slack_along = 8 * EPS * length[side]
    if np.any(np.diff(along)[np.diff(side) == 0] < -slack_along[1:][np.diff(side) == 0]) \
            or np.any(along < -slack_along) or np.any(along > length[side] + slack_along):
        return None
    # the map's side is the segment q_k q_k+1; the input side's chord joins the boundary's corners: they differ
    # by the corners' offsets (a few round-offs), added to the bound and taken from the lower estimate
    offset = np.hypot(*(points[boundary.corners] - q).T)
    slack = np.maximum(offset, offset[[1, 2, 3, 0]]) + e + 16 * EPS * length
    bounds, lows, worst = np.zeros(4), np.zeros(4), np.zeros(4, dtype=int)
    for k in range(4):
        on = np.flatnonzero(side == k)
        j = int(on[np.argmax(across[on])])
        bounds[k], lows[k], worst[k] = across[j] + slack[k], max(across[j] - slack[k], 0.0), j
    diagonal = box_diagonal(points)
    k = int(np.argmax(bounds))
    error, lower = float(bounds[k]), float(lows.max())
    return BoundaryDistance(
        error=error / diagonal, error_absolute=error, lower=lower / diagonal, lower_absolute=lower,
        map_to_input=error, input_to_map=error, worst_parameter=np.asarray(parameters[worst[k]], dtype=float),
        diagonal=diagonal, converged=True, exact_curves=False, map_pieces=4, input_pieces=int(points.shape[0]),
        _map_bound=bounds, _map_uv=SIDE_MIDPOINTS, _input_bound=np.zeros(0), _input_uv=np.zeros((0, 2)))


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
    space = spline.space
    c = np.asarray(spline.coefficients, dtype=float)
    if space.num_levels != 1 or c.ndim != 2 or c.shape[1] != 2 or boundary.curves is not None:
        return None
    known = _space_constants(space, order)
    if known.corner_functions is None:
        return None
    local = LocalCoordinates.of(boundary.points)
    coef = local.to_local(c)
    points = local.to_local(boundary.points)
    parameters = np.asarray(boundary.parameters, dtype=float)
    q = coef[known.corner_functions]
    size = float(np.abs(q).max())
    e = float(np.abs(coef - bilinear_points(q, known.greville)).max()) + 2 * FORMULA_ULPS * EPS * size
    eta_u, eta_v = e * known.derivative_factors[0], e * known.derivative_factors[1]

    # x_u and x_v at the corners (0,0), (1,0), (1,1), (0,1); det J and its rounding there
    xu = np.array([q[1] - q[0], q[1] - q[0], q[2] - q[3], q[2] - q[3]])
    xv = np.array([q[3] - q[0], q[2] - q[1], q[2] - q[1], q[3] - q[0]])
    nu, nv = np.hypot(xu[:, 0], xu[:, 1]), np.hypot(xv[:, 0], xv[:, 1])
    det = _cross(xu, xv)
    mu, mv = float(nu.max()), float(nv.max())  # the largest |x_u|, |x_v| (norms of affine maps: at the ends)
    det_low = float((det - 8 * EPS * nu * nv).min()) - (eta_u * mv + mu * eta_v + eta_u * eta_v)
    tau = rtol * mu * mv
    if not det_low > tau:
        return None

    # the scaled Jacobian: exact minimum at the corners (at leaf-cell corners on every cell), less the share
    # of the coefficients' offset e (rho: the derivatives' offsets over the smallest |x_u|, |x_v|, which are at
    # least det J / max |x_v| and det J / max |x_u|) and of rounding: x_u, x_v at a point carry 3 round-offs of
    # max |x_u|, max |x_v|, which is at most mu mv / det_low times their size; 16 round-offs of that, relative
    rho_u, rho_v = eta_u * mv / det_low, eta_v * mu / det_low
    rounding = 16 * EPS * mu * mv / det_low

    def lower(sj: np.ndarray) -> np.ndarray:
        return (sj - rounding - rho_u - rho_v - rho_u * rho_v) / ((1 + rho_u) * (1 + rho_v))

    corner_sj = det / (nu * nv)
    cells, grid = known.cells, known.cell_corners
    grid_u = (1 - grid[:, 1:2]) * xu[0] + grid[:, 1:2] * xu[3]
    grid_v = (1 - grid[:, :1]) * xv[0] + grid[:, :1] * xv[1]
    cell_sj = _scaled_jacobian(_det(grid_u, grid_v), grid_u, grid_v).reshape(-1, 4).min(axis=1)
    cell_bounds = lower(cell_sj)
    worst = int(np.argmin(cell_bounds))
    value = float(cell_bounds[worst])
    sampled_sj = float(corner_sj.min())
    scaled = ScaledJacobianBound(value=value, reason=None, cell_bounds=cell_bounds, sampled=sampled_sj,
                                 worst_cell=tuple(int(x) for x in cells[worst]), rounds=0, subcells=0,
                                 roundoff=(sampled_sj - value) / max(abs(sampled_sj), EPS))

    # area-weighted figures: the general route's Gauss rule, x_u and x_v in closed form
    uv, w = known.gauss_points, known.gauss_weights
    su = (1 - uv[:, 1:2]) * xu[0] + uv[:, 1:2] * xu[3]
    sv = (1 - uv[:, :1]) * xv[0] + uv[:, :1] * xv[1]
    quad_det = _det(su, sv)
    f = _functionals_from({"su": su, "sv": sv, "suu": np.zeros_like(su), "svv": np.zeros_like(sv), "w": w})
    sj = _scaled_jacobian(quad_det, su, sv)
    lowest = int(np.argmin(det))
    cert = Certificate(True, np.zeros((0, 3), dtype=np.int64), np.zeros((0, 4)), np.zeros(0, dtype=bool),
                       np.zeros((0, 2)), np.zeros(0), float(det.min()), 0, np.full(cells.shape[0], tau))
    samples = SampleStatistics(min_det_j=float(det.min()), max_det_j=float(det.max()),
                               min_scaled_jacobian=sampled_sj, argmin=CORNERS[lowest].copy(), num_samples=4,
                               num_nonpositive=int(np.count_nonzero(det <= 0)))

    geo = _geometric_distance(points, parameters, boundary, q, e, local.scale)
    if geo is None:
        return None
    residual = np.hypot(*(bilinear_points(q, parameters) - points).T) + e + FORMULA_ULPS * EPS * size
    k = int(np.argmax(residual))
    diagonal = box_diagonal(points)
    report = QualityReport(
        boundary_error=float(residual[k] / diagonal), boundary_error_absolute=float(residual[k]),
        boundary_error_argmax=k, geometric_boundary_error=geo.error,
        geometric_boundary_error_absolute=geo.error_absolute, regular=True, certified_regular=True,
        min_det_j=float(min(det.min(), quad_det.min())), min_scaled_jacobian=min(sampled_sj, float(sj.min())),
        mean_scaled_jacobian=float(w @ sj / w.sum()), negative_jacobian_area_fraction=0.0,
        orthogonality=f["orthogonality"], skewness=f["skewness"], eccentricity=f["eccentricity"],
        uncertified_cells=0, certificate=cert, samples=samples, boundary_distance=geo, scaled_jacobian_bound=scaled)
    return report.scaled(local.scale)
