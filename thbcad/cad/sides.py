"""Exact side curves: pieces of CAD edges (lines, polynomial B-splines, Bezier curves) as 2-D B-splines.

A side of a face that runs along one edge whose curve is a line or a polynomial B-spline/Bezier curve can be
kept exactly (Falini, Speh & Juttler 2015, Remark 1): the poles are mapped into the plane frame (an affine map,
so the curve maps with them), the piece is cut out, oriented along the walk, reparameterized affinely to
[0, 1] and degree-elevated.  :meth:`thbcad.cad.faces.FaceBoundary.side_curves` decides which sides qualify.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry.frame import PlaneFrame
from .occ import enum_name
from .sampling import evaluate

__all__ = ["CORNER_SNAP_TOLERANCE", "SideCurve", "edge_bspline", "snap_corners"]

#: Side curves whose ends are this far apart (relative to the face size) are snapped to a common corner.
CORNER_SNAP_TOLERANCE = 1e-6
#: Largest deviation (relative to the face size) of a converted side curve from the edge it comes from.
CONVERSION_TOLERANCE = 1e-9
#: Parameters (uniform on [0, 1]) at which a converted side curve is checked against the edge.
CHECK_POINTS = 7
#: Relative spread of the weights below which a rational curve counts as polynomial.
WEIGHT_TOLERANCE = 1e-14
#: Relative margin by which a piece must lie inside the curve's domain to be cut out (else the whole curve).
DOMAIN_EPS = 1e-13
#: Guard against division by zero.
TINY = 1e-300


@dataclass(frozen=True)
class SideCurve:
    """Side ``side`` of a :class:`thbcad.cad.faces.FaceBoundary` (corner k to corner k + 1) and whether it is
    kept exactly.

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


def _polynomial_piece(adaptor: Any, lo: float, hi: float, frame: PlaneFrame, degree: int) -> tuple[Any, str]:
    """The piece [lo, hi] of a B-spline or Bezier edge as a 2-D ``BSplineCurve`` in the edge's parameter (poles
    projected onto the plane), or (None, why not: rational, periodic, degree above ``degree``)."""
    from OCP.GeomAbs import GeomAbs_BSplineCurve

    from ..geometry.curves import BSplineCurve

    is_bspline = adaptor.GetType() == GeomAbs_BSplineCurve
    geom = adaptor.BSpline() if is_bspline else adaptor.Bezier()
    name = "B-spline" if is_bspline else "Bezier"
    d = int(geom.Degree())
    if geom.IsRational():
        w = np.array([geom.Weight(i + 1) for i in range(geom.NbPoles())])
        if np.ptp(w) > WEIGHT_TOLERANCE * w.max():
            return None, f"is a rational {name} edge (weights {w.min():.6g}..{w.max():.6g}): the map is polynomial"
    if is_bspline and geom.IsPeriodic():
        return None, "is a periodic B-spline edge"
    if d > degree:
        return None, f"is a degree-{d} {name} edge, above the space's degree {degree}"
    if is_bspline:
        seq = geom.KnotSequence()
        knots = np.array([seq.Value(i) for i in range(seq.Lower(), seq.Upper() + 1)])
    else:
        knots = np.repeat([0.0, 1.0], d + 1)
    curve = BSplineCurve(d, knots, frame.to_2d(_pole_array(geom)))
    a0, b0 = curve.domain
    eps = DOMAIN_EPS * max(b0 - a0, TINY)
    if lo > a0 + eps or hi < b0 - eps:
        curve = curve.restricted(max(lo, a0), min(hi, b0))
    return curve, ""


def edge_bspline(edge: Any, u_start: float, u_end: float, frame: PlaneFrame, degree: int,
                 size: float) -> tuple[Any, str]:
    """The piece [u_start, u_end] of an edge's curve (line, polynomial B-spline or Bezier) as a 2-D
    ``BSplineCurve`` on [0, 1] of degree ``degree`` in walk direction, or (None, why not).

    Lines become degree-1 B-splines through the two end points (a line's point is affine in its parameter).
    ``BRepAdaptor_Curve.BSpline()``/``Bezier()`` return the curve with the edge's location applied.  The poles
    are projected orthogonally onto the plane; the projection is affine, so the 2-D curve is exactly the
    projection of the edge, as the samples are (STEP edges may leave the plane within the planarity tolerance,
    their poles farther).  The result is checked against projected ``BRepAdaptor_Curve`` values at
    :data:`CHECK_POINTS` parameters (:data:`CONVERSION_TOLERANCE` of the face size ``size``).
    """
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_BezierCurve, GeomAbs_BSplineCurve, GeomAbs_Line

    from ..geometry.curves import BSplineCurve

    adaptor = BRepAdaptor_Curve(edge)
    kind = adaptor.GetType()
    lo, hi = min(u_start, u_end), max(u_start, u_end)
    if kind == GeomAbs_Line:
        curve = BSplineCurve(1, [lo, lo, hi, hi], frame.to_2d(evaluate(adaptor, np.array([lo, hi]))[0]))
    elif kind in (GeomAbs_BSplineCurve, GeomAbs_BezierCurve):
        curve, reason = _polynomial_piece(adaptor, lo, hi, frame, degree)
        if curve is None:
            return None, reason
    else:
        return None, f"is a {enum_name(kind, 'GeomAbs_')} edge, not a line or polynomial B-spline"
    if u_end < u_start:
        curve = curve.reversed()
    curve = curve.reparameterized(0.0, 1.0).elevated(degree)
    t = np.linspace(0.0, 1.0, CHECK_POINTS)
    ref = frame.to_2d(evaluate(adaptor, u_start + t * (u_end - u_start))[0])
    dev = float(np.linalg.norm(curve.evaluate(t)[:, :2] - ref, axis=1).max())
    if dev > CONVERSION_TOLERANCE * size:
        return None, f"converts to a B-spline {dev:.3g} away from the edge"
    return curve, ""


def snap_corners(curves: list) -> tuple[list, float]:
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
