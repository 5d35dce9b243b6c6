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

from ..geometry.polygon import angle_between

__all__ = ["BoundaryBatch", "stack_rings", "side_of_points", "box_diagonals", "ring_areas", "corner_turns",
           "segment_cumsum", "ring_neighbours"]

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
        points, starts, owner = stack_rings([b.points for b in boundaries])
        corners = starts[:, None] + np.array([b.corners for b in boundaries], dtype=np.int64).reshape(-1, 4)
        return cls(points, np.concatenate([b.parameters for b in boundaries]).reshape(-1, 2), starts, corners, owner,
                   side_of_points(starts, corners, points.shape[0]))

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
        """(n,) the diagonal of every boundary's bounding box (:func:`box_diagonals`)."""
        return box_diagonals(self.points, self.starts)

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


def stack_rings(rings: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (N, 2), starts (n,), owner (N,)): the rings' points one ring after the other, every ring's first
    index, and the ring of every point."""
    counts = np.array([r.shape[0] for r in rings], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    return np.concatenate(rings).reshape(-1, 2), starts, np.repeat(np.arange(len(rings)), counts)


def side_of_points(starts: np.ndarray, corners: np.ndarray, total: int) -> np.ndarray:
    """(total,) the side (0..3) of every point of stacked rings whose corners (n, 4) are indices into the stack,
    each ring's corner 0 its first point (a corner starts its side)."""
    marks = np.zeros(total + 1, dtype=np.int64)
    np.add.at(marks, corners[:, 1:].ravel(), 1)
    np.add.at(marks, starts[1:], -3)  # a new ring starts again at side 0
    return np.cumsum(marks[:-1])


def box_diagonals(points: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """(n,) the diagonal of every stacked ring's axis-aligned bounding box, computed as
    :func:`thbcad.geometry.polygon.box_diagonal` computes one (the same bits)."""
    lo, hi = np.minimum.reduceat(points, starts), np.maximum.reduceat(points, starts)
    return np.sqrt(((hi - lo) ** 2).sum(axis=1))


def ring_areas(points: np.ndarray, starts: np.ndarray, owner: np.ndarray, following: np.ndarray) -> np.ndarray:
    """(n,) the signed area of every stacked ring (positive counter-clockwise): the shoelace formula on the ring
    centred first, as :func:`thbcad.geometry.polygon.signed_area`; ``following`` from :func:`ring_neighbours`."""
    counts = np.diff(np.append(starts, points.shape[0]))
    q = points - (np.add.reduceat(points, starts) / counts[:, None])[owner]
    return 0.5 * np.add.reduceat(q[:, 0] * q[following, 1] - q[following, 0] * q[:, 1], starts)


def corner_turns(points: np.ndarray, at: np.ndarray, previous: np.ndarray, following: np.ndarray) -> np.ndarray:
    """The turning angle (radians, left positive) of stacked rings at their points ``at``, between the segment
    arriving there and the one leaving, as :func:`thbcad.geometry.polygon.turning_angles` (scale 1) has it."""
    return angle_between(points[at] - points[previous[at]], points[following[at]] - points[at])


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
