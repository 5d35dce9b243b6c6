"""The THB-spline core: exact counts, basis properties on random hierarchies, an independent dense reference."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from thbcad import SpaceError, THBSpace, THBSpline, load, read_gismo, write_gismo
from thbcad.splines.bspline import KnotLevels

from fixtures_path import gismo_file


def refine_boundary(space: THBSpace) -> THBSpace:
    """Refine every finest-level cell touching the boundary of [0, 1]^2 (the paper's Table 1 experiment)."""
    return space.refine(space.finest_boundary_cells())


def test_table1_dimensions():
    space = THBSpace(degree=(3, 3), elements=(4, 4))
    dims, per_level, tensor = [], [], []
    for level in range(4):
        dims.append(space.num_functions)
        per_level.append(space.functions_per_level)
        nu, nv = space.tensor_shape(level)
        tensor.append(nu * nv)
        space = refine_boundary(space)
    assert dims == [49, 97, 193, 385]
    assert tensor == [49, 121, 361, 1225]
    assert per_level == [[49], [25, 72], [25, 32, 136], [25, 32, 64, 264]]


def test_gismo_simple_counts():
    space = read_gismo(gismo_file("thbbasis/simple.xml"))
    assert space.functions_per_level == [36, 3, 16]


def random_space(draw, max_levels=3):
    p = draw(st.integers(1, 3))
    q = draw(st.integers(1, 3))
    nu = draw(st.integers(1, 3))
    nv = draw(st.integers(1, 3))
    space = THBSpace(degree=(p, q), elements=(nu, nv))
    for _ in range(draw(st.integers(0, max_levels))):
        cells = space.leaf_cells()
        mask = draw(st.lists(st.booleans(), min_size=len(cells), max_size=len(cells)))
        chosen = cells[np.array(mask, dtype=bool)]
        if len(chosen):
            space = space.refine(chosen)
    return space


spaces = st.composite(random_space)


def sample_points(space: THBSpace, per_cell: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    b = space.cell_bounds(space.leaf_cells())
    r = rng.random((b.shape[0], per_cell, 2))
    u = b[:, [0]] + (b[:, [1]] - b[:, [0]]) * r[..., 0]
    v = b[:, [2]] + (b[:, [3]] - b[:, [2]]) * r[..., 1]
    return np.column_stack([u.ravel(), v.ravel()])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spaces())
def test_partition_of_unity_nonnegativity_independence(space):
    p, q = space.degree
    uv = sample_points(space, per_cell=(p + 1) * (q + 1) + 2)
    B = space.evaluate(uv)
    assert B.shape == (uv.shape[0], space.num_functions)
    np.testing.assert_allclose(np.asarray(B.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert B.min() >= -1e-14
    assert np.linalg.matrix_rank(B.toarray()) == space.num_functions
    # derivatives of a partition of unity sum to zero
    for du, dv in ((1, 0), (0, 1)):
        np.testing.assert_allclose(np.asarray(space.evaluate(uv, du, dv).sum(axis=1)).ravel(), 0.0, atol=1e-8)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spaces(max_levels=2), st.data())
def test_nestedness(space, data):
    rng = np.random.default_rng(1)
    spline = THBSpline(space, rng.normal(size=(space.num_functions, 2)))
    cells = space.leaf_cells()
    mask = data.draw(st.lists(st.booleans(), min_size=len(cells), max_size=len(cells)))
    chosen = cells[np.array(mask, dtype=bool)]
    finer = spline.refined(chosen) if len(chosen) else spline
    assert finer.space.num_functions >= space.num_functions
    uv = sample_points(finer.space, per_cell=3, seed=2)
    np.testing.assert_allclose(finer.evaluate(uv), spline.evaluate(uv), atol=1e-10)


def dense_reference(space: THBSpace, uv: np.ndarray) -> np.ndarray:
    """THB basis by the textbook definition with dense tensor matrices (an independent implementation).

    Omega^l is taken as the union of finer leaf cells; truncation is applied with full two-scale matrices.
    """
    h = space.hierarchy
    p, q = space.degree
    L = space.num_levels
    g, li, lj, rep = h.leaves
    masks = []  # masks[l][i, j]: level-l cell lies in Omega^l
    for level in range(L):
        nu, nv = space.level_shape(level)
        m = np.zeros((nu, nv), dtype=bool)
        for lev, i, j, r in zip(g, li, lj, rep):
            if r >= level:  # the leaf lies in Omega^level; mark the level-l cells it covers
                if lev >= level:
                    s = lev - level
                    m[i >> s, j >> s] = True
        # keep only cells entirely inside: every leaf under it must have rep >= level
        full = np.zeros_like(m)
        for i, j in zip(*np.nonzero(m)):
            b = space.cell_bounds(np.array([[level, i, j]]))[0]
            pts = np.array([[b[0] + (b[1] - b[0]) * x, b[2] + (b[3] - b[2]) * y] for x in (0.13, 0.5, 0.87)
                            for y in (0.11, 0.5, 0.89)])
            full[i, j] = np.all(h.point_levels(pts) >= level)
        masks.append(full)

    def support_inside(level, mask):
        ku, kv = KnotLevels(space.knots[0], p), KnotLevels(space.knots[1], q)
        fu, lu = ku.function_cells(level)
        fv, lv = kv.function_cells(level)
        nfu, nfv = len(fu), len(fv)
        out = np.zeros((nfu, nfv), dtype=bool)
        if mask is None:
            return out
        for a in range(nfu):
            for b in range(nfv):
                out[a, b] = mask[fu[a]:lu[a] + 1, fv[b]:lv[b] + 1].all()
        return out

    funcs = []
    for level in range(L):
        inside = support_inside(level, masks[level])
        deeper = support_inside(level, masks[level + 1] if level + 1 < L else None) if level + 1 < L else \
            np.zeros_like(inside)
        if level + 1 < L:
            nu, nv = masks[level].shape
            refined = np.zeros((nu, nv), dtype=bool)
            for i in range(nu):
                for j in range(nv):
                    refined[i, j] = masks[level + 1][2 * i:2 * i + 2, 2 * j:2 * j + 2].all()
            deeper = support_inside(level, refined)
        act = inside & ~deeper
        for b in range(act.shape[1]):  # G+Smo order: u fastest
            for a in range(act.shape[0]):
                if act[a, b]:
                    funcs.append((level, a, b))
    ku, kv = KnotLevels(space.knots[0], p), KnotLevels(space.knots[1], q)
    values = np.zeros((uv.shape[0], len(funcs)))
    for n, (level, a, b) in enumerate(funcs):
        c = np.zeros((ku.num_functions(level), kv.num_functions(level)))
        c[a, b] = 1.0
        for m in range(level + 1, L):
            c = ku.subdivision(m - 1).toarray() @ c @ kv.subdivision(m - 1).toarray().T
            c[support_inside(m, masks[m])] = 0.0
        M = L - 1
        Bu = BSpline.design_matrix(uv[:, 0], ku.knots(M), p).toarray()
        Bv = BSpline.design_matrix(uv[:, 1], kv.knots(M), q).toarray()
        values[:, n] = np.einsum("na,ab,nb->n", Bu, c, Bv)
    return values


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spaces(max_levels=3))
def test_against_dense_reference(space):
    uv = sample_points(space, per_cell=2, seed=3)
    uv = np.clip(uv, 0.0, 1.0 - 1e-12)  # scipy's design_matrix is half-open at 1
    ours = space.evaluate(uv).toarray()
    ref = dense_reference(space, uv)
    assert ours.shape == ref.shape
    np.testing.assert_allclose(ours, ref, atol=1e-12)


def test_blocks_and_per_block_cell_matrices_give_the_same_matrices(monkeypatch):
    """Evaluation runs on blocks of points, builds the cells' matrices per block when all of them are too
    big, and gives runs of points of one cell dense products of their own (crowded cells' points sorted by
    cell): with tiny limits (crowded cells from 2 points, runs of at most 3 points, so that runs split at
    block, cell and run bounds and uncrowded points follow; then dense products for every block, blocks of 7
    points, per-block matrices, and at last the padded product only) every order's matrix
    has the one-pass result's pattern and its values to rounding (the dense products sum in another order),
    and the values match the independent dense reference."""
    from thbcad.splines import evaluation

    space = refine_boundary(THBSpace((3, 2), (3, 4)))
    space = space.refine(space.finest_boundary_cells(sides=(0, 3)))
    uv = np.clip(sample_points(space, per_cell=3, seed=8), 0.0, 1.0 - 1e-12)
    uv = np.vstack([uv, np.random.default_rng(9).random((40, 2)) * 0.3])  # a few crowded cells near 0
    orders = ((0, 0), (1, 0), (0, 1), (2, 1), (1, 2))
    one_pass = space.basis(uv, orders)
    cell_of_point, cells = evaluation._cells_of(space, *space.hierarchy.point_cells(uv))
    assert np.bincount(cell_of_point).max() < evaluation.CROWDED_POINTS  # the defaults: no crowded cell here
    widest = evaluation._cell_widths(space, evaluation._extraction_rows(space, *cells)).max()
    three_points = 3 * 12 * widest  # multiply-adds of a run of three points
    for name, value in (("CROWDED_POINTS", 2), ("RUN_PRODUCTS", three_points), ("RUN_LENGTH", 1),
                        ("BLOCK_POINTS", 7), ("ENTRY_BUDGET", 2000), ("RUN_LENGTH", 10**9)):
        monkeypatch.setattr(evaluation, name, value)
        split = space.basis(uv, orders)
        for a, b in zip(one_pass, split):
            assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
            np.testing.assert_allclose(b.data, a.data, rtol=0, atol=1e-14 * np.abs(a.data).max())
            assert b.has_sorted_indices and not np.any(b.data == 0.0)  # exact zeros (and the padding) are not stored
        np.testing.assert_allclose(split[0].toarray(), dense_reference(space, uv), atol=1e-12)


def test_crowded_cells_keep_the_points_order():
    """200 points, most in one cell: the dense per-cell products on the points sorted by cell give the rows
    back in the points' order (against the points evaluated one by one, and against the dense reference)."""
    from thbcad.splines import evaluation

    space = refine_boundary(THBSpace((2, 3), (2, 2)))
    rng = np.random.default_rng(5)
    uv = np.vstack([rng.random((150, 2)) * 0.05 + 0.3, rng.random((50, 2))])[rng.permutation(200)]
    cells = evaluation._cells_of(space, *space.hierarchy.point_cells(uv))[0]
    assert np.bincount(cells).max() >= evaluation.CROWDED_POINTS > np.bincount(cells).min()
    orders = ((0, 0), (1, 0), (0, 1), (1, 1))
    together = space.basis(uv, orders)
    for k, row in enumerate(uv[::17]):
        alone = space.basis(row[None, :], orders)
        for a, b in zip(together, alone):  # the same functions, the same values up to rounding
            assert np.array_equal(a[17 * k].indices, b.indices)
            np.testing.assert_allclose(a[17 * k].toarray(), b.toarray(), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(together[0].toarray(), dense_reference(space, uv), atol=1e-12)


def test_level0_matches_tensor_product_and_derivatives():
    ku = np.array([0, 0, 0, 0, 0.2, 0.2, 0.5, 1, 1, 1, 1.0])
    kv = np.array([0, 0, 0, 0.3, 0.6, 1, 1, 1.0])
    space = THBSpace(degree=(3, 2), knots=(ku, kv))
    uv = np.random.default_rng(4).random((300, 2))
    uv[:4] = [[0, 0], [1, 1], [0.2, 0.6], [1, 0.3]]
    # a small space and one of more than 128 functions (the extraction is assembled in groups of 128)
    larger = THBSpace(degree=(3, 2), knots=(np.r_[0, 0, 0, np.linspace(0, 1, 15), 1, 1, 1],
                                            np.r_[0, 0, np.linspace(0, 1, 12), 1, 1]))
    for space in (space, larger):
        ku, kv = space.knots
        nu, nv = ku.size - 4, kv.size - 3
        for du, dv in ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)):
            Bu = np.stack([BSpline(ku, np.eye(nu)[i], 3)(uv[:, 0], nu=du) for i in range(nu)], 1)
            Bv = np.stack([BSpline(kv, np.eye(nv)[i], 2)(uv[:, 1], nu=dv) for i in range(nv)], 1)
            ref = np.einsum("na,nb->nba", Bu, Bv).reshape(len(uv), -1)  # u fastest
            np.testing.assert_allclose(space.evaluate(uv, du, dv).toarray(), ref, atol=1e-9)


