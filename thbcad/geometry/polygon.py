"""Closed polygons (rings) in the plane: area, size, turning angles.

A ring is an (n, 2) array of vertices without a repeated closing vertex. The bounding-box diagonal is the
paper's reference length (Falini, Speh, Juttler 2015, section 6): every relative error and tolerance in
thbcad is divided by it.
"""

from __future__ import annotations

import numpy as np

from ..errors import BoundaryError

__all__ = ["signed_area", "box_diagonal", "turning_angles", "angle_between", "subdivide_segments",
           "pieces_for_max_length", "segment_distance"]


def signed_area(ring: np.ndarray) -> float:
    """Signed area by the shoelace formula (positive for counter-clockwise rings), centred first for
    round-off.

    >>> signed_area(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]))
    2.0
    """
    q = np.asarray(ring, dtype=float)
    q = q - q.mean(axis=0)
    x, y = q[:, 0], q[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def box_diagonal(points: np.ndarray, box: str = "axis") -> float:
    """Diagonal of the bounding box of ``points``: ``"axis"`` the axis-aligned box (the paper's measure),
    ``"oriented"`` the minimum-area rotated rectangle (shapely), which does not change when the input turns.

    >>> box_diagonal(np.array([[0.0, 0.0], [3.0, 4.0]]))
    5.0
    """
    points = np.asarray(points, dtype=float)
    size = float(np.sqrt(np.sum((points.max(axis=0) - points.min(axis=0)) ** 2)))  # as batches compute it
    if box == "axis":
        return size
    if box == "oriented":
        import shapely

        # centre and normalise first: GEOS loses digits on far-off or huge coordinates
        if not np.isfinite(size) or size == 0.0:
            return size
        local = (points - points.mean(axis=0)) / size
        hull = shapely.convex_hull(shapely.MultiPoint(local))
        if hull.geom_type != "Polygon":  # collinear points: the segment is its own rectangle
            return size
        # the minimum-area rectangle has a side on a hull edge (Freeman, Shapira 1975): try every edge.
        # (shapely.minimum_rotated_rectangle returned a degenerate rectangle for inputs 1e-16 apart.)
        xy = np.asarray(hull.exterior.coords)
        edge = np.diff(xy, axis=0)
        edge = edge[np.linalg.norm(edge, axis=1) > 0]
        u = edge / np.linalg.norm(edge, axis=1)[:, None]
        along, across = xy @ u.T, xy @ np.column_stack([-u[:, 1], u[:, 0]]).T  # (hull points, edges)
        width, height = np.ptp(along, axis=0), np.ptp(across, axis=0)
        k = int(np.argmin(width * height))
        return size * float(np.hypot(width[k], height[k]))
    raise BoundaryError(f"box must be 'axis' or 'oriented', not {box!r}.")


def angle_between(d_in: np.ndarray, d_out: np.ndarray) -> np.ndarray:
    """Signed angle (radians, in (-pi, pi]) that turns direction ``d_in`` into ``d_out``, row by row: positive
    for a left (counter-clockwise) turn."""
    cross = d_in[..., 0] * d_out[..., 1] - d_in[..., 1] * d_out[..., 0]
    dot = np.sum(d_in * d_out, axis=-1)
    return np.arctan2(cross, dot)


def turning_angles(points: np.ndarray, scale: int = 1) -> np.ndarray:
    """Signed turning angle (radians, positive = left turn) at every vertex of a closed ring.

    The angle between the chords p[i-k] -> p[i] and p[i] -> p[i+k], k = ``scale``: k = 1 gives the exact
    exterior angle of a polygon; k > 1 measures turning on a scale of a few points, which makes a kink of a
    densely sampled curve stand out against noise. The interior angle is pi minus the turning angle.
    """
    p = np.asarray(points, dtype=float)
    return angle_between(p - np.roll(p, scale, axis=0), np.roll(p, -scale, axis=0) - p)


def subdivide_segments(ring: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A closed polyline with segment i (vertex i to vertex i + 1) cut into ``pieces[i]`` equal parts: the same
    curve. Returns the new vertices and the new index of every old vertex."""
    pieces = np.asarray(pieces, dtype=int)
    seg = np.roll(ring, -1, axis=0) - ring
    starts = np.concatenate([[0], np.cumsum(pieces)[:-1]])
    t = np.concatenate([np.arange(k) / k for k in pieces])
    owner = np.repeat(np.arange(ring.shape[0]), pieces)
    return ring[owner] + t[:, None] * seg[owner], starts


def pieces_for_max_length(ring: np.ndarray, length: float) -> np.ndarray:
    """Per segment of a closed polyline, the number of equal parts that makes every part at most ``length``."""
    seg = np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1)
    return np.maximum(1, np.ceil(seg / length)).astype(int)


def segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance from points x to segments [a, b] (broadcast, last axis the coordinates) and the
    segment parameter in [0, 1] of the nearest point."""
    ab = b - a
    ll = np.einsum("...i,...i->...", ab, ab)
    lam = np.einsum("...i,...i->...", x - a, ab)
    lam = np.where(ll > 0, np.clip(lam / np.where(ll > 0, ll, 1.0), 0.0, 1.0), 0.0)
    r = x - a - lam[..., None] * ab
    return np.sqrt(np.einsum("...i,...i->...", r, r)), lam
