"""Planar CAD faces -> ordered 2-D boundary samples with four parameter corners.

Pipeline for one face (each step is a function below):

1. :func:`faces_of` / :func:`as_face` turn a build123d ``Face``, a CadQuery ``Face`` or ``Workplane``, anything
   with a ``.wrapped`` TopoDS shape, or a ``TopoDS_Face`` into OCP faces (duck typing: neither ``cadquery`` nor
   ``build123d`` is imported here).
2. :func:`plane_frame`: planarity by ``GeomLib_IsPlanarSurface`` with a tolerance relative to the face size (STEP
   files often store planes as degree-1 B-spline surfaces, so the surface type alone is not enough), and an
   orthonormal frame (origin, x, y, normal) of the plane; the normal follows the face orientation, so the outer
   wire runs counter-clockwise in the 2-D frame.  ``frame.to_3d``/``frame.to_2d`` are affine maps with
   orthonormal axes, so results map back to 3-D to round-off.
3. The outer wire (``BRepTools.OuterWire_s``) is walked with ``BRepTools_WireExplorer(wire, face)``; each edge is
   read through ``BRepAdaptor_Curve`` whatever its type (line, circle, ellipse, B-spline, ...), oriented by
   ``explorer.Current().Orientation()``, and sampled adaptively: a parameter interval is bisected while the
   midpoint deviates from the chord by more than the chord tolerance, the tangent turns by more than
   ``max_turn`` over it, or it is longer than ``max_spacing`` (all relative to the face size).  Interior knots
   of B-spline edges are always samples, so C0 kinks (multiplicity >= degree) sit on a sample.
4. Corner candidates: every edge joint and every kink inside a B-spline edge, with the signed turning angle
   ``theta = atan2(t_in x t_out, t_in . t_out)`` of the unit tangents and the interior angle ``pi - theta``.
5. Four parameter corners (:func:`choose_corners`): given by the user, or automatically, see its docstring.

Only this module and :mod:`thbcad.cad.step_io` touch OCP; imports are inside functions.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from ..boundary import is_kink, kink_penalties
from ..errors import BoundaryError, UnsupportedFaceError
from ..geometry.frame import PlaneFrame

__all__ = [
    "PlaneFrame",
    "EdgeInfo",
    "CornerCandidate",
    "FaceBoundary",
    "FaceFailure",
    "faces_of",
    "as_face",
    "is_planar",
    "plane_frame",
    "count_holes",
    "face_area",
    "face_size",
    "curve_type_name",
    "surface_type_name",
    "face_boundary",
    "choose_corners",
    "check_sample_tolerance",
    "SideCurve",
    "SAMPLE_TOLERANCE_RANGE",
]

#: Default relative tolerances (fractions of the face size, :func:`face_size`: outer wire length / pi).
DEFAULT_TOLERANCE = 1e-3  # chord deviation of the boundary samples
DEFAULT_MAX_SPACING = 0.02  # longest sampled segment
DEFAULT_PLANAR_TOLERANCE = 1e-6  # GeomLib_IsPlanarSurface tolerance
#: Accepted sampling tolerances: below, a curved edge takes hundreds of thousands of samples (the count grows
#: like tol**-0.5); above, the polygon no longer follows the edges.
SAMPLE_TOLERANCE_RANGE = (1e-7, 0.1)
#: Side curves whose ends are this far apart (relative to the face size) are snapped to a common corner.
CORNER_SNAP_TOLERANCE = 1e-6


def check_sample_tolerance(value: Any, what: str = "sample tolerance") -> float:
    """``value`` as a float if it is a relative sampling tolerance in :data:`SAMPLE_TOLERANCE_RANGE`, else a
    :class:`BoundaryError` naming ``what`` (e.g. the command-line option) and the accepted range."""
    lo, hi = SAMPLE_TOLERANCE_RANGE
    try:
        tol = float(value)
    except (TypeError, ValueError):
        tol = math.nan
    if not lo <= tol <= hi:  # also refuses NaN
        raise BoundaryError(
            f"{what} {value}: give a number from {lo:g} to {hi:g}, the largest deviation of the boundary samples' "
            f"polygon from the face's edges as a fraction of the face size (default {DEFAULT_TOLERANCE:g})"
        )
    return tol


# ----------------------------------------------------------------------------------------------------------
# OCP version shims (OCP 7.9 names static methods ``X_s`` and has TopTools map typedefs; OCP 8 does not)
# ----------------------------------------------------------------------------------------------------------


def _downcast(shape: Any, kind: str) -> Any:
    from OCP.TopoDS import TopoDS

    fn = getattr(TopoDS, kind + "_s", None) or getattr(TopoDS, kind)
    return fn(shape)


def _new_shape_map() -> Any:
    try:
        from OCP.TopTools import TopTools_IndexedMapOfShape as ShapeMap
    except ImportError:  # OCP >= 8
        from OCP.OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap
    return ShapeMap()


def _sub_shapes(shape: Any, kind: str) -> list:
    """Distinct sub-shapes of ``shape`` of type ``kind`` ('Face', 'Edge', 'Wire'), in explorer order."""
    import OCP.TopAbs as TopAbs
    from OCP.TopExp import TopExp

    shape_map = _new_shape_map()
    TopExp.MapShapes_s(shape, getattr(TopAbs, "TopAbs_" + kind.upper()), shape_map)
    return [_downcast(shape_map.FindKey(i), kind) for i in range(1, shape_map.Extent() + 1)]


def _enum_name(value: Any, prefix: str) -> str:
    name = getattr(value, "name", None) or str(value).rsplit(".", 1)[-1]
    return name[len(prefix):] if name.startswith(prefix) else name


def curve_type_name(edge: Any) -> str:
    """Curve type of an edge as a short name: 'Line', 'Circle', 'Ellipse', 'BSplineCurve', 'BezierCurve', ..."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve

    return _enum_name(BRepAdaptor_Curve(edge).GetType(), "GeomAbs_")


