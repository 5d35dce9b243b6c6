"""Four-sided patches of a region: every coarse triangle split into three quadrilaterals.

The layout (the classic all-quadrilateral split of a triangulation, as in Catmull-Clark's first step): each
triangle (a, b, c) of :func:`thbcad.layout.triangulation.triangulate` gets the midpoints of its edges and its
centroid g; the patch at vertex a has the corners a, m_ab, g, m_ca, and likewise at b and c. An edge that is the
chord of an arc of a ring is replaced by the arc, and its midpoint is the arc's middle sample, so the patches
follow the region's boundary exactly (as far as its samples go); every other side is a straight cut. Because
every edge is split at its midpoint on both of its triangles, the patches meet corner to corner: the layout is
conforming, and every interface between two patches is one straight segment.

A patch's interior angles are about the triangle's angle at its vertex, 90 degrees at the two edge midpoints
and 120 degrees at the centroid, which is why the triangulation avoids thin triangles. Each patch is checked:
its boundary must be a simple ring with positive area; where an arc crosses a cut, the arc is bisected and the
layout rebuilt (:func:`split_region`). The patches' areas add up to the region's area (shapely), and they do not
overlap (:meth:`PatchLayout.check`).

References: Falini, Mantzaflaris, Juttler (2015), "Planar domain parameterization with THB-splines" (the
single-patch maps used per patch); Buchegger, Juttler (2017), "Planar multi-patch domain parameterization via
patch adjacency graphs" (why a conforming layout of four-sided patches is the basis of multi-patch analysis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from itertools import accumulate
from typing import Callable, Sequence

import numpy as np

from ..errors import BoundaryError
from ..geometry.local import LocalCoordinates
from ..geometry.polygon import angle_between, pieces_for_max_length, signed_area, subdivide_segments
from .region import Region
from .triangulation import MAX_ARC_TURN_DEG, CoarseVertices, Triangulation, triangulate

__all__ = ["PatchSide", "Patch", "Interface", "PatchLayout", "split_region", "patch_boundaries",
           "MAX_LAYOUT_ROUNDS"]

#: Rebuilds of the layout (after bisecting arcs that cross cuts) before the region is refused.
MAX_LAYOUT_ROUNDS = 8
#: Two triangles make one quadrilateral patch only if its corner angles lie strictly between 180 minus this
#: and this (degrees).
MAX_QUAD_ANGLE_DEG = 160.0
#: Ring segments longer than the region's diagonal over this get samples inserted first (so that arcs can be
#: bisected where the layout needs it).
MAX_SEGMENTS_PER_DIAGONAL = 64
#: An arc is halved at its middle sample only if that lies within this share of its length from the middle
#: by arc length; else at the point at half its length.
MAX_MIDDLE_OFFSET = 0.25
#: A patch corner turns the patch's boundary by at least this much (degrees), else its arcs are bisected: at a
#: flat corner det J is zero (a random 176-gon at tol 1e-4: a fan patch with a 180-degree corner at its
#: centroid, the one patch of 2,800 not certified).
MIN_CORNER_TURN_DEG = 1.0
#: Samples on a straight cut: its length over the region's median sample spacing, within these bounds.
CUT_SAMPLES = (4, 16)


@dataclass(frozen=True, eq=False)
class PatchSide:
    """One side of a patch, from its start corner to its end corner: ``points`` (k, 2) both ends included;
    ``straight`` for a cut through the region (an interface), else a piece of ring ``ring`` on the arc that
    starts at its sample ``arc``."""

    points: np.ndarray
    straight: bool
    ring: int = -1
    arc: int = -1

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]


@dataclass(frozen=True, eq=False)
class Patch:
    """A four-sided patch: side k runs from corner k to corner k + 1 (counter-clockwise), and corner k goes to
    the k-th corner (0,0), (1,0), (1,1), (0,1) of the parameter square."""

    sides: tuple[PatchSide, PatchSide, PatchSide, PatchSide]
    nodes: tuple[int, int, int, int]

    @property
    def corners(self) -> np.ndarray:
        return np.array([s.start for s in self.sides])

    def ring(self) -> tuple[np.ndarray, list[int]]:
        """(points, corner indices): the closed boundary, every side's points but its last (the next side's
        first). The points are read-only (made once per patch)."""
        points, starts = self._ring
        return points, list(starts)

    @cached_property
    def _ring(self) -> tuple[np.ndarray, tuple[int, ...]]:
        pieces = [s.points[:-1] for s in self.sides]
        points = np.concatenate(pieces)
        points.setflags(write=False)
        return points, tuple(accumulate([len(p) for p in pieces[:-1]], initial=0))

    def boundary(self, max_gap: float | None = None):
        """The patch's :class:`thbcad.Boundary` (its corners given, chord-length parameters); with ``max_gap``,
        segments longer than that get equally spaced points (the same polyline, and the same chord-length
        parameters at the old points), so that a fit at the points follows the polyline between its vertices."""
        from ..boundary import Boundary

        points, corners = self.ring()
        if max_gap is not None:
            points, new_index = subdivide_segments(points, pieces_for_max_length(points, max_gap))
            corners = new_index[corners].tolist()
        return Boundary.of_patch_ring(points, corners)  # simple and counter-clockwise: checked by the layout

    @property
    def area(self) -> float:
        return signed_area(self.ring()[0])

    def straight_sides(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """side -> (start, end) of every straight side."""
        return {k: (s.start, s.end) for k, s in enumerate(self.sides) if s.straight}


def patch_boundaries(patches: Sequence[Patch]) -> list:
    """Every patch's :meth:`Patch.boundary` (without ``max_gap``), computed together
    (:meth:`thbcad.Boundary.of_patch_rings`)."""
    from ..boundary import Boundary

    return Boundary.of_patch_rings([patch.ring() for patch in patches])


@dataclass(frozen=True)
class Interface:
    """Side ``side_a`` of patch ``patch_a`` is side ``side_b`` of patch ``patch_b``, run the other way."""

    patch_a: int
    side_a: int
    patch_b: int
    side_b: int


@dataclass(frozen=True, eq=False)
class PatchLayout:
    """Conforming four-sided patches of a region (see the module docstring).

    Attributes:
        region: the region split.
        patches: the patches.
        interfaces: every shared side once.
        nodes: (m, 2) the patch corners; ``Patch.nodes`` index them.
        triangulation: the coarse triangulation the patches come from.
    """

    region: Region
    patches: tuple[Patch, ...]
    interfaces: tuple[Interface, ...]
    nodes: np.ndarray
    triangulation: Triangulation

    def __len__(self) -> int:
        return len(self.patches)

    def boundary_sides(self) -> list[tuple[int, int]]:
        """(patch, side) of every side on the region's boundary."""
        return [(i, k) for i, p in enumerate(self.patches) for k, s in enumerate(p.sides) if not s.straight]

    def check(self) -> dict[str, float]:
        """Areas of the patches against the region (shapely): every patch positive and simple, their sum equal
        to the region's area and to the area of their union (no overlap), up to round-off.

        Returns {"region_area", "patch_area_sum", "union_area", "relative_gap"}; raises BoundaryError when
        the patches do not tile the region to 1e-9 of its area. Computed once per layout (GEOS's validation of
        the coverage of thousands of patches takes a few tenths of a second).
        """
        return dict(self._areas)

    @cached_property
    def _areas(self) -> dict[str, float]:
        import shapely

        polys = _polygons(self.patches)
        total = float(shapely.area(polys).sum())
        # a valid coverage (no overlaps, neighbours' edges matching vertex for vertex, as a conforming layout's
        # do: GEOS's CoverageValidator) has interiors that do not overlap, so the area of its union is the sum of
        # the areas; where it is not valid the general union decides
        union = total if shapely.coverage_is_valid(polys) else float(shapely.union_all(polys).area)
        region = self.region.area
        gap = max(abs(total - region), abs(union - region)) / region
        if gap > 1e-9:
            raise BoundaryError(f"the patches do not tile the face (relative area gap {gap:.2g}); report this face")
        return {"region_area": region, "patch_area_sum": total, "union_area": union, "relative_gap": gap}

    def mapped(self, f: Callable[[np.ndarray], np.ndarray]) -> "PatchLayout":
        """The same layout with every point array (rings, patch sides, nodes, triangulation vertices) mapped by
        ``f`` (an affine map of the plane that keeps orientation, e.g. back from working coordinates)."""
        region = replace(self.region, rings=tuple(f(r) for r in self.region.rings))
        # every side's points (and every ring a patch has stacked already) mapped in one call, then cut apart
        sides = [s for p in self.patches for s in p.sides]
        rings = [p.__dict__["_ring"] if "_ring" in p.__dict__ else None for p in self.patches]
        arrays = [s.points for s in sides] + [r[0] for r in rings if r is not None]
        mapped = np.split(f(np.concatenate(arrays)), np.cumsum([a.shape[0] for a in arrays])[:-1])
        patches, stacked = [], iter(mapped[len(sides):])
        for k, (p, ring) in enumerate(zip(self.patches, rings)):
            patch = Patch(tuple(PatchSide(pts, s.straight, s.ring, s.arc)
                                for s, pts in zip(p.sides, mapped[4 * k:4 * k + 4])), p.nodes)
            if ring is not None:  # f maps point by point: the mapped ring is the ring of the mapped sides
                points = next(stacked)
                points.setflags(write=False)
                patch.__dict__["_ring"] = (points, ring[1])
            patches.append(patch)
        patches = tuple(patches)
        tri = Triangulation(f(self.triangulation.vertices), self.triangulation.vertex_of, self.triangulation.triangles)
        out = PatchLayout(region, patches, self.interfaces, f(self.nodes), tri)
        if "_areas" in self.__dict__:  # an area check made: areas scale by the map's determinant, the gap not
            o, (e1, e2) = f(np.zeros((1, 2)))[0], f(np.eye(2))
            det = float((e1 - o)[0] * (e2 - o)[1] - (e1 - o)[1] * (e2 - o)[0])
            out.__dict__["_areas"] = {k: v if k == "relative_gap" else v * det for k, v in self._areas.items()}
        return out

    def __repr__(self) -> str:
        return (f"PatchLayout({len(self.patches)} patches, {len(self.interfaces)} interfaces, "
                f"{self.region.num_holes} hole(s))")


