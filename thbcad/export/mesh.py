"""Quad and triangle meshes of a THB map with quality fields (for FEM solvers, viewers and mesh-quality checks).

Every leaf cell of the map is sampled on a uniform (k + 1) x (k + 1) grid of parameter points (k per cell,
fixed or chosen from a target edge length in the image); points shared by neighbouring cells are merged. A leaf
where a straight-sided element comes out inverted although the map is regular at it gets twice the k, and the
mesh is made again (a few rounds, within a bound on its growth; see :func:`mesh`).

- ``kind="quad"``: k x k quads per leaf cell. Where neighbouring leaves have different sizes (or different k)
  the finer side has *hanging nodes* on the coarser cell's edges: the mesh is then not conforming, and
  :attr:`Mesh.conforming` says so (it is True exactly when no quad has a mesh vertex inside one of its edges).
- ``kind="triangle"``: the Delaunay triangulation (scipy/Qhull) of all sample points in the parameter square.
  A triangulation of a point set uses every point as a vertex, so the mesh is conforming (no hanging nodes)
  whatever the leaf sizes; degenerate (zero-area) triangles from collinear points are dropped.

Point data: ``det_J`` (det of the planar Jacobian [s_u, s_v]), ``scaled_jacobian`` (det J / (|s_u| |s_v|)) and
``uv``. Cell data: ``min_scaled_jacobian`` (the map's, minimum over the element's vertices and centroid),
``element_quality`` (the straight-sided element's own scaled Jacobian: minimum over its corners of
cross(e1, e2) / (|e1| |e2|), times 2 / sqrt(3) for triangles so that an equilateral triangle has 1) and ``leaf``
(index into ``space.leaf_cells()``). Coordinates are 3-D: z = 0, or placed by an affine frame (see
:func:`thbcad.geometry.frame.make_frame`); the fields are those of the planar map, which a rigid placement keeps.

Files: meshio for VTU, VTK, XDMF (XML data) and Gmsh MSH 4.1 (binary) with all fields (and only those: the
element tags ``gmsh:physical``/``gmsh:geometrical``, constant for one face, go into MSH files only); trimesh for PLY (with the point
fields), OBJ and GLB (geometry only). Every file is written atomically.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ThbcadError
from ..tolerances import ROUNDOFF_RTOL, ULP_RTOL

__all__ = ["Mesh", "mesh", "element_quality", "map_fields", "fields_of", "field_points", "FIELD_ORDERS",
           "MESHIO_FORMATS", "TRIMESH_FORMATS", "MAX_K",
           "MAX_REFINE_ROUNDS", "MAX_REFINE_GROWTH"]

MESHIO_FORMATS = {".vtu": "vtu", ".vtk": "vtk", ".xdmf": "xdmf", ".msh": "gmsh"}
TRIMESH_FORMATS = {".ply": "ply", ".obj": "obj", ".glb": "glb"}
MAX_K = 256  # sub-elements per leaf and direction at most
MAX_REFINE_ROUNDS = 6  # times a leaf's k is doubled at most to straighten out inverted elements
MAX_REFINE_GROWTH = 8  # ... while the mesh grows to at most this many times its elements


@dataclass
class Mesh:
    """A mesh of a THB map: ``points`` (n, 3), ``uv`` (n, 2), ``cells`` (m, 3) or (m, 4) vertex indices
    (counter-clockwise in the parameter square), ``kind`` ("triangle" or "quad"), ``point_data`` and
    ``cell_data`` (see the module docstring), ``conforming`` (no hanging nodes)."""

    points: np.ndarray
    uv: np.ndarray
    cells: np.ndarray
    kind: str
    point_data: dict[str, np.ndarray] = field(default_factory=dict)
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)
    conforming: bool = True

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_cells(self) -> int:
        return int(self.cells.shape[0])

    def __repr__(self) -> str:
        fields = ", ".join([*self.point_data, *(f"{k} (cells)" for k in self.cell_data)])
        return (f"Mesh({self.num_points} points, {self.num_cells} {self.kind} cells"
                + (f"; fields {fields}" if fields else "") + ("" if self.conforming else "; hanging nodes") + ")")

    def triangles(self) -> np.ndarray:
        """Triangles of the mesh (quads split along their 0-2 diagonal)."""
        if self.kind == "triangle":
            return self.cells
        c = self.cells
        return np.vstack([c[:, [0, 1, 2]], c[:, [0, 2, 3]]])

    def to_meshio(self, gmsh: bool = False) -> Any:
        """A ``meshio.Mesh`` with the point and cell data of the mesh and nothing else (VTU, VTK and XDMF files
        carry only these fields). ``gmsh``: for a Gmsh MSH file, pad ``uv`` to 3 components (u, v, 0), as Gmsh
        fields have 1, 3 or 9 components, and add the element tags MSH needs (every element in physical group
        1 and geometrical entity 1: the one face)."""
        import meshio

        point_data = dict(self.point_data)
        cell_data = {k: [np.asarray(v, dtype=float)] for k, v in self.cell_data.items()}
        if gmsh:
            point_data["uv"] = np.column_stack([self.uv, np.zeros(self.num_points)])
            cell_data["gmsh:physical"] = [np.ones(self.num_cells, dtype=int)]
            cell_data["gmsh:geometrical"] = [np.ones(self.num_cells, dtype=int)]
        return meshio.Mesh(self.points, [(self.kind, self.cells)], point_data=point_data,
                           cell_data=cell_data)

    def to_trimesh(self) -> Any:
        """A ``trimesh.Trimesh`` (vertex order kept) with ``vertex_attributes`` det_J, scaled_jacobian, u, v."""
        import trimesh

        attrs = {"det_J": self.point_data["det_J"], "scaled_jacobian": self.point_data["scaled_jacobian"],
                 "u": self.uv[:, 0].copy(), "v": self.uv[:, 1].copy()}
        return trimesh.Trimesh(self.points, self.triangles(), vertex_attributes=attrs, process=False)

    def write(self, path: str | os.PathLike) -> str:
        """Write by extension: .vtu .vtk .xdmf .msh (meshio, with fields), .ply (trimesh, point fields), .obj .glb
        (trimesh, geometry). Atomic: a temporary file beside the target, renamed on success."""
        from ..atomic import atomic_path

        target = os.fspath(path)
        ext = os.path.splitext(target)[1].lower()
        if ext not in MESHIO_FORMATS and ext not in TRIMESH_FORMATS:
            known = ", ".join(sorted([*MESHIO_FORMATS, *TRIMESH_FORMATS]))
            raise ThbcadError(f"unknown mesh format {ext!r} for {target}: use one of {known}")
        with atomic_path(target) as tmp:
            if ext in MESHIO_FORMATS:
                import meshio

                fmt = MESHIO_FORMATS[ext]
                kwargs: dict[str, Any] = {"data_format": "XML"} if fmt == "xdmf" else {}
                if fmt == "gmsh":
                    kwargs = {"binary": True}  # meshio cannot read back its own ASCII MSH with fields
                out = self.to_meshio(gmsh=fmt == "gmsh")
                if fmt == "vtk":  # legacy VTK vectors have 3 components (meshio would pad uv and print a warning)
                    out.point_data["uv"] = np.column_stack([self.uv, np.zeros(self.num_points)])
                try:
                    meshio.write(tmp, out, file_format=fmt, **kwargs)
                except ImportError as exc:  # meshio's XDMF writer imports h5py even for XML data
                    raise ThbcadError(f"writing {ext} needs the '{exc.name}' package: pip install {exc.name}") from exc
            else:
                self.to_trimesh().export(tmp, file_type=TRIMESH_FORMATS[ext])
        return target


def _cells_per_leaf(spline: Any, bounds: np.ndarray, per_cell: int, target_edge: float | None) -> np.ndarray:
    """k per leaf: ``per_cell``, or ceil(longest image side / target_edge) with sides measured as polylines of
    8 segments (an underestimate of the arc length by at most the chord error), clipped to 1..MAX_K."""
    n = bounds.shape[0]
    if target_edge is None:
        return np.full(n, int(per_cell), dtype=np.int64)
    if not target_edge > 0:
        raise ThbcadError(f"target_edge must be positive; got {target_edge}")
    t = np.linspace(0.0, 1.0, 9)
    u0, u1, v0, v1 = bounds.T
    lengths = []
    for fixed_u, side in ((None, v0), (None, v1), (u0, None), (u1, None)):
        if fixed_u is None:
            uu = u0[:, None] + (u1 - u0)[:, None] * t[None, :]
            vv = np.broadcast_to(side[:, None], uu.shape)
        else:
            vv = v0[:, None] + (v1 - v0)[:, None] * t[None, :]
            uu = np.broadcast_to(fixed_u[:, None], vv.shape)
        xy = spline.evaluate(np.column_stack([uu.ravel(), vv.ravel()])).reshape(n, t.size, -1)
        lengths.append(np.linalg.norm(np.diff(xy, axis=1), axis=2).sum(axis=1))
    longest = np.max(lengths, axis=0)
    return np.clip(np.ceil(longest / target_edge).astype(np.int64), 1, MAX_K)


def _leaf_grids(bounds: np.ndarray, ks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample points of all leaves and their quads: (uv (N, 2) with repeats, quads (M, 4) into uv, leaf (M,))."""
    uv_parts, quad_parts, leaf_parts = [], [], []
    offset = 0
    for k in np.unique(ks):  # loop over the few distinct k, vectorised over the leaves
        sel = np.flatnonzero(ks == k)
        k = int(k)
        s = np.arange(k + 1) / k
        b = bounds[sel]
        uu = b[:, 0:1] + (b[:, 1:2] - b[:, 0:1]) * s[None, :]
        vv = b[:, 2:3] + (b[:, 3:4] - b[:, 2:3]) * s[None, :]
        pts = np.empty((sel.size, k + 1, k + 1, 2))
        pts[..., 0] = uu[:, :, None]
        pts[..., 1] = vv[:, None, :]
        pts[:, -1, :, 0] = b[:, 1:2]  # exact cell edges, so shared points merge
        pts[:, :, -1, 1] = b[:, 3:4]
        uv_parts.append(pts.reshape(-1, 2))
        a, c = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        base = (a * (k + 1) + c).ravel()
        local = np.column_stack([base, base + (k + 1), base + (k + 1) + 1, base + 1])
        cell_off = offset + np.arange(sel.size)[:, None, None] * (k + 1) ** 2
        quad_parts.append((cell_off + local[None, :, :]).reshape(-1, 4))
        leaf_parts.append(np.repeat(sel, k * k))
        offset += sel.size * (k + 1) ** 2
    return np.vstack(uv_parts), np.vstack(quad_parts), np.concatenate(leaf_parts)


