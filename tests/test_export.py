"""Exact B-spline patch export of THB maps, single-patch fit, boundary curves, OCC surfaces, STEP round trip, and
OCC's Coons patch (thbcad.export.patches, thbcad.cad.surfaces)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from thbcad import THBSpace, THBSpline, ThbcadError
from thbcad.cad import surfaces
from thbcad.export import patches as export_patches
from thbcad.geometry.frame import make_frame
from thbcad.geometry.square import edge_points


HAS_OCP = importlib.util.find_spec("build123d") is not None
needs_ocp = pytest.mark.skipif(not HAS_OCP, reason="build123d/OCP not installed (pip install thbcad[cad])")


def _scale(spline):
    return float(np.abs(spline.coefficients).max())


@pytest.fixture(scope="module")
def synthetic():
    """Random coefficients on a 3-level space with non-uniform knots, a double knot and degrees (2, 3)."""
    ku = np.array([0, 0, 0, 0.2, 0.5, 0.5, 0.7, 1, 1, 1])
    kv = np.array([0, 0, 0, 0, 0.3, 0.6, 1, 1, 1, 1])
    space = THBSpace(degree=(2, 3), knots=(ku, kv))
    space = space.refine([(0, 1, 1), (0, 2, 1), (0, 0, 2)])
    space = space.refine([(1, 2, 2), (1, 3, 3)])
    coef = np.random.default_rng(3).normal(size=(space.num_functions, 2))
    return THBSpline(space, coef)


def _locate_patch(patches, uv):
    """Index of the patch containing each point (half-open rectangles, closed at 1); -1 if none."""
    out = np.full(uv.shape[0], -1)
    count = np.zeros(uv.shape[0], dtype=int)
    for k, p in enumerate(patches):
        (u0, u1), (v0, v1) = p.u_range, p.v_range
        inside = ((uv[:, 0] >= u0) & ((uv[:, 0] < u1) | (u1 == 1.0))
                  & (uv[:, 1] >= v0) & ((uv[:, 1] < v1) | (v1 == 1.0)))
        out[inside] = k
        count += inside
    assert np.all(count == 1), "patches must partition [0, 1]^2"
    return out


@pytest.mark.parametrize("name", ["synthetic", "puzzle", pytest.param("indiana", marks=pytest.mark.slow)])
@pytest.mark.parametrize("grid_level", [0, 1])
def test_patches_reproduce_map(name, grid_level, request):
    spline = request.getfixturevalue(name)
    patches = export_patches.to_bspline_patches(spline, grid_level=grid_level)
    area = sum((p.u_range[1] - p.u_range[0]) * (p.v_range[1] - p.v_range[0]) for p in patches)
    assert area == pytest.approx(1.0, abs=1e-14)
    uv = np.random.default_rng(11).uniform(size=(4000, 2))
    which = _locate_patch(patches, uv)
    got = np.empty((uv.shape[0], 2))
    for k, p in enumerate(patches):
        sel = which == k
        got[sel] = p.evaluate(uv[sel])
        # every patch uses the level-l knots of its own rectangle: its knot count is fixed by the level
        ku = spline.space.level_knots(p.level)[0]
        inner = ku[(ku > p.u_range[0]) & (ku < p.u_range[1])]
        assert p.shape[0] == inner.size + spline.space.degree[0] + 1
    err = np.abs(got - spline.evaluate(uv)).max() / _scale(spline)
    assert err <= 1e-12
    # derivatives too (the patches are the same polynomials, not only the same values)
    for k, p in enumerate(patches[:3]):
        sel = which == k
        if sel.any():
            d = p.derivatives(uv[sel], ((1, 0), (0, 1)))
            ref = spline.jacobian(uv[sel])
            assert np.abs(d[0] - ref[:, :, 0]).max() <= 1e-9 * _scale(spline)
            assert np.abs(d[1] - ref[:, :, 1]).max() <= 1e-9 * _scale(spline)


def test_patch_levels_are_finest_inside(puzzle):
    """Each patch's level is the finest representation level of the leaves inside its rectangle."""
    space = puzzle.space
    patches = export_patches.to_bspline_patches(puzzle)
    b = space.cell_bounds(space.leaf_cells())
    rep = space.hierarchy.leaves[3]
    mid_u, mid_v = (b[:, 0] + b[:, 1]) / 2, (b[:, 2] + b[:, 3]) / 2
    for p in patches:
        inside = ((mid_u > p.u_range[0]) & (mid_u < p.u_range[1]) & (mid_v > p.v_range[0]) & (mid_v < p.v_range[1]))
        assert p.level == rep[inside].max()
    # the puzzle piece: level 3 along the boundary, level 0 in the middle -> 5 rectangles on the 4 x 4 grid
    assert len(patches) == 5
    assert sorted(p.level for p in patches) == [0, 3, 3, 3, 3]


