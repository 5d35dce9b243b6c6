"""A boundary whose four sides are straight segments: its bilinear map, exact and regular when convex.

Most patches of a split face are such quadrilaterals (colorado: 575 of its 774 patches lie inside the face,
all four sides cuts). Their map needs no fit: the bilinear map x(u, v) = (1-u)(1-v) c0 + u(1-v) c1 + uv c2 +
(1-u)v c3 of the corners c_k (:meth:`thbcad.THBSpline.bilinear`) has the four segments as its sides, each run
at constant speed in the side's parameter, as :func:`thbcad.layout.snap_straight_sides` makes every straight
side, so it is conforming with its neighbours as it stands. It is also what the linear method's functionals
tend to as the boundary is met: x_uu = x_vv = 0, so it is harmonic (the Dirichlet energy's minimiser), and
the thin plate energy's first variation 4 x_uv . (d(1,1) - d(1,0) - d(0,1) + d(0,0)) vanishes for every d that
is zero on the boundary. Its Jacobian determinant is affine in u and in v,
det J = (c1 - c0) x (c3 - c0) + u (c1 - c0) x t + v t x (c3 - c0), t = c2 - c3 - c1 + c0, so it is positive on
the whole square exactly when it is at the four corners, that is, when the quadrilateral is strictly convex:
only those boundaries are taken (:func:`convex_quadrilateral`).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from ..geometry.polygon import box_diagonal
from ..splines.thb import THBSpace, THBSpline
from ..tolerances import STRICT_RTOL
from .options import MethodSettings
from .outcome import MethodOutcome

__all__ = ["convex_quadrilateral", "bilinear"]

#: The next corner of each of the four (an index array: np.roll is slow on four rows).
NEXT = np.array([1, 2, 3, 0])


def convex_quadrilateral(boundary: Any) -> np.ndarray | None:
    """The (4, 2) corners of a boundary whose sides are straight (every sample within :data:`STRICT_RTOL`
    of the boundary's diagonal from its side's chord, in order along it) and whose corners make a strictly
    convex counter-clockwise quadrilateral; None for any other boundary."""
    corners = boundary.corner_points
    if corners.shape[0] != 4:
        return None
    edges = corners[NEXT] - corners
    turns = edges[:, 0] * edges[NEXT, 1] - edges[:, 1] * edges[NEXT, 0]
    length = np.hypot(edges[:, 0], edges[:, 1])
    if np.any(length == 0.0) or np.any(turns <= STRICT_RTOL * length * length[NEXT]):
        return None
    side, along, across, _ = boundary.chord_coordinates()
    same_side = np.diff(side) == 0
    if across.max() > STRICT_RTOL * box_diagonal(boundary.points) or np.any(np.diff(along)[same_side] < 0.0) \
            or np.any(along > length[side]):
        return None
    return corners


@lru_cache(maxsize=8)
def level0_space(degree: tuple[int, int], elements: tuple[int, int]) -> THBSpace:
    """The uniform level-0 space of ``degree`` and ``elements``, one instance shared by every bilinear patch (its
    extraction and Greville points are computed once)."""
    return THBSpace(degree=degree, elements=elements)


def bilinear(boundary: Any, settings: MethodSettings) -> MethodOutcome:
    """The bilinear map of a convex quadrilateral (:func:`convex_quadrilateral` must have accepted
    ``boundary``) in the level-0 space of ``settings`` (its degree and elements), as a one-step outcome."""
    corners = convex_quadrilateral(boundary)
    if corners is None:
        raise ValueError("bilinear() takes a boundary of four straight sides making a convex quadrilateral")
    spline = THBSpline.bilinear(level0_space(tuple(settings.fit.degree), tuple(settings.fit.elements)), corners)
    return MethodOutcome(spline, (), "tolerance", float("nan"), details={"bilinear": True})
