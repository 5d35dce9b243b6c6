"""THB maps out as OCC surfaces: ``Geom_BSplineSurface`` faces, sewn shells, STEP files, OCC's Coons patch.

The exact tensor-product patches come from :mod:`thbcad.export.patches`; here they become OCC geometry
(OCP 7.9 and OCP 8 both), placed in 3-D by a frame (:func:`thbcad.geometry.frame.make_frame`).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ParameterizationError, ThbcadError
from ..export.patches import (BoundaryCurve, Patch, boundary_curves, coefficient_scale, coons_patch_numpy,
                              fit_single_patch, to_bspline_patches)
from ..geometry.frame import make_frame
from ..geometry.square import edge_points, grid

__all__ = [
    "occ_arrays",
    "knot_arrays",
    "scaled_jacobian",
    "patch_to_surface",
    "surface_to_patch",
    "to_faces",
    "to_shell",
    "to_step",
    "maps_to_step",
    "coons_surface",
    "coons_patch_quality",
]

#: Tolerance (model units) of the faces OCC makes on the patch surfaces (``BRepBuilderAPI_MakeFace``).
FACE_TOLERANCE = 1e-6
#: Default sewing tolerance of the patch faces, relative to the map's size (:func:`coefficient_scale`).
SEWING_TOLERANCE = 1e-7
#: Agreement (relative, and absolute relative to the map's size) asked of the numpy and OCC derivatives of
#: the Coons surface.
D1_AGREEMENT = 1e-8
#: Samples per side at which the Coons patch's boundary is compared with the map's.
BOUNDARY_SAMPLES = 401

def occ_arrays() -> tuple[Any, Any, Any, Any]:
    """(Array1 of gp_Pnt, Array2 of gp_Pnt, Array1 of real, Array1 of int): OCP 7.x names them TColgp_/TColStd_,
    OCP 8 moved them to ``OCP.collections``."""
    try:
        from OCP.TColgp import TColgp_Array1OfPnt, TColgp_Array2OfPnt
        from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal

        return TColgp_Array1OfPnt, TColgp_Array2OfPnt, TColStd_Array1OfReal, TColStd_Array1OfInteger
    except ImportError:
        from OCP.collections import Array1_double, Array1_gp_Pnt, Array1_int, Array2_gp_Pnt

        return Array1_gp_Pnt, Array2_gp_Pnt, Array1_double, Array1_int


def knot_arrays(knots: np.ndarray) -> tuple[Any, Any]:
    """OCC arrays (distinct knots, multiplicities), 1-based, of a knot vector with repeated knots."""
    _, _, real1, int1 = occ_arrays()
    vals, mult = Patch.distinct(knots)
    k, m = real1(1, vals.size), int1(1, vals.size)
    for n, (x, r) in enumerate(zip(vals, mult)):
        k.SetValue(n + 1, float(x))
        m.SetValue(n + 1, int(r))
    return k, m


def patch_to_surface(patch: Patch) -> Any:
    """An OCC ``Geom_BSplineSurface`` with the patch's degrees, knots, multiplicities and (3-D) poles."""
    from OCP.Geom import Geom_BSplineSurface
    from OCP.gp import gp_Pnt

    _, array2_pnt, _, _ = occ_arrays()
    c = patch.control_points
    if c.shape[2] == 2:
        c = np.concatenate([c, np.zeros(c.shape[:2] + (1,))], axis=2)
    nu, nv, _ = c.shape
    poles = array2_pnt(1, nu, 1, nv)
    for a in range(nu):
        for b in range(nv):
            poles.SetValue(a + 1, b + 1, gp_Pnt(*map(float, c[a, b])))

    uk, um = knot_arrays(patch.knots_u)
    vk, vm = knot_arrays(patch.knots_v)
    return Geom_BSplineSurface(poles, uk, vk, um, vm, int(patch.degree[0]), int(patch.degree[1]))


