"""The linear direct method (paper section 3) with the adaptive loop: functionals, the paper's cases, honesty of
the quality report, invariance."""

import dataclasses

import numpy as np
import pytest

from thbcad import Boundary, ParameterizationError, THBSpace, domains, parameterize, read_gismo
from thbcad.methods.adaptive import mark_boundary_cells, tensor_product_dofs
from thbcad.methods.functionals import functional_matrix, functional_matrix_reference
from thbcad.methods.linear import boundary_weights
from thbcad.splines.knots import curve_base_knots
from thbcad.splines.quadrature import gauss_rule

from fixtures_path import gismo_file


def _interpolate(space, f):
    """Coefficients of a polynomial map f(uv) -> (m, 2) contained in ``space`` (least squares at Gauss nodes)."""
    uv, _ = gauss_rule(space)
    a = space.evaluate(uv).toarray()
    return np.linalg.lstsq(a, f(uv), rcond=None)[0]


def _refined_space():
    return THBSpace((3, 3), (4, 4)).refine([(0, 0, 0), (0, 1, 0), (0, 2, 0), (0, 0, 1)]).refine([(1, 0, 0), (1, 1, 0)])


# ---------------------------------------------------------------------------------------------- functionals
@pytest.mark.parametrize("kind", ["length", "uniformity"])
def test_functional_matrix_matches_direct_quadrature(kind):
    space = _refined_space()
    k = functional_matrix(space, kind)
    ref = functional_matrix_reference(space, kind)
    assert k.shape == (space.num_functions,) * 2
    assert abs(k - ref).max() <= 1e-12 * abs(ref).max()
    assert abs(k - k.T).max() == 0.0


def test_functional_matrix_cache_keys_on_the_space_and_hands_out_copies():
    """An equal space built anew gets the same matrix (the cache's key is the space's value, not its identity);
    a different space, cell weights or functional gets its own; changing a returned matrix changes no other."""
    first = functional_matrix(_refined_space(), "uniformity")
    again = functional_matrix(_refined_space(), "uniformity")
    assert first is not again and (first != again).nnz == 0
    first.data[:] = 0.0
    assert abs(functional_matrix(_refined_space(), "uniformity") - again).max() == 0.0
    other = THBSpace((3, 3), (4, 4)).refine([(0, 0, 0)])
    assert functional_matrix(other, "uniformity").shape == (other.num_functions,) * 2
    weights = np.full(_refined_space().num_leaf_cells, 2.0)
    weighted = functional_matrix(_refined_space(), "uniformity", cell_weights=weights)
    assert abs(weighted - 2.0 * again).max() <= 1e-12 * abs(again).max()
    length = functional_matrix(_refined_space(), "length")
    assert abs(length - functional_matrix_reference(_refined_space(), "length")).max() <= 1e-12 * abs(length).max()


def test_functional_values_on_known_maps():
    space = _refined_space()
    kl, ku = functional_matrix(space, "length"), functional_matrix(space, "uniformity")
    ident = _interpolate(space, lambda uv: uv)
    quad = _interpolate(space, lambda uv: uv**2)  # (u^2, v^2): s_uu = (2, 0), s_vv = (0, 2)
    ql = sum(ident[:, i] @ kl @ ident[:, i] for i in range(2))
    qu_ident = sum(ident[:, i] @ ku @ ident[:, i] for i in range(2))
    qu_quad = sum(quad[:, i] @ ku @ quad[:, i] for i in range(2))
    ql_quad = sum(quad[:, i] @ kl @ quad[:, i] for i in range(2))  # int 4u^2 + 4v^2 = 8/3
    assert ql == pytest.approx(2.0, rel=1e-12)
    assert abs(qu_ident) < 1e-11
    assert qu_quad == pytest.approx(8.0, rel=1e-11)
    assert ql_quad == pytest.approx(8.0 / 3.0, rel=1e-11)


def test_boundary_weights_sum_to_the_square_perimeter():
    b = domains.wiggly_rectangle(n=200)
    w = boundary_weights(b.parameters)
    assert w.sum() == pytest.approx(4.0) and np.all(w > 0)


# ---------------------------------------------------------------------------------------------- the loop
def test_marking_adds_neighbours_along_the_boundary():
    space = THBSpace((3, 3), (8, 8))
    uv = np.array([[0.5 + 1e-3, 0.0]])  # in cell (0, 4, 0)
    cells = mark_boundary_cells(space, uv, np.array([1.0]), 0.5)
    assert sorted(map(tuple, cells.tolist())) == [(0, i, 0) for i in range(2, 7)]  # 4 +- 2 neighbours
    assert mark_boundary_cells(space, uv, np.array([0.1]), 0.5).shape == (0, 3)