def test_spline_derivatives_match_finite_differences():
    space = refine_boundary(refine_boundary(THBSpace((3, 3), (3, 3))))
    rng = np.random.default_rng(5)
    spline = THBSpline(space, rng.normal(size=(space.num_functions, 2)))
    uv = 0.05 + 0.9 * rng.random((50, 2))
    h = 1e-6
    J = spline.jacobian(uv)
    fd_u = (spline.evaluate(uv + [h, 0]) - spline.evaluate(uv - [h, 0])) / (2 * h)
    fd_v = (spline.evaluate(uv + [0, h]) - spline.evaluate(uv - [0, h])) / (2 * h)
    np.testing.assert_allclose(J[:, :, 0], fd_u, atol=1e-5)
    np.testing.assert_allclose(J[:, :, 1], fd_v, atol=1e-5)
    det = spline.det_jacobian(uv)
    np.testing.assert_allclose(det, J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0])


def test_points_on_edges_and_upper_end():
    space = refine_boundary(THBSpace((2, 2), (2, 2)))
    t = np.linspace(0, 1, 9)
    uv = np.array([(a, b) for a in t for b in t])
    B = space.evaluate(uv)
    np.testing.assert_allclose(np.asarray(B.sum(axis=1)).ravel(), 1.0, atol=1e-13)
    loc = space.locate(uv)
    bounds = space.cell_bounds(space.leaf_cells()[loc])
    assert np.all((bounds[:, 0] <= uv[:, 0]) & (uv[:, 0] <= bounds[:, 1]))
    assert np.all((bounds[:, 2] <= uv[:, 1]) & (uv[:, 1] <= bounds[:, 3]))