def surface_type_name(face: Any) -> str:
    """Surface type of a face: 'Plane', 'Cylinder', 'BSplineSurface', ..."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    return _enum_name(BRepAdaptor_Surface(face).GetType(), "GeomAbs_")


# ----------------------------------------------------------------------------------------------------------
# Accepting faces
# ----------------------------------------------------------------------------------------------------------


def is_cad_object(obj: Any) -> bool:
    """True for the objects :func:`faces_of` takes: OCP shapes, build123d and CadQuery objects (a CadQuery
    ``Workplane`` included), anything with a ``.wrapped`` shape. Imports nothing."""
    module = type(obj).__module__ or ""
    return hasattr(obj, "wrapped") or module.split(".")[0] in ("OCP", "cadquery", "build123d")


def faces_of(obj: Any) -> list:
    """All ``TopoDS_Face`` objects of ``obj`` (deduplicated, in explorer order).

    ``obj`` may be a TopoDS shape, a build123d shape (``Face``, ``Sketch``, ``Solid``...), a CadQuery shape or
    ``Workplane`` (its ``vals()``), anything with a ``.wrapped`` TopoDS shape, a builder with ``.faces()``, or a
    list/tuple of those.  CadQuery and build123d are only used through their objects' attributes.
    """
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopoDS import TopoDS_Shape

    if isinstance(obj, (list, tuple)):
        return [f for item in obj for f in faces_of(item)]
    if isinstance(obj, TopoDS_Shape):
        shape = obj
    elif type(obj).__module__.startswith("cadquery") and callable(getattr(obj, "vals", None)):
        return faces_of(list(obj.vals()))  # cadquery.Workplane: the objects on its stack
    elif hasattr(obj, "wrapped"):
        shape = obj.wrapped
        if shape is None:
            raise UnsupportedFaceError(f"the {type(obj).__name__} is empty (its .wrapped shape is None)")
    elif callable(getattr(obj, "faces", None)):
        return faces_of(list(obj.faces()))  # e.g. a build123d BuildSketch builder
    else:
        raise UnsupportedFaceError(
            f"cannot take a face from a {type(obj).__name__}: pass a build123d or CadQuery Face/Workplane, an "
            "object with a .wrapped TopoDS shape, a TopoDS_Face, or a STEP/BREP path to read_faces()"
        )
    if not isinstance(shape, TopoDS_Shape):
        raise UnsupportedFaceError(f"{type(obj).__name__}.wrapped is a {type(shape).__name__}, not a TopoDS shape")
    if shape.IsNull():
        raise UnsupportedFaceError(f"the {type(obj).__name__} holds a null shape")
    if shape.ShapeType() == TopAbs_FACE:
        return [_downcast(shape, "Face")]
    return _sub_shapes(shape, "Face")


def as_face(obj: Any) -> Any:
    """The single ``TopoDS_Face`` of ``obj`` (see :func:`faces_of`); refuses objects with 0 or several faces."""
    faces = faces_of(obj)
    if len(faces) != 1:
        raise UnsupportedFaceError(
            f"expected one face, got a {type(obj).__name__} with {len(faces)} faces: pick one (e.g. "
            "shape.faces()[i], or thbcad.cad.read_faces(path, select=[i]))"
        )
    return faces[0]


# ----------------------------------------------------------------------------------------------------------
# Face properties
# ----------------------------------------------------------------------------------------------------------


def count_holes(face: Any) -> int:
    """Number of inner wires (holes) of a face: its wires minus the outer one."""
    return max(len(_sub_shapes(face, "Wire")) - 1, 0)


def face_area(face: Any) -> float:
    """Area of the (trimmed) face by ``BRepGProp.SurfaceProperties_s``."""
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props)
    return float(props.Mass())


def face_size(face: Any) -> float:
    """Length scale of a face, the unit of all relative tolerances: the length of its outer wire over pi (the
    diameter of a circle of the same perimeter).  Unlike a bounding box it does not change when the face moves,
    so a face and a rotated copy are sampled alike."""
    from OCP.BRepGProp import BRepGProp
    from OCP.BRepTools import BRepTools
    from OCP.GProp import GProp_GProps

    wire = BRepTools.OuterWire_s(face)
    props = GProp_GProps()
    BRepGProp.LinearProperties_s(face if wire.IsNull() else wire, props)
    return float(props.Mass()) / math.pi


def _planarity(face: Any, rel_tol: float) -> Any:
    """``gp_Pln`` of the face's surface if ``GeomLib_IsPlanarSurface`` accepts it at ``rel_tol * size``, else None."""
    from OCP.BRep import BRep_Tool
    from OCP.GeomLib import GeomLib_IsPlanarSurface

    checker = GeomLib_IsPlanarSurface(BRep_Tool.Surface_s(face), rel_tol * max(face_size(face), 1e-300))
    return checker.Plan() if checker.IsPlanar() else None


