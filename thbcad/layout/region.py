"""A planar region bounded by several closed curves: one outer loop and any number of holes.

The curves are given as dense rings of samples (a polyline is its own curve; a sampled CAD edge or G+Smo curve
is represented by its samples). Every ring is stored with the material on its left: the outer ring
counter-clockwise, the holes clockwise. ``features`` are the samples where a ring turns sharply (a corner of
the face, a kink of an outline): a patch layout puts patch corners there, so that no patch side has to follow
a sharp turn.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..boundary.checks import prepare_ring
from ..errors import BoundaryError
from ..geometry.polygon import box_diagonal, pieces_for_max_length, subdivide_segments, turning_angles

__all__ = ["Region", "FEATURE_ANGLE_DEG", "POLYLINE_FEATURE_ANGLE_DEG"]

#: A sample of a ring of sampled curves (CAD edges, G+Smo curves: ``Region.polyline`` False) where the ring turns
#: by more than this (degrees, either way) is a feature (a patch corner).
FEATURE_ANGLE_DEG = 30.0
#: The same for a polyline's vertex. A polyline kinks at every vertex, and a patch side through a kink is fitted
#: only by refining there (about a level per halving of the error), while a side between two vertices is a
#: segment, which the patch's bilinear map follows exactly (:mod:`thbcad.methods.quadrilateral`): with 5
#: degrees instead of 30, 1,799 of colorado's 1,846 patches are bilinear (556 of 606), and its split takes
#: 5.9 s instead of 12.2 s (BENCHMARKS.md, "Real outlines").
POLYLINE_FEATURE_ANGLE_DEG = 5.0


@dataclass(frozen=True, eq=False)
class Region:
    """A planar region: ``rings[0]`` the outer loop (CCW), ``rings[1:]`` the holes (CW), each an (n, 2)
    array without a repeated closing point; ``features[r]`` the sorted sample indices of ring r that must be
    patch corners."""

    rings: tuple[np.ndarray, ...]
    features: tuple[np.ndarray, ...]
    #: True: the rings are the curves themselves (a polyline: GIS outlines, point files), so a patch fits them
    #: along every segment; False: they sample smooth curves (CAD edges, G+Smo curves), fitted at the samples
    polyline: bool = True
    #: For sampled curves: how far the polyline of the samples may stray from the curves (a CAD sampler's
    #: absolute chord tolerance); 0 for a polyline, or where it is not known. A patch of the split may differ
    #: from the samples' polyline by that much more than its tolerance (:mod:`thbcad.multipatch`)
    sampling_deviation: float = 0.0

    def __post_init__(self) -> None:
        for a in (*self.rings, *self.features):
            a.setflags(write=False)

    @classmethod
    def from_rings(cls, outer: np.ndarray, holes: Sequence[np.ndarray] = (),
                   features: Sequence[Sequence[int]] | None = None,
                   feature_angle_deg: float | None = None, polyline: bool = True,
                   sampling_deviation: float = 0.0) -> "Region":
        """A region from its outer ring and hole rings (either orientation; each must be simple).

        ``features``: per ring (outer first) the sample indices that must be patch corners, in the caller's
        indexing; None chooses every sample where the ring turns by more than ``feature_angle_deg`` (default
        :data:`POLYLINE_FEATURE_ANGLE_DEG` for a polyline, :data:`FEATURE_ANGLE_DEG` for sampled curves). The
        features given are kept, and the sharp turns are added to them. ``polyline``, ``sampling_deviation``: see
        the attributes.

        Raises:
            BoundaryError: a ring that is not a simple closed curve, a hole outside the outer ring, rings that
                cross or touch.
        """
        import shapely

        if not (np.isfinite(sampling_deviation) and sampling_deviation >= 0.0):
            raise BoundaryError(f"sampling_deviation {sampling_deviation!r}: give a finite length of at least 0 "
                                "(how far the samples' polyline may stray from the curves; 0 for a polyline)")
        if feature_angle_deg is None:
            feature_angle_deg = POLYLINE_FEATURE_ANGLE_DEG if polyline else FEATURE_ANGLE_DEG
        raw = [outer, *holes]
        rings, feats = [], []
        for r, pts in enumerate(raw):
            what = "the outer loop" if r == 0 else f"hole {r}"
            try:
                stored, _, reversed_, _, to_stored = prepare_ring(pts, min_points=3)
            except BoundaryError as exc:
                raise BoundaryError(f"{what}: {exc}") from None
            if r > 0:  # holes clockwise: material on the left
                stored = stored[::-1]
                to_stored = stored.shape[0] - 1 - to_stored
            sharp = np.flatnonzero(np.abs(turning_angles(stored)) > np.radians(feature_angle_deg))
            given = to_stored[np.asarray(features[r], dtype=int)] if features is not None else np.empty(0, int)
            rings.append(np.ascontiguousarray(stored))
            feats.append(np.unique(np.concatenate([sharp, given]).astype(int)))
        outer_poly = shapely.Polygon(rings[0])
        for r, hole in enumerate(rings[1:], start=1):
            hp = shapely.Polygon(hole)
            if not outer_poly.contains(hp):
                raise BoundaryError(f"hole {r} is not inside the outer loop (or touches it): a face's holes must "
                                    "lie strictly inside its outer boundary")
            for s, other in enumerate(rings[1:r], start=1):
                if hp.intersects(shapely.Polygon(other)):
                    raise BoundaryError(f"holes {s} and {r} overlap or touch: merge them into one hole")
        return cls(tuple(rings), tuple(feats), polyline, float(sampling_deviation))

    def with_max_segment(self, length: float) -> "Region":
        """The same region with equally spaced samples inserted into every segment longer than ``length`` (a
        polyline is the same curve; features keep their samples)."""
        region = self
        for r, ring in enumerate(self.rings):
            region, _ = region.subdivided(r, pieces_for_max_length(ring, length))
        return region

    def subdivided(self, r: int, pieces: np.ndarray) -> tuple["Region", np.ndarray]:
        """The same region with segment i of ring r (from sample i to sample i + 1) cut into ``pieces[i]`` equal
        parts (a polyline is the same curve; a sampled curve stays within its sampling tolerance).

        Returns:
            the region, and the new index of every old sample of ring r (features are renumbered with it).
        """
        ring, starts = subdivide_segments(self.rings[r], pieces)
        rings = tuple(ring if k == r else x for k, x in enumerate(self.rings))
        features = tuple(starts[f] if k == r else f for k, f in enumerate(self.features))
        return replace(self, rings=rings, features=features), starts

    @property
    def num_holes(self) -> int:
        return len(self.rings) - 1

    @property
    def diagonal(self) -> float:
        """Diagonal of the bounding box of the outer ring (the reference length of relative errors)."""
        return box_diagonal(self.rings[0])

    def polygon(self):
        """The region as a shapely Polygon with holes."""
        import shapely

        return shapely.Polygon(self.rings[0], [h for h in self.rings[1:]])

    @property
    def area(self) -> float:
        return float(self.polygon().area)

    def __repr__(self) -> str:
        return (f"Region(outer {len(self.rings[0])} samples, {self.num_holes} hole(s), "
                f"{sum(f.size for f in self.features)} features)")
