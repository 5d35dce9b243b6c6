"""A coarse triangulation of a region whose boundary vertices are samples of its rings.

Every ring is cut into arcs at chosen samples (the coarse vertices): the features (sharp turns) first, then, by
bisection in arc length, wherever an arc turns by more than :data:`MAX_ARC_TURN_DEG`, strays from its chord by
more than :data:`MAX_ARC_BULGE` of the chord's length, or is longer than :data:`MAX_CHORD_TO_GAP` times its
distance to the nearest other chord. The polygon of the chords (with holes) is given a quality triangulation
by Shewchuk's Triangle (Ruppert's Delaunay refinement), whose points on the chords become bisections of
their arcs at ring samples: see :func:`triangulate`.

The caller (:mod:`thbcad.layout.patches`) replaces every chord by its arc; where an arc then crosses a cut, it
asks for that arc to be bisected (:meth:`CoarseVertices.bisect`) and triangulates again.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import BoundaryError
from ..geometry.polygon import turning_angles
from .region import Region

__all__ = ["CoarseVertices", "Triangulation", "triangulate", "MAX_ARC_TURN_DEG", "MAX_ARC_BULGE",
           "MIN_TRIANGLE_DEG"]

#: An arc between two coarse vertices turns by at most this much in total (degrees), by default.
MAX_ARC_TURN_DEG = 90.0
#: An arc strays from its chord by at most this fraction of the chord's length.
MAX_ARC_BULGE = 0.15
#: The triangulation's quality bound: Triangle refines every triangle with a smaller angle (degrees), except
#: where the polygon's own angles are smaller. The patches' corners follow the triangles' angles; measured on
#: the outlines (colorado at tol 1e-5: min scaled Jacobian 0.003 at 20 degrees, where obtuse triangles give
#: patch corners of 180 degrees at their centroids; 0.30 at 30).
MIN_TRIANGLE_DEG = 30.0
#: A triangle made of two consecutive arcs meeting at a larger interior angle (degrees) gets a Steiner point.
MAX_EAR_ANGLE_DEG = 150.0
#: An arc meets a cut at no smaller angle than this (degrees), else the arc is bisected.
MIN_ARC_CORNER_DEG = 15.0
#: A chord is at most this many times as long as its distance to the nearest non-adjacent chord (the local
#: feature size), so that the triangles between two loops are not thin.
MAX_CHORD_TO_GAP = 3.0
#: A single segment of a ring is halved for the triangulation only if its halves are at least this share of
#: the shortest chord at the start: near a small angle of the polygon, Triangle asks for the chords at its apex to
#: be split again and again (a random 150-gon: patches of 1e-9 of its diagonal before this floor).
MIN_HALF_SHARE = 0.5


def _arc_lengths(ring: np.ndarray) -> np.ndarray:
    """(n + 1,) arc length at every sample of the closed ring, the last entry the perimeter."""
    seg = np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


@dataclass
class CoarseVertices:
    """The coarse vertices of every ring: ``indices[r]`` sorted sample indices of ring r (at least three)."""

    region: Region
    indices: list[np.ndarray]
    #: single segments are not halved into pieces shorter than this (absolute; set by :meth:`initial`)
    min_half: float = 0.0

    @classmethod
    def initial(cls, region: Region, max_arc_turn_deg: float = MAX_ARC_TURN_DEG) -> "CoarseVertices":
        """Features, at least three per ring, then bisection until every arc is flat (turning by at most
        ``max_arc_turn_deg`` in all, straying from its chord by at most :data:`MAX_ARC_BULGE` of it) and short
        enough."""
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
            coarse._flatten(r, max_arc_turn_deg)
        coarse._fit_to_gaps()
        coarse.min_half = MIN_HALF_SHARE * min(
            float(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1).min()) for c in coarse.polygon_rings())
        return coarse

    def _chords(self) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
        """Every arc's chord as a shapely line (made in one call) and its (ring, start, end), in the order of
        :meth:`arcs`."""
        import shapely

        ends, owners = [], []
        for r, ring in enumerate(self.region.rings):
            idx = self.indices[r]
            following = np.roll(idx, -1)
            ends.append(np.stack([ring[idx], ring[following]], axis=1))
            owners += [(r, s, e) for s, e in zip(idx.tolist(), following.tolist())]
        return shapely.linestrings(np.concatenate(ends)), owners

    def _fit_to_gaps(self, max_rounds: int = 12) -> None:
        """Bisect every arc whose chord is longer than :data:`MAX_CHORD_TO_GAP` times its distance to the
        nearest chord that does not share a vertex with it."""
        import shapely

        for _ in range(max_rounds):
            lines, owners = self._chords()
            tree = shapely.STRtree(lines)
            # every (chord, chord nearer than its length / MAX_CHORD_TO_GAP) at once; a pair sharing a vertex
            # (the same ring, an end in common) does not count
            i, j = tree.query(lines, predicate="dwithin", distance=shapely.length(lines) / MAX_CHORD_TO_GAP)
            o = np.asarray(owners)
            shared = (o[i, 0] == o[j, 0]) & ((o[i, 1] == o[j, 1]) | (o[i, 1] == o[j, 2])
                                             | (o[i, 2] == o[j, 1]) | (o[i, 2] == o[j, 2]))
            if not self._bisect_many([owners[k][:2] for k in np.unique(i[(i != j) & ~shared]).tolist()]):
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

    def split_single_segments(self) -> bool:
        """Insert the midpoint of every arc that is a single segment of its ring (a polyline is the same curve),
        so that every arc has a middle sample; False if there was none."""
        n = [ring.shape[0] for ring in self.region.rings]
        return self._split_segments([(r, start) for r in range(len(n)) for start, end in self.arcs(r)
                                     if (end - start) % n[r] == 1])

    def _split_segments(self, arcs: Sequence[tuple[int, int]]) -> bool:
        """Insert the midpoint of the arcs (ring, start) that are single segments of their rings (their starts
        before the insertion); False if there was none. Their midpoints are samples, not coarse vertices."""
        changed = False
        for r, ring in enumerate(self.region.rings):
            single = [start for k, start in arcs if k == r]
            if single:
                pieces = np.ones(ring.shape[0], dtype=int)
                pieces[single] = 2
                self.region, new_index = self.region.subdivided(r, pieces)
                self.indices[r] = new_index[self.indices[r]]
                changed = True
        return changed

    def bisect_all(self, arcs: Sequence[tuple[int, int]]) -> bool:
        """Bisect every arc (ring, start), its starts read before any change; an arc that is a single segment
        of its ring gets its midpoint inserted first (a polyline is the same curve) if its halves are no shorter
        than :attr:`min_half`. False if nothing changed."""
        arcs = sorted(set(arcs))
        rings = self.region.rings
        shortest = 2.0 * self.min_half
        single = {(r, s) for r, s in arcs if (self._end(r, s) - s) % rings[r].shape[0] == 1
                  and np.linalg.norm(rings[r][self._end(r, s)] - rings[r][s]) >= shortest}
        changed = self._bisect_many([(r, s) for r, s in arcs if (r, s) not in single])
        if not single:
            return changed
        # the arcs' starts move with the insertion: renumber them through the ring's new indices
        old = [idx.copy() for idx in self.indices]
        self._split_segments(sorted(single))
        self._bisect_many([(r, int(self.indices[r][np.searchsorted(old[r], s)])) for r, s in sorted(single)])
        return True

    def _end(self, r: int, start: int) -> int:
        """The end sample of the arc of ring r that starts at sample ``start``."""
        idx = self.indices[r]
        return int(idx[(int(np.searchsorted(idx, start)) + 1) % idx.size])

    def bisect(self, r: int, start: int) -> bool:
        """Add the middle of the arc of ring r that starts at sample ``start``; False if it cannot be split."""
        return self._bisect_many([(r, start)])

    def _bisect_many(self, arcs: Sequence[tuple[int, int]]) -> bool:
        """Add the middle of every one of the distinct arcs (ring, start), all found before any is added (an
        arc's middle does not depend on the other arcs); False if none can be split."""
        added: list[list[int]] = [[] for _ in self.indices]
        for r, start in arcs:
            mid = self.middle(r, start, self._end(r, start))
            if mid is not None:
                added[r].append(mid)
        for r, mids in enumerate(added):
            if mids:
                self.indices[r] = np.unique(np.concatenate([self.indices[r], mids]))
        return any(added)

    def _flatten(self, r: int, max_arc_turn_deg: float) -> None:
        ring = self.region.rings[r]
        turn = np.abs(turning_angles(ring))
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
                if (total_turn > max_arc_turn_deg or bulge > MAX_ARC_BULGE * chord) and self.bisect(r, start):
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


def _triangle(coarse: CoarseVertices, steiner: list[np.ndarray], split_chords: bool
              ) -> tuple[Triangulation, list[tuple[int, int]]]:
    """The constrained quality triangulation of the chord polygon (holes too) and the given Steiner points by
    Shewchuk's Triangle (through the ``triangle`` package): every angle at least :data:`MIN_TRIANGLE_DEG` where
    the polygon's angles allow. With ``split_chords`` Triangle may put points on the chords (Ruppert's
    encroachment rule); the arcs (ring, start) whose chords it split are returned, to be bisected at their
    samples. Without, the chords stay whole edges (Triangle's switch Y) and the list is empty."""
    import shapely
    import triangle

    rings = coarse.polygon_rings()
    poly = shapely.Polygon(rings[0], rings[1:])
    if not poly.is_valid:
        raise _InvalidCoarsePolygon(shapely.is_valid_reason(poly))
    vertex_of = [(r, int(i)) for r, idx in enumerate(coarse.indices) for i in idx]  # chord k starts at vertex k
    starts = np.cumsum([0] + [ring.shape[0] for ring in rings])
    segments = np.concatenate([np.column_stack([np.arange(a, b), np.roll(np.arange(a, b), -1)])
                               for a, b in zip(starts[:-1], starts[1:])])
    given = np.vstack([*rings, *(np.asarray(steiner).reshape(-1, 2),)])
    data = {"vertices": given, "segments": segments, "segment_markers": np.arange(2, segments.shape[0] + 2)}
    if len(rings) > 1:  # a seed inside every hole's chord polygon
        data["holes"] = np.array([shapely.Polygon(h).representative_point().coords[0] for h in rings[1:]])
    out = triangle.triangulate(data, f"pq{MIN_TRIANGLE_DEG}Q" + ("" if split_chords else "Y"))
    vertices, triangles = out["vertices"], np.asarray(out["triangles"], dtype=np.int64)
    vertex_of += [(-1, k) for k in range(vertices.shape[0] - len(vertex_of))]
    p = vertices[triangles]
    cw = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]) < 0
    triangles[cw] = triangles[cw][:, [0, 2, 1]]
    split = []
    if split_chords:
        pieces = np.bincount(np.asarray(out["segment_markers"]).ravel() - 2, minlength=segments.shape[0])
        split = [vertex_of[k] for k in np.flatnonzero(pieces > 1).tolist()]
    return Triangulation(vertices, tuple(vertex_of), np.ascontiguousarray(triangles)), split