def is_planar(face: Any, rel_tol: float = DEFAULT_PLANAR_TOLERANCE) -> bool:
    """Whether the face's surface is a plane to ``rel_tol`` times the face size (``GeomLib_IsPlanarSurface``).

    Works for degree-1 B-spline planes from STEP files as well as ``Geom_Plane``.
    """
    return _planarity(as_face(face), rel_tol) is not None


def _surface_normal(face: Any) -> np.ndarray | None:
    """Unit normal of the face at the middle of its UV box, reversed for reversed faces (None if singular)."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepTools import BRepTools
    from OCP.gp import gp_Pnt, gp_Vec
    from OCP.TopAbs import TopAbs_REVERSED

    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    BRepAdaptor_Surface(face).D1(0.5 * (u0 + u1), 0.5 * (v0 + v1), p, du, dv)
    n = du.Crossed(dv)
    if n.Magnitude() < 1e-300:
        return None
    out = np.array([n.X(), n.Y(), n.Z()]) / n.Magnitude()
    return -out if face.Orientation() == TopAbs_REVERSED else out


def plane_frame(face: Any, rel_tol: float = DEFAULT_PLANAR_TOLERANCE) -> PlaneFrame:
    """Plane frame of a planar face; refuses non-planar faces with :class:`UnsupportedFaceError`.

    Origin: the face centroid (``BRepGProp``) projected onto the plane (keeps 2-D coordinates small, hence
    round-off low); axes from the ``gp_Pln`` of ``GeomLib_IsPlanarSurface``; the normal is turned to agree with
    the face's oriented surface normal (``du x dv``, negated for reversed faces).
    """
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    face = as_face(face)
    pln = _planarity(face, rel_tol)
    if pln is None:
        raise UnsupportedFaceError(
            f"the face is not planar (surface type {surface_type_name(face)}; it deviates from every plane by "
            f"more than {rel_tol:g} of its size): a thbcad patch is planar; pick a planar face (select='planar')"
        )
    ax = pln.Position()
    vec = lambda d: np.array([d.X(), d.Y(), d.Z()], dtype=float)  # noqa: E731
    x, y, n = vec(ax.XDirection()), vec(ax.YDirection()), vec(ax.Direction())
    y = np.cross(n, x)  # right-handed whatever gp_Ax3's handedness
    o = vec(ax.Location())
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props)
    c = vec(props.CentreOfMass())
    origin = c - ((c - o) @ n) * n
    frame = PlaneFrame(origin, x, y, n)
    face_n = _surface_normal(face)
    if face_n is not None and face_n @ n < 0:
        frame = frame.flipped()
    return frame


# ----------------------------------------------------------------------------------------------------------
# Edge sampling
# ----------------------------------------------------------------------------------------------------------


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


def _evaluate(adaptor: Any, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and first derivatives of an adaptor curve at parameters ``us`` (one OCP call per parameter)."""
    from OCP.gp import gp_Pnt, gp_Vec

    pts = np.empty((len(us), 3))
    der = np.empty((len(us), 3))
    p, v = gp_Pnt(), gp_Vec()
    for k, u in enumerate(us):
        adaptor.D1(float(u), p, v)
        pts[k] = p.X(), p.Y(), p.Z()
        der[k] = v.X(), v.Y(), v.Z()
    return pts, der


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unsigned angle between rows of a and b (0 where a vector vanishes)."""
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    ok = (na > 1e-300) & (nb > 1e-300)
    c = np.einsum("ij,ij->i", a, b) / np.where(ok, na * nb, 1.0)
    s = np.linalg.norm(np.cross(a, b), axis=-1) / np.where(ok, na * nb, 1.0)
    return np.where(ok, np.arctan2(s, c), 0.0)


def _bspline_knots_and_kinks(adaptor: Any, u0: float, u1: float,
                             angle_tol: float) -> tuple[list[float], list[tuple[float, np.ndarray, np.ndarray]]]:
    """Interior knots of a B-spline edge in (u0, u1), and its kinks: knots of multiplicity >= degree where the
    one-sided derivatives (``LocalD1`` over the spans left and right of the knot) differ in direction."""
    from OCP.GeomAbs import GeomAbs_BSplineCurve
    from OCP.gp import gp_Pnt, gp_Vec

    if adaptor.GetType() != GeomAbs_BSplineCurve:
        return [], []
    bs = adaptor.BSpline()
    deg = bs.Degree()
    eps = 1e-12 * max(abs(u1 - u0), 1.0)
    knots, kinks = [], []
    p, vl, vr = gp_Pnt(), gp_Vec(), gp_Vec()
    for k in range(2, bs.NbKnots()):
        u = bs.Knot(k)
        if not (u0 + eps < u < u1 - eps):
            continue
        knots.append(u)
        if bs.Multiplicity(k) >= deg:
            bs.LocalD1(u, k - 1, k, p, vl)
            bs.LocalD1(u, k, k + 1, p, vr)
            tl, tr = np.array([vl.X(), vl.Y(), vl.Z()]), np.array([vr.X(), vr.Y(), vr.Z()])
            if _angle_between(tl[None], tr[None])[0] > angle_tol:
                kinks.append((u, tl, tr))
    return knots, kinks


@dataclass
class _EdgeSamples:
    curve_type: str
    reversed: bool
    first: float
    last: float
    params: np.ndarray  # (m,) in walk order, including the end point
    points: np.ndarray  # (m, 3)
    tangents: np.ndarray  # (m, 3) oriented along the walk
    kinks: list  # (local sample index, t_in, t_out) in walk orientation
    edge: Any = None  # the TopoDS_Edge

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def _sample_edge(edge: Any, tol: float, max_len: float, max_turn: float, angle_tol: float,
                 max_depth: int = 40) -> _EdgeSamples:
    """Adaptive samples of one edge (any curve type, through ``BRepAdaptor_Curve``).

    Start: the end points, 4 equal parameter steps for curved edges, all interior B-spline knots.  A segment
    [a, b] with midpoint m is bisected while ``dist(P(m), chord) > tol``, ``|P(m)-P(a)| + |P(b)-P(m)| >
    max_len`` or ``angle(T(a), T(m)) + angle(T(m), T(b)) > max_turn``.  Each pass evaluates only the midpoints
    of undecided segments and tests all of them at once.
    """
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_Line
    from OCP.TopAbs import TopAbs_REVERSED

    adaptor = BRepAdaptor_Curve(edge)
    u0, u1 = adaptor.FirstParameter(), adaptor.LastParameter()
    knots, kinks = _bspline_knots_and_kinks(adaptor, u0, u1, angle_tol)
    n0 = 1 if adaptor.GetType() == GeomAbs_Line else 4
    us = np.unique(np.concatenate([np.linspace(u0, u1, n0 + 1), knots]))
    pts, der = _evaluate(adaptor, us)
    done_u, done_p, done_d = [us[:1]], [pts[:1]], [der[:1]]  # accepted segment *end* points are added below
    ua, ub, pa, pb, da, db = us[:-1], us[1:], pts[:-1], pts[1:], der[:-1], der[1:]
    min_du = 1e-12 * max(abs(u1 - u0), 1e-300)
    for depth in range(max_depth + 1):
        if len(ua) == 0:
            break
        um = 0.5 * (ua + ub)
        pm, dm = _evaluate(adaptor, um)
        chord = pb - pa
        clen = np.linalg.norm(chord, axis=1)
        dev = np.where(clen > 1e-300, np.linalg.norm(np.cross(pm - pa, chord), axis=1) / np.maximum(clen, 1e-300),
                       np.linalg.norm(pm - pa, axis=1))
        arc = np.linalg.norm(pm - pa, axis=1) + np.linalg.norm(pb - pm, axis=1)
        turn = _angle_between(da, dm) + _angle_between(dm, db)
        split = ((dev > tol) | (arc > max_len) | (turn > max_turn)) & ((ub - ua) > min_du) & (depth < max_depth)
        keep = ~split
        done_u.append(ub[keep])
        done_p.append(pb[keep])
        done_d.append(db[keep])
        # split segments: [a, m] and [m, b]; m is already evaluated and becomes a sample of the edge
        ua, ub = np.concatenate([ua[split], um[split]]), np.concatenate([um[split], ub[split]])
        pa, pb = np.concatenate([pa[split], pm[split]]), np.concatenate([pm[split], pb[split]])
        da, db = np.concatenate([da[split], dm[split]]), np.concatenate([dm[split], db[split]])
    u = np.concatenate(done_u)
    order = np.argsort(u, kind="stable")
    u, p, d = u[order], np.concatenate(done_p)[order], np.concatenate(done_d)[order]
    reverse = edge.Orientation() == TopAbs_REVERSED
    local_kinks = []
    for uk, tl, tr in kinks:
        j = int(np.argmin(np.abs(u - uk)))
        local_kinks.append((j, tl, tr))
    if reverse:
        m = len(u)
        u, p, d = u[::-1].copy(), p[::-1].copy(), -d[::-1]
        local_kinks = [(m - 1 - j, -tr, -tl) for j, tl, tr in local_kinks]
    local_kinks.sort(key=lambda k: k[0])
    return _EdgeSamples(_enum_name(adaptor.GetType(), "GeomAbs_"), reverse, u0, u1, u, p, d, local_kinks, edge)


def _outer_wire_samples(face: Any, tol: float, max_len: float, max_turn: float,
                        angle_tol: float) -> list[_EdgeSamples]:
    """Samples of the edges of the face's outer wire, walked in order (``BRepTools_WireExplorer`` with face)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepTools import BRepTools, BRepTools_WireExplorer

    wire = BRepTools.OuterWire_s(face)
    if wire.IsNull():
        raise UnsupportedFaceError("the face has no outer wire (an unbounded surface): it cannot be one patch")
    explorer = BRepTools_WireExplorer(wire, face)
    edges = []
    while explorer.More():
        edge = explorer.Current()
        if not BRep_Tool.Degenerated_s(edge):
            edges.append(_sample_edge(edge, tol, max_len, max_turn, angle_tol))
        explorer.Next()
    if not edges:
        raise UnsupportedFaceError("the face's outer wire has no (non-degenerate) edges")
    return edges


