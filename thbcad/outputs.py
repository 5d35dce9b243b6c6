"""Writing a :class:`thbcad.Result` by file ending: STEP patches, meshes with quality fields, THB files.

One dispatcher, :func:`write_result`, serves ``Result.to_step``/``Result.to_mesh``, ``thbcad parameterize -o``
and ``thbcad convert``:

- ``.step``/``.stp``: the exact B-spline patches of the map (:func:`thbcad.cad.surfaces.to_step`, merged maximal
  rectangles, sewn into one shell), placed by the result's plane frame, so a face read from a CAD model goes
  back into its original 3-D plane (the frame is affine with orthonormal axes: control points map exactly);
- ``.vtu``/``.vtk``/``.xdmf``/``.msh`` (meshio) and ``.ply``/``.obj``/``.glb`` (trimesh): :func:`thbcad.export.mesh.mesh`
  of the map with ``det_J``, ``scaled_jacobian``, ``uv`` (see :mod:`thbcad.export.mesh`), placed by the same frame;
- ``.json``/``.xml``: :meth:`thbcad.Result.save` (lossless THB JSON, G+Smo ``THBSpline2``), in the 2-D frame.

build123d/OCP/meshio are imported only by the writers that need them.
"""

from __future__ import annotations

import os
from typing import Any

from .errors import FormatError
from .export.mesh import MESHIO_FORMATS, TRIMESH_FORMATS

__all__ = ["STEP_TYPES", "MESH_TYPES", "SPLINE_TYPES", "OUTPUT_TYPES", "check_output", "write_result",
           "result_to_step", "result_to_mesh", "result_to_faces", "frame_of"]

STEP_TYPES = (".step", ".stp")
#: the endings of :mod:`thbcad.export.mesh`'s meshio and trimesh writers
MESH_TYPES = tuple(MESHIO_FORMATS) + tuple(TRIMESH_FORMATS)
SPLINE_TYPES = (".json", ".xml")
#: Every ending :func:`write_result` writes.
OUTPUT_TYPES = SPLINE_TYPES + STEP_TYPES + MESH_TYPES


def _ext(path: str | os.PathLike) -> str:
    return os.path.splitext(os.fspath(path))[1].lower()


def check_output(path: str | os.PathLike) -> None:
    """Raise :class:`FormatError` for an ending :func:`write_result` cannot write (before any computing)."""
    ext = _ext(path)
    if ext not in OUTPUT_TYPES:
        raise FormatError(
            f"{os.fspath(path)}: cannot write {ext or 'files without an ending'!r}; use one of "
            + ", ".join(OUTPUT_TYPES))


def frame_of(result: Any, frame: Any = None) -> Any:
    """The placement to use: ``frame`` if given, else the result's own (``Result.frame``, None: z = 0)."""
    return frame if frame is not None else getattr(result, "frame", None)


def result_to_step(result: Any, path: str | os.PathLike, frame: Any = None, single_patch: bool = False,
                   tol: float = 1e-6) -> str:
    """Exact patches (or one patch fitted to ``tol``, ``single_patch=True``) as a STEP shell; returns the path."""
    from .cad.surfaces import to_step

    return to_step(result.spline, path, frame=frame_of(result, frame), single_patch=single_patch, tol=tol)


def result_to_mesh(result: Any, kind: str = "quad", per_cell: int = 4, target_edge: float | None = None,
                   frame: Any = None, refine_inverted: bool = True) -> Any:
    """:class:`thbcad.export.mesh.Mesh` of the map in 3-D (placed by the result's frame unless ``frame`` is given;
    ``refine_inverted``: see :func:`thbcad.export.mesh.mesh`)."""
    from .export.mesh import mesh

    return mesh(result.spline, kind=kind, per_cell=per_cell, target_edge=target_edge,
                frame=frame_of(result, frame), refine_inverted=refine_inverted)


def result_to_faces(result: Any, frame: Any = None, single_patch: bool = False, tol: float = 1e-6) -> list:
    """Faces of the exact patches (or one fitted patch), placed in the result's plane: CadQuery Faces when the
    input was a CadQuery object (``details["cad_library"]``), build123d Faces otherwise."""
    from .cad.surfaces import to_faces

    return to_faces(result.spline, frame=frame_of(result, frame), single_patch=single_patch, tol=tol,
                    library=face_library(result))


def face_library(result: Any) -> str:
    """"cadquery" when the result was made from a CadQuery object, else "build123d"."""
    return str(result.details.get("cad_library") or "build123d")


def write_result(result: Any, path: str | os.PathLike, *, frame: Any = None, mesh_kind: str = "quad",
                 per_cell: int = 4, target_edge: float | None = None, single_patch: bool = False) -> str:
    """Write ``result`` to ``path`` by its ending (see the module docstring); atomic; returns the path.

    Raises:
        FormatError: an unknown ending.
    """
    check_output(path)
    if getattr(result, "is_multipatch", False):  # thbcad.multipatch.MultiPatchResult writes itself
        return result.write(path, frame=frame, mesh_kind=mesh_kind, per_cell=per_cell)
    ext = _ext(path)
    if ext in SPLINE_TYPES:
        result.save(path)
    elif ext in STEP_TYPES:
        result_to_step(result, path, frame=frame, single_patch=single_patch)
    else:
        result_to_mesh(result, kind=mesh_kind, per_cell=per_cell, target_edge=target_edge, frame=frame).write(path)
    return os.fspath(path)
