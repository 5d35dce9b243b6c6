"""OCP helpers for faces: taking faces from CAD objects, sub-shapes, type names, area, size and plane.

- :func:`faces_of` / :func:`as_face` turn a build123d ``Face``, a CadQuery ``Face`` or ``Workplane``, anything
  with a ``.wrapped`` TopoDS shape, or a ``TopoDS_Face`` into OCP faces (duck typing: neither ``cadquery`` nor
  ``build123d`` is imported here).
- :func:`plane_frame`: planarity by ``GeomLib_IsPlanarSurface`` with a tolerance relative to the face size (STEP
  files often store planes as degree-1 B-spline surfaces, so the surface type alone is not enough), and an
  orthonormal frame (origin, x, y, normal) of the plane whose normal follows the face orientation, so the outer
  wire runs counter-clockwise in the 2-D frame.

OCP 7.9 names static methods ``X_s`` and has TopTools map typedefs, OCP 8 does not; :func:`downcast` and
:func:`sub_shapes` take both.  OCP is imported inside the functions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import UnsupportedFaceError
from ..geometry.frame import PlaneFrame

__all__ = [
    "DEFAULT_PLANAR_TOLERANCE",
    "downcast",
    "sub_shapes",
    "enum_name",
    "curve_type_name",
    "surface_type_name",
    "is_cad_object",
    "faces_of",
    "as_face",
    "count_holes",
    "face_area",
    "face_size",
    "planarity",
    "is_planar",
    "plane_frame",
]

#: Default planarity tolerance (``GeomLib_IsPlanarSurface``), a fraction of the face size (:func:`face_size`).
DEFAULT_PLANAR_TOLERANCE = 1e-6
#: Guard against division by zero: sizes and vector lengths below this count as zero.
TINY = 1e-300


# ----------------------------------------------------------------------------------------------------------
# Shapes and names
# ----------------------------------------------------------------------------------------------------------


def downcast(shape: Any, kind: str) -> Any:
    """``TopoDS.<kind>`` of a shape ('Face', 'Edge', 'Wire', ...), on OCP 7.9 (``Face_s``) and 8 (``Face``)."""
    from OCP.TopoDS import TopoDS

    fn = getattr(TopoDS, kind + "_s", None) or getattr(TopoDS, kind)
    return fn(shape)


def _new_shape_map() -> Any:
    try:
        from OCP.TopTools import TopTools_IndexedMapOfShape as ShapeMap
    except ImportError:  # OCP >= 8
        from OCP.OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap
    return ShapeMap()


def sub_shapes(shape: Any, kind: str) -> list:
    """Distinct sub-shapes of ``shape`` of type ``kind`` ('Face', 'Edge', 'Wire'), in explorer order."""
    import OCP.TopAbs as TopAbs
    from OCP.TopExp import TopExp

    shape_map = _new_shape_map()
    TopExp.MapShapes_s(shape, getattr(TopAbs, "TopAbs_" + kind.upper()), shape_map)
    return [downcast(shape_map.FindKey(i), kind) for i in range(1, shape_map.Extent() + 1)]


def enum_name(value: Any, prefix: str) -> str:
    """Name of an OCP enum value without its prefix: ``enum_name(GeomAbs_Line, "GeomAbs_") == "Line"``."""
    name = getattr(value, "name", None) or str(value).rsplit(".", 1)[-1]
    return name[len(prefix):] if name.startswith(prefix) else name


def curve_type_name(edge: Any) -> str:
    """Curve type of an edge as a short name: 'Line', 'Circle', 'Ellipse', 'BSplineCurve', 'BezierCurve', ..."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve

    return enum_name(BRepAdaptor_Curve(edge).GetType(), "GeomAbs_")


