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
from typing import Any, Sequence

import numpy as np

from ..boundary.batch import NEXT, BoundaryBatch
from ..geometry.local import power_of_two_scale
from ..geometry.square import bilinear_points
from ..splines.thb import THBSpace, THBSpline
from ..tolerances import STRICT_RTOL

__all__ = ["CHORD_SHARE", "chord_limits", "convex_quadrilateral", "convex_quadrilaterals", "bilinear_maps",
           "level0_space"]

#: A boundary whose sides stray from their chords by at most this share of the tolerance (absolute) gets the
#: bilinear map of its corners: its sides the chords, within the tolerance of the boundary.
CHORD_SHARE = 0.5


def chord_limits(batch: BoundaryBatch, tol_absolute: float | np.ndarray) -> np.ndarray:
    """(n,) how far each boundary of ``batch`` may stray from its sides' chords and still count as straight for
    :func:`convex_quadrilaterals`: :data:`CHORD_SHARE` of the absolute tolerance, at least :data:`STRICT_RTOL`
    of its diagonal."""
    return np.maximum(STRICT_RTOL * batch.box_diagonals(), CHORD_SHARE * np.asarray(tol_absolute, dtype=float))


def convex_quadrilaterals(batch: BoundaryBatch, straightness: np.ndarray | None = None) -> np.ndarray:
    """(n,) which boundaries of ``batch`` have straight sides (every sample within ``straightness`` (n,)
    of its side's chord, in order along it; by default :data:`STRICT_RTOL` of its boundary's diagonal) and
    corners that make a strictly convex counter-clockwise quadrilateral."""
    corners = batch.corner_points
    edges = corners[:, NEXT] - corners
    turns = edges[..., 0] * edges[:, NEXT, 1] - edges[..., 1] * edges[:, NEXT, 0]
    length = np.hypot(edges[..., 0], edges[..., 1])
    convex = np.all(length > 0.0, axis=1) & np.all(turns > STRICT_RTOL * length * length[:, NEXT], axis=1)
    along, across, _ = batch.chord_coordinates()
    owner, groups = batch.owner, batch.groups
    with np.errstate(invalid="ignore"):
        limit = STRICT_RTOL * batch.box_diagonals() if straightness is None else np.asarray(straightness)
        bent = across > limit[owner]
        backwards = (np.diff(groups) == 0) & (np.diff(along) < 0.0)
        beyond = along > length.ravel()[groups]
    n = len(batch)
    straight = ~((np.bincount(owner[bent], minlength=n) > 0) | (np.bincount(owner[:-1][backwards], minlength=n) > 0)
                 | (np.bincount(owner[beyond], minlength=n) > 0))
    return convex & straight


def convex_quadrilateral(boundary: Any) -> np.ndarray | None:
    """The (4, 2) corners of a boundary that :func:`convex_quadrilaterals` accepts; None for any other
    boundary."""
    return boundary.corner_points if convex_quadrilaterals(BoundaryBatch.of([boundary]))[0] else None


@lru_cache(maxsize=8)
def level0_space(degree: tuple[int, int], elements: tuple[int, int]) -> THBSpace:
    """The uniform level-0 space of ``degree`` and ``elements``, one instance shared by every bilinear patch (its
    extraction and Greville points are computed once)."""
    return THBSpace(degree=degree, elements=elements)


def bilinear_maps(batch: BoundaryBatch, degree: Sequence[int], elements: Sequence[int]) -> list[THBSpline]:
    """The bilinear map (:meth:`thbcad.THBSpline.bilinear`) of every boundary of ``batch`` (each accepted by
    :func:`convex_quadrilaterals`) in the level-0 space of ``degree`` and ``elements``, computed in every
    boundary's working coordinates (:class:`thbcad.geometry.local.LocalCoordinates`) and written in the
    user's."""
    space = level0_space(tuple(degree), tuple(elements))
    lo, hi = batch.boxes()
    centre, scale = (lo + hi) / 2.0, power_of_two_scale(np.hypot(*(hi - lo).T))[:, None, None]
    local = bilinear_points((batch.corner_points - centre[:, None]) / scale, space.greville())
    return [THBSpline(space, c) for c in local * scale + centre[:, None]]