# ----------------------------------------------------------------------------------------------------------
# Corners
# ----------------------------------------------------------------------------------------------------------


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


def _signed_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed angle from 2-D vectors a to b (rows), in (-pi, pi]."""
    return np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], np.einsum("...i,...i->...", a, b))


def _polygon_area(xy: np.ndarray) -> float:
    """Signed shoelace area of a closed polygon given without repeated end point."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _quad_areas(points: np.ndarray, subsets: np.ndarray) -> np.ndarray:
    """Signed areas of the quadrilaterals points[subsets[k]] (subsets (m, 4) in boundary order)."""
    q = points[subsets]  # (m, 4, 2)
    x, y = q[..., 0], q[..., 1]
    return 0.5 * (np.einsum("ij,ij->i", x, np.roll(y, -1, axis=1)) - np.einsum("ij,ij->i", np.roll(x, -1, axis=1), y))


def choose_corners(points: np.ndarray, candidates: Sequence[CornerCandidate], *, min_turn: float,
                   tie: float = math.radians(5.0), max_pool: int = 16,
                   kinks: Sequence[CornerCandidate] = ()) -> list[int]:
    """Four automatic parameter corners (indices into ``points``, increasing).

    The pool is the convex candidates with ``turning >= min_turn`` (sharp joints/kinks and fillet points,
    see :func:`face_boundary`).  Among all 4-subsets of the (at most ``max_pool`` strongest) pool we maximise
    ``S = sum(min(turning, 90 deg))``, the "sharpest corners" criterion with turns beyond a right angle counting
    as a right angle.  Among subsets within ``tie`` of the best S, those with the fewest crowded sides, then the
    fewest crossings, win (:func:`thbcad.boundary.kink_penalties`, over the ``kinks``: sharp joints, convex or
    reflex, that are not corners; the linear method follows each with a C0 knot line), and among those the one
    whose quadrilateral (the four corner points in boundary order) has the largest area.  So four sharp corners
    beat fillets, an L-shaped face gets the corners that put its inner vertices on opposite sides, a
    six-cornered convex face the four spanning the largest quadrilateral, and a rounded rectangle its four
    fillet midpoints.  With fewer than 4 in the pool, 'flat' corners are added at the arc-length midpoint of the
    longest stretch between chosen corners (a triangle gets one 180-degree corner).
    """
    pool = [c for c in candidates if c.turning >= min_turn and c.kind != "flat"]
    pool.sort(key=lambda c: -c.turning)
    pool = pool[:max_pool]
    n = len(points)
    if len(pool) >= 4:
        idx = np.array(sorted({c.index for c in pool}))
        weight = {}
        for c in pool:
            weight[c.index] = max(weight.get(c.index, -np.inf), min(c.turning, math.pi / 2))
        if len(idx) >= 4:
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
        chosen = list(idx)
    else:
        chosen = sorted({c.index for c in pool})
    seg = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])  # cum[i] = arc length to point i; cum[n] = perimeter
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


