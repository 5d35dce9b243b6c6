"""G+Smo XML: THB bases and splines (``THBSplineBasis2``, ``THBSpline2``) and a reader for every file type.

A ``<box level="l">i0 j0 i1 j1</box>`` puts the level-l cells i0 <= i < i1, j0 <= j < j1 into Omega^l
(level-l knot-span indices). G+Smo numbers the functions of a THB basis level by level and, inside a level, by
the flat tensor index with u running fastest; thbcad uses the same order, so coefficient lists carry over.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import FormatError, SpaceError
from ..splines.thb import THBSpace, THBSpline
from ..atomic import write_text
from .gismo_xml import parse_coefs, parse_file, parse_knot_vector, parse_numbers

__all__ = ["read_thb", "write_gismo", "read_gismo", "write_gismo_multipatch", "read_gismo_multipatch", "GISMO_SIDE"]


def _parse_thb_basis(basis: ET.Element, what: str) -> THBSpace:
    tensor = basis.find("Basis[@type='TensorBSplineBasis2']")
    if tensor is None:
        raise FormatError(f"{what}: THBSplineBasis2 without a TensorBSplineBasis2 inside")
    comps = sorted(tensor.findall("Basis"), key=lambda b: int(b.get("index", "0")))
    if len(comps) != 2:
        raise FormatError(f"{what}: TensorBSplineBasis2 needs two BSplineBasis components, found {len(comps)}")
    (p, ku), (q, kv) = (parse_knot_vector(c.find("KnotVector"), what) for c in comps)
    boxes = []
    for box in basis.findall("box"):
        numbers = parse_numbers(box, what)
        if numbers.size != 4 or "level" not in box.attrib:
            raise FormatError(f"{what}: a <box> needs a level attribute and four indices i0 j0 i1 j1")
        boxes.append((int(box.get("level")), *(int(x) for x in numbers)))
    try:
        probe = THBSpace(degree=(p, q), knots=(ku, kv))
        boxes = [_clip_box(probe, box, what) for box in boxes]
        space = THBSpace(degree=(p, q), knots=(ku, kv))
        return space.refine_boxes(boxes) if boxes else space
    except SpaceError as exc:
        raise FormatError(f"{what}: {exc}") from None


def _clip_box(space: THBSpace, box: tuple[int, ...], what: str) -> tuple[int, ...]:
    """Clip a box to its level's grid (G+Smo files contain boxes reaching past the domain), with a warning."""
    level, i0, j0, i1, j1 = box
    if level < 0:
        raise SpaceError(f"box {box} has a negative level")
    nu, nv = space.level_shape(level)
    clipped = (level, max(i0, 0), max(j0, 0), min(i1, nu), min(j1, nv))
    if clipped != box:
        warnings.warn(f"{what}: box {box[1:]} of level {level} reaches past the {nu} x {nv} cells of its level; "
                      f"clipped to {clipped[1:]}", stacklevel=3)
    return clipped


def read_thb(path: str | os.PathLike) -> THBSpace | THBSpline:
    """Read the first ``THBSpline2`` geometry (a spline) or ``THBSplineBasis2`` (a space) of a G+Smo file."""
    root = parse_file(path)
    what = os.fspath(path)
    geom = root.find(".//Geometry[@type='THBSpline2']")
    if geom is not None:
        return _parse_thb_geometry(geom, what)
    basis = root.find(".//Basis[@type='THBSplineBasis2']")
    if basis is None:
        raise FormatError(f"{what}: no THBSpline2 or THBSplineBasis2 in the file")
    return _parse_thb_basis(basis, what)


def _parse_thb_geometry(geom: ET.Element, what: str) -> THBSpline:
    basis = geom.find("Basis[@type='THBSplineBasis2']")
    if basis is None:
        raise FormatError(f"{what}: THBSpline2 without a THBSplineBasis2")
    space = _parse_thb_basis(basis, what)
    coefs = parse_coefs(geom.find("coefs"), what)
    if coefs.shape[0] != space.num_functions:
        raise FormatError(f"{what}: {coefs.shape[0]} coefficients for a basis of {space.num_functions} functions")
    return THBSpline(space, coefs)


#: thbcad's side k of [0,1]^2 (0: v=0, 1: u=1, 2: v=1, 3: u=0) -> G+Smo's boxSide (1 west, 2 east, 3 south, 4 north)
GISMO_SIDE = (3, 2, 4, 1)