def test_leaf_cells_partition_the_square():
    space = refine_boundary(refine_boundary(THBSpace((3, 3), (4, 4))))
    b = space.cell_bounds(space.leaf_cells())
    assert np.isclose(np.sum((b[:, 1] - b[:, 0]) * (b[:, 3] - b[:, 2])), 1.0, rtol=0, atol=1e-14)
    assert len(space.leaf_cells()) == 16 - 12 + 12 * 4 - 28 + 28 * 4


def test_refinement_deep_is_sparse():
    space = THBSpace((3, 3), (4, 4))
    for _ in range(15):
        cells = space.leaf_cells()
        top = cells[:, 0].max()
        space = space.refine(cells[(cells[:, 0] == top) & (cells[:, 1] == 0) & (cells[:, 2] == 0)])
    assert space.num_levels == 16
    assert space.num_leaf_cells == 16 + 15 * 3  # each step splits one corner cell into four
    B = space.evaluate(np.array([[0.0, 0.0], [1e-6, 2e-6], [0.5, 0.5]]))
    np.testing.assert_allclose(np.asarray(B.sum(axis=1)).ravel(), 1.0, atol=1e-12)


def test_admissible_refinement_limits_levels_per_cell():
    space = THBSpace((2, 2), (4, 4))
    for _ in range(4):
        cells = space.leaf_cells()
        top = cells[:, 0].max()
        corner = cells[(cells[:, 0] == top) & (cells[:, 1] == 0) & (cells[:, 2] == 0)]
        space = space.refine_admissible(corner, m=2)
    uv = sample_points(space, per_cell=2, seed=6)
    B = space.evaluate(uv).tocsr()
    levels = space.function_levels()
    for row in range(B.shape[0]):
        cols = B.indices[B.indptr[row]:B.indptr[row + 1]][B.data[B.indptr[row]:B.indptr[row + 1]] > 1e-14]
        acting = np.unique(levels[cols])
        assert acting.max() - acting.min() + 1 <= 2
    # without grading, the same marks let more levels act on a cell
    plain = THBSpace((2, 2), (4, 4))
    for _ in range(4):
        cells = plain.leaf_cells()
        top = cells[:, 0].max()
        plain = plain.refine(cells[(cells[:, 0] == top) & (cells[:, 1] == 0) & (cells[:, 2] == 0)])
    Bp = plain.evaluate(np.array([[1e-4, 1e-4]]))
    assert np.unique(plain.function_levels()[Bp.indices[Bp.data > 1e-14]]).size > 2