# ----------------------------------------------------------------------------------------------------------
# The result
# ----------------------------------------------------------------------------------------------------------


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
        return _polygon_area(self.points)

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

    def side_curves(self, degree: int | Sequence[int] = 3) -> tuple["SideCurve", ...]:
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

    def _side(self, k: int, degree: int) -> "SideCurve":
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
            curve, reason = _edge_bspline(self.edge_shapes[e], float(u[0]), u_end, self.frame, degree, self.size)
        except Exception as exc:  # an OCP or conversion failure costs the side its exactness, not the face
            curve, reason = None, f"could not be read as a B-spline ({type(exc).__name__}: {exc})"
        return SideCurve(k, (e,), types, curve, reason, float(u[0]), u_end)

    def boundary_and_sides(self, degree: int | Sequence[int] | None = None,
                           **kwargs: Any) -> tuple[Any, tuple["SideCurve", ...]]:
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
            curves, gap = _snap_corners([s.curve for s in sides])
            deg = tuple(int(d) for d in np.broadcast_to(np.atleast_1d(degree), (2,)))
            if curve_base_knots(curves, deg, (1, 1)) is None:
                sides = tuple(replace(s, curve=None, reason="has knots the space cannot take (over "
                                      f"{MAX_BASE_KNOTS} knots across opposite sides)") for s in sides)
            elif gap <= CORNER_SNAP_TOLERANCE * self.size:
                per = int(max(64, max(np.diff(np.append(self.corners, len(self.points))))))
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
        return replace(b, notes=(*b.notes, *notes)), sides

    def to_boundary(self, degree: int | Sequence[int] | None = None, **kwargs: Any) -> Any:
        """The :class:`thbcad.boundary.Boundary` of the face: with ``degree=None``,
        ``Boundary.from_points(points, corners=corners, **kwargs)``; with the space's degree, exact side curves
        where all four sides allow it (see :meth:`boundary_and_sides`)."""
        return self.boundary_and_sides(degree, **kwargs)[0]


