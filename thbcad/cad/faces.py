"""Planar CAD faces -> ordered 2-D boundary samples with four parameter corners (:func:`face_boundary`).

Pipeline for one face, each step in its module:

1. :mod:`thbcad.cad.occ`: take the face (:func:`~thbcad.cad.occ.as_face`), refuse holes, check planarity and
   build the plane frame (:func:`~thbcad.cad.occ.plane_frame`, normal along the face orientation, so the outer
   wire runs counter-clockwise in the 2-D frame);
2. :mod:`thbcad.cad.sampling`: sample the outer wire edge by edge, kinks of B-spline edges on samples;
3. :mod:`thbcad.cad.corners`: corner candidates (joints, kinks, fillet points) and four parameter corners,
   automatic (:func:`~thbcad.cad.corners.choose_face_corners`) or given by the user;
4. here: the samples rolled so that the first corner is sample 0, as a :class:`FaceBoundary`, whose sides
   can be exact B-spline curves of the CAD edges (:mod:`thbcad.cad.sides`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from ..boundary import is_kink
from ..errors import BoundaryError, UnsupportedFaceError
from ..geometry.frame import PlaneFrame
from .corners import (DEFAULT_MIN_CORNER_DEG, CornerCandidate, choose_face_corners, fillet_candidates,
                      joint_candidates, shoelace_area, user_corners)
from .occ import DEFAULT_PLANAR_TOLERANCE, as_face, count_holes, face_area, face_size, plane_frame
from .sampling import (DEFAULT_MAX_SPACING, DEFAULT_MAX_TURN_DEG, DEFAULT_TOLERANCE, KINK_TOLERANCE, EdgeSamples,
                       check_sample_tolerance, outer_wire_samples)
from .sides import CORNER_SNAP_TOLERANCE, SideCurve, edge_bspline, snap_corners

__all__ = ["EdgeInfo", "FaceBoundary", "FaceFailure", "face_boundary"]

#: Consecutive edges whose ends are farther apart than this many chord tolerances give a warning.
GAP_WARNING = 10.0
#: Samples farther off the plane than this fraction of the face size (or 10 planarity tolerances) give a warning.
OFF_PLANE_WARNING = 1e-9
#: Fewest samples per side of an exact boundary (``Boundary.from_curves``).
MIN_SAMPLES_PER_SIDE = 64


@dataclass(frozen=True)
class EdgeInfo:
    """One edge of the outer wire, in walk order: its curve type, orientation, curve range and samples."""

    index: int
    curve_type: str
    reversed: bool
    first: float
    last: float
    length: float
    start: int  # index into FaceBoundary.points of the edge's first sample
    count: int  # number of samples that belong to this edge (its end point belongs to the next edge)


@dataclass(frozen=True)
class FaceFailure:
    """A face that could not be turned into a :class:`FaceBoundary`: its index and the typed error."""

    index: int | None
    error: Exception

    @property
    def reason(self) -> str:
        return str(self.error)

    @property
    def kind(self) -> str:
        return type(self.error).__name__


@dataclass(frozen=True)
class FaceBoundary:
    """The outer boundary of a planar face as an ordered, counter-clockwise 2-D polygon in its plane frame.

    points: (n, 2) samples, no repeated end point; ``corners``: the four parameter corners (indices into points,
    increasing, ``corners[0] == 0``); ``edge_index``: (n,) outer-wire edge (walk order) of each sample, a joint
    belonging to its outgoing edge; ``params``: curve parameter of each sample on its edge; ``edges``: per-edge
    :class:`EdgeInfo`; ``candidates``: every :class:`CornerCandidate` found; ``frame``: the plane frame
    (``points_3d == frame.to_3d(points)``); ``tolerance``: the absolute chord tolerance used.
    """

    points: np.ndarray
    corners: np.ndarray
    frame: PlaneFrame
    edge_index: np.ndarray
    params: np.ndarray
    edges: tuple[EdgeInfo, ...]
    candidates: tuple[CornerCandidate, ...]
    corner_source: str
    tolerance: float
    size: float
    face_area: float
    face: Any = field(repr=False, compare=False)
    index: int | None = None
    warnings: tuple[str, ...] = ()
    edge_shapes: tuple = field(default=(), repr=False, compare=False)  # the TopoDS_Edges, walk order

    @property
    def points_3d(self) -> np.ndarray:
        return self.frame.to_3d(self.points)

    @property
    def edge_types(self) -> tuple[str, ...]:
        return tuple(e.curve_type for e in self.edges)

    @property
    def sampled_area(self) -> float:
        return shoelace_area(self.points)

    @property
    def perimeter(self) -> float:
        return float(np.linalg.norm(np.roll(self.points, -1, axis=0) - self.points, axis=1).sum())

    @property
    def corner_angles(self) -> np.ndarray:
        """Interior angle in degrees at each chosen corner (like ``Boundary.corner_angles``), from the strongest
        candidate there: the tangent angle at a joint or kink, 180 minus the fillet share at a fillet point,
        180 at a flat corner."""
        best = {}
        for c in self.candidates:
            if c.index not in best or abs(c.turning) > abs(best[c.index].turning):
                best[c.index] = c
        return np.array([best[i].interior_deg if i in best else 180.0 for i in self.corners])

    def side_curves(self, degree: int | Sequence[int] = 3) -> tuple[SideCurve, ...]:
        """The four sides (corner k to corner k + 1) as exact B-spline curves where the CAD edges allow it.

        A side is exact when it runs along one edge (all of it or a piece between corners) whose curve is a
        line or a polynomial B-spline/Bezier curve of degree at most the space's (``degree``: p for sides 0 and
        2, q for sides 1 and 3): the edge's poles are mapped into the plane frame (an affine map, so the curve
        maps with them), the piece is cut out, oriented along the counter-clockwise walk, reparameterized
        affinely to [0, 1] and degree-elevated, all exactly (the paper's Remark 1).  Side parameter t then
        corresponds to the edge parameter ``u_start + t (u_end - u_start)``.  Other sides carry the reason.
        """
        p, q = (int(d) for d in np.broadcast_to(np.atleast_1d(degree), (2,)))
        return tuple(self._side(k, p if k in (0, 2) else q) for k in range(4))

    def _side(self, k: int, degree: int) -> SideCurve:
        n = len(self.points)
        a, b = int(self.corners[k]), (int(self.corners[k + 1]) if k < 3 else n)
        along = list(dict.fromkeys(int(e) for e in self.edge_index[a:b]))  # edges in walk order
        types = "+".join(self.edges[e].curve_type for e in along)
        if len(along) != 1:
            return SideCurve(k, tuple(along), types, None, f"runs along {len(along)} edges ({types})")
        e = along[0]
        info = self.edges[e]
        j = b % n
        if int(self.edge_index[j]) == e and j != info.start:  # the side ends inside edge e
            u_end = float(self.params[j])
        else:  # at the edge's end in walk order
            u_end = info.first if info.reversed else info.last
        u = np.append(self.params[a:b], u_end)
        step = np.diff(u) * (-1.0 if info.reversed else 1.0)
        if not np.all(step > 0):
            return SideCurve(k, (e,), types, None, f"crosses the start of the closed edge {e}")
        if not self.edge_shapes:
            return SideCurve(k, (e,), types, None, "the edges were not kept")
        try:
            curve, reason = edge_bspline(self.edge_shapes[e], float(u[0]), u_end, self.frame, degree, self.size)
        except Exception as exc:  # an OCP or conversion failure costs the side its exactness, not the face
            curve, reason = None, f"could not be read as a B-spline ({type(exc).__name__}: {exc})"
        return SideCurve(k, (e,), types, curve, reason, float(u[0]), u_end)

    def boundary_and_sides(self, degree: int | Sequence[int] | None = None,
                           **kwargs: Any) -> tuple[Any, tuple[SideCurve, ...]]:
        """(:class:`thbcad.boundary.Boundary`, the four :class:`SideCurve`) for a space of bidegree ``degree``.

        When all four sides are exact (:meth:`side_curves`) the boundary is ``Boundary.from_curves`` of the
        four side curves with the corners at their joints, so that a method that supports it (the linear
        method, Remark 1) keeps them exactly; the curves' ends are snapped to a common point at each corner
        when they differ by at most :data:`CORNER_SNAP_TOLERANCE` of the face size (a note gives the gap).
        Otherwise it is ``Boundary.from_points`` of the samples with these corners and a note that says which
        sides could be exact and why the others cannot; with ``degree=None`` the samples alone and no sides.
        """
        from ..boundary import Boundary
        from ..splines.knots import MAX_BASE_KNOTS, curve_base_knots

        sides = () if degree is None else self.side_curves(degree)
        notes = []
        if degree is not None and all(s.exact for s in sides):
            curves, gap = snap_corners([s.curve for s in sides])
            deg = tuple(int(d) for d in np.broadcast_to(np.atleast_1d(degree), (2,)))
            if curve_base_knots(curves, deg, (1, 1)) is None:
                sides = tuple(replace(s, curve=None, reason="has knots the space cannot take (over "
                                      f"{MAX_BASE_KNOTS} knots across opposite sides)") for s in sides)
            elif gap <= CORNER_SNAP_TOLERANCE * self.size:
                per = int(max(MIN_SAMPLES_PER_SIDE, max(np.diff(np.append(self.corners, len(self.points))))))
                b = Boundary.from_curves(curves, samples_per_curve=per, corners="joints",
                                         parameterization=kwargs.pop("parameterization", "curve"), **kwargs)
                notes.append("exact side curves from the CAD edges (sides 0-3: "
                             + ", ".join(s.curve_type for s in sides) + ")")
                if gap > 0:
                    notes.append(f"side curve ends snapped at the corners (largest gap {gap:.3g})")
                return replace(b, notes=(*b.notes, *notes)), sides
            else:
                sides = tuple(replace(s, curve=None, reason=f"has curve ends {gap:.3g} apart at a corner")
                              for s in sides)
        b = Boundary.from_points(self.points, corners=[int(c) for c in self.corners], **kwargs)
        if degree is not None:
            exact = [str(s.side) for s in sides if s.exact]
            notes.append("boundary sampled: " + "; ".join(f"side {s.side} {s.reason}" for s in sides if not s.exact)
                         + (f" (side{'s' if len(exact) > 1 else ''} {', '.join(exact)} could be exact)"
                            if exact else ""))
        return replace(b, notes=(*b.notes, *notes), sampled_curves=True, sampling_deviation=self.tolerance), sides

    def to_boundary(self, degree: int | Sequence[int] | None = None, **kwargs: Any) -> Any:
        """The :class:`thbcad.boundary.Boundary` of the face: with ``degree=None``,
        ``Boundary.from_points(points, corners=corners, **kwargs)``; with the space's degree, exact side curves
        where all four sides allow it (see :meth:`boundary_and_sides`)."""
        return self.boundary_and_sides(degree, **kwargs)[0]


# ----------------------------------------------------------------------------------------------------------
# face_boundary and its steps
# ----------------------------------------------------------------------------------------------------------


def _simply_connected_face(face: Any) -> Any:
    """The ``TopoDS_Face`` of ``face`` (:func:`thbcad.cad.occ.as_face`), refused if it has holes."""
    face = as_face(face)
    holes = count_holes(face)
    if holes:
        raise UnsupportedFaceError(
            f"the face has {holes} hole{'s' if holes != 1 else ''} (inner wire{'s' if holes != 1 else ''}): a "
            "single patch needs a simply connected face; split the face or remove the holes first"
        )
    return face


@dataclass(frozen=True)
class _Wire:
    """The outer wire's samples joined: every edge contributes its samples but its end point (the next edge's
    start); ``starts[e]`` is the index of edge e's first sample."""

    starts: list[int]
    points: np.ndarray  # (n, 3)
    edge_index: np.ndarray  # (n,)
    params: np.ndarray  # (n,)