def surface_to_patch(surface: Any) -> Patch:
    """A non-rational OCC B-spline surface (``Geom_BSplineSurface`` or a ``Geom_Surface`` handle of one) as a
    numpy :class:`Patch` with 3-D control points (for vectorised evaluation and checks)."""
    from OCP.Geom import Geom_BSplineSurface

    s = surface if isinstance(surface, Geom_BSplineSurface) else Geom_BSplineSurface.DownCast(surface)
    if s is None:
        raise ThbcadError(f"surface is a {type(surface).__name__}, not a B-spline surface")
    if s.IsURational() or s.IsVRational():
        raise ThbcadError("rational surfaces are not supported here")

    def knots(n, get_k, get_m):
        return np.repeat([get_k(i) for i in range(1, n + 1)], [get_m(i) for i in range(1, n + 1)])

    ku = knots(s.NbUKnots(), s.UKnot, s.UMultiplicity)
    kv = knots(s.NbVKnots(), s.VKnot, s.VMultiplicity)
    nu, nv = s.NbUPoles(), s.NbVPoles()
    c = np.array([[[s.Pole(a, b).X(), s.Pole(a, b).Y(), s.Pole(a, b).Z()] for b in range(1, nv + 1)]
                  for a in range(1, nu + 1)])
    return Patch((float(ku[0]), float(ku[-1])), (float(kv[0]), float(kv[-1])), (s.UDegree(), s.VDegree()),
                 ku, kv, c)


#: the libraries whose Face class :func:`to_faces` returns
FACE_LIBRARIES = ("build123d", "cadquery")


