"""A coarse triangulation of a region whose vertices are samples of its rings.

Every ring is cut into arcs at chosen samples (the coarse vertices): the features (sharp turns) first, then, by
bisection in arc length, wherever an arc turns by more than :data:`MAX_ARC_TURN_DEG` or strays from its chord by
more than :data:`MAX_ARC_BULGE` of the chord's length. The polygon of the chords (with holes) is triangulated by
a constrained Delaunay triangulation (shapely / GEOS, ``constrained_delaunay_triangles``), which maximises the
smallest angle over the triangulations of those vertices. A triangle whose smallest angle is below
:data:`MIN_TRIANGLE_DEG` has the longest of its chord edges bisected, and the triangulation is repeated.

The caller (:mod:`thbcad.layout.patches`) replaces every chord by its arc; where an arc then crosses a cut, it
asks for that arc to be bisected (:meth:`CoarseVertices.bisect`) and triangulates again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BoundaryError
from .region import Region, _turning

__all__ = ["CoarseVertices", "Triangulation", "triangulate", "MAX_ARC_TURN_DEG", "MAX_ARC_BULGE",
           "MIN_TRIANGLE_DEG"]

#: An arc between two coarse vertices turns by at most this much in total (degrees).
MAX_ARC_TURN_DEG = 90.0
#: An arc strays from its chord by at most this fraction of the chord's length.
MAX_ARC_BULGE = 0.15
#: Triangles with a smaller angle (degrees) get a chord edge bisected when they have one.
MIN_TRIANGLE_DEG = 20.0
#: A chord is at most this many times as long as its distance to the nearest non-adjacent chord (the local
#: feature size), so that the triangles between two loops are not thin.
MAX_CHORD_TO_GAP = 3.0
#: Rounds of bisection for thin triangles (each round bisects at most one chord per thin triangle).
QUALITY_ROUNDS = 4


def _arc_lengths(ring: np.ndarray) -> np.ndarray:
    """(n + 1,) arc length at every sample of the closed ring, the last entry the perimeter."""
    seg = np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


@dataclass
class CoarseVertices:
    """The coarse vertices of every ring: ``indices[r]`` sorted sample indices of ring r (at least three)."""

    region: Region
    indices: list[np.ndarray]

    @classmethod
    def initial(cls, region: Region) -> "CoarseVertices":
        """Features, at least three per ring, then bisection until every arc is flat and short enough."""
        out = []
        for ring, feats in zip(region.rings, region.features):
            idx = np.asarray(feats, dtype=int)
            if idx.size < 3:
                s = _arc_lengths(ring)
                targets = (s[idx[0]] if idx.size else 0.0) + s[-1] * np.arange(3) / 3.0
                extra = np.searchsorted(s[:-1], np.mod(targets, s[-1]))
                idx = np.unique(np.concatenate([idx, np.minimum(extra, ring.shape[0] - 1)]))
            out.append(idx)
        coarse = cls(region, out)
        for r in range(len(region.rings)):
            coarse._flatten(r)
        coarse._fit_to_gaps()
        return coarse

    def _chords(self) -> tuple[list, list[tuple[int, int, int]]]:
        import shapely

        lines, owners = [], []
        for r, ring in enumerate(self.region.rings):
            for start, end in self.arcs(r):
                lines.append(shapely.LineString([ring[start], ring[end]]))
                owners.append((r, start, end))
        return lines, owners

    def _fit_to_gaps(self, max_rounds: int = 12) -> None:
        """Bisect every arc whose chord is longer than :data:`MAX_CHORD_TO_GAP` times its distance to the
        nearest chord that does not share a vertex with it."""
        import shapely

        for _ in range(max_rounds):
            lines, owners = self._chords()
            tree = shapely.STRtree(lines)
            ends = [{(o[0], o[1]), (o[0], o[2])} for o in owners]
            split = False
            for i, line in enumerate(lines):
                near = tree.query(line, predicate="dwithin", distance=line.length / MAX_CHORD_TO_GAP)
                if any(j != i and not (ends[i] & ends[j]) for j in near):
                    split |= self.bisect(owners[i][0], owners[i][1])
            if not split:
                return

    def arcs(self, r: int) -> list[tuple[int, int]]:
        """(start, end) sample indices of the arcs of ring r (end < start for the arc that wraps around)."""
        idx = self.indices[r]
        return [(int(idx[k]), int(idx[(k + 1) % idx.size])) for k in range(idx.size)]

    def arc_samples(self, r: int, start: int, end: int) -> np.ndarray:
        """Sample indices of ring r from ``start`` to ``end`` inclusive, along the ring's direction."""
        n = self.region.rings[r].shape[0]
        return np.mod(np.arange(start, start + (end - start) % n + 1), n)

    def middle(self, r: int, start: int, end: int) -> int | None:
        """The sample nearest to the middle (by arc length) of an arc, None if the arc has no inner sample."""
        ids = self.arc_samples(r, start, end)
        if ids.size < 3:
            return None
        pts = self.region.rings[r][ids]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        k = int(np.clip(np.argmin(np.abs(s - 0.5 * s[-1])), 1, ids.size - 2))
        return int(ids[k])

    def bisect(self, r: int, start: int) -> bool:
        """Add the middle of the arc of ring r that starts at sample ``start``; False if it cannot be split."""
        idx = self.indices[r]
        k = int(np.searchsorted(idx, start))
        end = int(idx[(k + 1) % idx.size])
        mid = self.middle(r, start, end)
        if mid is None:
            return False
        self.indices[r] = np.unique(np.append(idx, mid))
        return True

    def _flatten(self, r: int) -> None:
        ring = self.region.rings[r]
        turn = np.abs(_turning(ring))
        changed = True
        while changed:
            changed = False
            for start, end in self.arcs(r):
                ids = self.arc_samples(r, start, end)
                a, b = ring[start], ring[end]
                chord = float(np.linalg.norm(b - a))
                inner = ids[1:-1]
                total_turn = float(np.degrees(turn[inner].sum())) if inner.size else 0.0
                if chord > 0.0 and inner.size:
                    d = b - a
                    bulge = float(np.abs((ring[inner, 0] - a[0]) * d[1] - (ring[inner, 1] - a[1]) * d[0]).max()) / chord
                else:
                    bulge = np.inf if inner.size else 0.0
                if (total_turn > MAX_ARC_TURN_DEG or bulge > MAX_ARC_BULGE * chord) and self.bisect(r, start):
                    changed = True

    def polygon_rings(self) -> list[np.ndarray]:
        return [ring[idx] for ring, idx in zip(self.region.rings, self.indices)]


