"""Corner candidates on a sampled outer wire and the choice of a face's four parameter corners.

Candidates (:class:`CornerCandidate`): every edge joint and every kink inside a B-spline edge, with the signed
turning angle ``theta = atan2(t_in x t_out, t_in . t_out)`` of the unit tangents in the plane frame
(:func:`thbcad.geometry.polygon.angle_between`) and the interior angle ``pi - theta``; and fillet points, at
quantiles of the turning of smoothly turning stretches.  :func:`choose_face_corners` picks four of them (the
polyline counterpart is :func:`thbcad.boundary.choose_corners`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..boundary import kink_penalties
from ..errors import BoundaryError
from ..geometry.frame import PlaneFrame
from ..geometry.polygon import angle_between
from .sampling import EdgeSamples, bspline_knots_and_kinks, evaluate, outer_wire_edges, unsigned_angle

__all__ = [
    "DEFAULT_MIN_CORNER_DEG",
    "USER_CORNER_SNAP",
    "CornerCandidate",
    "shoelace_area",
    "joint_candidates",
    "fillet_candidates",
    "choose_face_corners",
    "user_corners",
    "count_sharp_corners",
]

#: Default least turning (degrees, 180 minus the interior angle) that makes a corner candidate eligible.
DEFAULT_MIN_CORNER_DEG = 20.0
#: A user corner given as a point snaps to the nearest sample no farther than this (fraction of the face size).
USER_CORNER_SNAP = 1e-2
#: Relative margin by which a quadrilateral's area must beat the best so far to win (ties keep the first).
AREA_TIE = 1e-12
#: Offsets tried for the turning quantiles of a closed smooth loop (no natural start).
LOOP_SHIFTS = 24


@dataclass(frozen=True)
class CornerCandidate:
    """A place on the boundary where a parameter corner could go.

    kind: 'joint' (edge joint), 'kink' (C0 knot inside a B-spline edge), 'fillet' (a point of a smoothly
    turning stretch, at a quantile of its turning angle) or 'flat' (added midpoint of a straight stretch).
    turning: signed turning angle in radians (> 0: convex for the counter-clockwise boundary); for a fillet the
    share of the stretch's turning this corner stands for.  interior = pi - turning.
    """

    index: int
    kind: str
    turning: float
    edge_in: int
    edge_out: int

    @property
    def interior(self) -> float:
        return math.pi - self.turning

    @property
    def turning_deg(self) -> float:
        return math.degrees(self.turning)

    @property
    def interior_deg(self) -> float:
        return math.degrees(self.interior)


def shoelace_area(xy: np.ndarray) -> float:
    """Signed shoelace area of a closed polygon given without repeated end point (not centred, unlike
    :func:`thbcad.geometry.polygon.signed_area`)."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _quad_areas(points: np.ndarray, subsets: np.ndarray) -> np.ndarray:
    """Signed areas of the quadrilaterals points[subsets[k]] (subsets (m, 4) in boundary order)."""
    q = points[subsets]  # (m, 4, 2)
    x, y = q[..., 0], q[..., 1]
    return 0.5 * (np.einsum("ij,ij->i", x, np.roll(y, -1, axis=1)) - np.einsum("ij,ij->i", np.roll(x, -1, axis=1), y))


# ----------------------------------------------------------------------------------------------------------
# Candidates
# ----------------------------------------------------------------------------------------------------------


def joint_candidates(samples: list[EdgeSamples], starts: list[int], frame: PlaneFrame) -> list[CornerCandidate]:
    """A 'joint' candidate where each edge starts (turning from the previous edge's end tangent) and a 'kink'
    candidate at each kink inside an edge; ``starts``: the sample index of each edge's first sample."""
    cands = []
    E = len(samples)
    for e, es in enumerate(samples):
        prev = samples[(e - 1) % E]
        tin, tout = frame.vectors_to_2d(prev.tangents[-1]), frame.vectors_to_2d(es.tangents[0])
        cands.append(CornerCandidate(starts[e], "joint", float(angle_between(tin, tout)), (e - 1) % E, e))
        for j, tl, tr in es.kinks:
            if 0 < j < len(es.params) - 1:
                turn = float(angle_between(frame.vectors_to_2d(tl), frame.vectors_to_2d(tr)))
                cands.append(CornerCandidate(starts[e] + j, "kink", turn, e, e))
    return cands