def to_faces(spline: Any, frame: Any = None, single_patch: bool = False, tol: float = 1e-6,
             grid_level: int = 0, library: str = "build123d") -> list:
    """Faces of the exact patches (or of one fitted patch, ``single_patch=True``), placed by ``frame`` (see
    :func:`make_frame`): build123d Faces, or CadQuery Faces with ``library="cadquery"``."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace

    if library == "cadquery":
        from cadquery import Face
    elif library == "build123d":
        from build123d import Face
    else:
        raise ParameterizationError(f"library {library!r}: use one of {', '.join(FACE_LIBRARIES)}")

    to3 = make_frame(frame)
    patches = [fit_single_patch(spline, tol).patch] if single_patch else to_bspline_patches(spline, grid_level)
    faces = []
    for patch in patches:
        maker = BRepBuilderAPI_MakeFace(patch_to_surface(patch.mapped(to3)), FACE_TOLERANCE)
        if not maker.IsDone():
            raise ParameterizationError("OCC could not make a face from a B-spline patch")
        faces.append(Face(maker.Face()))
    return faces


def _sew(faces: list, tolerance: float) -> Any:
    """One build123d Shell of ``faces`` sewn by ``BRepBuilderAPI_Sewing`` at ``tolerance``."""
    from build123d import Shell
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Sewing
    from OCP.TopAbs import TopAbs_SHELL
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    if len(faces) == 1:
        return Shell(faces)
    sew = BRepBuilderAPI_Sewing(tolerance)
    for f in faces:
        sew.Add(f.wrapped)
    sew.Perform()
    shape = sew.SewedShape()
    exp = TopExp_Explorer(shape, TopAbs_SHELL)
    to_shell_cast = getattr(TopoDS, "Shell_s", None) or TopoDS.Shell  # OCP 7.x / OCP 8
    shells = []
    while exp.More():
        shells.append(to_shell_cast(exp.Current()))
        exp.Next()
    if len(shells) != 1:
        raise ParameterizationError(f"sewing the {len(faces)} patches gave {len(shells)} shells, not one")
    return Shell(shells[0])


def to_shell(spline: Any, frame: Any = None, single_patch: bool = False, tol: float = 1e-6,
             grid_level: int = 0, sewing_tolerance: float | None = None) -> Any:
    """The patch faces sewn into one build123d Shell (``BRepBuilderAPI_Sewing``, by default with
    :data:`SEWING_TOLERANCE` of the map's size)."""
    faces = to_faces(spline, frame, single_patch, tol, grid_level)
    tol_s = sewing_tolerance if sewing_tolerance is not None else SEWING_TOLERANCE * coefficient_scale(spline)
    return _sew(faces, tol_s)


def _write_step(shell: Any, path: str | os.PathLike) -> str:
    from build123d import export_step

    from ..atomic import atomic_path

    with atomic_path(path) as tmp:
        if not export_step(shell, tmp):
            raise ThbcadError(f"STEP export to {path} failed")
    return os.fspath(path)


def to_step(spline: Any, path: str | os.PathLike, frame: Any = None, single_patch: bool = False,
            tol: float = 1e-6, grid_level: int = 0) -> str:
    """Write the sewn shell (exact patches, or one fitted patch) to a STEP file atomically; returns the path."""
    return _write_step(to_shell(spline, frame, single_patch, tol, grid_level), path)


def maps_to_step(splines: Sequence[Any], path: str | os.PathLike, frame: Any = None) -> str:
    """Write the exact B-spline pieces of several maps (the patches of a multi-patch map) as one sewn shell to
    a STEP file atomically; returns the path."""
    faces = [f for s in splines for f in to_faces(s, frame)]
    scale = max(coefficient_scale(s) for s in splines)
    return _write_step(_sew(faces, SEWING_TOLERANCE * scale), path)


def _curve_to_occ(curve: BoundaryCurve, to3: Callable, reverse: bool = False) -> Any:
    from OCP.Geom import Geom_BSplineCurve
    from OCP.gp import gp_Pnt

    array1_pnt = occ_arrays()[0]
    pts = to3(curve.control_points)
    knots = curve.knots
    if reverse:
        pts, knots = pts[::-1], 1.0 - knots[::-1]
    poles = array1_pnt(1, pts.shape[0])
    for n, pnt in enumerate(pts):
        poles.SetValue(n + 1, gp_Pnt(*map(float, pnt)))
    k, m = knot_arrays(knots)
    return Geom_BSplineCurve(poles, k, m, int(curve.degree))


def coons_surface(spline: Any, frame: Any = None) -> Any:
    """OCC's Coons patch (``GeomFill_BSplineCurves`` with ``GeomFill_CoonsStyle``) from the map's four exact
    boundary curves, given as a closed loop (sides 0, 1, then 2 and 3 reversed); a ``Geom_BSplineSurface``."""
    from OCP.GeomFill import GeomFill_BSplineCurves, GeomFill_CoonsStyle

    to3 = make_frame(frame)
    c = boundary_curves(spline)
    occ = [_curve_to_occ(c[0], to3), _curve_to_occ(c[1], to3), _curve_to_occ(c[2], to3, True),
           _curve_to_occ(c[3], to3, True)]
    fill = GeomFill_BSplineCurves(occ[0], occ[1], occ[2], occ[3], GeomFill_CoonsStyle)
    return fill.Surface()


def scaled_jacobian(su: np.ndarray, sv: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(det J, det J / (|S_u| |S_v|)) of rows of first derivatives: 3-D ones measured along ``normal``, 2-D ones
    as they are; the scaled Jacobian is 0 where a derivative vanishes."""
    det = np.cross(su, sv) @ normal if su.shape[1] == 3 else su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
    norm = np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1)
    sj = np.zeros_like(det)
    np.divide(det, norm, out=sj, where=norm > 0)
    return det, sj


def _check_d1(surf: Any, ouv: np.ndarray, su: np.ndarray, sv: np.ndarray, scale: float) -> None:
    """Cross-check the numpy derivatives of an OCC surface against OCC's own D1 at five of the points."""
    from OCP.gp import gp_Pnt, gp_Vec

    for k in np.linspace(0, ouv.shape[0] - 1, 5).astype(int):
        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        surf.D1(float(ouv[k, 0]), float(ouv[k, 1]), p, du, dv)
        if not np.allclose([du.X(), du.Y(), dv.X(), dv.Y()], [*su[k, :2], *sv[k, :2]], rtol=D1_AGREEMENT,
                           atol=D1_AGREEMENT * scale):
            raise ThbcadError("numpy evaluation of OCC's Coons surface disagrees with OCC's D1")


def _oriented_quality(prefix: str, su: np.ndarray, sv: np.ndarray) -> dict:
    """Min and mean scaled Jacobian, min det J and the fraction of non-positive det J of 2-D derivatives, taken
    with the orientation of the surface's boundary loop (the sign of its mean det J)."""
    det, sj = scaled_jacobian(su, sv, np.array([0.0, 0.0, 1.0]))
    sign = 1.0 if det.mean() >= 0 else -1.0
    return {f"{prefix}_min_scaled_jacobian": float((sign * sj).min()),
            f"{prefix}_mean_scaled_jacobian": float((sign * sj).mean()),
            f"{prefix}_min_det_j": float((sign * det).min()),
            f"{prefix}_nonpositive_fraction": float(np.mean(sign * det <= 0))}


def coons_patch_quality(spline: Any, samples: int = 101) -> dict:
    """Quality of OCC's Coons patch beside the THB map's, on the same uniform samples x samples grid.

    The scaled Jacobian det J / (|S_u| |S_v|) is taken with the orientation of each surface's own boundary
    loop (the sign of its mean det J), so a regular patch has positive values whichever way OCC orients it.
    Returns min and mean scaled Jacobian and min det J of both, their fraction of non-positive samples (the
    minimum is often at a corner, where both surfaces have the boundary curves' tangents and so the same value;
    the mean tells them apart), the Coons patch's deviation from the map's boundary (relative), its pole grid
    shape, and the deviation of OCC's patch from the bilinearly blended Coons patch of the same curves
    (relative).  The numpy evaluation of OCC's patch is checked against OCC's ``D1``.
    """
    from scipy.spatial import cKDTree

    surf = coons_surface(spline)  # in the z = 0 plane: 2-D quality is frame independent
    occ_patch = surface_to_patch(surf)
    scale = coefficient_scale(spline)
    t = np.linspace(0.0, 1.0, samples)
    uv = grid(t, t)
    (u0, u1), (v0, v1) = occ_patch.u_range, occ_patch.v_range
    to_occ = lambda x: np.column_stack([u0 + (u1 - u0) * x[:, 0], v0 + (v1 - v0) * x[:, 1]])  # noqa: E731
    ouv = to_occ(uv)
    s, su, sv = occ_patch.derivatives(ouv, ((0, 0), (1, 0), (0, 1)))
    _check_d1(surf, ouv, su, sv, scale)
    su_t, sv_t = spline.derivatives(uv, ((1, 0), (0, 1)))
    # boundary of the Coons patch against the map: the surface's image of the square's boundary
    bt = np.linspace(0.0, 1.0, BOUNDARY_SAMPLES)
    target = np.vstack([spline.evaluate(edge_points(k, bt)) for k in range(4)])
    got = np.vstack([occ_patch.evaluate(to_occ(edge_points(k, bt))) for k in range(4)])[:, :2]
    ref = coons_patch_numpy(boundary_curves(spline), uv)
    return {
        **_oriented_quality("coons", su, sv),
        **_oriented_quality("thb", su_t, sv_t),
        "coons_boundary_deviation": float(cKDTree(target).query(got)[0].max()) / scale,
        "coons_vs_bilinear_coons": float(cKDTree(ref).query(s[:, :2])[0].max()) / scale,
        "coons_poles": [int(x) for x in occ_patch.shape],
        "samples": int(uv.shape[0]),
    }