@dataclass(frozen=True)
class SideCurve:
    """Side ``side`` of a :class:`FaceBoundary` (corner k to corner k + 1) and whether it is kept exactly.

    edges: outer-wire edges (walk order) it runs along; curve_type: their types joined by '+'; curve: the exact
    side curve (:class:`thbcad.geometry.curves.BSplineCurve` in frame coordinates, domain [0, 1], walk
    direction) or None; reason: why it is not exact; u_start, u_end: edge parameters of its ends (exact sides).
    """

    side: int
    edges: tuple[int, ...]
    curve_type: str
    curve: Any = None
    reason: str = ""
    u_start: float | None = None
    u_end: float | None = None

    @property
    def exact(self) -> bool:
        return self.curve is not None

    def to_dict(self) -> dict:
        """JSON-ready summary (no curve data)."""
        out = {"side": self.side, "edges": list(self.edges), "curve_type": self.curve_type, "exact": self.exact}
        if self.exact:
            out.update(degree=int(self.curve.degree), control_points=int(self.curve.num_control_points),
                       edge_range=[self.u_start, self.u_end])
        else:
            out["reason"] = self.reason
        return out


def _pole_array(curve: Any) -> np.ndarray:
    """(n, 3) poles of a Geom_BSplineCurve / Geom_BezierCurve."""
    out = np.empty((curve.NbPoles(), 3))
    for i in range(curve.NbPoles()):
        p = curve.Pole(i + 1)
        out[i] = p.X(), p.Y(), p.Z()
    return out


def _edge_bspline(edge: Any, u_start: float, u_end: float, frame: PlaneFrame, degree: int,
                  size: float) -> tuple[Any, str]:
    """The piece [u_start, u_end] of an edge's curve (line, polynomial B-spline or Bezier) as a 2-D
    ``BSplineCurve`` on [0, 1] of degree ``degree`` in walk direction, or (None, why not).

    Lines become degree-1 B-splines through the two end points (a line's point is affine in its parameter).
    ``BRepAdaptor_Curve.BSpline()``/``Bezier()`` return the curve with the edge's location applied.  The poles
    are projected orthogonally onto the plane; the projection is affine, so the 2-D curve is exactly the
    projection of the edge, as the samples are (STEP edges may leave the plane within the planarity tolerance,
    their poles farther).  The result is checked against projected ``BRepAdaptor_Curve`` values at 7 parameters
    (1e-9 of the face size).
    """
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_BezierCurve, GeomAbs_BSplineCurve, GeomAbs_Line

    from ..geometry.curves import BSplineCurve

    adaptor = BRepAdaptor_Curve(edge)
    kind = adaptor.GetType()
    lo, hi = min(u_start, u_end), max(u_start, u_end)
    if kind == GeomAbs_Line:
        curve = BSplineCurve(1, [lo, lo, hi, hi], frame.to_2d(_evaluate(adaptor, np.array([lo, hi]))[0]))
    elif kind in (GeomAbs_BSplineCurve, GeomAbs_BezierCurve):
        geom = adaptor.BSpline() if kind == GeomAbs_BSplineCurve else adaptor.Bezier()
        name = "B-spline" if kind == GeomAbs_BSplineCurve else "Bezier"
        d = int(geom.Degree())
        if geom.IsRational():
            w = np.array([geom.Weight(i + 1) for i in range(geom.NbPoles())])
            if np.ptp(w) > 1e-14 * w.max():
                return None, f"is a rational {name} edge (weights {w.min():.6g}..{w.max():.6g}): the map is polynomial"
        if kind == GeomAbs_BSplineCurve and geom.IsPeriodic():
            return None, "is a periodic B-spline edge"
        if d > degree:
            return None, f"is a degree-{d} {name} edge, above the space's degree {degree}"
        poles = _pole_array(geom)
        if kind == GeomAbs_BSplineCurve:
            seq = geom.KnotSequence()
            knots = np.array([seq.Value(i) for i in range(seq.Lower(), seq.Upper() + 1)])
        else:
            knots = np.repeat([0.0, 1.0], d + 1)
        curve = BSplineCurve(d, knots, frame.to_2d(poles))
        a0, b0 = curve.domain
        eps = 1e-13 * max(b0 - a0, 1e-300)
        if lo > a0 + eps or hi < b0 - eps:
            curve = curve.restricted(max(lo, a0), min(hi, b0))
    else:
        return None, f"is a {_enum_name(kind, 'GeomAbs_')} edge, not a line or polynomial B-spline"
    if u_end < u_start:
        curve = curve.reversed()
    curve = curve.reparameterized(0.0, 1.0).elevated(degree)
    t = np.linspace(0.0, 1.0, 7)
    ref = frame.to_2d(_evaluate(adaptor, u_start + t * (u_end - u_start))[0])
    dev = float(np.linalg.norm(curve.evaluate(t)[:, :2] - ref, axis=1).max())
    if dev > 1e-9 * size:
        return None, f"converts to a B-spline {dev:.3g} away from the edge"
    return curve, ""