def _join(samples: list[EdgeSamples]) -> _Wire:
    starts, pieces = [], []
    total = 0
    for es in samples:
        starts.append(total)
        total += len(es.params) - 1
        pieces.append(es.points[:-1])
    edge_index = np.concatenate([np.full(len(es.params) - 1, e) for e, es in enumerate(samples)])
    params = np.concatenate([es.params[:-1] for es in samples])
    return _Wire(starts, np.concatenate(pieces), edge_index, params)


def _plane_coordinates(samples: list[EdgeSamples], pts3: np.ndarray, frame: PlaneFrame, tol: float,
                       planar_tolerance: float, size: float) -> tuple[PlaneFrame, np.ndarray, list[str]]:
    """(frame, 2-D samples, warnings): the frame flipped if the wire runs clockwise in it, so that the
    boundary is counter-clockwise; warnings for gaps between edges and samples off the plane."""
    warnings = []
    gaps = [np.linalg.norm(samples[e].points[-1] - samples[(e + 1) % len(samples)].points[0])
            for e in range(len(samples))]
    if max(gaps) > GAP_WARNING * tol:
        warnings.append(f"outer wire has gaps up to {max(gaps):.3g} between consecutive edges")
    off = np.abs(frame.offset(pts3)).max()
    if off > max(10 * planar_tolerance * size, OFF_PLANE_WARNING * size):
        warnings.append(f"boundary samples lie up to {off:.3g} off the face plane")
    xy = frame.to_2d(pts3)
    if shoelace_area(xy) < 0:  # wire orientation disagrees with the surface normal: keep the boundary CCW
        frame = frame.flipped()
        xy = frame.to_2d(pts3)
        warnings.append("outer wire runs clockwise about the face normal; the frame was flipped")
    return frame, xy, warnings