def write_gismo_multipatch(splines, interfaces, boundary, path: str | os.PathLike) -> None:
    """Write patches as G+Smo XML (atomically): one ``THBSpline2`` geometry per patch (ids 0, 1, ...) and a
    ``<MultiPatch parDim="2">`` naming them, its ``<interfaces>`` (patch, boxSide, patch, boxSide per line) and
    its ``<boundary>`` (patch, boxSide per line). ``interfaces``: (patch_a, side_a, patch_b, side_b) with
    thbcad's side numbers; ``boundary``: (patch, side) pairs (see :data:`GISMO_SIDE`)."""
    root = ET.Element("xml")
    for index, spline in enumerate(splines):
        geom = ET.SubElement(root, "Geometry", type="THBSpline2", id=str(index))
        geom.append(_basis_element(spline.space))
        coefs = ET.SubElement(geom, "coefs", geoDim=str(spline.dim))
        coefs.text = "\n" + "\n".join(_numbers(row) for row in spline.coefficients) + "\n"
    mp = ET.SubElement(root, "MultiPatch", parDim="2", id=str(len(splines)))
    ET.SubElement(mp, "patches", type="id_range").text = f"0 {len(splines) - 1}"
    ET.SubElement(mp, "interfaces").text = "\n" + "".join(
        f"{a} {GISMO_SIDE[sa]} {b} {GISMO_SIDE[sb]}\n" for a, sa, b, sb in interfaces)
    ET.SubElement(mp, "boundary").text = "\n" + "".join(f"{p} {GISMO_SIDE[k]}\n" for p, k in boundary)
    ET.indent(root)
    write_text(path, '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def read_gismo_multipatch(path: str | os.PathLike) -> tuple[list[THBSpline], list[tuple[int, int, int, int]],
                                                             list[tuple[int, int]]]:
    """Read a file of :func:`write_gismo_multipatch` (or any G+Smo ``MultiPatch`` of ``THBSpline2`` patches):
    (patches, interfaces, boundary) with thbcad's side numbers; an interface line's extra entries (G+Smo's
    direction map and orientation) are skipped."""
    root = parse_file(path)
    what = os.fspath(path)
    mp = root.find("MultiPatch")
    if mp is None:
        raise FormatError(f"{what}: no <MultiPatch> in the file")
    by_id = {g.get("id"): g for g in root.findall("Geometry") if g.get("type") == "THBSpline2"}
    patches = mp.find("patches")
    if patches is None:
        raise FormatError(f"{what}: the MultiPatch has no <patches>")
    ids = parse_numbers(patches, what).astype(int).tolist()
    if (patches.get("type") or "id_range") == "id_range" and len(ids) == 2:
        ids = list(range(ids[0], ids[1] + 1))
    missing = [i for i in ids if str(i) not in by_id]
    if missing:
        raise FormatError(f"{what}: the MultiPatch names patches {missing} that are no THBSpline2 geometry")
    splines = [_parse_thb_geometry(by_id[str(i)], f"{what}, patch {i}") for i in ids]
    ours = {g: k for k, g in enumerate(GISMO_SIDE)}
    position = {i: n for n, i in enumerate(ids)}

    def rows(tag: str, width: int) -> list[list[int]]:
        out = []
        for line in (mp.findtext(tag) or "").strip().splitlines():
            values = [int(x) for x in line.split()]
            if len(values) < width:
                raise FormatError(f"{what}: <{tag}> line {line!r} has fewer than {width} numbers")
            out.append(values[:width])
        return out

    try:
        interfaces = [(position[a], ours[sa], position[b], ours[sb]) for a, sa, b, sb in rows("interfaces", 4)]
        boundary = [(position[p], ours[k]) for p, k in rows("boundary", 2)]
    except (KeyError, ValueError) as exc:
        raise FormatError(f"{what}: a MultiPatch side or patch number is out of range ({exc})") from None
    return splines, interfaces, boundary


def _boxes(space: THBSpace) -> list[tuple[int, int, int, int, int]]:
    """The domains F_1, F_2, ... as boxes: maximal runs of cells along u in every row of cells."""
    h = space.hierarchy
    out = []
    for level in range(1, h.num_levels):
        keys = h.domains[level]
        if keys.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(keys) != 1) + 1
        starts = keys[np.concatenate([[0], breaks])]
        ends = keys[np.concatenate([breaks - 1, [keys.size - 1]])]
        i0, j0 = h.unkey(level, starts)
        i1, j1 = h.unkey(level, ends)
        # runs never wrap rows because a row ends at i = nu - 1 and the next starts at i = 0 only if both are
        # present; split such runs at row ends
        for a0, b0, a1, b1 in zip(i0.tolist(), j0.tolist(), i1.tolist(), j1.tolist()):
            nu = h.shape(level)[0]
            for row in range(b0, b1 + 1):
                lo = a0 if row == b0 else 0
                hi = a1 if row == b1 else nu - 1
                out.append((level, lo, row, hi + 1, row + 1))
    return out


