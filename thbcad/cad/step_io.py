"""Reading STEP and BREP models, selecting their faces, and describing them (``thbcad info``).

Faces are numbered from 0 in the order of ``TopExp.MapShapes`` over the whole model (the order a
``TopExp_Explorer`` meets them, each face once).  Selections: ``None``/"all", "planar" (all planar faces),
"largest" (the face of largest area), an int, a list of ints, or a string like "3,5,8".
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from ..errors import FormatError, ThbcadError, UnsupportedFaceError
from .corners import DEFAULT_MIN_CORNER_DEG, count_sharp_corners
from .faces import FaceBoundary, FaceFailure, face_boundary
from .occ import (DEFAULT_PLANAR_TOLERANCE, count_holes, curve_type_name, face_area, faces_of, planarity,
                  sub_shapes, surface_type_name)
from .sampling import check_sample_tolerance

__all__ = ["FaceRef", "read_shape", "read_faces", "face_boundaries", "describe_faces", "STEP_SUFFIXES",
           "BREP_SUFFIXES"]

#: File suffixes read as STEP (``STEPControl_Reader``) and as BREP (``BRepTools.Read_s``).
STEP_SUFFIXES = (".step", ".stp")
BREP_SUFFIXES = (".brep", ".brp")


def read_shape(path: str | Path) -> Any:
    """The whole model of a STEP (``STEPControl_Reader``, all roots) or BREP (``BRepTools.Read_s``) file."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in STEP_SUFFIXES + BREP_SUFFIXES:
        raise FormatError(f"{path}: unknown CAD file type {suffix!r}; thbcad reads .step/.stp and .brep/.brp")
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    if suffix in STEP_SUFFIXES:
        from OCP.IFSelect import IFSelect_RetDone
        from OCP.STEPControl import STEPControl_Reader

        reader = STEPControl_Reader()
        with _occ_output() as said:
            status = reader.ReadFile(str(path))
        if status != IFSelect_RetDone:
            why = next((line for line in said if "ERR" in line or "Fail" in line), said[0] if said else "")
            raise FormatError(f"{path}: not a readable STEP file" + (f" ({why})" if why else ""))
        reader.TransferRoots()
        shape = reader.OneShape()
    else:
        from OCP.BRep import BRep_Builder
        from OCP.BRepTools import BRepTools
        from OCP.TopoDS import TopoDS_Shape

        shape = TopoDS_Shape()
        try:
            ok = BRepTools.Read_s(shape, str(path), BRep_Builder())
        except Exception as exc:  # OCP raises Standard_Failure subclasses on malformed files
            raise FormatError(f"{path}: not a readable BREP file ({exc})") from exc
        if ok is False:
            raise FormatError(f"{path}: not a readable BREP file")
    if shape.IsNull():
        raise FormatError(f"{path}: the file holds no shape")
    return shape


@contextmanager
def _occ_output() -> Iterator[list[str]]:
    """What OCC prints on the process's standard output meanwhile (its STEP parser writes its errors there, in
    colour), kept from the terminal: the list is filled, without the colour codes and the stars, at the end."""
    lines: list[str] = []
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 1)
        try:
            yield lines
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            capture.seek(0)
            text = re.sub(r"\x1b\[[0-9;]*m", "", capture.read().decode("utf-8", "replace"))
            lines.extend(" ".join(line.strip(" *").split()) for line in text.splitlines() if line.strip(" *"))


@dataclass(frozen=True)
class FaceRef:
    """One face of a model: its index (0-based, model order), the ``TopoDS_Face`` and where it came from.

    ``wrapped`` makes it acceptable wherever a face is (``face_boundary(ref)``)."""

    index: int
    face: Any
    source: str | None = None

    @property
    def wrapped(self) -> Any:
        return self.face

    def boundary(self, **kwargs: Any) -> FaceBoundary:
        """:func:`thbcad.cad.face_boundary` of this face (raises for unsupported faces)."""
        return face_boundary(self.face, index=self.index, **kwargs)


def _model_faces(source: Any) -> tuple[list, str | None]:
    if isinstance(source, (str, Path)):
        return faces_of(read_shape(source)), str(source)
    return faces_of(source), None


