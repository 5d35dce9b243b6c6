"""A coarse triangulation of a region whose boundary vertices are samples of its rings.

Every ring is cut into arcs at chosen samples (the coarse vertices): the features (sharp turns) first, then, by
bisection in arc length, wherever an arc turns by more than :data:`MAX_ARC_TURN_DEG`, strays from its chord by
more than :data:`MAX_ARC_BULGE` of the chord's length, or is longer than :data:`MAX_CHORD_TO_GAP` times its
distance to the nearest other chord. The polygon of the chords (with holes) is triangulated by a conforming
Delaunay triangulation with Steiner points inside, refined in the manner of Ruppert, "A Delaunay refinement
algorithm for quality 2-dimensional mesh generation", J. Algorithms 18 (1995): see :func:`triangulate`.

The caller (:mod:`thbcad.layout.patches`) replaces every chord by its arc; where an arc then crosses a cut, it
asks for that arc to be bisected (:meth:`CoarseVertices.bisect`) and triangulates again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BoundaryError
from ..geometry.polygon import turning_angles
from .region import Region

__all__ = ["CoarseVertices", "Triangulation", "triangulate", "MAX_ARC_TURN_DEG", "MAX_ARC_BULGE",
           "MIN_TRIANGLE_DEG"]

#: An arc between two coarse vertices turns by at most this much in total (degrees).
MAX_ARC_TURN_DEG = 90.0
#: An arc strays from its chord by at most this fraction of the chord's length.
MAX_ARC_BULGE = 0.15
#: Triangles with a smaller angle (degrees) are refined (:func:`triangulate`).
MIN_TRIANGLE_DEG = 20.0
#: A triangle made of two consecutive arcs meeting at a larger interior angle (degrees) gets a Steiner point.
MAX_EAR_ANGLE_DEG = 150.0
#: Times the rings may get samples inserted so that missing chords can be bisected.
MAX_DENSIFICATIONS = 3
#: An arc meets a cut at no smaller angle than this (degrees), else the arc is bisected.
MIN_ARC_CORNER_DEG = 15.0
#: A chord is at most this many times as long as its distance to the nearest non-adjacent chord (the local
#: feature size), so that the triangles between two loops are not thin.
MAX_CHORD_TO_GAP = 3.0
#: The refinement adds at most this many vertices (Steiner points and bisections) per vertex it starts with,
#: and at least 16: near small angles of the input, Delaunay refinement would otherwise never stop.
REFINEMENT_BUDGET = 1.0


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
            lines = np.asarray(lines, dtype=object)
            tree = shapely.STRtree(lines)
            # every (chord, chord nearer than its length / MAX_CHORD_TO_GAP) at once; a pair sharing a vertex
            # (the same ring, an end in common) does not count
            i, j = tree.query(lines, predicate="dwithin", distance=shapely.length(lines) / MAX_CHORD_TO_GAP)
            o = np.asarray(owners)
            shared = (o[i, 0] == o[j, 0]) & ((o[i, 1] == o[j, 1]) | (o[i, 1] == o[j, 2])
                                             | (o[i, 2] == o[j, 1]) | (o[i, 2] == o[j, 2]))
            split = False
            for k in np.unique(i[(i != j) & ~shared]).tolist():
                split |= self.bisect(owners[k][0], owners[k][1])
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

    def split_single_segments(self) -> bool:
        """Insert the midpoint of every arc that is a single segment of its ring (a polyline is the same curve),
        so that every arc has a middle sample; False if there was none."""
        changed = False
        for r, ring in enumerate(self.region.rings):
            n = ring.shape[0]
            single = [start for start, end in self.arcs(r) if (end - start) % n == 1]
            if single:
                pieces = np.ones(n, dtype=int)
                pieces[single] = 2
                self.region, new_index = self.region.subdivided(r, pieces)
                self.indices[r] = new_index[self.indices[r]]
                changed = True
        return changed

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


def _delaunay(coarse: CoarseVertices, steiner: list[np.ndarray]) -> tuple[Triangulation, list[tuple[int, int]]]:
    """Delaunay triangulation (scipy / Qhull) of the coarse vertices and the Steiner points, restricted to the
    chord polygon, and the arcs (ring, start) whose chord is not an edge of it (to be bisected)."""
    import shapely
    from scipy.spatial import Delaunay

    rings = coarse.polygon_rings()
    poly = shapely.Polygon(rings[0], rings[1:])
    if not poly.is_valid:
        raise _InvalidCoarsePolygon(shapely.is_valid_reason(poly))
    vertex_of = [(r, int(i)) for r, idx in enumerate(coarse.indices) for i in idx]
    vertex_of += [(-1, k) for k in range(len(steiner))]
    vertices = np.vstack([*rings, *(np.asarray(steiner).reshape(-1, 2),)])
    # four far points make the convex hull, so that no vertex of the region lies on it: collinear vertices on
    # the hull (a straight border subdivided) otherwise give flat triangles of three of them (pennsylvania
    # simplified to 300 vertices: a layout that failed); the triangles at the far points lie outside
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    reach = 10.0 * float(np.linalg.norm(hi - lo))
    far = (lo + hi) / 2 + reach * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    simplices = Delaunay(np.vstack([vertices, far])).simplices
    simplices = simplices[np.all(simplices < len(vertices), axis=1)]
    p = vertices[simplices]
    centre = p.mean(axis=1)
    simplices = simplices[shapely.contains_xy(poly, centre[:, 0], centre[:, 1])]
    p = vertices[simplices]
    cw = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]) < 0
    simplices[cw] = simplices[cw][:, [0, 2, 1]]
    edges = {(min(t[k], t[(k + 1) % 3]), max(t[k], t[(k + 1) % 3])) for t in simplices.tolist() for k in range(3)}
    where = {v: k for k, v in enumerate(vertex_of)}
    missing = []
    for r in range(len(rings)):
        for start, end in coarse.arcs(r):
            a, b = where[(r, start)], where[(r, end)]
            if (min(a, b), max(a, b)) not in edges:
                missing.append((r, start))
    return Triangulation(vertices, tuple(vertex_of), np.ascontiguousarray(simplices)), missing


def _circumcentres(p: np.ndarray) -> np.ndarray:
    """(t, 2) circumcentres of triangles p (t, 3, 2)."""
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    d = 2.0 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    sa, sb, sc = (np.sum(x * x, axis=1) for x in (a, b, c))
    ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
    uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    return np.column_stack([ux, uy])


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
    return any([coarse.bisect(*owners[k][:2]) for k in sorted(bad)])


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
      ring about 180): a Steiner point inside the triangle;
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
    changed = False
    for c in np.flatnonzero(ear & (_ccw_angles(tangent_out, tangent_back) > MAX_EAR_ANGLE_DEG)).tolist():
        # an apex over v, inward: outside the diametral circles of the two chords at v
        along = tangent_out[c] - tangent_back[c]
        inward = np.array([-along[1], along[0]]) / np.linalg.norm(along)
        point = pv[c] + 0.75 * max(np.linalg.norm(pu[c] - pv[c]), np.linalg.norm(pw[c] - pv[c])) * inward
        if shapely.contains_xy(poly, point[0], point[1]) and not np.any(np.linalg.norm(mid - point, axis=1) < half):
            steiner.append(point)
            changed = True
    leaving = arc_out & ~ear & (_ccw_angles(tangent_out, pu - pv) < MIN_ARC_CORNER_DEG)
    arriving = arc_in & ~ear & (_ccw_angles(pw - pv, tangent_back) < MIN_ARC_CORNER_DEG)
    # bisected after the pass, which reads the current arcs
    arcs = set(zip(r[leaving].tolist(), i[leaving].tolist())) | set(zip(r[arriving].tolist(),
                                                                        prev_i[arriving].tolist()))
    return any([coarse.bisect(r, start) for r, start in sorted(arcs)]) or changed


def _vertex_count(coarse: CoarseVertices, steiner: list[np.ndarray]) -> int:
    return sum(idx.size for idx in coarse.indices) + len(steiner)


def _refine(coarse: CoarseVertices, tri: Triangulation, bad: np.ndarray, steiner: list[np.ndarray],
            budget: int) -> bool:
    """One round of Ruppert's refinement on the triangles ``bad``, in their order: a circumcentre that
    encroaches on chords (lies in their diametral circles) has those chords bisected; else, inside the polygon
    and farther than 1e-3 of the region's diagonal from every vertex and every Steiner point so far, it becomes
    a Steiner point; until the vertices number ``budget``. The encroachment, inside and distance tests of all
    circumcentres are made at once (k-d trees: one by one they cost quadratic time, west_virginia's 16,000
    patches), only the distance to this round's own new points one after another. Returns whether anything was
    changed."""
    import shapely
    from scipy.spatial import cKDTree

    rings = coarse.polygon_rings()
    owners = [(k, int(start)) for k, idx in enumerate(coarse.indices) for start in idx]
    mid, half = _chord_circles(rings)
    poly = shapely.Polygon(rings[0], rings[1:])
    spacing = 1e-3 * coarse.region.diagonal
    with np.errstate(divide="ignore", invalid="ignore"):  # a flat triangle has no circumcentre
        centres = _circumcentres(tri.vertices[tri.triangles[bad]])
    centres = centres[np.all(np.isfinite(centres), axis=1)]
    if centres.shape[0] == 0:
        return False
    # every chord whose circle may hold the centre (the tree's radius a little above the largest), tested below
    near = cKDTree(mid).query_ball_point(centres, float(half.max()) * (1.0 + 1e-9))
    inside = shapely.contains_xy(poly, centres[:, 0], centres[:, 1])
    clearance = cKDTree(np.vstack([tri.vertices, *steiner])).query(centres)[0]
    added = np.empty_like(centres)
    count, changed = 0, False
    for c, candidates, is_inside, clear in zip(centres, near, inside, clearance):
        candidates = np.sort(np.asarray(candidates, dtype=int))
        encroached = candidates[np.linalg.norm(mid[candidates] - c, axis=1) < half[candidates]]
        if encroached.size:
            changed |= any([coarse.bisect(*owners[k]) for k in encroached])
        elif is_inside and clear > spacing and (count == 0 or
                                                np.linalg.norm(added[:count] - c, axis=1).min() > spacing):
            steiner.append(c)
            added[count] = c
            count += 1
            changed = True
        if _vertex_count(coarse, steiner) >= budget:
            break
    return changed


def triangulate(coarse: CoarseVertices, max_rounds: int = 60) -> Triangulation:
    """A conforming Delaunay triangulation of the coarse polygon refined in the manner of Ruppert (1995): the
    circumcentre of a triangle with an angle below :data:`MIN_TRIANGLE_DEG` becomes a Steiner point, unless it
    encroaches on a chord (lies in the chord's diametral circle), which is then bisected instead; chords that
    are no Delaunay edge are bisected too, and arcs whose chords cross are bisected before anything else.
    At most :data:`REFINEMENT_BUDGET` new vertices per initial vertex; an odd number of triangles gets its longest chord bisected, so
    that the triangles can be paired into quadrilaterals. ``coarse`` is updated in place."""
    steiner: list[np.ndarray] = []
    tri = None
    densified = 0
    initial = sum(idx.size for idx in coarse.indices)
    budget = initial + max(16, int(REFINEMENT_BUDGET * initial))
    for _ in range(max_rounds):
        try:
            tri, missing = _delaunay(coarse, steiner)
        except _InvalidCoarsePolygon as exc:
            if not _repair_invalid(coarse):
                raise BoundaryError(f"the face's loops are too close to be cut into patches ({exc})") from None
            continue
        if missing:
            if not any([coarse.bisect(r, start) for r, start in missing]):
                if densified >= MAX_DENSIFICATIONS:
                    raise BoundaryError("the face's loops could not be triangulated (a loop's chords stay out of "
                                        "the Delaunay triangulation); sample it differently or simplify it")
                densified += 1
                coarse.split_single_segments()  # the missing chords' arcs are single segments
            continue
        bad = np.flatnonzero(tri.angles().min(axis=1) < MIN_TRIANGLE_DEG)
        changed = _fix_arc_corners(coarse, tri, steiner)
        if bad.size and _vertex_count(coarse, steiner) < budget:
            changed |= _refine(coarse, tri, bad, steiner, budget)
        if changed:
            continue
        if len(tri.triangles) % 2:
            longest = max(((float(np.linalg.norm(coarse.region.rings[r][e] - coarse.region.rings[r][s])), r, s)
                           for r in range(len(coarse.region.rings)) for s, e in coarse.arcs(r)))
            if coarse.bisect(longest[1], longest[2]):
                continue
        return tri
    if tri is None:
        raise BoundaryError("the face's loops could not be triangulated; report this face")
    return tri
