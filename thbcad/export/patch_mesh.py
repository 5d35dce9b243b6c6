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
from .mesh import FIELD_ORDERS, Mesh, element_quality, field_points, fields_of

__all__ = ["multipatch_mesh"]


def _grid_cells(k: int) -> np.ndarray:
    """Counter-clockwise quadrilaterals of a (k + 1) x (k + 1) grid numbered row by row (u fastest)."""
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="xy")
    a = (j * (k + 1) + i).ravel()
    return np.column_stack([a, a + 1, a + k + 2, a + k + 1])


#: Patches whose fields are computed together (their values, first derivatives: 3 x 545 points x 2 doubles,
#: 26 kB each on the default grid).
PATCH_CHUNK = 1024


def _patch_fields(splines: Sequence[Any], uv: np.ndarray, quads: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`~thbcad.export.mesh.map_fields` of every patch on the grid ``uv`` with elements ``quads``, stacked
    (patch first: points (patches, n, 2), det J and the scaled Jacobian (patches, n), the elements' minimum
    (patches, m)); the basis evaluated once per space (the patches of a split face share a few: west_virginia's
    15,448 one) and applied to the coefficients of its patches side by side, :data:`PATCH_CHUNK` at a time."""
    points = field_points(uv, quads)
    by_space: dict[tuple, list[int]] = {}
    for index, spline in enumerate(splines):
        by_space.setdefault(spline.space.signature, []).append(index)
    n, count = uv.shape[0], len(splines)
    xy, det, sj, min_sj = np.empty((count, n, 2)), np.empty((count, n)), np.empty((count, n)), \
        np.empty((count, quads.shape[0]))
    for members in by_space.values():
        matrices = splines[members[0]].space.basis(points, FIELD_ORDERS)
        for start in range(0, len(members), PATCH_CHUNK):
            chunk = members[start:start + PATCH_CHUNK]
            stacked = np.hstack([splines[i].coefficients for i in chunk])  # (functions, 2 * patches)
            # each (patches, points, 2)
            values = [(m @ stacked).reshape(points.shape[0], len(chunk), 2).transpose(1, 0, 2) for m in matrices]
            xy[chunk], det[chunk], sj[chunk], min_sj[chunk] = fields_of(*values, n, quads)
    return xy, det, sj, min_sj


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
    xy, dets, sjs, min_sj = (a.reshape(-1, *a.shape[2:]) for a in _patch_fields(splines, uv, quads))
    count = len(splines)
    cells = (quads[None, :, :] + uv.shape[0] * np.arange(count)[:, None, None]).reshape(-1, 4)
    uvs, patch = np.tile(uv, (count, 1)), np.repeat(np.arange(count, dtype=float), quads.shape[0])
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(xy).query_pairs(max(merge_tolerance, 0.0), output_type="ndarray")
    n = xy.shape[0]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, component = connected_components(graph, directed=False)  # labels 0, 1, ... in order of first node
    keep = np.unique(component, return_index=True)[1]  # the first node of every group of coincident nodes
    cells = component[cells]
    if kind == "triangle":
        cells = np.vstack([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]])
        min_sj, patch = np.tile(min_sj, 2), np.tile(patch, 2)
    points2 = xy[keep]
    return Mesh(
        points=make_frame(frame)(points2), uv=uvs[keep], cells=np.ascontiguousarray(cells, np.int64),
        kind=kind,
        point_data={"det_J": dets[keep], "scaled_jacobian": sjs[keep], "uv": uvs[keep]},
        cell_data={"min_scaled_jacobian": min_sj, "element_quality": element_quality(points2, cells),
                   "patch": patch},
        conforming=True,
    )