def test_indiana_map_boundary_and_area():
    spline = read_gismo(gismo_file("paper-era/indiana_thb.xml"))
    assert spline.space.num_functions == 1423
    t = np.linspace(0, 1, 4001)[:-1]
    square = np.concatenate([np.c_[t, 0 * t], np.c_[1 + 0 * t, t], np.c_[1 - t, 1 + 0 * t], np.c_[0 * t, 1 - t]])
    ring = spline.evaluate(square)
    x, y = ring[:, 0], ring[:, 1]
    polygon_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    # independent: integrate det J over the parameter domain
    from thbcad.splines.quadrature import gauss_rule

    uv, w = gauss_rule(spline.space, (4, 4))
    det = spline.det_jacobian(uv)
    assert det.min() > 0  # G+Smo's Indiana result is regular
    integral = float(w @ det)
    assert abs(polygon_area - integral) < 1e-4 * integral
    width, height = ring.max(axis=0) - ring.min(axis=0)
    assert 0.55 < width / height < 0.7  # Indiana is about 1.6 times taller than wide
    from shapely.geometry import LinearRing

    assert LinearRing(ring).is_simple  # the image of the square's boundary is a simple closed curve


def test_puzzle_piece_files():
    good = read_gismo(gismo_file("paper-era/thbPuzzlePiece.xml"))
    bad = read_gismo(gismo_file("paper-era/thbPuzzlePieceSingular.xml"))
    assert good.space == bad.space
    uv = sample_points(good.space, per_cell=6, seed=7)
    assert good.det_jacobian(uv).min() > 0
    assert bad.det_jacobian(uv).min() < 0