class _InvalidCoarsePolygon(Exception):
    """The polygon of the chords crosses itself (an arc too coarse near another ring)."""


def _repair_invalid(coarse: CoarseVertices) -> bool:
    """Bisect every arc whose chord crosses or touches another chord; False if none could be bisected."""
    import shapely

    chords, owners = coarse._chords()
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
    return coarse.bisect_all([owners[k][:2] for k in sorted(bad)])


def _chord_circles(chord_rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(centres, radii) of the diametral circles of every chord, ring by ring in arc order."""
    ends = np.vstack([np.column_stack([r, np.roll(r, -1, axis=0)]) for r in chord_rings])  # chords a -> b
    return 0.5 * (ends[:, :2] + ends[:, 2:]), 0.5 * np.linalg.norm(ends[:, 2:] - ends[:, :2], axis=1)


def _ccw_angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles in degrees turning directions a (m, 2) counter-clockwise into directions b, in (-180, 180]."""
    return np.degrees(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))


def _fix_arc_corners(coarse: CoarseVertices, tri: Triangulation, steiner: list[np.ndarray]) -> bool:
    """Repair the triangle corners whose patch would get a bad angle where an arc meets it (angles measured
    along the ring's samples, not the chords):

    * two consecutive arcs of a ring meeting at an interior angle above :data:`MAX_EAR_ANGLE_DEG` (on a smooth
      ring about 180): a Steiner point inside the triangle, or, where it would lie outside the polygon or
      encroach on a chord, both arcs bisected;
    * an arc leaving the corner at less than :data:`MIN_ARC_CORNER_DEG` from the triangle's other edge there
      (a cut nearly tangent to a circle): the arc is bisected, so its chord follows it more closely.

    Returns whether anything was changed."""
    import shapely

    rings = coarse.region.rings
    chord_rings = coarse.polygon_rings()
    poly = shapely.Polygon(chord_rings[0], chord_rings[1:])
    mid, half = _chord_circles(chord_rings)
    # every triangle corner v with its neighbours u (before) and w (after), triangle by triangle
    v = tri.triangles.ravel()
    u, w = tri.triangles[:, [2, 0, 1]].ravel(), tri.triangles[:, [1, 2, 0]].ravel()
    of = np.asarray(tri.vertex_of, dtype=np.int64).reshape(-1, 2)
    ring_of, sample_of = of[:, 0], of[:, 1]
    r, i = ring_of[v], sample_of[v]
    prev_i, next_i = np.zeros_like(i), np.zeros_like(i)
    tangent_out, tangent_back = np.zeros((v.size, 2)), np.zeros((v.size, 2))
    for k, (ring, idx) in enumerate(zip(rings, coarse.indices)):
        on = r == k
        pos = np.searchsorted(idx, i[on])
        prev_i[on], next_i[on] = idx[pos - 1], idx[(pos + 1) % idx.size]
        n = ring.shape[0]
        tangent_out[on] = ring[(i[on] + 1) % n] - ring[i[on]]  # along the ring, away from v
        tangent_back[on] = ring[(i[on] - 1) % n] - ring[i[on]]  # against the ring, away from v
    on_ring = r >= 0
    arc_out = on_ring & (ring_of[w] == r) & (sample_of[w] == next_i)  # v -> w: the chord of the arc leaving v
    arc_in = on_ring & (ring_of[u] == r) & (sample_of[u] == prev_i)  # u -> v: the chord of the arc arriving
    pv, pu, pw = tri.vertices[v], tri.vertices[u], tri.vertices[w]
    ear = arc_out & arc_in
    changed, flat_ears = False, set()
    for c in np.flatnonzero(ear & (_ccw_angles(tangent_out, tangent_back) > MAX_EAR_ANGLE_DEG)).tolist():
        # an apex over v, inward: outside the diametral circles of the two chords at v
        along = tangent_out[c] - tangent_back[c]
        inward = np.array([-along[1], along[0]]) / np.linalg.norm(along)
        point = pv[c] + 0.75 * max(np.linalg.norm(pu[c] - pv[c]), np.linalg.norm(pw[c] - pv[c])) * inward
        if shapely.contains_xy(poly, point[0], point[1]) and not np.any(np.linalg.norm(mid - point, axis=1) < half):
            steiner.append(point)
            changed = True
        else:  # no room for the apex (heart2p: a 178-degree patch corner): both arcs are bisected instead
            flat_ears.update({(int(r[c]), int(prev_i[c])), (int(r[c]), int(i[c]))})
    leaving = arc_out & ~ear & (_ccw_angles(tangent_out, pu - pv) < MIN_ARC_CORNER_DEG)
    arriving = arc_in & ~ear & (_ccw_angles(pw - pv, tangent_back) < MIN_ARC_CORNER_DEG)
    # bisected after the pass, which reads the current arcs
    arcs = flat_ears | set(zip(r[leaving].tolist(), i[leaving].tolist())) | set(zip(r[arriving].tolist(),
                                                                                    prev_i[arriving].tolist()))
    return coarse.bisect_all(list(arcs)) or changed