@lru_cache(maxsize=32)
def _unit_weights(n: int) -> np.ndarray:
    """(n, 2) the weights (1 - t, t) of n equally spaced parameters t from 0 to 1 (read-only): times the
    (2, 2) array of a segment's ends, its n points."""
    t = np.linspace(0.0, 1.0, n)
    w = np.column_stack([1.0 - t, t])
    w.setflags(write=False)
    return w


class _Builder:
    """Patches of one triangulation; records the arcs that cross cuts."""

    def __init__(self, coarse: CoarseVertices, tri: Triangulation):
        self.coarse, self.tri = coarse, tri
        region = coarse.region
        spacing = np.concatenate([np.linalg.norm(np.roll(r, -1, axis=0) - r, axis=1) for r in region.rings])
        self.spacing = float(np.median(spacing))
        self.chords = {}
        for r in range(len(region.rings)):
            where = {v: k for k, v in enumerate(tri.vertex_of) if v[0] == r}
            for start, end in coarse.arcs(r):
                if (r, start) in where and (r, end) in where:
                    self.chords[(where[(r, start)], where[(r, end)])] = (r, start, end)
        self.node_index: dict[tuple, int] = {}
        self.node_points: list[np.ndarray] = []
        self.cuts: dict[tuple, np.ndarray] = {}

    def node(self, key: tuple, point: np.ndarray) -> int:
        if key not in self.node_index:
            self.node_index[key] = len(self.node_points)
            self.node_points.append(np.asarray(point, dtype=float))
        return self.node_index[key]

    def arc(self, a: int, b: int) -> tuple[int, np.ndarray, int] | None:
        """(ring, sample indices, start) of the arc whose chord is the edge a -> b, or None for a cut."""
        found = self.chords.get((a, b))
        if found is None:
            return None
        r, start, end = found
        return r, self.coarse.arc_samples(r, start, end), start

    def whole_edge(self, a: int, b: int) -> PatchSide:
        """Edge a -> b as one patch side: its arc, or a straight cut."""
        found = self.arc(a, b)
        if found is not None:
            r, ids, _ = found
            return PatchSide(self.coarse.region.rings[r][ids], False, r, int(ids[0]))
        return self.cut(("v", a), self.tri.vertices[a], ("v", b), self.tri.vertices[b])

    def edge_halves(self, a: int, b: int) -> tuple[PatchSide, PatchSide, int]:
        """The two halves a -> m, m -> b of edge a -> b, and the node of m (an arc's middle sample, or the
        midpoint of a cut)."""
        found = self.arc(a, b)
        if found is not None:
            r, ids, start = found
            pts = self.coarse.region.rings[r][ids]
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
            mid = self.coarse.middle(r, ids[0], ids[-1])
            k = -1 if mid is None else int(np.flatnonzero(ids == mid)[0])
            if k < 0 or abs(s[k] - 0.5 * s[-1]) > MAX_MIDDLE_OFFSET * s[-1]:
                # no sample near the arc's middle (a single segment, or one beside an end: slovakia's patch
                # of a 179-degree corner): the point at half its length, a point of the same polyline
                j = int(np.clip(np.searchsorted(s, 0.5 * s[-1]) - 1, 0, len(s) - 2))
                w = (0.5 * s[-1] - s[j]) / (s[j + 1] - s[j])
                pts = np.vstack([pts[: j + 1], pts[j] + w * (pts[j + 1] - pts[j]), pts[j + 1:]])
                k = j + 1
            m = self.node(("arc", r, start), pts[k])
            return (PatchSide(pts[: k + 1], False, r, start), PatchSide(pts[k:], False, r, start), m)
        va, vb = self.tri.vertices[a], self.tri.vertices[b]
        mid = 0.5 * (va + vb) if a < b else 0.5 * (vb + va)
        m = self.node(("mid", min(a, b), max(a, b)), mid)
        return self.cut(("v", a), va, ("m", m), mid), self.cut(("m", m), mid, ("v", b), vb), m

    def cut(self, key_a: tuple, pa: np.ndarray, key_b: tuple, pb: np.ndarray) -> PatchSide:
        """A straight side from pa to pb, its samples computed once from the end with the smaller key, so that
        the two patches sharing it get the same points bit for bit (read-only: one array, the other patch's
        side runs through it backwards)."""
        flip = key_b < key_a
        key = (key_b, key_a) if flip else (key_a, key_b)
        pts = self.cuts.get(key)
        if pts is None:
            p0, p1 = (pb, pa) if flip else (pa, pb)
            (x0, y0), (x1, y1) = p0.tolist(), p1.tolist()  # Python floats: cheaper than numpy's scalars here
            lo, hi = CUT_SAMPLES
            n = min(max(math.ceil(math.hypot(x1 - x0, y1 - y0) / self.spacing), lo), hi) + 1
            pts = _unit_weights(n) @ np.array([[x0, y0], [x1, y1]])
            pts[0], pts[-1] = p0, p1
            pts.setflags(write=False)
            self.cuts[key] = pts
        return PatchSide(pts[::-1] if flip else pts, True)

    def build(self, cells: list[tuple[int, ...]]) -> tuple[list[Patch], np.ndarray]:
        """Patches of ``cells`` (quadrilaterals and unpaired triangles of coarse vertices, counter-clockwise):
        see :func:`_split_edges` for which edges are split at their midpoints. A cell with no split edge is one
        patch; a quadrilateral split across one pair of opposite edges gives two; a triangle, or a
        quadrilateral split across both pairs, gives one patch per corner around its centroid."""
        tri = self.tri
        for v in range(len(tri.vertices)):
            self.node(("v", v), tri.vertices[v])
        split = _split_edges(cells)
        patches = []
        for c, cell in enumerate(cells):
            n = len(cell)
            edges = [(cell[k], cell[(k + 1) % n]) for k in range(n)]
            cut = [_edge_key(*e) in split for e in edges]
            if not any(cut):
                sides = tuple(self.whole_edge(*e) for e in edges)
                patches.append(Patch(sides, tuple(self.node_index[("v", v)] for v in cell)))
            elif n == 4 and cut[0] == cut[2] and cut[1] == cut[3] and cut[0] != cut[1]:
                patches.extend(self._strip(cell if cut[0] else cell[1:] + cell[:1]))
            else:
                patches.extend(self._fan(c, cell))
        return patches, np.array(self.node_points)

    def _strip(self, cell: tuple[int, ...]) -> list[Patch]:
        """Quadrilateral a, b, c, d split across edges ab and cd: patches a m1 m2 d and m1 b c m2."""
        a, b, c, d = cell
        a_m1, m1_b, n1 = self.edge_halves(a, b)
        c_m2, m2_d, n2 = self.edge_halves(c, d)
        across = self.cut(("m", n1), a_m1.end, ("m", n2), m2_d.start)
        back = PatchSide(across.points[::-1], True)
        v = self.node_index
        return [Patch((a_m1, across, m2_d, self.whole_edge(d, a)), (v[("v", a)], n1, n2, v[("v", d)])),
                Patch((m1_b, self.whole_edge(b, c), c_m2, back), (n1, v[("v", b)], v[("v", c)], n2))]

    def _fan(self, c: int, cell: tuple[int, ...]) -> list[Patch]:
        """A cell split at its edge midpoints and centroid: one patch per corner."""
        n = len(cell)
        halves = {(cell[k], cell[(k + 1) % n]): self.edge_halves(cell[k], cell[(k + 1) % n]) for k in range(n)}
        g = self.tri.vertices[list(cell)].mean(axis=0)
        gk = ("g", c)
        gn = self.node(gk, g)
        out = []
        for k in range(n):
            prev, v, nxt = cell[k - 1], cell[k], cell[(k + 1) % n]
            out_half, _, m_out = halves[(v, nxt)]  # v -> m(v, nxt)
            _, in_half, m_in = halves[(prev, v)]  # m(prev, v) -> v
            sides = (out_half,
                     self.cut(("m", m_out), out_half.end, gk, g),
                     self.cut(gk, g, ("m", m_in), in_half.start),
                     in_half)
            out.append(Patch(sides, (self.node_index[("v", v)], m_out, gn, m_in)))
        return out


