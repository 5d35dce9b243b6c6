"""Adaptive samples of a face's outer wire, edge by edge, with the kinks inside B-spline edges.

The outer wire (``BRepTools.OuterWire_s``) is walked with ``BRepTools_WireExplorer(wire, face)``; each edge is
read through ``BRepAdaptor_Curve`` whatever its type (line, circle, ellipse, B-spline, ...), oriented by
``explorer.Current().Orientation()``, and sampled adaptively: a parameter interval is bisected while the
midpoint deviates from the chord by more than the chord tolerance, the tangent turns by more than ``max_turn``
over it, or it is longer than ``max_spacing`` (all relative to the face size, :func:`thbcad.cad.occ.face_size`).
Interior knots of B-spline edges are always samples, so C0 kinks (multiplicity >= degree) sit on a sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import BoundaryError, UnsupportedFaceError
from .occ import enum_name

__all__ = [
    "DEFAULT_TOLERANCE",
    "DEFAULT_MAX_SPACING",
    "DEFAULT_MAX_TURN_DEG",
    "KINK_TOLERANCE",
    "SAMPLE_TOLERANCE_RANGE",
    "check_sample_tolerance",
    "EdgeSamples",
    "evaluate",
    "unsigned_angle",
    "bspline_knots_and_kinks",
    "sample_edge",
    "outer_wire_edges",
    "outer_wire_samples",
    "split_sample_tolerance",
]

#: Default chord deviation of the boundary samples, a fraction of the face size.
DEFAULT_TOLERANCE = 1e-3
#: A face split into patches is sampled with at most this share of the fit tolerance as its chord tolerance (when
#: none is given): the patches are fitted to the samples, and between them to the cubic through them, so the
#: samples' polyline must follow the edges well within the tolerance (at the default 1e-3, as1-tu-203's plates
#: with a hole came 2.4e-4 of the diagonal from their edges at tol 1e-5; sampled at a quarter of it, 1.6e-6).
SPLIT_SAMPLING_SHARE = 0.25
#: Default longest sampled segment, a fraction of the face size.
DEFAULT_MAX_SPACING = 0.02
#: Default largest turn of the tangent over one sampled segment, degrees.
DEFAULT_MAX_TURN_DEG = 10.0
#: Least angle (radians) between the one-sided tangents at a B-spline knot that makes the knot a kink.
KINK_TOLERANCE = math.radians(0.5)
#: Accepted sampling tolerances: below, a curved edge takes hundreds of thousands of samples (the count grows
#: like tol**-0.5); above, the polygon no longer follows the edges.
SAMPLE_TOLERANCE_RANGE = (1e-7, 0.1)
#: Shortest parameter step bisection makes and knots' distance from the ends, relative to the edge's range.
PARAM_EPS = 1e-12
#: Guard against division by zero: lengths below this count as zero.
TINY = 1e-300
#: Deepest bisection of one initial segment.
MAX_DEPTH = 40


def split_sample_tolerance(tol: float) -> float:
    """The chord tolerance (relative to the face size) of the samples of a face that is split into patches at
    fit tolerance ``tol``, when none is given: :data:`DEFAULT_TOLERANCE`, or :data:`SPLIT_SAMPLING_SHARE` of
    ``tol`` where that is smaller (not below :data:`SAMPLE_TOLERANCE_RANGE`)."""
    return min(DEFAULT_TOLERANCE, max(SAMPLE_TOLERANCE_RANGE[0], SPLIT_SAMPLING_SHARE * float(tol)))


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


@dataclass
class EdgeSamples:
    """Samples of one edge of the outer wire, in walk order (the edge's orientation applied)."""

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


def evaluate(adaptor: Any, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def unsigned_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unsigned angle in [0, pi] between rows of 3-D vectors a and b (0 where a vector vanishes).  Not the
    signed 2-D turning angle of :func:`thbcad.geometry.polygon.angle_between`."""
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    ok = (na > TINY) & (nb > TINY)
    c = np.einsum("ij,ij->i", a, b) / np.where(ok, na * nb, 1.0)
    s = np.linalg.norm(np.cross(a, b), axis=-1) / np.where(ok, na * nb, 1.0)
    return np.where(ok, np.arctan2(s, c), 0.0)


def bspline_knots_and_kinks(adaptor: Any, u0: float, u1: float,
                            angle_tol: float) -> tuple[list[float], list[tuple[float, np.ndarray, np.ndarray]]]:
    """Interior knots of a B-spline edge in (u0, u1), and its kinks ``(u, t_left, t_right)``: knots of
    multiplicity >= degree where the one-sided derivatives (``LocalD1`` over the spans left and right of the
    knot) differ in direction by more than ``angle_tol``.  Other curve types have neither."""
    from OCP.GeomAbs import GeomAbs_BSplineCurve
    from OCP.gp import gp_Pnt, gp_Vec

    if adaptor.GetType() != GeomAbs_BSplineCurve:
        return [], []
    bs = adaptor.BSpline()
    deg = bs.Degree()
    eps = PARAM_EPS * max(abs(u1 - u0), 1.0)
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
            if unsigned_angle(tl[None], tr[None])[0] > angle_tol:
                kinks.append((u, tl, tr))
    return knots, kinks


def _bisect(adaptor: Any, us: np.ndarray, tol: float, max_len: float, max_turn: float,
            max_depth: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(parameters, points, derivatives), increasing in the parameter, of the start parameters ``us`` and the
    midpoints bisection adds.  Each pass evaluates only the midpoints of undecided segments and tests them all
    at once (the tests: :func:`sample_edge`)."""
    pts, der = evaluate(adaptor, us)
    done_u, done_p, done_d = [us[:1]], [pts[:1]], [der[:1]]  # accepted segment *end* points are added below
    ua, ub, pa, pb, da, db = us[:-1], us[1:], pts[:-1], pts[1:], der[:-1], der[1:]
    min_du = PARAM_EPS * max(abs(us[-1] - us[0]), TINY)
    for depth in range(max_depth + 1):
        if len(ua) == 0:
            break
        um = 0.5 * (ua + ub)
        pm, dm = evaluate(adaptor, um)
        chord = pb - pa
        clen = np.linalg.norm(chord, axis=1)
        dev = np.where(clen > TINY, np.linalg.norm(np.cross(pm - pa, chord), axis=1) / np.maximum(clen, TINY),
                       np.linalg.norm(pm - pa, axis=1))
        arc = np.linalg.norm(pm - pa, axis=1) + np.linalg.norm(pb - pm, axis=1)
        turn = unsigned_angle(da, dm) + unsigned_angle(dm, db)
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
    return u[order], np.concatenate(done_p)[order], np.concatenate(done_d)[order]


def sample_edge(edge: Any, tol: float, max_len: float, max_turn: float, angle_tol: float,
                max_depth: int = MAX_DEPTH) -> EdgeSamples:
    """Adaptive samples of one edge (any curve type, through ``BRepAdaptor_Curve``), in walk order.

    Start: the end points, 4 equal parameter steps for curved edges, all interior B-spline knots.  A segment
    [a, b] with midpoint m is bisected while ``dist(P(m), chord) > tol``, ``|P(m)-P(a)| + |P(b)-P(m)| >
    max_len`` or ``angle(T(a), T(m)) + angle(T(m), T(b)) > max_turn``.  Kinks (``angle_tol``,
    :func:`bspline_knots_and_kinks`) are given by the index of their sample.
    """
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_Line
    from OCP.TopAbs import TopAbs_REVERSED

    adaptor = BRepAdaptor_Curve(edge)
    u0, u1 = adaptor.FirstParameter(), adaptor.LastParameter()
    knots, kinks = bspline_knots_and_kinks(adaptor, u0, u1, angle_tol)
    n0 = 1 if adaptor.GetType() == GeomAbs_Line else 4
    us = np.unique(np.concatenate([np.linspace(u0, u1, n0 + 1), knots]))
    u, p, d = _bisect(adaptor, us, tol, max_len, max_turn, max_depth)
    reverse = edge.Orientation() == TopAbs_REVERSED
    local_kinks = [(int(np.argmin(np.abs(u - uk))), tl, tr) for uk, tl, tr in kinks]
    if reverse:
        m = len(u)
        u, p, d = u[::-1].copy(), p[::-1].copy(), -d[::-1]
        local_kinks = [(m - 1 - j, -tr, -tl) for j, tl, tr in local_kinks]
    local_kinks.sort(key=lambda k: k[0])
    return EdgeSamples(enum_name(adaptor.GetType(), "GeomAbs_"), reverse, u0, u1, u, p, d, local_kinks, edge)


def outer_wire_edges(face: Any) -> list | None:
    """The non-degenerate edges of the face's outer wire in walk order (``BRepTools_WireExplorer`` with the
    face, each edge oriented as the walk meets it); None for a face without an outer wire."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepTools import BRepTools, BRepTools_WireExplorer

    wire = BRepTools.OuterWire_s(face)
    if wire.IsNull():
        return None
    explorer = BRepTools_WireExplorer(wire, face)
    edges = []
    while explorer.More():
        edge = explorer.Current()
        if not BRep_Tool.Degenerated_s(edge):
            edges.append(edge)
        explorer.Next()
    return edges


def outer_wire_samples(face: Any, tol: float, max_len: float, max_turn: float,
                       angle_tol: float) -> list[EdgeSamples]:
    """:func:`sample_edge` of every edge of the face's outer wire, in walk order; refuses a face without one."""
    edges = outer_wire_edges(face)
    if edges is None:
        raise UnsupportedFaceError("the face has no outer wire (an unbounded surface): it cannot be one patch")
    if not edges:
        raise UnsupportedFaceError("the face's outer wire has no (non-degenerate) edges")
    return [sample_edge(edge, tol, max_len, max_turn, angle_tol) for edge in edges]
