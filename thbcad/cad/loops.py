"""All loops of a planar CAD face (outer wire and holes) as a :class:`thbcad.layout.Region`.

Every wire of the face is sampled edge by edge exactly as the outer wire of a single-patch face
(:func:`thbcad.cad.sampling.sample_edge`, the same chord tolerance, spacing and turning limits), in the face's
plane frame (:func:`thbcad.cad.occ.plane_frame`, flipped if the outer wire runs clockwise in it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import UnsupportedFaceError
from ..geometry.frame import PlaneFrame
from .corners import shoelace_area
from .occ import DEFAULT_PLANAR_TOLERANCE, as_face, face_size, plane_frame
from .sampling import (DEFAULT_MAX_SPACING, DEFAULT_MAX_TURN_DEG, DEFAULT_TOLERANCE, KINK_TOLERANCE,
                       check_sample_tolerance, sample_edge, split_sample_tolerance)

__all__ = ["face_region", "split_face_region"]


def _wires(face: Any) -> list:
    """The face's wires, the outer wire first."""
    from OCP.BRepTools import BRepTools
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    outer = BRepTools.OuterWire_s(face)
    if outer.IsNull():
        raise UnsupportedFaceError("the face has no outer wire (an unbounded surface): it cannot be parameterized")
    cast = getattr(TopoDS, "Wire_s", None) or TopoDS.Wire
    inner = []
    explorer = TopExp_Explorer(face, TopAbs_WIRE)
    while explorer.More():
        wire = cast(explorer.Current())
        if not wire.IsSame(outer):
            inner.append(wire)
        explorer.Next()
    return [outer, *inner]


def _wire_points(wire: Any, face: Any, tol: float, max_len: float, max_turn: float) -> np.ndarray:
    """(n, 3) samples of a wire in walk order, each edge's last sample dropped (the next edge's first)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepTools import BRepTools_WireExplorer

    explorer = BRepTools_WireExplorer(wire, face)
    pieces = []
    while explorer.More():
        edge = explorer.Current()
        if not BRep_Tool.Degenerated_s(edge):
            pieces.append(sample_edge(edge, tol, max_len, max_turn, KINK_TOLERANCE).points[:-1])
        explorer.Next()
    if not pieces:
        raise UnsupportedFaceError("a wire of the face has no (non-degenerate) edges")
    return np.vstack(pieces)


def face_region(face: Any, tolerance: float = DEFAULT_TOLERANCE, *, max_spacing: float = DEFAULT_MAX_SPACING,
                max_turn_deg: float = DEFAULT_MAX_TURN_DEG,
                planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE) -> tuple[Any, PlaneFrame]:
    """(Region, frame) of a planar face with or without holes: its wires sampled in the face's plane.

    ``tolerance``: chord deviation relative to the face size (as :func:`thbcad.cad.face_boundary`).

    Raises:
        UnsupportedFaceError: a non-planar face, a face without an outer wire.
        BoundaryError: a wire that is not a simple closed curve in the plane, a hole outside the outer wire.
    """
    from ..layout import Region

    tolerance = check_sample_tolerance(tolerance)
    face = as_face(face)
    frame = plane_frame(face, planar_tolerance)
    size = face_size(face)
    rings3 = [_wire_points(w, face, tolerance * size, max_spacing * size, math.radians(max_turn_deg))
              for w in _wires(face)]
    if shoelace_area(frame.to_2d(rings3[0])) < 0:
        frame = frame.flipped()
    rings = [frame.to_2d(r) for r in rings3]
    return Region.from_rings(rings[0], rings[1:], polyline=False, sampling_deviation=tolerance * size), frame


def split_face_region(face: Any, tol: float) -> tuple[Any, PlaneFrame]:
    """:func:`face_region` of a face to be split into patches at fit tolerance ``tol`` (relative to the diagonal
    of the face's box): its chord tolerance :func:`thbcad.cad.sampling.split_sample_tolerance` of ``tol`` in the
    units of the face's size (the outer wire's length over pi), so that the samples stay within a quarter of
    the tolerance of the edges however the face's size and its box compare (a comb-shaped face: its size 3.6
    times its diagonal); sampled again where the first guess, ``tol`` as if the two were alike, was coarser."""
    first = split_sample_tolerance(tol)
    region, frame = face_region(face, tolerance=first)
    size = region.sampling_deviation / first
    wanted = split_sample_tolerance(tol * region.diagonal / size)
    return (region, frame) if wanted >= first else face_region(face, tolerance=wanted)
