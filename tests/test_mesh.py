"""Quad and triangle meshes of THB maps with quality fields, and their files (thbcad.export.mesh)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from thbcad import THBSpace, THBSpline, ThbcadError
from thbcad.export.mesh import mesh


HAS_MESHIO = importlib.util.find_spec("meshio") is not None
HAS_H5PY = importlib.util.find_spec("h5py") is not None
needs_meshio = pytest.mark.skipif(not HAS_MESHIO, reason="meshio not installed (pip install meshio)")


def _warped(space):
    """A regular non-affine map: the identity plus a small smooth bump, fitted in the space."""
    ident = THBSpline.fit_identity(space)
    c = ident.coefficients.copy()
    c[:, 0] += 0.05 * np.sin(np.pi * c[:, 1])
    c[:, 1] *= 2.0
    return THBSpline(space, c)


def _edges(tris):
    e = np.sort(np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)


def test_quad_counts_single_level():
    spline = _warped(THBSpace(degree=(2, 2), elements=(2, 3)))
    m = mesh(spline, "quad", per_cell=3)
    assert m.num_points == 7 * 10 and m.num_cells == 6 * 9
    assert m.conforming  # one level, one k: no hanging nodes
    assert m.cells.shape == (54, 4)
    # counter-clockwise in uv and in the image (the map is orientation preserving)
    assert np.all(m.cell_data["element_quality"] > 0)


def test_quad_hanging_nodes_stated(puzzle):
    m = mesh(puzzle, "quad", per_cell=2)
    assert m.num_cells == 4 * puzzle.space.num_leaf_cells
    assert not m.conforming  # leaves of levels 0..3 meet
    assert np.array_equal(np.bincount(m.cell_data["leaf"].astype(int)), np.full(puzzle.space.num_leaf_cells, 4))


@pytest.mark.parametrize("name", ["puzzle", "indiana"])
def test_triangles_conforming(name, request):
    spline = request.getfixturevalue(name)
    m = mesh(spline, "triangle", per_cell=2, refine_inverted=False)
    quad = mesh(spline, "quad", per_cell=2, refine_inverted=False)
    assert m.num_points == quad.num_points  # the same sample points
    edges, counts = _edges(m.cells)
    assert counts.max() == 2  # no edge in three triangles
    # boundary edges (used once) lie on the boundary of the parameter square: no cracks inside
    uv = m.uv[edges[counts == 1]]
    on_side = np.any((np.abs(uv - 0.0) < 1e-14) | (np.abs(uv - 1.0) < 1e-14), axis=1)
    same_side = np.any(on_side & (np.abs(uv[:, 0] - uv[:, 1]) < 1e-14), axis=1)
    assert np.all(same_side)
    # Euler characteristic of a disk and total parameter area 1
    assert m.num_points - edges.shape[0] + m.num_cells == 1
    p = m.uv[m.cells]
    area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                  - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    assert np.all(area > 0) and area.sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind", ["quad", "triangle"])
def test_inverted_elements_of_a_regular_map_refined_away(indiana, kind):
    """Indiana's map is certified regular, but 2 x 2 straight elements per leaf invert where it bends sharply
    (measured: 4 quads, 2 triangles); their leaves get a finer k until none is inverted, the others keep k = 2."""
    coarse = mesh(indiana, kind, per_cell=2, refine_inverted=False)
    fine = mesh(indiana, kind, per_cell=2)
    bad_leaves = np.unique(coarse.cell_data["leaf"][coarse.cell_data["element_quality"] <= 0]).astype(int)
    assert bad_leaves.size > 0 and np.all(fine.cell_data["element_quality"] > 0)
    per_leaf = np.bincount(fine.cell_data["leaf"].astype(int), minlength=indiana.space.num_leaf_cells)
    if kind == "quad":
        assert np.all(per_leaf[bad_leaves] >= 16)  # k doubled at least once: 4 x 4 or more quads
        assert np.count_nonzero(per_leaf != 4) < 0.1 * per_leaf.size


def test_folded_map_keeps_its_inverted_elements():
    """No k straightens a fold: elements where the map itself folds are not refined, the mesh grows by at most
    MAX_REFINE_GROWTH, and the inverted elements are still there to be seen."""
    from thbcad.export.mesh import MAX_REFINE_GROWTH

    space = THBSpace(degree=(2, 2), elements=(3, 3))
    c = THBSpline.fit_identity(space).coefficients.copy()
    centre = np.argmin(np.linalg.norm(c - 0.5, axis=1))
    c[centre] = [1.4, 1.4]  # pulls an interior control point over the corner: a fold
    folded = THBSpline(space, c)
    coarse = mesh(folded, "quad", per_cell=2, refine_inverted=False)
    fine = mesh(folded, "quad", per_cell=2)
    assert np.any(coarse.cell_data["min_scaled_jacobian"] <= 0)  # the map folds
    assert np.any(fine.cell_data["element_quality"] <= 0)
    assert coarse.num_cells <= fine.num_cells <= MAX_REFINE_GROWTH * coarse.num_cells


def test_fields(puzzle):
    frame = (np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.6, 0.8]), np.array([1.0, 0.0, 0.0]))
    m = mesh(puzzle, "triangle", per_cell=3, frame=frame)
    assert np.allclose(m.point_data["det_J"], puzzle.det_jacobian(m.uv), rtol=1e-12, atol=1e-14)
    xy = puzzle.evaluate(m.uv)
    assert np.allclose(m.points, frame[0] + xy[:, :1] * frame[1] + xy[:, 1:] * frame[2], atol=1e-12)
    sj = m.point_data["scaled_jacobian"]
    assert np.all(sj <= 1.0 + 1e-12) and np.all(sj >= -1.0 - 1e-12)
    # the regular puzzle map: every sample positive; cell minimum never above its vertices' values
    assert sj.min() > 0
    assert np.all(m.cell_data["min_scaled_jacobian"] <= sj[m.cells].min(axis=1) + 1e-15)
    # element quality is 1 at best (squares, equilateral triangles)
    assert m.cell_data["element_quality"].max() <= 1.0 + 1e-12


def test_target_edge(puzzle):
    c = puzzle.coefficients
    size = float(np.ptp(c, axis=0).max())
    target = size / 100
    coarse = mesh(puzzle, "quad", target_edge=2 * target)
    fine = mesh(puzzle, "quad", target_edge=target)
    assert fine.num_points > 2 * coarse.num_points  # halving the edge length: about 4 times the points
    xy = fine.points[:, :2]
    c = fine.cells
    lengths = np.linalg.norm(xy[np.roll(c, -1, axis=1)] - xy[c], axis=2)
    assert np.median(lengths) <= target and lengths.max() <= 2 * target
    with pytest.raises(ThbcadError):
        mesh(puzzle, target_edge=-1.0)


@needs_meshio
@pytest.mark.parametrize("kind", ["quad", "triangle"])
@pytest.mark.parametrize("ext", ["vtu", "vtk", "msh"])
def test_meshio_files(puzzle, tmp_path, kind, ext):
    import meshio

    m = mesh(puzzle, kind, per_cell=2)
    path = tmp_path / f"out.{ext}"
    m.write(path)
    assert not list(tmp_path.glob(".tmp-*"))
    back = meshio.read(path)
    assert back.points.shape == m.points.shape
    assert back.cells[0].type == kind and np.array_equal(back.cells[0].data, m.cells)
    # the file's points are the map at the file's uv (z = 0: the map is planar), to round-off
    scale = np.abs(puzzle.coefficients).max()
    assert np.allclose(back.points[:, :2], puzzle.evaluate(back.point_data["uv"][:, :2]), rtol=0, atol=1e-12 * scale)
    assert np.array_equal(back.points, m.points) and not back.points[:, 2].any()
    for name in ("det_J", "scaled_jacobian"):
        assert np.allclose(back.point_data[name].ravel(), m.point_data[name], rtol=1e-10, atol=1e-14)
    assert np.allclose(back.point_data["uv"][:, :2], m.uv, atol=1e-14)
    assert np.allclose(back.cell_data["min_scaled_jacobian"][0].ravel(), m.cell_data["min_scaled_jacobian"],
                       rtol=1e-10)


@needs_meshio
def test_xdmf(puzzle, tmp_path):
    m = mesh(puzzle, "quad", per_cell=1)
    path = tmp_path / "out.xdmf"
    if not HAS_H5PY:
        with pytest.raises(ThbcadError, match="h5py"):
            m.write(path)
        assert not path.exists() and not list(tmp_path.glob(".tmp-*"))
        pytest.skip("h5py not installed: meshio's XDMF writer needs it (the error message was checked)")
    import meshio

    m.write(path)
    back = meshio.read(path)
    assert np.allclose(back.point_data["det_J"], m.point_data["det_J"])


def test_trimesh_files(puzzle, tmp_path):
    trimesh = pytest.importorskip("trimesh")
    m = mesh(puzzle, "quad", per_cell=2)
    tm = m.to_trimesh()
    assert tm.faces.shape[0] == 2 * m.num_cells and tm.vertices.shape[0] == m.num_points
    assert np.allclose(tm.vertex_attributes["det_J"], m.point_data["det_J"])
    m.write(tmp_path / "out.ply")
    back = trimesh.load(tmp_path / "out.ply", process=False)
    raw = back.metadata["_ply_raw"]["vertex"]["data"]
    assert np.allclose(raw["det_J"], m.point_data["det_J"], rtol=1e-6)
    assert np.allclose(raw["u"], m.uv[:, 0], atol=1e-7) and np.allclose(raw["v"], m.uv[:, 1], atol=1e-7)
    # PLY, OBJ and GLB store the vertices in single precision or 8 digits: the same vertices and triangles
    scale = np.abs(puzzle.coefficients).max()
    uv = np.column_stack([raw["u"], raw["v"]]).astype(float)
    assert np.abs(back.vertices[:, :2] - puzzle.evaluate(uv)).max() <= 1e-6 * scale  # the map at the file's uv
    m.write(tmp_path / "out.obj")
    m.write(tmp_path / "out.glb")
    scene = trimesh.load(tmp_path / "out.glb")
    assert len(scene.geometry) == 1
    for what, loaded in (("ply", back), ("obj", trimesh.load(tmp_path / "out.obj", process=False)),
                         ("glb", next(iter(scene.geometry.values())))):
        assert loaded.vertices.shape == m.points.shape, what
        assert np.abs(loaded.vertices - m.points).max() <= 1e-6 * scale, what
        assert np.array_equal(loaded.faces, m.triangles()), what
    with pytest.raises(ThbcadError, match="unknown mesh format"):
        m.write(tmp_path / "out.xyz")
    assert not (tmp_path / "out.xyz").exists()