def _snap_corners(curves: list) -> tuple[list, float]:
    """Move the end control points of four clamped side curves to the mean of the two curve ends at each corner
    (end of side k, start of side k + 1); returns (curves, largest gap)."""
    from ..geometry.curves import BSplineCurve

    ctrl = [np.array(c.control_points[:, :2]) for c in curves]
    gap = 0.0
    for k in range(4):
        a, b = ctrl[k][-1], ctrl[(k + 1) % 4][0]
        gap = max(gap, float(np.linalg.norm(a - b)))
        ctrl[k][-1] = ctrl[(k + 1) % 4][0] = 0.5 * (a + b)
    if gap == 0.0:
        return list(curves), 0.0
    return [BSplineCurve(c.degree, c.knots, p, c.weights) for c, p in zip(curves, ctrl)], gap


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


def _fillet_candidates(samples: list[_EdgeSamples], starts: list[int], frame: PlaneFrame, n: int,
                       min_turn: float) -> list[CornerCandidate]:
    """Fillet corner candidates: each edge piece between joints/kinks whose net turning Theta >= min_turn gets
    k = max(1, round(Theta / 90 deg)) candidates, at the samples where its cumulative turning is closest to
    (j + 1/2) Theta / k; each stands for a turning of Theta / k."""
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
            cum = np.concatenate([[0.0], np.cumsum(_signed_angle(tp[:-1], tp[1:]))])
            theta = cum[-1]
            if theta < min_turn:
                continue
            k = max(1, int(round(theta / (math.pi / 2))))
            shifts = [0.5]
            if len(samples) == 1 and len(cuts) == 2 and k == 4:
                # a closed smooth loop (disc, ellipse...) has no natural start: shift the turning quantiles to
                # the offset whose four points span the largest quadrilateral
                shifts = list(np.linspace(0.0, 1.0, 24, endpoint=False))
            xy = frame.to_2d(es.points[a:b + 1])
            best = None
            for sh in shifts:
                js = [1 + int(np.argmin(np.abs(cum[1:-1] - (q + sh) * theta / k))) for q in range(k)]
                area = _polygon_area(xy[js]) if k >= 3 else 0.0
                if best is None or area > best[0] + 1e-12 * abs(area):
                    best = (area, js)
            for j in best[1]:
                out.append(CornerCandidate((s0 + a + j) % n, "fillet", float(theta / k), e, e))
    return out