@dataclass(frozen=True)
class Triangulation:
    """Triangles of the coarse polygon: ``vertices`` (m, 2) with ``vertex_of[k] = (ring, sample)``, and
    ``triangles`` (t, 3) vertex indices, counter-clockwise."""

    vertices: np.ndarray
    vertex_of: tuple[tuple[int, int], ...]
    triangles: np.ndarray

    def angles(self) -> np.ndarray:
        """(t, 3) interior angles in degrees at the three vertices of every triangle."""
        p = self.vertices[self.triangles]
        out = np.empty(self.triangles.shape)
        for k in range(3):
            u = p[:, (k + 1) % 3] - p[:, k]
            w = p[:, (k + 2) % 3] - p[:, k]
            cos = np.sum(u * w, axis=1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
            out[:, k] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        return out


def _constrained_delaunay(coarse: CoarseVertices) -> Triangulation:
    import shapely

    rings = coarse.polygon_rings()
    poly = shapely.Polygon(rings[0], rings[1:])
    if not poly.is_valid:
        raise _InvalidCoarsePolygon(shapely.is_valid_reason(poly))
    lookup = {}
    vertices, vertex_of = [], []
    for r, (ring, idx) in enumerate(zip(rings, coarse.indices)):
        for point, i in zip(ring, idx):
            lookup[(float(point[0]), float(point[1]))] = len(vertices)
            vertices.append(point)
            vertex_of.append((r, int(i)))
    tris = []
    for tri in shapely.constrained_delaunay_triangles(poly).geoms:
        xy = np.asarray(tri.exterior.coords)[:3]
        try:
            ids = [lookup[(float(x), float(y))] for x, y in xy]
        except KeyError:  # GEOS never adds points; guard against it all the same
            raise BoundaryError("the triangulation of the face added a vertex; report this face") from None
        a, b, c = (vertices[i] for i in ids)
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) < 0:
            ids = [ids[0], ids[2], ids[1]]
        tris.append(ids)
    return Triangulation(np.asarray(vertices, dtype=float), tuple(vertex_of), np.asarray(tris, dtype=int))