def _quantile_samples(cum: np.ndarray, xy: np.ndarray, k: int, closed_loop: bool) -> list[int]:
    """Samples (local indices) where the cumulative turning ``cum`` of a stretch is closest to
    (j + 1/2) Theta / k, j < k; for a closed smooth loop (disc, ellipse...), which has no natural start, the
    quantiles are shifted to the offset whose k points span the largest polygon."""
    theta = cum[-1]
    shifts = list(np.linspace(0.0, 1.0, LOOP_SHIFTS, endpoint=False)) if closed_loop else [0.5]
    best = None
    for sh in shifts:
        js = [1 + int(np.argmin(np.abs(cum[1:-1] - (q + sh) * theta / k))) for q in range(k)]
        area = shoelace_area(xy[js]) if k >= 3 else 0.0
        if best is None or area > best[0] + AREA_TIE * abs(area):
            best = (area, js)
    return best[1]


def fillet_candidates(samples: list[EdgeSamples], starts: list[int], frame: PlaneFrame, n: int,
                      min_turn: float) -> list[CornerCandidate]:
    """Fillet corner candidates: each edge piece between joints/kinks whose net turning Theta >= min_turn gets
    k = max(1, round(Theta / 90 deg)) candidates, at the samples where its cumulative turning is closest to
    (j + 1/2) Theta / k; each stands for a turning of Theta / k.  ``n``: the number of samples of the wire."""
    out = []
    for e, (es, s0) in enumerate(zip(samples, starts)):
        t = frame.vectors_to_2d(es.tangents)
        cuts = [0] + [j for j, _, _ in es.kinks if 0 < j < len(t) - 1] + [len(t) - 1]
        kink_at = {j: (tin, tout) for j, tin, tout in es.kinks}
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b - a < 2:
                continue
            tp = t[a:b + 1].copy()
            if a in kink_at:
                tp[0] = frame.vectors_to_2d(kink_at[a][1])
            if b in kink_at:
                tp[-1] = frame.vectors_to_2d(kink_at[b][0])
            cum = np.concatenate([[0.0], np.cumsum(angle_between(tp[:-1], tp[1:]))])
            theta = cum[-1]
            if theta < min_turn:
                continue
            k = max(1, int(round(theta / (math.pi / 2))))
            closed_loop = len(samples) == 1 and len(cuts) == 2 and k == 4
            for j in _quantile_samples(cum, frame.to_2d(es.points[a:b + 1]), k, closed_loop):
                out.append(CornerCandidate((s0 + a + j) % n, "fillet", float(theta / k), e, e))
    return out


# ----------------------------------------------------------------------------------------------------------
# Choosing four
# ----------------------------------------------------------------------------------------------------------


def _best_four(points: np.ndarray, pool: list[CornerCandidate], tie: float,
               kinks: Sequence[CornerCandidate]) -> list[int] | None:
    """The best 4-subset of the pool's sample indices (:func:`choose_face_corners`), or None when the pool
    holds fewer than 4 distinct indices."""
    idx = np.array(sorted({c.index for c in pool}))
    if len(idx) < 4:
        return None
    weight = {}
    for c in pool:
        weight[c.index] = max(weight.get(c.index, -np.inf), min(c.turning, math.pi / 2))
    subsets = np.array(list(itertools.combinations(range(len(idx)), 4)))
    w = np.array([weight[i] for i in idx])
    score = w[subsets].sum(axis=1)
    area = _quad_areas(points, idx[subsets])
    ok = np.flatnonzero(score >= score.max() - tie)
    penalty = kink_penalties(idx[subsets[ok]], np.array([k.index for k in kinks], dtype=np.int64),
                             np.array([k.turning < 0 for k in kinks], dtype=bool)) @ np.array([1 << 20, 1])
    ok = ok[penalty == penalty.min()]
    best = ok[np.argmax(area[ok])]
    return [int(i) for i in idx[subsets[best]]]


def _add_flat_corners(points: np.ndarray, chosen: list[int]) -> list[int]:
    """``chosen`` topped up to four corners, each new one at the sample nearest the arc-length midpoint of the
    longest stretch between the corners so far (sample 0 when there are none)."""
    n = len(points)
    seg = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])  # cum[i] = arc length to point i; cum[n] = perimeter
    chosen = list(chosen)
    while len(chosen) < 4:
        if not chosen:
            chosen = [0]
            continue
        starts = np.array(sorted(chosen))
        ends = np.roll(starts, -1)
        lengths = (cum[ends] - cum[starts]) % cum[n]
        if len(starts) == 1:
            lengths = np.array([cum[n]])
        k = int(np.argmax(lengths))
        target = (cum[starts[k]] + 0.5 * lengths[k]) % cum[n]
        j = int(np.argmin(np.abs(cum[:n] - target)))
        if j in chosen:  # too few samples: take the next free one
            j = next(i for i in range(n) if i not in chosen)
        chosen.append(j)
    return sorted(int(i) for i in chosen)