def test_stop_reasons_and_unknown_method():
    b = domains.wiggly_rectangle(n=200)
    r = parameterize(b, method="linear", tol=1e-9, max_levels=2)
    assert r.stopped_by == "max_levels" and r.levels == 2 and not r.tolerance_met and not r.ok
    r = parameterize(b, method="linear", tol=1e-9, max_iterations=2)
    assert r.stopped_by == "max_iterations" and len(r.history) == 2
    with pytest.raises(ParameterizationError, match="unknown method 'magic'"):
        parameterize(b, method="magic")


def test_larger_lambda_pulls_the_boundary_more():
    b = domains.wiggly_rectangle(n=200)
    errs = [parameterize(b, method="linear", tol=1e-12, max_iterations=3, lam=lam).quality.boundary_error for lam in (1e-8, 1e-5, 1e-2)]
    assert errs[0] < errs[1] < errs[2]


# ---------------------------------------------------------------------------------------------- paper cases
def _dense_det(spline, n=160):
    t = np.linspace(0.0, 1.0, n)
    uu, vv = np.meshgrid(t, t)
    return spline.det_jacobian(np.column_stack([uu.ravel(), vv.ravel()]))


def _check_certificate_against_sampling(result):
    """Certified -> every dense sample positive; a negative dense sample -> neither regular nor certified."""
    det = _dense_det(result.spline)
    q = result.quality
    if q.certified_regular:
        assert det.min() > 0 and q.regular
    if det.min() <= 0:
        assert not q.regular and not q.certified_regular and q.negative_jacobian_area_fraction > 0


def test_figure6_wiggly_side_reaches_1e6_with_fewer_dofs_than_tensor_product():
    r = parameterize(domains.wiggly_rectangle(), method="linear", tol=1e-6)
    rep = r.report()
    # the paper's figure: the residual at the samples (the geometric one against their polyline holds the chords'
    # sagitta, 4.8e-4, which the samples' curve is allowed)
    assert r.stopped_by == "tolerance" and rep["fit_residual"] <= 1e-6 and r.tolerance_met
    assert rep["dofs"] < rep["tensor_product_dofs"]
    assert rep["tensor_product_dofs"] == tensor_product_dofs(r.spline.space) == (4 * 2 ** (r.levels - 1) + 3) ** 2
    assert rep["certified_regular"] and rep["regular"]
    # Table 1 style: per level, THB dofs against the tensor-product dofs of that level (49, 121, 361, 1225...)
    tp = [h.tensor_product_dofs for h in r.history]
    assert tp[:4] == [49, 121, 361, 1225]
    assert all(h.dofs <= t for h, t in zip(r.history, tp)) and r.history[-1].dofs < tp[-1] / 10
    _check_certificate_against_sampling(r)


def _indiana_outline(per_side=500):
    spline = read_gismo(gismo_file("paper-era/indiana_thb.xml"))
    t = np.arange(per_side) / per_side
    o, z = np.ones_like(t), np.zeros_like(t)
    uv = np.vstack([np.c_[t, z], np.c_[o, t], np.c_[1 - t, o], np.c_[z, 1 - t]])
    return spline, uv, spline.evaluate(uv)


def test_indiana_as_the_paper_runs_it():
    """Degree 3, lambda = 1e-12, Q_u, 2000 samples of the outline of G+Smo's Indiana map with the parameters of
    that map's boundary: the boundary error goes below 1e-6 at 7 levels (the paper: 7 levels) and the map is
    certified regular. (With chord-length parameters instead, the method reaches 1e-6 only at 9 levels and the
    map folds near the Ohio river: the sampling parameters matter; see the report.)"""
    _, uv, pts = _indiana_outline()
    b = Boundary.from_points(pts, corners=[0, 500, 1000, 1500], samples_of_curves=True)
    b = dataclasses.replace(b, parameters=uv)
    r = parameterize(b, method="linear", degree=3, lam=1e-12, functional="uniformity", tol=1e-6)
    rep = r.report()
    print("indiana:", rep["levels"], "levels", rep["dofs"], "dofs", rep["tensor_product_dofs"], "tensor-product",
          rep["fit_residual"], rep["seconds"], "s")
    assert rep["fit_residual"] < 1e-6 and r.stopped_by == "tolerance"  # the paper's figure, at the samples
    assert rep["regular"] and rep["certified_regular"]
    assert rep["levels"] <= 8
    assert rep["dofs"] < rep["tensor_product_dofs"] / 10
    _check_certificate_against_sampling(r)