def test_every_gismo_thb_file_reads():
    from fixtures_path import GISMO

    if not GISMO.exists():
        pytest.skip("shared fixtures absent")
    found = 0
    for path in sorted(GISMO.rglob("*.xml")):
        text = path.read_text()
        if "THBSplineBasis2" not in text:
            continue
        with pytest.warns(UserWarning, match="clipped") if "thbs_basis_02" in path.name else _nullcontext():
            obj = read_gismo(path)
        space = obj.space if isinstance(obj, THBSpline) else obj
        uv = sample_points(space, per_cell=1, seed=8)
        np.testing.assert_allclose(np.asarray(space.evaluate(uv).sum(axis=1)).ravel(), 1.0, atol=1e-12)
        found += 1
    assert found == 5


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_json_and_gismo_round_trips(tmp_path):
    spline = read_gismo(gismo_file("paper-era/thbPuzzlePiece.xml"))
    spline.save(tmp_path / "map.json")
    back = load(tmp_path / "map.json")
    assert back.space == spline.space
    assert np.array_equal(back.coefficients, spline.coefficients)
    write_gismo(back, tmp_path / "map.xml")
    again = read_gismo(tmp_path / "map.xml")
    assert again.space == spline.space
    assert np.array_equal(again.coefficients, spline.coefficients)
    space_only = refine_boundary(THBSpace((2, 3), (3, 2)))
    space_only_path = tmp_path / "space.json"
    from thbcad.splines.json_format import save

    save(space_only, space_only_path)
    assert load(space_only_path) == space_only
    assert json.loads(space_only_path.read_text())["format"] == "thbcad-thb"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"degree": (0, 2)}, "degree"),
        ({"degree": (6, 2)}, "degree"),
        ({"degree": (2, 2), "knots": ([0, 0, 0.5, 1, 1, 1], [0, 0, 0, 1, 1, 1])}, "open"),
        ({"degree": (2, 2), "knots": ([0, 0, 0, 0.7, 0.5, 1, 1, 1], [0, 0, 0, 1, 1, 1])}, "non-decreasing"),
        ({"degree": (2, 2), "knots": ([0, 0, 0, 2, 2, 2], [0, 0, 0, 1, 1, 1])}, "[0, 1]"),
        ({"degree": (2, 2), "elements": (0, 3)}, "elements"),
    ],
)
def test_bad_spaces(kwargs, message):
    with pytest.raises(SpaceError, match=message.replace("[", r"\[").replace("]", r"\]")):
        THBSpace(**kwargs)


def test_bad_cells_points_and_files(tmp_path):
    space = THBSpace((2, 2), (2, 2))
    with pytest.raises(SpaceError, match="outside level 0"):
        space.refine([(0, 2, 0)])
    with pytest.raises(SpaceError, match="not a leaf"):
        space.refine([(0, 0, 0)]).refine([(0, 0, 0)])
    with pytest.raises(SpaceError, match="outside the parameter domain"):
        space.evaluate(np.array([[0.5, 1.0000001]]))
    with pytest.raises(SpaceError, match="NaN"):
        space.evaluate(np.array([[np.nan, 0.5]]))
    with pytest.raises(SpaceError, match="one row per function"):
        THBSpline(space, np.zeros((3, 2)))
    bad = tmp_path / "bad.xml"
    bad.write_text("<xml><Basis type='THBSplineBasis2'>")
    from thbcad import FormatError

    with pytest.raises(FormatError, match="malformed XML"):
        read_gismo(bad)
    with pytest.raises(FormatError, match="not a thbcad THB file"):
        (tmp_path / "x.json").write_text("{}")
        load(tmp_path / "x.json")