def choose_face_corners(points: np.ndarray, candidates: Sequence[CornerCandidate], *, min_turn: float,
                        tie: float = math.radians(5.0), max_pool: int = 16,
                        kinks: Sequence[CornerCandidate] = ()) -> list[int]:
    """Four automatic parameter corners of a CAD face (indices into ``points``, increasing).

    The pool is the convex candidates with ``turning >= min_turn`` (sharp joints/kinks and fillet points,
    see :func:`thbcad.cad.faces.face_boundary`).  Among all 4-subsets of the (at most ``max_pool`` strongest)
    pool we maximise ``S = sum(min(turning, 90 deg))``, the "sharpest corners" criterion with turns beyond a
    right angle counting as a right angle.  Among subsets within ``tie`` of the best S, those with the fewest
    crowded sides, then the fewest crossings, win (:func:`thbcad.boundary.kink_penalties`, over the ``kinks``:
    sharp joints, convex or reflex, that are not corners; the linear method follows each with a C0 knot line),
    and among those the one whose quadrilateral (the four corner points in boundary order) has the largest
    area.  So four sharp corners beat fillets, an L-shaped face gets the corners that put its inner vertices on
    opposite sides, a six-cornered convex face the four spanning the largest quadrilateral, and a rounded
    rectangle its four fillet midpoints.  With fewer than 4 in the pool, 'flat' corners are added at the
    arc-length midpoint of the longest stretch between chosen corners (a triangle gets one 180-degree corner).
    """
    pool = [c for c in candidates if c.turning >= min_turn and c.kind != "flat"]
    pool.sort(key=lambda c: -c.turning)
    pool = pool[:max_pool]
    best = _best_four(points, pool, tie, kinks)
    if best is not None:
        return best
    return _add_flat_corners(points, sorted({c.index for c in pool}))


def user_corners(corners: Sequence[Any], xy: np.ndarray, pts3: np.ndarray, starts: list[int],
                 size: float) -> list[int]:
    """Sample indices (increasing) of four user corners: ints k (the start of outer-wire edge k), 3-D points
    (against ``pts3``) or 2-D frame points (against ``xy``), a point snapping to the nearest sample within
    :data:`USER_CORNER_SNAP` of the face size."""
    if len(corners) != 4:
        raise BoundaryError(f"give exactly 4 corners, got {len(corners)}")
    out = []
    for c in corners:
        if isinstance(c, (int, np.integer)):
            if not -len(starts) <= int(c) < len(starts):
                raise BoundaryError(f"corner {c}: the outer wire has {len(starts)} edges (0..{len(starts) - 1})")
            out.append(starts[int(c)])
            continue
        p = np.asarray(c, dtype=float).ravel()
        if p.size == 3:
            d = np.linalg.norm(pts3 - p, axis=1)
        elif p.size == 2:
            d = np.linalg.norm(xy - p, axis=1)
        else:
            raise BoundaryError(f"corner {c!r}: give an edge number, a 3-D point or a 2-D frame point")
        j = int(np.argmin(d))
        if d[j] > USER_CORNER_SNAP * size:
            raise BoundaryError(f"corner {c!r} is {d[j]:.3g} away from the face boundary: give a point on it")
        out.append(j)
    if len(set(out)) != 4:
        raise BoundaryError(f"the 4 corners must be distinct boundary points, got sample indices {out}")
    return sorted(out)


def count_sharp_corners(face: Any, min_turn_deg: float) -> int:
    """Number of sharp corners on the outer wire: joints and B-spline kinks where the 3-D unit tangent turns by
    at least ``min_turn_deg`` (a cheap count without sampling, valid for non-planar faces too)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.TopAbs import TopAbs_REVERSED

    edges = outer_wire_edges(face) or []
    ends = []  # (start tangent, end tangent) in walk orientation
    kinks = 0
    tol = math.radians(min_turn_deg)
    for edge in edges:
        adaptor = BRepAdaptor_Curve(edge)
        u0, u1 = adaptor.FirstParameter(), adaptor.LastParameter()
        _, d = evaluate(adaptor, np.array([u0, u1]))
        if edge.Orientation() == TopAbs_REVERSED:
            d = -d[::-1]
        ends.append(d)
        kinks += len(bspline_knots_and_kinks(adaptor, u0, u1, tol)[1])
    if not ends:
        return 0
    t_in = np.array([ends[e - 1][1] for e in range(len(ends))])
    t_out = np.array([e[0] for e in ends])
    return int((unsigned_angle(t_in, t_out) >= tol).sum()) + kinks