def _select(faces: list, select: Any, planar_tolerance: float) -> list[int]:
    n = len(faces)
    if select is None or (isinstance(select, str) and select.strip().lower() == "all"):
        return list(range(n))
    if isinstance(select, str):
        key = select.strip().lower()
        if key == "planar":
            return [i for i, f in enumerate(faces) if planarity(f, planar_tolerance) is not None]
        if key == "largest":
            if not faces:
                return []
            areas = [face_area(f) for f in faces]
            return [max(range(n), key=areas.__getitem__)]
        try:
            select = [int(s) for s in key.replace(" ", "").split(",") if s]
        except ValueError:
            raise FormatError(
                f"face selection {select!r}: use 'all', 'planar', 'largest' or indices like '0,3,7'"
            ) from None
    if isinstance(select, int):
        select = [select]
    out = []
    for i in select:
        if not 0 <= int(i) < n:
            raise FormatError(f"face index {i} out of range: the model has {n} faces, numbered 0..{n - 1} "
                              "(no negative numbers; thbcad info MODEL lists them)")
        out.append(int(i))
    return out


def read_faces(source: str | Path | Any, select: Any = None, *,
               planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE) -> list[FaceRef]:
    """Faces of a STEP/BREP file (or of any shape :func:`faces_of` accepts), chosen by ``select``.

    select: None or "all"; "planar" (every face ``GeomLib_IsPlanarSurface`` accepts, holes or not); "largest"
    (largest area); an int, a sequence of ints, or "i,j,k" (0-based model order, no negative numbers).
    """
    faces, src = _model_faces(source)
    return [FaceRef(i, faces[i], src) for i in _select(faces, select, planar_tolerance)]


def face_boundaries(source: str | Path | Any, select: Any = None, **kwargs: Any) -> list[FaceBoundary | FaceFailure]:
    """:func:`face_boundary` of every selected face; a face that fails gives a :class:`FaceFailure` holding the
    typed error (holes, not planar, ...), so one bad face never stops the others. A bad ``tolerance`` is the
    caller's error, not the faces': it raises ``BoundaryError`` before any face is read."""
    if "tolerance" in kwargs:
        check_sample_tolerance(kwargs["tolerance"])
    out: list[FaceBoundary | FaceFailure] = []
    planar_tolerance = kwargs.get("planar_tolerance", DEFAULT_PLANAR_TOLERANCE)
    for ref in read_faces(source, select, planar_tolerance=planar_tolerance):
        try:
            out.append(ref.boundary(**kwargs))
        except ThbcadError as exc:
            out.append(FaceFailure(ref.index, exc))
        except Exception as exc:  # an OCP failure on a malformed face must not end a multi-face run
            out.append(FaceFailure(ref.index, UnsupportedFaceError(f"face {ref.index}: OCP failed: {exc}")))
    return out


def _planned_layout(face: Any) -> dict[str, Any]:
    """{"patches": n} of the face's planned multi-patch layout, or {"layout_error": why}."""
    from ..errors import ThbcadError
    from ..layout import split_region
    from .loops import face_region

    try:
        return {"patches": len(split_region(face_region(face)[0]))}
    except ThbcadError as exc:
        return {"layout_error": str(exc)}


def describe_faces(source: str | Path | Any, *, planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE,
                   min_corner_deg: float = DEFAULT_MIN_CORNER_DEG) -> list[dict]:
    """One dict per face for ``thbcad info``: index, surface (type), planar, holes, edges (outer wire),
    edges_total, edge_types (counts over all the face's edges), corners (sharp corners of the outer wire,
    turning >= ``min_corner_deg``), area, ``ok`` (planar and hole-free, i.e. a patch candidate) and, for a
    planar face with holes, ``patches``: the number of patches of its planned layout
    (:func:`thbcad.layout.split_region` of :func:`thbcad.cad.loops.face_region`; ``layout_error`` if it cannot
    be split)."""
    from OCP.BRepTools import BRepTools

    faces, _ = _model_faces(source)
    rows = []
    for i, face in enumerate(faces):
        row: dict[str, Any] = {"index": i}
        try:
            edges = sub_shapes(face, "Edge")
            outer = sub_shapes(BRepTools.OuterWire_s(face), "Edge")
            planar = planarity(face, planar_tolerance) is not None
            holes = count_holes(face)
            row.update(
                surface=surface_type_name(face), planar=planar, holes=holes, edges=len(outer),
                edges_total=len(edges), edge_types=dict(Counter(curve_type_name(e) for e in edges)),
                corners=count_sharp_corners(face, min_corner_deg), area=face_area(face), ok=planar and holes == 0,
            )
            if planar and holes:
                row.update(_planned_layout(face))
        except Exception as exc:  # describe must list every face, even a broken one
            row.update(ok=False, error=f"{type(exc).__name__}: {exc}")
        rows.append(row)
    return rows
