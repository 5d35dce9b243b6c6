"""CAD faces in: build123d / CadQuery / OCP faces and STEP or BREP files -> planar boundary polygons.

This package is the only part of thbcad that imports OCP (and, only when handed one of their objects, it relies
on build123d or CadQuery objects through duck typing: it never imports ``cadquery`` or ``build123d`` itself).
All OCP imports happen inside the functions, so ``import thbcad.cad`` is cheap.

Modules, lowest first: :mod:`.occ` (OCP helpers: faces of CAD objects, sub-shapes, type names, area, size,
plane frame), :mod:`.sampling` (adaptive samples of the outer wire), :mod:`.corners` (corner candidates and
the choice of four), :mod:`.sides` (exact side curves of CAD edges), :mod:`.faces` (:class:`FaceBoundary`),
:mod:`.step_io` (models: reading, selecting, describing), :mod:`.surfaces` (THB maps out as OCC surfaces).

Main entry points:

- :func:`face_boundary` -- one planar, simply connected face -> :class:`FaceBoundary` (2-D samples of the outer
  wire in the face's plane frame, four parameter corners, corner candidates, per-point edge index);
- :func:`read_faces` -- faces of a STEP/BREP file (or of any shape) with a selection ("all", "planar",
  "largest", indices) as :class:`FaceRef` objects;
- :func:`face_boundaries` -- many faces at once, each giving a :class:`FaceBoundary` or a :class:`FaceFailure`;
- :func:`describe_faces` -- the table behind ``thbcad info``.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "PlaneFrame": "thbcad.geometry.frame",
    "FaceBoundary": "thbcad.cad.faces",
    "CornerCandidate": "thbcad.cad.corners",
    "EdgeInfo": "thbcad.cad.faces",
    "FaceFailure": "thbcad.cad.faces",
    "SideCurve": "thbcad.cad.sides",
    "as_face": "thbcad.cad.occ",
    "faces_of": "thbcad.cad.occ",
    "is_cad_object": "thbcad.cad.occ",
    "is_planar": "thbcad.cad.occ",
    "plane_frame": "thbcad.cad.occ",
    "face_boundary": "thbcad.cad.faces",
    "face_region": "thbcad.cad.loops",
    "split_face_region": "thbcad.cad.loops",
    "count_holes": "thbcad.cad.occ",
    "face_area": "thbcad.cad.occ",
    "face_size": "thbcad.cad.occ",
    "choose_face_corners": "thbcad.cad.corners",
    "check_sample_tolerance": "thbcad.cad.sampling",
    "FaceRef": "thbcad.cad.step_io",
    "read_shape": "thbcad.cad.step_io",
    "read_faces": "thbcad.cad.step_io",
    "face_boundaries": "thbcad.cad.step_io",
    "describe_faces": "thbcad.cad.step_io",
}

__all__ = list(_LAZY)


def __getattr__(name: str):
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'thbcad.cad' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