def element_quality(xy: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """min over corners of cross(next - here, prev - here) / (|.| |.|) of the straight-sided elements."""
    m = cells.shape[1]
    p = xy[cells]  # (M, m, 2)
    e_next = np.roll(p, -1, axis=1) - p
    e_prev = np.roll(p, 1, axis=1) - p
    cross = e_next[..., 0] * e_prev[..., 1] - e_next[..., 1] * e_prev[..., 0]
    norm = np.linalg.norm(e_next, axis=2) * np.linalg.norm(e_prev, axis=2)
    q = np.zeros_like(cross)
    np.divide(cross, norm, out=q, where=norm > 0)
    q = q.min(axis=1)
    return q * (2.0 / np.sqrt(3.0)) if m == 3 else q


#: The derivative orders a mesh's fields need: the map and its first derivatives.
FIELD_ORDERS = ((0, 0), (1, 0), (0, 1))


def field_points(uv: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Where :func:`map_fields` evaluates a map: the points ``uv`` (n, 2), then the centroids of the elements
    ``cells`` (m, k) (vertex indices into ``uv``)."""
    return np.vstack([uv, uv[cells].mean(axis=1)])


def map_fields(spline: Any, uv: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, ...]:
    """The fields a mesh of the map carries: (image points s(uv), det J and the scaled Jacobian
    det J / (|s_u| |s_v|) at the points, per element the minimum scaled Jacobian over its vertices and
    centroid), from one evaluation of the map and its first derivatives at the points and the element
    centroids (:func:`field_points`). ``cells``: (m, k) vertex indices of the elements into ``uv``."""
    return fields_of(*spline.derivatives(field_points(uv, cells), FIELD_ORDERS), uv.shape[0], cells)


def fields_of(s: np.ndarray, su: np.ndarray, sv: np.ndarray, n: int, cells: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`map_fields` from the map's values ``s`` and first derivatives ``su``, ``sv`` (..., N, 2) at the
    :func:`field_points` of ``n`` points and the elements ``cells``; leading axes (several maps at the same
    points) are kept."""
    det = su[..., 0] * sv[..., 1] - su[..., 1] * sv[..., 0]
    norm = np.linalg.norm(su, axis=-1) * np.linalg.norm(sv, axis=-1)
    sj = np.zeros_like(det)
    np.divide(det, norm, out=sj, where=norm > 0)
    return s[..., :n, :], det[..., :n], sj[..., :n], np.minimum(sj[..., :n][..., cells].min(axis=-1), sj[..., n:])


def _hanging_nodes(uv: np.ndarray, quads: np.ndarray) -> bool:
    """True when some mesh vertex lies strictly inside an edge of some quad (axis-parallel edges in uv)."""
    from scipy.spatial import cKDTree

    e0 = uv[quads]
    a, b = e0, np.roll(e0, -1, axis=1)
    mid = ((a + b) / 2).reshape(-1, 2)
    half = (np.abs(b - a).max(axis=2) / 2).ravel()
    tree = cKDTree(uv)
    # any vertex within the open edge: query the ball around each midpoint, excluding the end points
    hits = tree.query_ball_point(mid, half * (1 - ROUNDOFF_RTOL), p=np.inf, return_length=True)
    return bool(np.any(hits > 0))


def mesh(spline: Any, kind: str = "quad", per_cell: int = 4, target_edge: float | None = None,
         frame: Any = None, refine_inverted: bool = True) -> Mesh:
    """Mesh a planar THB map (see the module docstring).

    Args:
        spline: a planar :class:`thbcad.THBSpline` (d = 2).
        kind: "quad" (k x k per leaf, hanging nodes between leaves of different size) or "triangle"
            (conforming Delaunay triangulation of the same points).
        per_cell: k, sub-elements per leaf cell and direction.
        target_edge: if given, k per leaf from this image edge length (overrides ``per_cell``).
        frame: placement in 3-D (None: z = 0; a PlaneFrame, an affine callable or (origin, x_dir, y_dir)).
        refine_inverted: where a straight-sided element comes out inverted (element quality <= 0) although
            the map's scaled Jacobian is positive at its vertices and centroid, double k of its leaf and mesh
            again: at most MAX_REFINE_ROUNDS times, k <= MAX_K, and while the mesh stays within
            MAX_REFINE_GROWTH times its elements. On a regular map the straight elements converge to the
            map's own Jacobian; at a fold of the map no k helps, and those elements are left as they are.
    """
    if kind not in ("quad", "triangle"):
        raise ThbcadError(f"mesh kind must be 'quad' or 'triangle'; got {kind!r}")
    if int(per_cell) < 1:
        raise ThbcadError(f"per_cell must be at least 1; got {per_cell}")
    if spline.dim != 2:
        raise ThbcadError("mesh needs a planar map (2 coordinates)")
    space = spline.space
    bounds = space.cell_bounds(space.leaf_cells())
    ks = _cells_per_leaf(spline, bounds, per_cell, target_edge)
    budget = MAX_REFINE_GROWTH * int((ks.astype(np.int64) ** 2).sum())  # elements per leaf ~ k^2
    for round_ in range(MAX_REFINE_ROUNDS + 1):
        uv, cells, cell_leaf = _elements(space, bounds, ks, kind)
        xy, det, sj, min_sj = map_fields(spline, uv, cells)
        quality = element_quality(xy, cells)
        # straight elements inverted where the map is not: a finer k helps there, never at a fold of the map
        leaves = np.unique(cell_leaf[(quality <= 0) & (min_sj > 0)])
        leaves = leaves[ks[leaves] < MAX_K]
        grown = ks.copy()
        grown[leaves] = np.minimum(2 * ks[leaves], MAX_K)
        if (not refine_inverted or leaves.size == 0 or round_ == MAX_REFINE_ROUNDS
                or int((grown.astype(np.int64) ** 2).sum()) > budget):
            break
        ks = grown
    conforming = kind == "triangle" or not _hanging_nodes(uv, cells)
    from ..geometry.frame import make_frame

    points = make_frame(frame)(xy)
    return Mesh(
        points=points,
        uv=uv,
        cells=np.ascontiguousarray(cells, dtype=np.int64),
        kind=kind,
        point_data={"det_J": det, "scaled_jacobian": sj, "uv": uv.copy()},
        cell_data={"min_scaled_jacobian": min_sj, "element_quality": quality, "leaf": cell_leaf.astype(float)},
        conforming=conforming,
    )


def _elements(space: Any, bounds: np.ndarray, ks: np.ndarray, kind: str):
    """(uv of the merged sample points, elements, leaf of every element) for k = ``ks`` per leaf."""
    uv_all, quads, leaf = _leaf_grids(bounds, ks)
    # merge points shared by neighbouring leaves (exact dyadic/rational coordinates up to round-off)
    key = np.round(uv_all * 2.0**40).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    uv = uv_all[first]
    quads = inverse.ravel()[quads]
    if kind == "quad":
        return uv, quads, leaf
    from scipy.spatial import Delaunay

    tri = Delaunay(uv).simplices
    p = uv[tri]
    area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0])
    keep = np.abs(area2) > ULP_RTOL * np.abs(area2).max()
    tri, area2 = tri[keep], area2[keep]
    tri[area2 < 0] = tri[area2 < 0][:, [0, 2, 1]]
    return uv, tri, space.locate(uv[tri].mean(axis=1))