def _basis_element(space: THBSpace) -> ET.Element:
    basis = ET.Element("Basis", type="THBSplineBasis2", levels=str(space.num_levels))
    tensor = ET.SubElement(basis, "Basis", type="TensorBSplineBasis2")
    for index, (deg, knots) in enumerate(zip(space.degree, space.knots)):
        comp = ET.SubElement(tensor, "Basis", type="BSplineBasis", index=str(index))
        kv = ET.SubElement(comp, "KnotVector", degree=str(deg))
        kv.text = _numbers(knots)
    for level, i0, j0, i1, j1 in _boxes(space):
        box = ET.SubElement(basis, "box", level=str(level))
        box.text = f"{i0} {j0} {i1} {j1}"
    return basis


def _numbers(values) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(values))


def _curve_element(curve, index: int) -> ET.Element:
    """``<Geometry type="BSpline">`` (or ``Nurbs``) of a :class:`~thbcad.geometry.curves.BSplineCurve`."""
    rational = curve.weights is not None
    geom = ET.Element("Geometry", type="Nurbs" if rational else "BSpline", id=str(index))
    basis = ET.SubElement(geom, "Basis", type="NurbsBasis" if rational else "BSplineBasis")
    inner = ET.SubElement(basis, "Basis", type="BSplineBasis") if rational else basis
    kv = ET.SubElement(inner, "KnotVector", degree=str(int(curve.degree)))
    kv.text = _numbers(curve.knots)
    if rational:
        ET.SubElement(basis, "weights").text = _numbers(curve.weights)
    ctrl = np.asarray(curve.control_points, dtype=float)
    coefs = ET.SubElement(geom, "coefs", geoDim=str(ctrl.shape[1]))
    coefs.text = "\n" + "\n".join(_numbers(row) for row in ctrl) + "\n"
    return geom


def write_gismo(obj, path: str | os.PathLike) -> None:
    """Write G+Smo XML (atomically): a THB spline (``THBSpline2``), a THB space (``THBSplineBasis2``), a
    B-spline/NURBS curve (``BSpline``/``Nurbs``), or a sequence of curves forming a closed loop (a
    ``PlanarDomain`` with one ``CurveLoop``; a :class:`~thbcad.geometry.curves.CurveSet` writes all its loops).
    """
    from ..geometry.curves import BSplineCurve, CurveSet

    root = ET.Element("xml")
    if isinstance(obj, BSplineCurve):
        root.append(_curve_element(obj, 0))
    elif isinstance(obj, CurveSet) or (isinstance(obj, (list, tuple)) and obj
                                        and all(isinstance(c, BSplineCurve) for c in obj)):
        loops = obj.loops if isinstance(obj, CurveSet) else [list(obj)]
        domain = ET.SubElement(root, "PlanarDomain", id="0")
        for k, loop in enumerate(loops):
            cl = ET.SubElement(domain, "CurveLoop", index=str(k))
            for i, curve in enumerate(loop):
                cl.append(_curve_element(curve, i))
    elif isinstance(obj, THBSpline):
        geom = ET.SubElement(root, "Geometry", type="THBSpline2", id="0")
        geom.append(_basis_element(obj.space))
        coefs = ET.SubElement(geom, "coefs", geoDim=str(obj.dim))
        coefs.text = "\n" + "\n".join(_numbers(row) for row in obj.coefficients) + "\n"
    elif isinstance(obj, THBSpace):
        root.append(_basis_element(obj))
    else:
        raise FormatError(f"cannot write {type(obj).__name__} as G+Smo XML: give a THBSpline, THBSpace, "
                          "BSplineCurve or a list of curves")
    ET.indent(root)
    write_text(path, '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def read_gismo(path: str | os.PathLike):
    """Read a G+Smo XML file: a :class:`THBSpline`, a :class:`THBSpace`, or boundary curves.

    THB content wins; otherwise the file's B-spline/NURBS curves, planar domains or patches are returned as a
    :class:`thbcad.geometry.curves.CurveSet`.
    """
    root = parse_file(path)
    if root.find(".//Geometry[@type='THBSpline2']") is not None or root.find(
        ".//Basis[@type='THBSplineBasis2']"
    ) is not None:
        return read_thb(path)
    from .gismo_curves import read_curves

    return read_curves(path)