def test_merge_rectangles_counts():
    labels = np.array([[0, 0, 1, 1],
                       [0, 0, 1, 1],
                       [2, 2, 2, 2],
                       [0, 1, 0, 1]])
    rects = export_patches.merge_rectangles(labels)
    cover = np.full(labels.shape, -1)
    for i0, i1, j0, j1, lab in rects:
        assert np.all(cover[i0:i1, j0:j1] == -1)
        assert np.all(labels[i0:i1, j0:j1] == lab)
        cover[i0:i1, j0:j1] = lab
    assert np.array_equal(cover, labels)
    # rows i = 0, 1 give two 2 x 2 blocks, row i = 2 one 1 x 4 block, row i = 3 four single cells
    assert len(rects) == 7
    assert len(export_patches.merge_rectangles(np.zeros((5, 3), dtype=int))) == 1


def test_boundary_curves_exact(synthetic, puzzle):
    for spline in (synthetic, puzzle):
        curves = export_patches.boundary_curves(spline)
        t = np.random.default_rng(2).uniform(size=300)
        for c in curves:
            uv = edge_points(c.side, t)
            assert np.abs(c.evaluate(t) - spline.evaluate(uv)).max() <= 1e-12 * _scale(spline)
        # the bilinear Coons patch of the curves interpolates them
        for side in range(4):
            uv = edge_points(side, t)
            ref = export_patches.coons_patch_numpy(curves, uv)
            assert np.abs(ref - spline.evaluate(uv)).max() <= 1e-12 * _scale(spline)


@pytest.mark.slow
def test_single_patch_fit(puzzle):
    coarse = export_patches.fit_single_patch(puzzle, tol=1e-2)
    assert coarse.relative <= 1e-2 and not coarse.exact
    assert coarse.level < puzzle.space.num_levels - 1
    # the reported deviation is a maximum over a dense grid: random points do not exceed it by much
    uv = np.random.default_rng(5).uniform(size=(3000, 2))
    indep = np.linalg.norm(coarse.patch.evaluate(uv) - puzzle.evaluate(uv), axis=1).max()
    assert indep <= 1.2 * max(coarse.deviation, coarse.boundary_deviation)
    assert indep >= 0.2 * coarse.deviation  # and it is not a gross overestimate either
    exact = export_patches.fit_single_patch(puzzle, tol=1e-13)
    assert exact.exact and exact.relative <= 1e-12
    assert np.abs(exact.patch.evaluate(uv) - puzzle.evaluate(uv)).max() <= 1e-12 * _scale(puzzle)
    # the finest level of a 4 x 4 cubic space at level 3: 32 + 3 control points per direction
    assert exact.patch.shape == (35, 35)


def test_frame_must_be_affine():
    with pytest.raises(ThbcadError, match="affine"):
        make_frame(lambda xy: np.column_stack([xy[:, 0] ** 2, xy[:, 1], 0 * xy[:, 0]]))
    f = make_frame(([1.0, 2.0, 3.0], [0.0, 0.6, 0.8], [1.0, 0.0, 0.0]))
    assert np.allclose(f(np.array([[2.0, 1.0]])), [[2.0, 3.2, 4.6]])


FRAME = (np.array([10.0, -4.0, 3.0]), np.array([0.0, 0.6, 0.8]), np.array([1.0, 0.0, 0.0]))


def _frame_3d(xy):
    o, x, y = FRAME
    return o + xy[:, :1] * x + xy[:, 1:2] * y