def test_exact_boundary_curves_are_kept_exactly():
    """deformedSquare.xml: four quadratic B-spline sides with knot 0.5. In a degree-2 space their knots lie on
    the grid, so the boundary coefficients are fixed (Remark 1) and the error is round-off after one solve."""
    b = Boundary.from_file(gismo_file("paper-era/deformedSquare.xml"))
    assert curve_base_knots(b.curves, (2, 2), (4, 4)) is not None
    r = parameterize(b, method="linear", degree=2, tol=1e-5)
    assert r.exact_boundary and r.report()["exact_boundary"]
    assert r.quality.boundary_error < 1e-13 and len(r.history) == 1
    assert r.quality.certified_regular
    r3 = parameterize(b, method="linear", degree=3, tol=1e-5)  # cubic space: the quadratic C1 curves are fitted, not exact
    assert not r3.exact_boundary and r3.tolerance_met and r3.quality.certified_regular
    _check_certificate_against_sampling(r3)


@pytest.mark.parametrize("name, corners", [("curvedL.xml", None), ("lake_pd.xml", "auto"), ("AustriaSmooth.xml", None)])
def test_fixture_domains_report_honest_quality(name, corners):
    b = Boundary.from_file(gismo_file(f"paper-era/{name}"), corners=corners)
    r = parameterize(b, method="linear", tol=1e-5)
    rep = r.report()
    print(name, {k: rep[k] for k in ("levels", "dofs", "boundary_error", "regular", "certified_regular",
                                      "negative_jacobian_area_fraction", "min_scaled_jacobian", "stopped_by")})
    _check_certificate_against_sampling(r)
    # exact curves: the residual at their samples, or how far the map certainly strays from them where larger
    assert rep["tolerance_met"] == (max(rep["fit_residual"], rep["boundary_error_lower"]) <= 1e-5)
    if name == "AustriaSmooth.xml":
        # the paper (section 6): the linear method folds on Austria, 4 % of the parameter area with det J < 0
        assert not rep["regular"] and not rep["certified_regular"]
        assert 0.005 < rep["negative_jacobian_area_fraction"] < 0.15
        # it meets the tolerance at the samples, but its boundary strays from the curves by 1.4e-3 between them
        assert rep["fit_residual"] <= 1e-5 < 1e-3 < rep["boundary_error_lower"] and not rep["tolerance_met"]
    if name == "curvedL.xml":
        # a reflex (270 degree) joint inside a side: with the default C0 knot line there (tests/test_kinks.py)
        # the map follows the kink and is certified; a smooth map (kinks=False) folds at the joint
        assert rep["certified_regular"] and rep["tolerance_met"]
        smooth = parameterize(b, method="linear", tol=1e-5, kinks=False).report()
        assert not smooth["regular"] and smooth["proven_singular_cells"] > 0


# ---------------------------------------------------------------------------------------------- invariance
def _figures(r):
    q = r.quality
    return np.array([q.boundary_error, q.min_scaled_jacobian, q.mean_scaled_jacobian, r.dofs, r.levels])


def test_similarity_invariance():
    """Translating, rotating, scaling by 1e-3 or 1e6 changes no relative figure beyond round-off. The rotation
    uses box='oriented' (minimum rotated rectangle): the paper's axis-aligned diagonal changes under rotation,
    and so would the tolerance and the marking."""
    b = domains.wiggly_rectangle(n=240)
    base = _figures(parameterize(b, method="linear", tol=1e-5, box="oriented"))
    c, s = np.cos(0.7), np.sin(0.7)
    for m, off in [
        (np.eye(2), (1234.5, -987.0)),
        (np.array([[c, -s], [s, c]]), (0.0, 0.0)),
        (1e-3 * np.eye(2), (5e-3, 0.0)),
        (1e6 * np.array([[c, -s], [s, c]]), (3e6, 1e6)),
    ]:
        r = parameterize(b.transformed(m, off), method="linear", tol=1e-5, box="oriented")
        got = _figures(r)
        assert got[3:].tolist() == base[3:].tolist()
        assert np.allclose(got[:3], base[:3], rtol=1e-6, atol=1e-12), (m, got, base)