def test_values_are_scipy_sparse():
    space = refine_boundary(THBSpace((3, 3), (4, 4)))
    B = space.evaluate(np.random.default_rng(9).random((10, 2)))
    assert sp.isspmatrix_csr(B) or isinstance(B, sp.csr_array)


@pytest.mark.parametrize("name", ["paper-era/lake_pd.xml", "paper-era/AustriaSmooth.xml", "paper-era/curvedL.xml",
                                  "paper-era/austria1_pdomain.xml"])
def test_gismo_curves_and_planar_domains_round_trip(tmp_path, name):
    from thbcad.io.gismo_curves import read_curves

    original = read_curves(gismo_file(name))
    write_gismo(original, tmp_path / "domain.xml")
    again = read_curves(tmp_path / "domain.xml")
    assert again.kind == "PlanarDomain" and again.num_loops == original.num_loops
    t = np.linspace(0.0, 1.0, 97)
    for loop_a, loop_b in zip(original.loops, again.loops):
        assert len(loop_a) == len(loop_b)
        for a, b in zip(loop_a, loop_b):
            assert a.degree == b.degree and np.array_equal(a.knots, b.knots)
            assert (a.weights is None) == (b.weights is None)
            ts = a.domain[0] + (a.domain[1] - a.domain[0]) * t
            np.testing.assert_array_equal(a.evaluate(ts), b.evaluate(ts))
    closed = read_curves(gismo_file("paper-era/AustriaSmooth.xml")).loops[0][0]  # one closed curve
    write_gismo(closed, tmp_path / "curve.xml")
    back = read_curves(tmp_path / "curve.xml")
    assert back.kind == "BSpline"
    np.testing.assert_array_equal(back.loops[0][0].control_points, closed.control_points)
    from thbcad import FormatError

    with pytest.raises(FormatError, match="cannot write"):
        write_gismo(object(), tmp_path / "bad.xml")
    assert not (tmp_path / "bad.xml").exists()


@pytest.mark.parametrize("count", [5, 5000])
def test_cells_of_points_counted_or_sorted(count):
    """The points' distinct cells, found by counting (many points, few cells) or by sorting (few points): every
    point's cell gives back its (level, span_u, span_v), and the cells are numbered in the order of their ids
    (as np.unique numbers them)."""
    from thbcad.splines import evaluation

    space = refine_boundary(refine_boundary(THBSpace((2, 2), (3, 3))))
    uv = np.random.default_rng(count).random((count, 2))
    located = space.hierarchy.point_cells(uv)
    ids = evaluation._cell_ids(space, *located)
    assert (ids.max() < 4 * ids.size) == (count == 5000)  # one case per branch
    cell_of_point, cells = evaluation._cells_of(space, *located)
    for mine, theirs in zip(cells, located):
        np.testing.assert_array_equal(mine[cell_of_point], theirs)
    np.testing.assert_array_equal(cell_of_point, np.unique(ids, return_inverse=True)[1])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spaces(), st.integers(0, 2**31 - 1))
def test_greville_coefficients_reproduce_the_identity_and_bilinear_maps(space, seed):
    """The Greville abscissae are the identity map's coefficients in any hierarchy (truncation keeps coarse
    coefficients), and the bilinear map of four random corners built on them agrees with the formula
    evaluated independently at random points."""
    rng = np.random.default_rng(seed)
    uv = sample_points(space, per_cell=3, seed=seed % 1000)
    np.testing.assert_allclose(THBSpline.fit_identity(space).evaluate(uv), uv, atol=1e-13)
    c = rng.normal(size=(4, 2))
    u, v = uv[:, :1], uv[:, 1:]
    expected = (1 - u) * (1 - v) * c[0] + u * (1 - v) * c[1] + u * v * c[2] + (1 - u) * v * c[3]
    np.testing.assert_allclose(THBSpline.bilinear(space, c).evaluate(uv), expected, atol=1e-12)