def _automatic_corners(xy: np.ndarray, cands: list[CornerCandidate], sharp: list[CornerCandidate],
                       fillets: list[CornerCandidate], min_turn: float,
                       edge_index: np.ndarray) -> tuple[list[int], str]:
    """(corners, source) by :func:`thbcad.cad.corners.choose_face_corners`: the sharp candidates when there
    are four, else with the fillet points too; a 'flat' candidate is appended to ``cands`` for each corner
    that is no candidate.  source: 'sharp', 'fillet', 'flat' or their combination."""
    kinks = [c for c in cands if c.kind in ("joint", "kink") and is_kink(c.turning)]
    chosen = choose_face_corners(xy, sharp if len(sharp) >= 4 else sharp + fillets, min_turn=min_turn, kinks=kinks)
    kinds = set()
    for i in chosen:
        here = [c for c in sharp + fillets if c.index == i]
        if not here:
            cands.append(CornerCandidate(i, "flat", 0.0, int(edge_index[i]), int(edge_index[i])))
        kinds.add("fillet" if here and all(c.kind == "fillet" for c in here) else "sharp" if here else "flat")
    return chosen, "+".join(k for k in ("sharp", "fillet", "flat") if k in kinds)


def face_boundary(face: Any, corners: Sequence[Any] | None = None, tolerance: float = DEFAULT_TOLERANCE, *,
                  max_spacing: float = DEFAULT_MAX_SPACING, max_turn_deg: float = DEFAULT_MAX_TURN_DEG,
                  min_corner_deg: float = DEFAULT_MIN_CORNER_DEG,
                  planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE, index: int | None = None) -> FaceBoundary:
    """Sample the outer boundary of a planar, simply connected face and choose its four parameter corners.

    face: anything :func:`thbcad.cad.occ.as_face` accepts.  corners: None (automatic,
    :func:`thbcad.cad.corners.choose_face_corners`) or four entries, each an int k (the vertex where outer-wire
    edge k starts, walk order), a 3-D point, or a 2-D point in the frame; points snap to the nearest sample
    (refused if farther than 1% of the face size).  tolerance: chord deviation relative to the face size
    (:func:`thbcad.cad.occ.face_size`); max_spacing: longest segment relative to the size; max_turn_deg:
    largest tangent turn per segment; min_corner_deg: the least turning (180 minus the interior angle) that
    makes a corner candidate eligible.

    Raises UnsupportedFaceError for faces with holes (with their count) or non-planar faces; BoundaryError for a
    tolerance outside :data:`thbcad.cad.sampling.SAMPLE_TOLERANCE_RANGE`
    (:func:`thbcad.cad.sampling.check_sample_tolerance`).
    """
    tolerance = check_sample_tolerance(tolerance)
    face = _simply_connected_face(face)
    frame = plane_frame(face, planar_tolerance)
    size = face_size(face)
    tol = tolerance * size
    samples = outer_wire_samples(face, tol, max_spacing * size, math.radians(max_turn_deg), KINK_TOLERANCE)
    wire = _join(samples)
    n = len(wire.points)
    frame, xy, warnings = _plane_coordinates(samples, wire.points, frame, tol, planar_tolerance, size)
    if n < 3:
        raise BoundaryError(f"the outer wire gave only {n} samples: lower the tolerance")

    cands = joint_candidates(samples, wire.starts, frame)
    min_turn = math.radians(min_corner_deg)
    sharp = [c for c in cands if c.turning >= min_turn]
    fillets = fillet_candidates(samples, wire.starts, frame, n, min_turn)
    cands.extend(fillets)
    if corners is None:
        chosen, source = _automatic_corners(xy, cands, sharp, fillets, min_turn, wire.edge_index)
    else:
        chosen, source = user_corners(corners, xy, wire.points, wire.starts, size), "user"

    return _rolled(samples, wire, xy, chosen, frame, cands, source, tol=tol, size=size, face=face, index=index,
                   warnings=warnings)


