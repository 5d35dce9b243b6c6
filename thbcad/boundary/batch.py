"""Many polyline boundaries as one set of flat arrays, for closed forms computed on all of them at once.

A split face has thousands of patches, most of them convex quadrilaterals whose map and quality report have
closed forms (:mod:`thbcad.methods.quadrilateral`, :mod:`thbcad.quality_bilinear`). One numpy call per patch
and figure costs more than the arithmetic; :class:`BoundaryBatch` stacks the boundaries' points one after the
other (boundary 0's first), so that every figure is one call over all points, and a figure per boundary or per
side is a reduction over consecutive runs (``np.maximum.reduceat``): every side holds at least its start
corner, and the sides of the boundaries follow each other in order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["BoundaryBatch", "segment_cumsum", "ring_neighbours"]

#: The next corner of each of the four.
NEXT = np.array([1, 2, 3, 0])


@dataclass(frozen=True, eq=False)
class BoundaryBatch:
    """Boundaries b = 0..n-1 of four corners, stacked.

    Attributes:
        points: (N, 2) every boundary's points, boundary after boundary.
        parameters: (N, 2) their parameters on the square's boundary.
        starts: (n,) index of every boundary's first point.
        corners: (n, 4) indices into ``points`` of every boundary's corners (increasing: a boundary's point 0
            is its corner 0).
        owner: (N,) the boundary of every point.
        side: (N,) the side (0..3) of every point within its boundary (a corner starts its side).
    """

    points: np.ndarray
    parameters: np.ndarray
    starts: np.ndarray
    corners: np.ndarray
    owner: np.ndarray
    side: np.ndarray

    @classmethod
    def of(cls, boundaries: Sequence[Any]) -> "BoundaryBatch":
        """The batch of :class:`thbcad.Boundary` objects (their corner 0 at their point 0, as every Boundary
        has it; at least one)."""
        if len(boundaries) == 0:
            raise ValueError("a BoundaryBatch holds at least one boundary")
        counts = np.array([b.points.shape[0] for b in boundaries], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        corners = starts[:, None] + np.array([b.corners for b in boundaries], dtype=np.int64).reshape(-1, 4)
        owner = np.repeat(np.arange(len(boundaries)), counts)
        marks = np.zeros(int(counts.sum()) + 1, dtype=np.int64)
        np.add.at(marks, corners[:, 1:].ravel(), 1)
        np.add.at(marks, starts[1:], -3)  # a new boundary starts again at side 0
        side = np.cumsum(marks[:-1])
        return cls(np.concatenate([b.points for b in boundaries]).reshape(-1, 2),
                   np.concatenate([b.parameters for b in boundaries]).reshape(-1, 2), starts, corners, owner, side)

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    @property
    def corner_points(self) -> np.ndarray:
        """(n, 4, 2) every boundary's corners."""
        return self.points[self.corners]

    @property
    def groups(self) -> np.ndarray:
        """(N,) the index b * 4 + k of every point's side k of boundary b."""
        return self.owner * 4 + self.side

    def per_side_max(self, values: np.ndarray) -> np.ndarray:
        """(n, 4) the largest of ``values`` (N,) on every side of every boundary."""
        return np.maximum.reduceat(values, self.corners.ravel()).reshape(-1, 4)

    def per_side_argmax(self, values: np.ndarray) -> np.ndarray:
        """(n, 4) the index into ``points`` of the first largest of ``values`` (N,) on every side."""
        largest = self.per_side_max(values).ravel()[self.groups]
        index = np.where(values == largest, np.arange(values.shape[0]), values.shape[0])
        return np.minimum.reduceat(index, self.corners.ravel()).reshape(-1, 4)

    def per_boundary(self, ufunc: np.ufunc, values: np.ndarray) -> np.ndarray:
        """``ufunc.reduceat`` of ``values`` (N, ...) over every boundary's points: (n, ...)."""
        return ufunc.reduceat(values, self.starts, axis=0)

    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi), each (n, 2): the corners of every boundary's axis-aligned bounding box."""
        return self.per_boundary(np.minimum, self.points), self.per_boundary(np.maximum, self.points)

    def box_diagonals(self) -> np.ndarray:
        """(n,) the diagonal of every boundary's bounding box."""
        lo, hi = self.boxes()
        return np.hypot(*(hi - lo).T)

    def chord_coordinates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every point's place relative to the chord of its side (corner k to corner k + 1): along (N,),
        the distance along the chord from its start; across (N,), the distance from the chord's line; and the
        chord lengths (n, 4); ``nan`` where a chord has zero length."""
        start = self.corner_points
        edge = start[:, NEXT] - start
        length = np.hypot(edge[..., 0], edge[..., 1])
        group = self.groups
        with np.errstate(invalid="ignore", divide="ignore"):
            d = self.points - start.reshape(-1, 2)[group]
            e = edge.reshape(-1, 2)[group] / length.ravel()[group, None]
            along = d[:, 0] * e[:, 0] + d[:, 1] * e[:, 1]
            across = np.abs(d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0])
        return along, across, length


def segment_cumsum(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """The cumulative sums of ``values`` (N,) restarted at every index of ``starts`` (increasing, the first 0):
    within every segment the same sums as ``np.cumsum`` of the segment alone, bit for bit (the segments of one
    length are summed together, as the rows of a matrix)."""
    ends = np.append(starts[1:], values.shape[0])
    sizes = ends - starts
    out = np.empty_like(values)
    for size in np.unique(sizes):
        rows = starts[sizes == size][:, None] + np.arange(size)
        out[rows] = np.cumsum(values[rows], axis=1)
    return out


def ring_neighbours(starts: np.ndarray, total: int) -> tuple[np.ndarray, np.ndarray]:
    """(previous, next) index of every point of rings stacked one after the other (ring r from ``starts[r]``
    to the next start, ``total`` points in all), each ring closed on itself."""
    ends = np.append(starts[1:], total)
    following = np.arange(1, total + 1)
    following[ends - 1] = starts
    previous = np.arange(-1, total - 1)
    previous[starts] = ends - 1
    return previous, following