def _edge_key(a: int, b: int) -> tuple[int, int]:
    """An undirected edge of coarse vertices: its ends in increasing order."""
    return (a, b) if a < b else (b, a)


def _split_edges(cells: list[tuple[int, ...]]) -> set[tuple[int, int]]:
    """Edges to split at their midpoints so that the patches stay conforming: every edge of an unpaired
    triangle, and, closed under the rule that a quadrilateral with a split edge has its opposite edge split too,
    the sheets of quadrilaterals they run through, each ending at the region's boundary or at a triangle."""
    opposite: dict[tuple[int, int], list[tuple[int, int]]] = {}
    start = []
    for cell in cells:
        n = len(cell)
        edges = [_edge_key(cell[k], cell[(k + 1) % n]) for k in range(n)]
        if n == 3:
            start.extend(edges)
        else:
            for k in range(4):
                opposite.setdefault(edges[k], []).append(edges[(k + 2) % 4])
    split, todo = set(start), list(start)
    while todo:
        for other in opposite.get(todo.pop(), ()):
            if other not in split:
                split.add(other)
                todo.append(other)
    return split


def _quad_angles(quads: np.ndarray, builder: "_Builder") -> np.ndarray:
    """(m, 4) interior angles (degrees) of quadrilateral cells ``quads`` (m, 4) of coarse vertices as their
    patches will have them: at the ends of an arc the direction of the arc's first or last segment, not of its
    chord (two arcs of a smooth ring meet at about 180)."""
    vertices = builder.tri.vertices
    start, end = quads, np.roll(quads, -1, axis=1)
    outgoing = vertices[end] - vertices[start]  # edge k leaves corner k ...
    incoming = outgoing.copy()  # ... and arrives at corner k + 1
    ends = {}  # chord -> the directions of its arc's first and last segments
    for flat, edge in enumerate(zip(start.ravel().tolist(), end.ravel().tolist())):
        if edge in builder.chords:
            if edge not in ends:
                r, ids, _ = builder.arc(*edge)
                ring = builder.coarse.region.rings[r]
                ends[edge] = (ring[ids[1]] - ring[ids[0]], ring[ids[-1]] - ring[ids[-2]])
            m, k = divmod(flat, 4)
            outgoing[m, k], incoming[m, k] = ends[edge]
    return 180.0 - np.degrees(angle_between(np.roll(incoming, 1, axis=1), outgoing))


