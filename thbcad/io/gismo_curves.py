"""Boundary curves from G+Smo XML files: B-spline and NURBS curves, planar domains, multipatches, patch sides.

G+Smo stores a domain's boundary as ``<Geometry type="BSpline">`` / ``"Nurbs"`` curves, as the curve loops of a
``<PlanarDomain>``, as a ``<MultiPatch parDim="1">`` of curves, or implicitly as the four sides of a
tensor-product patch (``TensorBSpline2`` / ``TensorNurbs2``) or the boundary sides of a ``<MultiPatch
parDim="2">``. :func:`read_curves` turns every one of these into loops of
:class:`~thbcad.geometry.curves.BSplineCurve` objects, each loop chained end to start.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import FormatError
from ..geometry.curves import BSplineCurve, CurveSet, chain_loop
from ..tolerances import STRICT_RTOL
from .gismo_xml import parse_coefs, parse_file, parse_knot_vector, parse_numbers

__all__ = ["read_curves", "patch_side_curve", "patch_boundary"]


# --------------------------------------------------------------------------------------------- XML reading
_CURVE_TYPES = {"BSpline", "Nurbs"}
_SURFACE_TYPES = {"TensorBSpline2", "TensorNurbs2"}


def _planar(ctrl: np.ndarray, what: str) -> np.ndarray:
    if ctrl.shape[1] == 2:
        return ctrl
    if ctrl.shape[1] == 3:
        z = ctrl[:, 2]
        scale = max(1.0, float(np.abs(ctrl[:, :2]).max()))
        if np.abs(z - z[0]).max() <= STRICT_RTOL * scale:
            return ctrl[:, :2]
        raise FormatError(f"{what}: the control points are not planar (z varies); project them to a plane first")
    raise FormatError(f"{what}: geoDim={ctrl.shape[1]}; planar boundaries need geoDim 2")


def _find_weights(basis: ET.Element, what: str) -> np.ndarray | None:
    w = basis.find(".//weights") if basis is not None else None
    return None if w is None else parse_numbers(w, what)


def _parse_curve(geom: ET.Element, what: str) -> BSplineCurve:
    gtype = geom.get("type")
    basis = geom.find("Basis")
    if basis is None:
        raise FormatError(f"{what}: <Geometry type=\"{gtype}\"> without <Basis>")
    degree, knots = parse_knot_vector(basis.find(".//KnotVector"), what)
    ctrl = _planar(parse_coefs(geom.find("coefs"), what), what)
    weights = _find_weights(basis, what) if gtype == "Nurbs" else None
    return BSplineCurve(degree, knots, ctrl, weights)


def _parse_surface(geom: ET.Element, what: str) -> tuple[tuple[int, np.ndarray], tuple[int, np.ndarray], np.ndarray, np.ndarray | None]:
    basis = geom.find("Basis")
    if basis is None:
        raise FormatError(f"{what}: <Geometry> without <Basis>")
    kvs = basis.findall(".//KnotVector")
    if len(kvs) != 2:
        raise FormatError(f"{what}: expected two <KnotVector> elements (u and v), found {len(kvs)}")
    ku, kv = parse_knot_vector(kvs[0], what), parse_knot_vector(kvs[1], what)
    ctrl = _planar(parse_coefs(geom.find("coefs"), what), what)
    nu, nv = len(ku[1]) - ku[0] - 1, len(kv[1]) - kv[0] - 1
    if ctrl.shape[0] != nu * nv:
        raise FormatError(f"{what}: {ctrl.shape[0]} control points, but the bases have {nu} x {nv} functions")
    weights = _find_weights(basis, what) if geom.get("type") == "TensorNurbs2" else None
    if weights is not None and weights.size != nu * nv:
        raise FormatError(f"{what}: {weights.size} weights for {nu * nv} control points")
    return ku, kv, ctrl.reshape(nv, nu, 2), None if weights is None else weights.reshape(nv, nu)


def patch_side_curve(geom: ET.Element, side: int, what: str) -> BSplineCurve:
    """Side ``side`` of a tensor patch in G+Smo numbering (1 west u=0, 2 east u=1, 3 south v=0, 4 north v=1),
    in the direction of the increasing free parameter."""
    (pu, ku), (pv, kv), ctrl, w = _parse_surface(geom, what)
    if side == 1:
        deg, k, c, ww = pv, kv, ctrl[:, 0], None if w is None else w[:, 0]
    elif side == 2:
        deg, k, c, ww = pv, kv, ctrl[:, -1], None if w is None else w[:, -1]
    elif side == 3:
        deg, k, c, ww = pu, ku, ctrl[0], None if w is None else w[0]
    elif side == 4:
        deg, k, c, ww = pu, ku, ctrl[-1], None if w is None else w[-1]
    else:
        raise FormatError(f"{what}: side {side} is not a G+Smo side index (1..4)")
    return BSplineCurve(deg, k, c, ww)


def patch_boundary(geom: ET.Element, what: str) -> list[BSplineCurve]:
    """The four sides of a tensor patch arranged counter-clockwise in the parameter square:
    v=0 (u increasing), u=1 (v increasing), v=1 (u decreasing), u=0 (v decreasing)."""
    south = patch_side_curve(geom, 3, what)
    east = patch_side_curve(geom, 2, what)
    north = patch_side_curve(geom, 4, what)
    west = patch_side_curve(geom, 1, what)
    return [south, east, north.reversed(), west.reversed()]


def _ids(patches: ET.Element, what: str) -> list[int]:
    nums = parse_numbers(patches, what).astype(int).tolist()
    if patches.get("type", "id_range") == "id_range":
        if len(nums) != 2:
            raise FormatError(f"{what}: <patches type=\"id_range\"> needs two numbers, found {len(nums)}")
        return list(range(nums[0], nums[1] + 1))
    return nums


def read_curves(path: str | os.PathLike) -> CurveSet:
    """Read the boundary curves of a G+Smo XML file.

    Supported: ``<PlanarDomain>`` (one loop per ``<CurveLoop>``; loops after the first are holes),
    ``<MultiPatch parDim="1">`` of curves, ``<MultiPatch parDim="2">`` of tensor patches (its ``<boundary>``
    sides, or all sides not in ``<interfaces>``), top-level ``BSpline`` / ``Nurbs`` curves (one loop), and one
    ``TensorBSpline2`` / ``TensorNurbs2`` patch (its four sides, see :func:`patch_boundary`).

    Raises:
        FormatError: unreadable file, or no boundary curves in it (names the geometry types found).
    """
    root = parse_file(path)
    name = os.path.basename(os.fspath(path))
    geoms = root.findall("Geometry")
    by_id = {g.get("id"): g for g in geoms if g.get("id") is not None}

    domain = root.find("PlanarDomain")
    if domain is not None:
        loops = []
        for li, loop in enumerate(domain.findall("CurveLoop")):
            raw = [
                _parse_curve(g, f"{name}, loop {li}, curve {ci}")
                for ci, g in enumerate(loop.findall("Geometry"))
                if g.get("type") in _CURVE_TYPES
            ]
            if not raw:
                raise FormatError(f"{name}: <CurveLoop index=\"{li}\"> holds no BSpline/Nurbs curve")
            chained, _ = chain_loop(raw)
            loops.append(chained)
        if not loops:
            raise FormatError(f"{name}: <PlanarDomain> without <CurveLoop>")
        notes = [f"PlanarDomain with {len(loops)} curve loop(s) of " + ", ".join(str(len(l)) for l in loops) + " curves"]
        if len(loops) > 1:
            notes.append(f"{len(loops) - 1} inner loop(s): the domain has holes")
        return CurveSet(loops, notes, "PlanarDomain")

    mp = root.find("MultiPatch")
    if mp is not None:
        what = f"{name}, MultiPatch"
        patches = mp.find("patches")
        if patches is None:
            raise FormatError(f"{what}: missing <patches>")
        ids = _ids(patches, what)
        missing = [i for i in ids if str(i) not in by_id]
        if missing:
            raise FormatError(f"{what}: patches {missing} are not <Geometry id=...> elements of the file")
        par_dim = int(mp.get("parDim", "1"))
        if par_dim == 1:
            raw = [_parse_curve(by_id[str(i)], f"{name}, curve id {i}") for i in ids]
            chained, notes = chain_loop(raw)
            return CurveSet([chained], [f"MultiPatch of {len(raw)} curves", *notes], "MultiPatch")
        if par_dim == 2:
            bnd = mp.find("boundary")
            if bnd is not None:
                nums = parse_numbers(bnd, what).astype(int)
                if nums.size % 2:
                    raise FormatError(f"{what}: <boundary> must list (patch, side) pairs")
                sides = [(ids[a] if a < len(ids) else a, s) for a, s in nums.reshape(-1, 2)]
            else:
                inner = set()
                itf = mp.find("interfaces")
                if itf is not None:
                    v = parse_numbers(itf, what).astype(int)
                    for row in v.reshape(-1, 5) if v.size % 5 == 0 else []:
                        inner.update({(ids[row[0]], row[1]), (ids[row[2]], row[3])})
                sides = [(i, s) for i in ids for s in (1, 2, 3, 4) if (i, s) not in inner]
            raw = [patch_side_curve(by_id[str(i)], s, f"{name}, patch {i} side {s}") for i, s in sides]
            chained, notes = chain_loop(raw)
            return CurveSet(
                [chained], [f"MultiPatch of {len(ids)} surface patches: {len(raw)} boundary sides", *notes],
                "MultiPatch",
            )
        raise FormatError(f"{what}: parDim={par_dim}; only curves (1) and planar patches (2) have boundaries")

    curves = [g for g in geoms if g.get("type") in _CURVE_TYPES]
    surfaces = [g for g in geoms if g.get("type") in _SURFACE_TYPES]
    if curves:
        raw = [_parse_curve(g, f"{name}, curve {i}") for i, g in enumerate(curves)]
        chained, notes = chain_loop(raw)
        kind = curves[0].get("type")
        return CurveSet([chained], [f"{len(raw)} {kind} curve(s)", *notes], kind)
    if len(surfaces) == 1:
        g = surfaces[0]
        return CurveSet(
            [patch_boundary(g, f"{name}, {g.get('type')}")],
            [f"the four sides of a {g.get('type')} patch (v=0, u=1, v=1 reversed, u=0 reversed)"],
            g.get("type"),
        )
    if len(surfaces) > 1:
        raise FormatError(
            f"{name}: {len(surfaces)} tensor patches without a <MultiPatch> saying how they connect; "
            "add a <MultiPatch parDim=\"2\"> with <boundary>, or give one patch"
        )
    found = sorted({f"{e.tag} type=\"{e.get('type')}\"" if e.get("type") else e.tag for e in root})
    raise FormatError(
        f"{name}: no boundary curves found (found: {', '.join(found) or 'nothing'}); expected BSpline/Nurbs "
        "curves, a PlanarDomain, a MultiPatch or a TensorBSpline2/TensorNurbs2 patch"
    )