def surface_type_name(face: Any) -> str:
    """Surface type of a face: 'Plane', 'Cylinder', 'BSplineSurface', ..."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    return enum_name(BRepAdaptor_Surface(face).GetType(), "GeomAbs_")


# ----------------------------------------------------------------------------------------------------------
# Accepting faces
# ----------------------------------------------------------------------------------------------------------


def is_cad_object(obj: Any) -> bool:
    """True for the objects :func:`faces_of` takes: OCP shapes, build123d and CadQuery objects (a CadQuery
    ``Workplane`` included), anything with a ``.wrapped`` shape. Imports nothing."""
    module = type(obj).__module__ or ""
    return hasattr(obj, "wrapped") or module.split(".")[0] in ("OCP", "cadquery", "build123d")


def _wrapped_shape(obj: Any) -> Any:
    """The TopoDS shape behind ``obj.wrapped``, refused if empty, not a shape or null."""
    from OCP.TopoDS import TopoDS_Shape

    shape = obj.wrapped
    if shape is None:
        raise UnsupportedFaceError(f"the {type(obj).__name__} is empty (its .wrapped shape is None)")
    if not isinstance(shape, TopoDS_Shape):
        raise UnsupportedFaceError(f"{type(obj).__name__}.wrapped is a {type(shape).__name__}, not a TopoDS shape")
    return shape


def faces_of(obj: Any) -> list:
    """All ``TopoDS_Face`` objects of ``obj`` (deduplicated, in explorer order).

    ``obj`` may be a TopoDS shape, a build123d shape (``Face``, ``Sketch``, ``Solid``...), a CadQuery shape or
    ``Workplane`` (its ``vals()``) or ``Sketch`` (its faces), anything with a ``.wrapped`` TopoDS shape, a builder with ``.faces()``, or a
    list/tuple of those.  CadQuery and build123d are only used through their objects' attributes.
    """
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopoDS import TopoDS_Shape

    if isinstance(obj, (list, tuple)):
        return [f for item in obj for f in faces_of(item)]
    if isinstance(obj, TopoDS_Shape):
        shape = obj
    elif type(obj).__module__.startswith("cadquery") and getattr(obj, "_faces", None) is not None \
            and getattr(obj, "_selection", None) is None:
        return faces_of(obj._faces)  # cadquery.Sketch without a selection (its vals() are the face's wires)
    elif type(obj).__module__.startswith("cadquery") and callable(getattr(obj, "vals", None)):
        return faces_of(list(obj.vals()))  # cadquery.Workplane: the objects on its stack
    elif hasattr(obj, "wrapped"):
        shape = _wrapped_shape(obj)
    elif callable(getattr(obj, "faces", None)):
        return faces_of(list(obj.faces()))  # e.g. a build123d BuildSketch builder
    else:
        raise UnsupportedFaceError(
            f"cannot take a face from a {type(obj).__name__}: pass a build123d or CadQuery Face/Workplane, an "
            "object with a .wrapped TopoDS shape, a TopoDS_Face, or a STEP/BREP path to read_faces()"
        )
    if shape.IsNull():
        raise UnsupportedFaceError(f"the {type(obj).__name__} holds a null shape")
    if shape.ShapeType() == TopAbs_FACE:
        return [downcast(shape, "Face")]
    return sub_shapes(shape, "Face")


def as_face(obj: Any) -> Any:
    """The single ``TopoDS_Face`` of ``obj`` (see :func:`faces_of`), or the planar face a single closed wire
    bounds; refuses objects with 0 or several faces."""
    faces = faces_of(obj)
    if not faces:
        return _face_of_wire(obj)
    if len(faces) != 1:
        raise UnsupportedFaceError(
            f"expected one face, got a {type(obj).__name__} with {len(faces)} faces: pick one by its number, "
            f"face=N in Python or --face N on the command line (0..{len(faces) - 1}; thbcad.cad.describe_faces "
            "or thbcad info MODEL list them), or pass the face itself (e.g. shape.faces()[N])"
        )
    return faces[0]


def _face_of_wire(obj: Any) -> Any:
    """The planar face bounded by the one closed wire of a face-less ``obj`` (a build123d/CadQuery Wire)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.TopoDS import TopoDS_Shape

    shape = obj if isinstance(obj, TopoDS_Shape) else (_wrapped_shape(obj) if hasattr(obj, "wrapped") else None)
    wires = [] if shape is None else sub_shapes(shape, "Wire")
    what = type(obj).__name__
    if len(wires) != 1:
        raise UnsupportedFaceError(f"expected one face, got a {what} with no face and {len(wires)} wires: pass a "
                                   "face, or one closed planar wire (its boundary)")
    if not BRep_Tool.IsClosed_s(wires[0]):
        raise UnsupportedFaceError(f"the {what} is an open wire: close it (its first and last points must meet) to "
                                   "bound a face")
    maker = BRepBuilderAPI_MakeFace(wires[0], True)  # only a plane
    if not maker.IsDone():
        raise UnsupportedFaceError(f"the {what} is a closed wire but not planar: a thbcad patch is planar")
    return maker.Face()


# ----------------------------------------------------------------------------------------------------------
# Face properties
# ----------------------------------------------------------------------------------------------------------


def count_holes(face: Any) -> int:
    """Number of inner wires (holes) of a face: its wires minus the outer one."""
    return max(len(sub_shapes(face, "Wire")) - 1, 0)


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


def planarity(face: Any, rel_tol: float) -> Any:
    """``gp_Pln`` of the face's surface if ``GeomLib_IsPlanarSurface`` accepts it at ``rel_tol * size``, else None."""
    from OCP.BRep import BRep_Tool
    from OCP.GeomLib import GeomLib_IsPlanarSurface

    checker = GeomLib_IsPlanarSurface(BRep_Tool.Surface_s(face), rel_tol * max(face_size(face), TINY))
    return checker.Plan() if checker.IsPlanar() else None


def is_planar(face: Any, rel_tol: float = DEFAULT_PLANAR_TOLERANCE) -> bool:
    """Whether the face's surface is a plane to ``rel_tol`` times the face size (``GeomLib_IsPlanarSurface``).

    Works for degree-1 B-spline planes from STEP files as well as ``Geom_Plane``.
    """
    return planarity(as_face(face), rel_tol) is not None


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
    if n.Magnitude() < TINY:
        return None
    out = np.array([n.X(), n.Y(), n.Z()]) / n.Magnitude()
    return -out if face.Orientation() == TopAbs_REVERSED else out


def plane_frame(face: Any, rel_tol: float = DEFAULT_PLANAR_TOLERANCE) -> PlaneFrame:
    """Plane frame of a planar face; refuses non-planar faces with :class:`UnsupportedFaceError`.

    Origin: the face centroid (``BRepGProp``) projected onto the plane (keeps 2-D coordinates small, hence
    round-off low); axes from the ``gp_Pln`` of ``GeomLib_IsPlanarSurface``; the normal is turned to agree with
    the face's oriented surface normal (``du x dv``, negated for reversed faces).  ``frame.to_3d``/``to_2d``
    are affine maps with orthonormal axes, so results map back to 3-D to round-off.
    """
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    face = as_face(face)
    pln = planarity(face, rel_tol)
    if pln is None:
        raise UnsupportedFaceError(
            f"the face is not planar (surface type {surface_type_name(face)}; it deviates from every plane by "
            f"more than {rel_tol:g} of its size): a thbcad patch is planar; pick a planar face (thbcad info MODEL marks them; "
            "thbcad convert --faces planar; read_faces(model, select='planar') in Python)"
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