#: Matching weights are integers (rustworkx): a pair's weight, in [0, 1], times this, rounded.
WEIGHT_SCALE = 2.0**40


#: Components of the pairing graph with more nodes than this are matched block by block (see
#: :func:`max_weight_matching`): Blossom's time grows about quadratically (west_virginia's quality
#: triangulation, 14,910 triangles in one component: 13.9 s whole; in blocks of 256 / 1,024 then along augmenting
#: paths 0.15 / 0.41 s, with 7,111 / 7,110 pairs, but on random weights 7.5 / 3 % less weight than the exact).
MATCHING_BLOCK = 1024


def _blossom(graph, nodes: list[int]) -> list[tuple[int, int]]:
    """rustworkx's maximum-weight maximum-cardinality matching of the subgraph on ``nodes`` (indices of
    ``graph``), as pairs of those indices."""
    import rustworkx as rx

    sub = graph.subgraph(sorted(nodes))
    return [(sub[x], sub[y]) for x, y in rx.max_weight_matching(sub, max_cardinality=True, weight_fn=int)]


def max_weight_matching(nodes: int, edges: list[tuple[int, int]], weights: list[float],
                        positions: np.ndarray | None = None) -> list[tuple[int, int]]:
    """A maximum-weight matching among the maximum-cardinality ones of the graph of ``nodes`` nodes and
    ``edges`` with ``weights`` in [0, 1] (as integers: times :data:`WEIGHT_SCALE`), by rustworkx's Blossom
    algorithm (Edmonds) run on each connected component alone: the optimum splits over the components
    (cardinality and weight add up), and the algorithm costs far more than linear time. A component of more
    than :data:`MATCHING_BLOCK` nodes with ``positions`` (nodes, 2) is matched in blocks of that many nodes
    consecutive along the Z-order (Morton) curve of their positions, then grown along the augmenting paths that
    a search from every node left single finds (:func:`_augmented`): a matching, not always of the largest
    cardinality (a heuristic; exact on components up to the block size). The pairs come sorted."""
    import rustworkx as rx

    graph = rx.PyGraph()
    graph.add_nodes_from(range(nodes))  # a node's payload: its index here
    graph.add_edges_from([(u, v, int(round(w * WEIGHT_SCALE))) for (u, v), w in zip(edges, weights)])
    pairs = []
    for part in rx.connected_components(graph):
        if len(part) <= 1:
            continue
        if positions is None or len(part) <= MATCHING_BLOCK:
            pairs += _blossom(graph, list(part))
            continue
        part = np.array(sorted(part))
        block_pairs = []
        for block in np.array_split(part[np.argsort(_morton(positions[part]), kind="stable")],
                                    -(-len(part) // MATCHING_BLOCK)):
            block_pairs += _blossom(graph, block.tolist())
        pairs += _augmented(graph, part.tolist(), block_pairs)
    return sorted(tuple(sorted(pair)) for pair in pairs)


def _augmented(graph, nodes: list[int], pairs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The matching ``pairs`` of the connected ``nodes`` of ``graph``, with one pair more for every augmenting
    path found: from each node left single, a breadth-first search along alternating paths (an edge not in the
    matching to a matched node, then that node's matched edge) for another single node; where it reaches one,
    the edges along the path swap in and out of the matching. Without the blossoms of Edmonds' algorithm a
    search can miss a path through an odd cycle, so the result need not be of the largest cardinality, but it is
    a matching with at least as many pairs (west_virginia at 1e-4, after blocks of 1,024: 16,292 -> 15,448
    patches against the blocks and a rematch around the single nodes, in 0.03 s)."""
    mate = {v: w for pair in pairs for v, w in (pair, pair[::-1])}
    for single in nodes:
        if single in mate:
            continue
        parent, frontier, found = {single: None}, [single], None
        while frontier and found is None:
            reached = []
            for u in frontier:
                for v in sorted(graph.neighbors(u)):  # rustworkx gives them in no fixed order
                    if v in parent:
                        continue
                    if v not in mate:
                        found = (u, v)
                        break
                    if mate[v] not in parent:
                        parent[v], parent[mate[v]] = u, v
                        reached.append(mate[v])
                if found is not None:
                    break
            frontier = reached
        if found is None:
            continue
        path = [found[1], found[0]]
        while parent[path[-1]] is not None:
            path.append(parent[path[-1]])
        for a, b in zip(path[0::2], path[1::2]):  # v, u, ... single: every second edge of it is the new pairs
            mate[a], mate[b] = b, a
    return [(v, w) for v, w in mate.items() if v < w]


def _morton(points: np.ndarray) -> np.ndarray:
    """Z-order (Morton) keys of points (m, 2) on a 2^16 x 2^16 grid over their bounding box."""
    lo, span = points.min(axis=0), np.ptp(points, axis=0)
    cells = np.floor((points - lo) / np.where(span > 0.0, span, 1.0) * 65535.0).astype(np.uint64)
    key = np.zeros(points.shape[0], dtype=np.uint64)
    for bit in range(16):
        for axis in range(2):
            key |= ((cells[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(2 * bit + axis)
    return key


def _pair_triangles(tri: Triangulation, builder: "_Builder") -> list[tuple[int, ...]]:
    """Cells for the patches: triangles paired across cuts into convex quadrilaterals by a maximum-weight
    matching of the dual graph (:func:`max_weight_matching`; Blossom-quad, Remacle et al. 2012), the weight of a
    pair its worst corner's sin(angle). Returns the quadrilaterals and the unpaired triangles."""
    owner: dict[tuple[int, int], int] = {}
    for t, (a, b, c) in enumerate(tri.triangles):
        for e in ((a, b), (b, c), (c, a)):
            owner[e] = t
    pairs, candidates = [], []
    for (x, y), t1 in owner.items():
        t2 = owner.get((y, x))
        if t2 is None or t1 > t2 or (x, y) in builder.chords:
            continue
        p = next(v for v in tri.triangles[t1] if v not in (x, y))
        q = next(v for v in tri.triangles[t2] if v not in (x, y))
        pairs.append((t1, t2))
        candidates.append((x, q, y, p))
    angles = _quad_angles(np.array(candidates, dtype=int).reshape(-1, 4), builder)
    convex = (angles.max(axis=1) < MAX_QUAD_ANGLE_DEG) & (angles.min(axis=1) > 180.0 - MAX_QUAD_ANGLE_DEG)
    weights = np.sin(np.radians(angles)).min(axis=1)
    quads = {pairs[k]: candidates[k] for k in np.flatnonzero(convex).tolist()}
    weights = weights[convex].tolist()
    matching = max_weight_matching(len(tri.triangles), list(quads), weights,
                                   tri.vertices[tri.triangles].mean(axis=1))
    cells, paired = [], set()
    for t1, t2 in matching:
        cells.append(quads[(t1, t2)])
        paired.update((t1, t2))
    cells.extend(tuple(int(v) for v in tri.triangles[t]) for t in range(len(tri.triangles)) if t not in paired)
    return cells


def _interfaces(patches: list[Patch]) -> list[Interface]:
    seen: dict[tuple[int, int], tuple[int, int]] = {}
    out = []
    for i, p in enumerate(patches):
        for k in range(4):
            if not p.sides[k].straight:
                continue
            a, b = p.nodes[k], p.nodes[(k + 1) % 4]
            other = seen.pop((b, a), None)
            if other is None:
                seen[(a, b)] = (i, k)
            else:
                out.append(Interface(other[0], other[1], i, k))
    if seen:
        raise BoundaryError(f"{len(seen)} cut(s) of the layout have no neighbour patch; report this face")
    return out


def _polygons(patches: Sequence[Patch]) -> np.ndarray:
    """The patches' rings as an array of shapely polygons (made in one call)."""
    import shapely

    from ..boundary.batch import stack_rings

    points, _, owner = stack_rings([p.ring()[0] for p in patches])
    return shapely.polygons(shapely.linearrings(points, indices=owner))


def _bad_patches(patches: list[Patch]) -> tuple[list[int], float | None]:
    """The patches whose ring is not simple, has no positive area, or a corner that is reflex or flatter than
    180 - :data:`MIN_CORNER_TURN_DEG` degrees (measured between its two ring segments, as the patch's Boundary
    measures it: a wiggly ring can turn a corner reflex right at the vertex that the arcs' chords showed
    convex; and the middles of two bent arcs of an ear can lie in line with its centroid), all rings tested
    together; and, where every one of them is bad for a flat corner only (a valid layout all the same), the
    smallest turn (radians) at their corners, else None."""
    import shapely

    from ..boundary.batch import corner_turns, ring_areas, ring_neighbours, stack_rings

    rings = [p.ring() for p in patches]
    points, starts, owner = stack_rings([r[0] for r in rings])
    previous, following = ring_neighbours(starts, points.shape[0])
    at = (starts[:, None] + np.array([r[1] for r in rings])).ravel()
    turns = corner_turns(points, at, previous, following).reshape(-1, 4)
    area = ring_areas(points, starts, owner, following)
    simple = shapely.is_simple(shapely.linearrings(points, indices=owner))
    invalid = (area <= 0.0) | np.any(turns < 0.0, axis=1) | ~simple
    bad = np.flatnonzero(invalid | np.any(turns < math.radians(MIN_CORNER_TURN_DEG), axis=1))
    return bad.tolist(), None if invalid.any() or bad.size == 0 else float(turns[bad].min())


def split_region(region: Region, max_arc_turn_deg: float = MAX_ARC_TURN_DEG) -> PatchLayout:
    """Split a region into conforming four-sided patches (see the module docstring); no boundary arc of a patch
    turns by more than ``max_arc_turn_deg`` in all (:meth:`CoarseVertices.initial`).

    The split is computed in working coordinates (:class:`~thbcad.geometry.local.LocalCoordinates` of the outer
    ring: the Delaunay triangulation and the shapely tests lose digits on far-off coordinates) and the layout
    returned in the region's own (:meth:`PatchLayout.mapped`).

    Raises:
        BoundaryError: the region could not be split (its loops too close for a cut between them, or an arc
            that stays crossed after :data:`MAX_LAYOUT_ROUNDS` layouts, or the same invalid patches twice in a
            row).
    """
    local = LocalCoordinates.of(region.rings[0])
    layout = _split(replace(region, rings=tuple(local.to_local(r) for r in region.rings)), max_arc_turn_deg)
    layout.check()  # in working coordinates, carried over by mapped()
    return layout.mapped(local.to_user)


def _split(region: Region, max_arc_turn_deg: float) -> PatchLayout:
    """:func:`split_region` in the region's coordinates."""
    region = region.with_max_segment(region.diagonal / MAX_SEGMENTS_PER_DIAGONAL)
    coarse = CoarseVertices.initial(region, max_arc_turn_deg)
    previous: frozenset = frozenset()
    # the first layout whose bad patches have a flat corner and nothing worse: its arcs are bisected once; where
    # that does not give a layout without flat corners, it is kept (valid patches, whose maps may be certified)
    flat_only: tuple[PatchLayout, float] | None = None
    for _ in range(MAX_LAYOUT_ROUNDS):
        tri = triangulate(coarse)
        builder = _Builder(coarse, tri)
        cells = _pair_triangles(tri, builder)
        patches, nodes = builder.build(cells)
        bad, flatness = _bad_patches(patches)
        if not bad or flatness is not None:
            layout = PatchLayout(coarse.region, tuple(patches), tuple(_interfaces(patches)), nodes, tri)
            if not bad:
                return layout
            if flat_only is not None:  # flat corners again after one round of bisections: the less flat layout
                return layout if flatness > flat_only[1] else flat_only[0]
            flat_only = (layout, flatness)
        # the same bad patches as the round before: the bisections do not reach them (no progress)
        signature = frozenset(patches[i].corners.round(12).tobytes() for i in bad)
        if signature == previous:
            break
        previous = signature
        split = False
        for i in bad:
            for side in patches[i].sides:
                if not side.straight:
                    split |= coarse.bisect(side.ring, side.arc)
        if not (split or coarse.split_single_segments()):
            break
    if flat_only is not None:
        return flat_only[0]
    raise BoundaryError("the face could not be cut into valid patches: its boundary crosses the cuts between "
                        "its loops; sample it more densely or simplify it")
