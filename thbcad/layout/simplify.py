"""A polyline region simplified within a share of the tolerance, so that features smaller than it are merged.

A GIS outline has clusters of vertices far closer together than any tolerance a user asks for (colorado: steps
of 2e-4 units on a 750-unit state, 3e-7 of its diagonal). Every sharp turn is a patch corner of the layout
(:mod:`thbcad.layout.region`), and a turn of a few millimetres beside kilometre-long sides leaves the
triangulation thin triangles that no refinement within its budget repairs; their patches are slivers. Such
a step is invisible at the tolerance: the region's rings are simplified first (shapely's topology-preserving
Douglas-Peucker, GEOS ``TopologyPreservingSimplifier``, which keeps a subsequence of the vertices and no ring
crossing another), the layout and the patch maps are made for the simplified rings, and the patches are fitted
to the tolerance minus the simplification's own distance, so that the map's boundary is within the tolerance
of the input (the Hausdorff distance obeys the triangle inequality).

The distance is bounded exactly (:func:`simplified`): every simplified segment AB replaces a chain of the
input from A to B. A point of a chain segment is at most as far from AB as the farther of its two ends (the
distance to a segment is convex along a line), and a point X of AB is at most as far from the chain as the
chain's vertices are from the line AB (the chain runs from A to B, so it crosses the perpendicular to AB at X,
at a point no farther from the line than its vertices are). So the largest distance of a chain vertex from its
segment bounds the two-sided Hausdorff distance between the rings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import BoundaryError
from ..geometry.polygon import turning_angles
from .region import Region

__all__ = ["Simplification", "simplified", "SIMPLIFICATION_SHARE"]

#: Share of a polyline face's tolerance (an absolute length: the tolerance times the diagonal) that the
#: simplification of its rings may use; the patches are fitted to what is left. Measured on colorado (501
#: vertices): share 0.25 at tol 1e-4 leaves 166 vertices, 142 patches instead of 774 and 3.2 s; at tol 1e-5,
#: 320 vertices, 592 patches, as fast as without (0.5 made the patches' fits miss their halved tolerance).
SIMPLIFICATION_SHARE = 0.25
#: The simplified rings may turn more sharply than the input does, but never at an angle below this (degrees)
#: between two segments: above it the layout's 30-degree triangles fit (oklahoma at 1e-4: 34.9 degrees at the
#: sharpest before, 33.4 after, 926 of its 2,646 vertices dropped).
SHARPEST_KEPT_DEG = 30.0


@dataclass(frozen=True)
class Simplification:
    """``region``: the simplified region (the input's when nothing was removed); ``bound``: an upper bound of
    the Hausdorff distance between its rings and the input's (absolute units, 0 when nothing was removed);
    ``vertices``: (input, simplified) vertex counts over all rings."""

    region: Region
    bound: float
    vertices: tuple[int, int]

    @classmethod
    def none(cls, region: Region) -> "Simplification":
        """The region as it is: nothing removed."""
        count = sum(r.shape[0] for r in region.rings)
        return cls(region, 0.0, (count, count))

    def to_dict(self, diagonal: float) -> dict:
        return {"vertices_before": self.vertices[0], "vertices_after": self.vertices[1],
                "hausdorff_bound": self.bound / diagonal}


def _chain_bound(ring: np.ndarray, kept: np.ndarray) -> float:
    """Largest distance of a vertex of ``ring`` from the segment between the kept vertices (sorted indices)
    that enclose it (module docstring)."""
    n = ring.shape[0]
    out = 0.0
    for a, b in zip(kept, np.roll(kept, -1)):
        inner = np.mod(np.arange(a + 1, a + (b - a) % n), n)
        if inner.size == 0:
            continue
        p, q = ring[a], ring[b]
        d = q - p
        t = np.clip((ring[inner] - p) @ d / max(float(d @ d), np.finfo(float).tiny), 0.0, 1.0)
        out = max(out, float(np.linalg.norm(ring[inner] - (p + t[:, None] * d), axis=1).max()))
    return out


def _sharpest(rings) -> float:
    """The smallest angle (radians) between the two segments at any vertex of the rings."""
    return min(float(np.min(np.pi - np.abs(turning_angles(r)))) for r in rings)


def _kept_indices(ring: np.ndarray, simple: np.ndarray) -> np.ndarray | None:
    """Sorted indices into ``ring`` of the vertices of ``simple`` (exact copies), None unless they are a
    cyclic subsequence of ``ring`` in either direction."""
    index = {tuple(p): i for i, p in enumerate(ring.tolist())}
    try:
        idx = np.array([index[tuple(p)] for p in simple.tolist()])
    except KeyError:
        return None
    for order in (idx, idx[::-1]):
        start = int(np.argmin(order))
        rolled = np.roll(order, -start)
        if np.all(np.diff(rolled) > 0):
            return rolled
    return None


def simplified(region: Region, distance: float) -> Simplification:
    """The region with its polyline rings simplified by at most ``distance`` (shapely, topology preserved), its
    features recomputed (every sharp turn of the simplified rings), and the exact bound of the distance moved
    (module docstring). The input region comes back unchanged where nothing is removed, where the result would
    not be a valid region with the same holes, where it is not made of the input's vertices, where it turns
    more sharply somewhere than the input does anywhere, or where the bound exceeds ``distance``."""
    import shapely

    unchanged = Simplification.none(region)
    count = unchanged.vertices[0]
    if not region.polyline or not distance > 0.0:
        return unchanged
    shape = region.polygon().simplify(distance, preserve_topology=True)
    if not isinstance(shape, shapely.Polygon) or not shape.is_valid or len(shape.interiors) != region.num_holes:
        return unchanged
    simple = [np.asarray(shape.exterior.coords)[:-1], *(np.asarray(h.coords)[:-1] for h in shape.interiors)]
    if sum(s.shape[0] for s in simple) == count or any(s.shape[0] < 3 for s in simple):
        return unchanged
    # no sharper turn than the input has, or than SHARPEST_KEPT_DEG: dropping the vertices of a narrow bay can
    # leave a needle (valid, but of a far smaller angle; west_virginia at 1e-5: a layout that fails after 170 s)
    if _sharpest(simple) < min(_sharpest(region.rings), math.radians(SHARPEST_KEPT_DEG)) * (1.0 - 1e-9):
        return unchanged
    # the holes may come back in another order: each is matched to the input hole whose vertices it keeps
    bound = 0.0
    rings = list(region.rings)
    for s in simple:
        matches = [(r, k) for r, ring in enumerate(rings) if (k := _kept_indices(ring, s)) is not None]
        if len(matches) != 1:
            return unchanged
        r, kept = matches[0]
        bound = max(bound, _chain_bound(rings[r], kept))
    # GEOS may leave a vertex farther than asked across a ring's seam (a hypothesis example: 0.0097 for 0.0078);
    # the share of the tolerance is then not kept
    if bound > distance:
        return unchanged
    try:
        out = Region.from_rings(simple[0], simple[1:], polyline=True)
    except BoundaryError:
        return unchanged
    return Simplification(out, bound, (count, sum(s.shape[0] for s in simple)))
