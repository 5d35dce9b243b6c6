"""One conforming mesh of a multi-patch map: every patch on the same uniform parameter grid, the nodes the
patches share along their interfaces merged.

Each patch is meshed with k x k quadrilaterals (or 2 k^2 triangles) of a uniform grid of [0,1]^2. Neighbouring
patches reproduce their common straight side exactly (:func:`thbcad.layout.snap_straight_sides`) and meet it at
side parameters t and 1 - t, so the grid nodes of the two sides are the same points up to round-off; nodes
closer than ``merge_tolerance`` are merged (scipy's cKDTree), which leaves no duplicated node on an interface.
Fields as :func:`thbcad.export.mesh.mesh` (``det_J``, ``scaled_jacobian``, ``uv``; cell ``min_scaled_jacobian``,
``element_quality``), and the cell field ``patch``, the index of the patch of every element.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..errors import ThbcadError
from ..geometry.frame import make_frame
from .mesh import Mesh, element_quality, map_fields

__all__ = ["multipatch_mesh"]


def _grid_cells(k: int) -> np.ndarray:
    """Counter-clockwise quadrilaterals of a (k + 1) x (k + 1) grid numbered row by row (u fastest)."""
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="xy")
    a = (j * (k + 1) + i).ravel()
    return np.column_stack([a, a + 1, a + k + 2, a + k + 1])


def multipatch_mesh(splines: Sequence[Any], kind: str = "quad", per_side: int = 16, frame: Any = None,
                    merge_tolerance: float = 0.0) -> Mesh:
    """A conforming mesh of all patches (see the module docstring).

    Args:
        splines: the patch maps (planar THB-splines).
        kind: "quad" or "triangle" (each quadrilateral split along its 0-2 diagonal).
        per_side: k, elements along every side of every patch.
        frame: placement in 3-D, as for :func:`thbcad.export.mesh.mesh`.
        merge_tolerance: nodes closer than this (absolute units) are one node.
    """
    if kind not in ("quad", "triangle"):
        raise ThbcadError(f"mesh kind must be 'quad' or 'triangle'; got {kind!r}")
    k = int(per_side)
    if k < 1:
        raise ThbcadError(f"per_side must be at least 1; got {per_side}")
    u = np.linspace(0.0, 1.0, k + 1)
    uv = np.column_stack([np.tile(u, k + 1), np.repeat(u, k + 1)])  # u fastest
    quads = _grid_cells(k)
    xy, dets, sjs, uvs, cells, min_sj, patch = [], [], [], [], [], [], []
    for index, spline in enumerate(splines):
        s, det, sj, msj = map_fields(spline, uv, quads)
        cells.append(quads + index * uv.shape[0])
        xy.append(s), dets.append(det), sjs.append(sj), uvs.append(uv), min_sj.append(msj)
        patch.append(np.full(quads.shape[0], float(index)))
    xy, cells = np.vstack(xy), np.vstack(cells)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(xy).query_pairs(max(merge_tolerance, 0.0), output_type="ndarray")
    n = xy.shape[0]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, component = connected_components(graph, directed=False)  # labels 0, 1, ... in order of first node
    keep = np.unique(component, return_index=True)[1]  # the first node of every group of coincident nodes
    cells = component[cells]
    min_sj, patch = np.concatenate(min_sj), np.concatenate(patch)
    if kind == "triangle":
        cells = np.vstack([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]])
        min_sj, patch = np.tile(min_sj, 2), np.tile(patch, 2)
    points2 = xy[keep]
    return Mesh(
        points=make_frame(frame)(points2), uv=np.vstack(uvs)[keep], cells=np.ascontiguousarray(cells, np.int64),
        kind=kind,
        point_data={"det_J": np.concatenate(dets)[keep], "scaled_jacobian": np.concatenate(sjs)[keep],
                    "uv": np.vstack(uvs)[keep]},
        cell_data={"min_scaled_jacobian": min_sj, "element_quality": element_quality(points2, cells),
                   "patch": patch},
        conforming=True,
    )