def face_boundary(face: Any, corners: Sequence[Any] | None = None, tolerance: float = DEFAULT_TOLERANCE, *,
                  max_spacing: float = DEFAULT_MAX_SPACING, max_turn_deg: float = 10.0,
                  min_corner_deg: float = 20.0, planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE,
                  index: int | None = None) -> FaceBoundary:
    """Sample the outer boundary of a planar, simply connected face and choose its four parameter corners.

    face: anything :func:`as_face` accepts.  corners: None (automatic, :func:`choose_corners`) or four entries,
    each an int k (the vertex where outer-wire edge k starts, walk order), a 3-D point, or a 2-D point in the
    frame; points snap to the nearest sample (refused if farther than 1% of the face size).  tolerance: chord
    deviation relative to the face size (:func:`face_size`); max_spacing: longest segment relative to the
    size; max_turn_deg: largest tangent turn per segment; min_corner_deg: the least turning (180 minus the
    interior angle) that makes a corner candidate eligible.

    Raises UnsupportedFaceError for faces with holes (with their count) or non-planar faces; BoundaryError for a
    tolerance outside :data:`SAMPLE_TOLERANCE_RANGE` (:func:`check_sample_tolerance`).
    """
    tolerance = check_sample_tolerance(tolerance)
    face = as_face(face)
    holes = count_holes(face)
    if holes:
        raise UnsupportedFaceError(
            f"the face has {holes} hole{'s' if holes != 1 else ''} (inner wire{'s' if holes != 1 else ''}): a "
            "single patch needs a simply connected face; split the face or remove the holes first"
        )
    frame = plane_frame(face, planar_tolerance)
    size = face_size(face)
    tol = tolerance * size
    angle_tol = math.radians(0.5)
    samples = _outer_wire_samples(face, tol, max_spacing * size, math.radians(max_turn_deg), angle_tol)
    warnings = []

    # assemble: every edge contributes its samples but its end point (the next edge's start)
    starts, pieces = [], []
    total = 0
    for es in samples:
        starts.append(total)
        total += len(es.params) - 1
        pieces.append(es.points[:-1])
    pts3 = np.concatenate(pieces)
    n = len(pts3)
    gaps = [np.linalg.norm(samples[e].points[-1] - samples[(e + 1) % len(samples)].points[0])
            for e in range(len(samples))]
    if max(gaps) > 10 * tol:
        warnings.append(f"outer wire has gaps up to {max(gaps):.3g} between consecutive edges")
    off = np.abs(frame.offset(pts3)).max()
    if off > max(10 * planar_tolerance * size, 1e-9 * size):
        warnings.append(f"boundary samples lie up to {off:.3g} off the face plane")
    xy = frame.to_2d(pts3)
    if _polygon_area(xy) < 0:  # wire orientation disagrees with the surface normal: keep the boundary CCW
        frame = frame.flipped()
        xy = frame.to_2d(pts3)
        warnings.append("outer wire runs clockwise about the face normal; the frame was flipped")
    edge_index = np.concatenate([np.full(len(es.params) - 1, e) for e, es in enumerate(samples)])
    params = np.concatenate([es.params[:-1] for es in samples])
    if n < 3:
        raise BoundaryError(f"the outer wire gave only {n} samples: lower the tolerance")

    # corner candidates: joints and kinks
    cands = []
    E = len(samples)
    for e, es in enumerate(samples):
        prev = samples[(e - 1) % E]
        tin, tout = frame.vectors_to_2d(prev.tangents[-1]), frame.vectors_to_2d(es.tangents[0])
        cands.append(CornerCandidate(starts[e], "joint", float(_signed_angle(tin, tout)), (e - 1) % E, e))
        for j, tl, tr in es.kinks:
            if 0 < j < len(es.params) - 1:
                turn = float(_signed_angle(frame.vectors_to_2d(tl), frame.vectors_to_2d(tr)))
                cands.append(CornerCandidate(starts[e] + j, "kink", turn, e, e))
    min_turn = math.radians(min_corner_deg)
    sharp = [c for c in cands if c.turning >= min_turn]
    fillets = _fillet_candidates(samples, starts, frame, n, min_turn)
    cands.extend(fillets)

    if corners is None:
        kinks = [c for c in cands if c.kind in ("joint", "kink") and is_kink(c.turning)]
        chosen = choose_corners(xy, sharp if len(sharp) >= 4 else sharp + fillets, min_turn=min_turn, kinks=kinks)
        kinds = set()
        for i in chosen:
            here = [c for c in sharp + fillets if c.index == i]
            if not here:
                cands.append(CornerCandidate(i, "flat", 0.0, int(edge_index[i]), int(edge_index[i])))
            kinds.add("fillet" if here and all(c.kind == "fillet" for c in here) else "sharp" if here else "flat")
        source = "+".join(k for k in ("sharp", "fillet", "flat") if k in kinds)
    else:
        chosen = _user_corners(corners, xy, pts3, frame, starts, size)
        source = "user"

    # rotate so that the first corner is sample 0
    c0 = chosen[0]
    roll = lambda a: np.roll(a, -c0, axis=0)  # noqa: E731
    shift = lambda i: (int(i) - c0) % n  # noqa: E731
    edges = tuple(
        EdgeInfo(e, es.curve_type, es.reversed, es.first, es.last, es.length, shift(starts[e]), len(es.params) - 1)
        for e, es in enumerate(samples)
    )
    cands = tuple(replace(c, index=shift(c.index)) for c in cands)
    return FaceBoundary(
        points=roll(xy), corners=np.array(sorted(shift(i) for i in chosen)), frame=frame,
        edge_index=roll(edge_index), params=roll(params), edges=edges, candidates=cands, corner_source=source,
        tolerance=tol, size=size, face_area=face_area(face), face=face, index=index, warnings=tuple(warnings),
        edge_shapes=tuple(es.edge for es in samples),
    )


def _user_corners(corners: Sequence[Any], xy: np.ndarray, pts3: np.ndarray, frame: PlaneFrame,
                  starts: list[int], size: float) -> list[int]:
    """Sample indices of four user corners (edge-start ints, 3-D or 2-D points snapped to the nearest sample)."""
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
        if d[j] > 1e-2 * size:
            raise BoundaryError(f"corner {c!r} is {d[j]:.3g} away from the face boundary: give a point on it")
        out.append(j)
    if len(set(out)) != 4:
        raise BoundaryError(f"the 4 corners must be distinct boundary points, got sample indices {out}")
    return sorted(out)