def triangulate(coarse: CoarseVertices, max_rounds: int = 60) -> Triangulation:
    """A quality triangulation of the coarse polygon whose boundary vertices are ring samples: Triangle
    (J. R. Shewchuk, "Triangle: engineering a 2D quality mesh generator and Delaunay triangulator", 1996;
    Ruppert's refinement, "A Delaunay refinement algorithm for quality 2-dimensional mesh generation",
    J. Algorithms 18, 1995) refines it to :data:`MIN_TRIANGLE_DEG`; where it needs a point on a chord, the chord's
    arc is bisected at its middle sample instead (a single segment at its midpoint) and the polygon triangulated
    again, until no chord is split (where no split chord can be bisected, once more with the chords kept
    whole). Arcs whose chords cross are bisected
    first, the arc corners repaired (:func:`_fix_arc_corners`), and an odd number of triangles gets its longest
    chord bisected, so that the triangles can be paired into quadrilaterals. ``coarse`` is updated in place."""
    steiner: list[np.ndarray] = []
    tri = None
    for _ in range(max_rounds):
        try:
            tri, split = _triangle(coarse, steiner, split_chords=True)
            if split:  # bisected and triangulated again, else triangulated with the chords kept whole
                if coarse.bisect_all(split):
                    continue
                tri, _ = _triangle(coarse, steiner, split_chords=False)
        except _InvalidCoarsePolygon as exc:
            if not _repair_invalid(coarse):
                raise BoundaryError(f"the face's loops are too close to be cut into patches ({exc})") from None
            continue
        if _fix_arc_corners(coarse, tri, steiner):
            continue
        if len(tri.triangles) % 2:
            longest = max(((float(np.linalg.norm(coarse.region.rings[r][e] - coarse.region.rings[r][s])), r, s)
                           for r in range(len(coarse.region.rings)) for s, e in coarse.arcs(r)))
            if coarse.bisect_all([longest[1:]]):
                continue
        return tri
    if tri is None:
        raise BoundaryError("the face's loops could not be triangulated; report this face")
    return tri
