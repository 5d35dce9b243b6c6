"""Straight interfaces reproduced exactly by every patch map that has them as sides.

A THB space of degree >= 1 contains every polynomial of degree 1 along a side of [0,1]^2 (THB-splines form a
partition of unity and preserve the coefficients of coarser levels, Giannelli, Juttler, Speleers 2012), so the
segment s(t) = a + t (b - a), t the side parameter of :func:`thbcad.geometry.square.side_parameter`, is the
trace of a map whose coefficients on that side are a + t_j (b - a) at suitable t_j. :func:`snap_straight_sides`
replaces the coefficients of the functions that do not vanish on the straight sides by the least-squares fit of
the segments at (p + 2) points per leaf edge (in working coordinates, :mod:`thbcad.geometry.local`), which is
exact to round-off (the residual is checked). Two patches
sharing a cut then have the same trace point for point, whatever either space's refinement along it, so the
multi-patch map is C0 across every interface.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..errors import ParameterizationError
from ..geometry.local import LocalCoordinates
from ..geometry.square import side_parameter
from ..splines.thb import THBSpline
from ..tolerances import ROUNDOFF_RTOL

__all__ = ["snap_straight_sides"]


def snap_straight_sides(spline: THBSpline, sides: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> THBSpline:
    """The map with its straight sides exact: ``sides`` maps a side k (0: v=0, 1: u=1, 2: v=1, 3: u=0, each
    run from corner k to corner k + 1) to its (start, end) points.

    Only the coefficients of functions that do not vanish on those sides change; corners shared with a curved
    side move to the exact corner point.

    Raises:
        ParameterizationError: the space cannot reproduce the segments (degree 0, never in thbcad).
    """
    if not sides:
        return spline
    space = spline.space
    p, q = space.degree
    # solved in working coordinates of the sides' ends: far-off segments keep their digits
    local = LocalCoordinates.of(np.array([end for ends in sides.values() for end in ends], dtype=float))
    uv, target = [], []
    for k, (a, b) in sides.items():
        a, b = local.to_local(a), local.to_local(b)
        pts = space.edge_points(k, per_cell=max(p, q) + 2)
        ends = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        pts = np.vstack([pts, ends[[k, (k + 1) % 4]]])
        t = side_parameter(pts, k)
        uv.append(pts)
        target.append(a[None, :] * (1.0 - t)[:, None] + b[None, :] * t[:, None])
    uv, target = np.vstack(uv), np.vstack(target)
    idx = np.unique(np.concatenate([space.edge_functions(k) for k in sides]))
    basis = space.evaluate(uv).tocsc()
    a = basis[:, idx]  # the other functions vanish on these sides
    sol, *_ = np.linalg.lstsq(a.toarray(), target, rcond=None)
    if np.abs(a @ sol - target).max() > ROUNDOFF_RTOL:
        raise ParameterizationError("the space cannot reproduce the straight sides of the patch exactly")
    coef = np.array(spline.coefficients, dtype=float, copy=True)
    coef[idx] = local.to_user(sol)
    return THBSpline(space, coef)