class _InvalidCoarsePolygon(Exception):
    """The polygon of the chords crosses itself (an arc too coarse near another ring)."""


def _repair_invalid(coarse: CoarseVertices) -> bool:
    """Bisect every arc whose chord crosses or touches another chord; False if none could be bisected."""
    import shapely

    chords, owners = [], []
    for r in range(len(coarse.region.rings)):
        ring = coarse.region.rings[r]
        for start, end in coarse.arcs(r):
            chords.append(shapely.LineString([ring[start], ring[end]]))
            owners.append((r, start))
    tree = shapely.STRtree(chords)
    bad = set()
    for i, j in zip(*tree.query(chords, predicate="intersects")):
        if i >= j:
            continue
        shared = {tuple(chords[i].coords[0]), tuple(chords[i].coords[-1])} & {
            tuple(chords[j].coords[0]), tuple(chords[j].coords[-1])}
        if shared and chords[i].intersection(chords[j]).geom_type == "Point":
            continue  # consecutive chords meeting at their common vertex
        bad.update((i, j))
    return any([coarse.bisect(*owners[k]) for k in sorted(bad)])


def _chord_edges(tri: Triangulation, coarse: CoarseVertices) -> dict[tuple[int, int], tuple[int, int]]:
    """(vertex a, vertex b) -> (ring, start sample) for every triangle edge that is the chord of an arc, with
    a -> b the ring's direction."""
    out = {}
    for r in range(len(coarse.region.rings)):
        for start, end in coarse.arcs(r):
            out[(start, end, r)] = (r, start)
    where = {v: k for k, v in enumerate(tri.vertex_of)}
    edges = {}
    for (start, end, r), owner in out.items():
        a, b = where.get((r, start)), where.get((r, end))
        if a is not None and b is not None:
            edges[(a, b)] = owner
    return edges


def triangulate(coarse: CoarseVertices, max_rounds: int = 12) -> Triangulation:
    """Constrained Delaunay triangulation of the coarse polygon, with arcs bisected where the chord polygon
    crosses itself and where a triangle is thinner than :data:`MIN_TRIANGLE_DEG` (see the module docstring).
    ``coarse`` is updated in place."""
    quality_rounds = 0
    for _ in range(max_rounds):
        try:
            tri = _constrained_delaunay(coarse)
        except _InvalidCoarsePolygon as exc:
            if not _repair_invalid(coarse):
                raise BoundaryError(f"the face's loops are too close to be cut into patches ({exc})") from None
            continue
        if quality_rounds >= QUALITY_ROUNDS:
            return tri
        quality_rounds += 1
        chords = _chord_edges(tri, coarse)
        angles = tri.angles()
        split = False
        for t in np.flatnonzero(angles.min(axis=1) < MIN_TRIANGLE_DEG):
            ids = tri.triangles[t]
            edges = [(ids[k], ids[(k + 1) % 3]) for k in range(3)]
            longest = max(edges, key=lambda e: float(np.linalg.norm(tri.vertices[e[0]] - tri.vertices[e[1]])))
            if longest in chords:  # longest-edge bisection, where that edge is on a loop
                split |= coarse.bisect(*chords[longest])
        if not split:
            return tri
    return _constrained_delaunay(coarse)