def _rolled(samples: list[EdgeSamples], wire: _Wire, xy: np.ndarray, chosen: list[int], frame: PlaneFrame,
            cands: list[CornerCandidate], source: str, *, tol: float, size: float, face: Any, index: int | None,
            warnings: list[str]) -> FaceBoundary:
    """The :class:`FaceBoundary`, every per-sample array and index rotated so that the first corner is
    sample 0."""
    n = len(xy)
    c0 = chosen[0]
    roll = lambda a: np.roll(a, -c0, axis=0)  # noqa: E731
    shift = lambda i: (int(i) - c0) % n  # noqa: E731
    edges = tuple(
        EdgeInfo(e, es.curve_type, es.reversed, es.first, es.last, es.length, shift(wire.starts[e]),
                 len(es.params) - 1)
        for e, es in enumerate(samples)
    )
    return FaceBoundary(
        points=roll(xy), corners=np.array(sorted(shift(i) for i in chosen)), frame=frame,
        edge_index=roll(wire.edge_index), params=roll(wire.params), edges=edges,
        candidates=tuple(replace(c, index=shift(c.index)) for c in cands), corner_source=source,
        tolerance=tol, size=size, face_area=face_area(face), face=face, index=index, warnings=tuple(warnings),
        edge_shapes=tuple(es.edge for es in samples),
    )