@needs_ocp
@pytest.mark.parametrize("name", ["puzzle", pytest.param("indiana", marks=pytest.mark.slow)])
def test_step_round_trip(name, request, tmp_path):
    from build123d import import_step
    from OCP.BRep import BRep_Tool

    spline = request.getfixturevalue(name)
    patches = export_patches.to_bspline_patches(spline)
    path = tmp_path / f"{name}.step"
    surfaces.to_step(spline, path, frame=FRAME)
    assert path.exists() and not list(tmp_path.glob(".tmp-*"))
    shape = import_step(str(path))
    faces = shape.faces()
    assert len(faces) == len(patches)
    ranges = sorted((p.u_range, p.v_range) for p in patches)
    seen = []
    rng = np.random.default_rng(8)
    scale = _scale(spline) + np.abs(FRAME[0]).max()
    worst = 0.0
    for f in faces:
        surf = BRep_Tool.Surface_s(f.wrapped)
        back = surfaces.surface_to_patch(surf)  # poles and knots read back through OCC
        seen.append((back.u_range, back.v_range))
        uv = np.column_stack([rng.uniform(*back.u_range, 200), rng.uniform(*back.v_range, 200)])
        ref = _frame_3d(spline.evaluate(uv))
        occ = np.array([[(pt := surf.Value(float(u), float(v))).X(), pt.Y(), pt.Z()] for u, v in uv[:50]])
        worst = max(worst, np.abs(back.evaluate(uv) - ref).max(), np.abs(occ - ref[:50]).max())
    assert sorted(seen) == ranges  # the surfaces keep the THB parameters
    assert worst <= 1e-9 * scale


@needs_ocp
def test_shell_is_sewn(puzzle):
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer

    shell = surfaces.to_shell(puzzle)
    assert len(shell.faces()) == 5
    assert BRepCheck_Analyzer(shell.wrapped).IsValid()
    # the free boundary of the sewn shell is one closed wire: the outline of the face
    fb = ShapeAnalysis_FreeBounds(shell.wrapped)
    closed = fb.GetClosedWires()
    exp = TopExp_Explorer(closed, TopAbs_EDGE)
    n_free = 0
    while exp.More():
        n_free += 1
        exp.Next()
    wires = TopExp_Explorer(closed, TopAbs_WIRE)
    n_wires = 0
    while wires.More():
        n_wires += 1
        wires.Next()
    assert n_wires == 1 and n_free >= 4


@needs_ocp
def test_single_patch_step(puzzle, tmp_path):
    from build123d import import_step
    from OCP.BRep import BRep_Tool

    path = tmp_path / "single.step"
    surfaces.to_step(puzzle, path, single_patch=True, tol=1e-2)
    faces = import_step(str(path)).faces()
    assert len(faces) == 1
    back = surfaces.surface_to_patch(BRep_Tool.Surface_s(faces[0].wrapped))
    fit = export_patches.fit_single_patch(puzzle, tol=1e-2)
    assert back.shape == fit.patch.shape
    uv = np.random.default_rng(4).uniform(size=(500, 2))
    assert np.abs(back.evaluate(uv)[:, :2] - fit.patch.evaluate(uv)).max() <= 1e-12 * _scale(puzzle)


@needs_ocp
def test_coons_patch_quality(puzzle, synthetic):
    q = surfaces.coons_patch_quality(puzzle)
    # OCC's Coons patch interpolates the exact boundary curves
    assert q["coons_boundary_deviation"] <= 1e-9
    # the puzzle piece: the THB map is regular, the Coons patch of the same boundary folds (measured:
    # min scaled Jacobian about -1.0, 22 % of samples with det J <= 0)
    assert q["thb_min_scaled_jacobian"] > 0.5 and q["thb_nonpositive_fraction"] == 0.0
    assert q["coons_min_scaled_jacobian"] < 0.0 and q["coons_nonpositive_fraction"] > 0.05
    # the THB side of the report agrees with an independent evaluation on the same grid
    t = np.linspace(0, 1, 101)
    uv = np.column_stack([np.repeat(t, 101), np.tile(t, 101)])
    assert q["thb_min_det_j"] == pytest.approx(puzzle.det_jacobian(uv).min(), rel=1e-12)
    J = puzzle.jacobian(uv)
    sj = np.linalg.det(J) / (np.linalg.norm(J[:, :, 0], axis=1) * np.linalg.norm(J[:, :, 1], axis=1))
    assert q["thb_mean_scaled_jacobian"] == pytest.approx(np.sign(sj.mean()) * sj.mean(), rel=1e-12)
    assert q["coons_min_scaled_jacobian"] < q["coons_mean_scaled_jacobian"] < q["thb_mean_scaled_jacobian"]
