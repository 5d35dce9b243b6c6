"""Validation of a boundary's points: finite, at least four distinct (three for a loop of a region that is
split), non-degenerate, simple, oriented CCW."""

from __future__ import annotations

import numpy as np

from ..errors import BoundaryError, TriangleError
from ..geometry.polygon import box_diagonal, signed_area

__all__ = ["REPEAT_TOLERANCE", "prepare_ring", "check_simple"]

_WORDS = {3: "three", 4: "four"}

#: Points closer than this fraction of the bounding-box diagonal count as repeated.
REPEAT_TOLERANCE = 1e-12


def prepare_ring(points, min_points: int = 4) -> tuple[np.ndarray, np.ndarray, bool, list[str], np.ndarray]:
    """Validate a ring and bring it to CCW without repeats; ``min_points`` distinct points at least (4 for one
    patch with four corners, 3 for a loop of a region that is split).

    Raises:
        TriangleError: three distinct points where four are needed (a triangle: split it).
        BoundaryError: anything else that is not a simple closed ring.

    Returns (stored points (n, 2) CCW, source index of each stored point, whether the input was reversed,
    notes, stored index of every raw point (a dropped repeat maps to the point it repeats)).
    """
    try:
        raw = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise BoundaryError("the points are not numbers: give an (n, 2) array of x, y coordinates") from None
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise BoundaryError(f"points of shape {raw.shape}: give an (n, 2) array of x, y coordinates")
    bad = ~np.all(np.isfinite(raw), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise BoundaryError(
            f"{int(bad.sum())} point(s) have NaN or infinite coordinates (first at index {i}: {raw[i].tolist()}); "
            "remove or fix them"
        )
    notes: list[str] = []
    n0 = raw.shape[0]
    if n0 == 0:
        raise BoundaryError("no points: a boundary needs at least four distinct points")
    diag = box_diagonal(raw)
    tol = REPEAT_TOLERANCE * diag
    step = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    keep = np.concatenate([[True], step > tol])
    idx = np.flatnonzero(keep)
    run = np.cumsum(keep) - 1  # raw index -> position in idx
    # repeated closing point(s)
    while idx.size > 1 and np.linalg.norm(raw[idx[-1]] - raw[idx[0]]) <= tol:
        idx = idx[:-1]
    run = np.where(run >= idx.size, 0, run)
    if idx.size < n0:
        notes.append(f"dropped {n0 - idx.size} repeated point(s)")
    pts = raw[idx]
    distinct = min(np.unique(pts, axis=0).shape[0], pts.shape[0])
    if distinct < min_points:
        counted = f"fewer than {_WORDS.get(min_points, min_points)} distinct points ({distinct} distinct of {n0})"
        if min_points == 3:
            raise BoundaryError(f"{counted}; a loop needs at least three")
        if distinct == 3:
            raise TriangleError(f"{counted}; a boundary with four corners needs at least four (method auto splits "
                                "a triangle into four-sided patches)")
        raise BoundaryError(f"{counted}; a boundary with four corners needs at least four")
    centred = pts - pts.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] <= 1e-13 * diag * np.sqrt(len(pts)):
        raise BoundaryError("the boundary has zero area: all points lie on one line")
    check_simple(pts)
    area = signed_area(pts)
    if abs(area) <= 1e-14 * diag * diag:
        raise BoundaryError("the boundary has zero area (a back-and-forth path)")
    reversed_ = area < 0
    if reversed_:
        pts = pts[::-1]
        idx = idx[::-1]
        run = (idx.size - 1) - run
        notes.append("clockwise input reversed to counter-clockwise")
    return pts, idx, reversed_, notes, run


def check_simple(pts: np.ndarray) -> None:
    """Raise BoundaryError with the location if the ring crosses or touches itself (shapely, O(n log n))."""
    import shapely

    ring = shapely.LinearRing(pts)
    if shapely.is_simple(ring):
        return
    reason = shapely.is_valid_reason(shapely.Polygon(pts))
    where = ""
    if "[" in reason:
        where = " at (" + reason[reason.index("[") + 1 : reason.rindex("]")].replace(" ", ", ") + ")"
    raise BoundaryError(
        f"the boundary is self-intersecting{where} ({reason}); a domain boundary must be a simple closed curve"
    )
