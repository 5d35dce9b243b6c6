"""The methods behind thbcad.parameterize: nonlinear, indirect and auto through the one entry point."""

import json

import numpy as np
import pytest

from thbcad import domains, parameterize
from thbcad.cli import main


@pytest.fixture(scope="module")
def jigsaw():
    return domains.jigsaw_piece()


@pytest.mark.slow
def test_nonlinear_moves_only_inner_coefficients_and_lowers_the_functional(jigsaw):
    linear = parameterize(jigsaw, method="linear", tol=1e-4, max_levels=6)
    assert not linear.quality.certified_regular  # the linear method folds on the jigsaw piece
    nonlinear = parameterize(jigsaw, method="nonlinear", tol=1e-4, max_levels=6, max_iter=8)
    rep = nonlinear.report()
    assert rep["method"] == "nonlinear" and rep["iterations"] == 8
    assert rep["functional_after"] < rep["functional_before"]
    assert nonlinear.quality.negative_jacobian_area_fraction < linear.quality.negative_jacobian_area_fraction
    fixed = nonlinear.spline.space.boundary_functions()
    assert np.array_equal(nonlinear.spline.coefficients[fixed], linear.spline.coefficients[fixed])
    assert nonlinear.spline.space == linear.spline.space


def test_auto_is_the_default_and_a_good_linear_map_ends_it(tmp_path):
    """auto is the default; a certified linear map of good quality is kept at once, and the result, its report
    and the command line name the method that made the map (linear), not "auto"."""
    result = parameterize(domains.wiggly_rectangle(), tol=1e-4)
    rep = result.report()
    assert result.ok and rep["chosen_method"] == "linear"
    assert [a["method"] for a in rep["tried"]] == ["linear"]
    assert result.method == rep["method"] == "linear" and result.requested_method == rep["requested_method"] == "auto"
    assert rep["analysis_warning"] is None
    explicit = parameterize(domains.wiggly_rectangle(), method="linear", tol=1e-4)
    assert explicit.requested_method is None and explicit.report()["requested_method"] == "linear"
    pts, report = tmp_path / "b.csv", tmp_path / "r.json"
    np.savetxt(pts, domains.wiggly_rectangle(n=200).points, delimiter=",")
    assert main(["parameterize", str(pts), "-o", str(tmp_path / "m.json"), "--tol", "1e-4", "--quiet",
                 "--samples-of-curves", "--report", str(report)]) == 0
    rep = json.loads(report.read_text())
    assert rep["method"] == "linear" and rep["requested_method"] == "auto"


def test_auto_tries_the_next_methods_when_the_map_folds(jigsaw):
    # one patch only (split=False): with none certified, auto would otherwise go on to split the piece
    result = parameterize(jigsaw, method="auto", tol=1e-3, max_levels=5, max_iter=5, max_iterations=3,
                          split=False)
    rep = result.report()
    tried = [a["method"] for a in rep["tried"]]
    assert tried[:2] == ["linear", "nonlinear"]
    assert rep["chosen_method"] in tried and result.method == rep["method"] == rep["chosen_method"]
    chosen = rep["tried"][tried.index(rep["chosen_method"])]
    assert chosen["certified_regular"] == result.quality.certified_regular
    if not result.quality.certified_regular:  # none certified: the least folded one is kept
        folded = [a["negative_jacobian_area_fraction"] for a in rep["tried"] if "error" not in a]
        assert chosen["negative_jacobian_area_fraction"] == min(folded)


def test_cli_nonlinear_report(tmp_path):
    out, report = tmp_path / "m.json", tmp_path / "r.json"
    b = domains.wiggly_rectangle(n=200)
    pts = tmp_path / "b.csv"
    np.savetxt(pts, b.points, delimiter=",")
    # the points sample a smooth curve (--samples-of-curves: as a polyline the fit follows their chords, 10 s)
    code = main(["parameterize", str(pts), "-o", str(out), "--method", "nonlinear", "--weights", "s=1,e=0.001",
                 "--max-iter", "3", "--tol", "1e-4", "--quiet", "--report", str(report), "--samples-of-curves"])
    rep = json.loads(report.read_text())
    # exit 0 exactly when the tolerance is met and the map certified regular (README), 3 otherwise
    assert code == (0 if rep["tolerance_met"] and rep["certified_regular"] else 3)
    assert rep["method"] == "nonlinear"
    assert rep["weights"]["s"] == 1.0 and rep["weights"]["e"] == 0.001
    assert {"iterations", "functional_before", "functional_after"} <= set(rep)
    assert rep["functional_after"] <= rep["functional_before"]
    # the written map is the reported one: its size, its regularity, and its corners on the reported corners
    from thbcad import load, quality

    spline = load(out)
    assert spline.space.num_functions == rep["dofs"]
    assess = quality.assess(spline)
    assert assess.certified_regular == rep["certified_regular"]
    assert assess.min_scaled_jacobian == pytest.approx(rep["min_scaled_jacobian"], rel=1e-6)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    diagonal = np.linalg.norm(np.ptp(b.points, axis=0))
    assert np.abs(spline.evaluate(square) - b.points[rep["corners"]]).max() <= 1e-4 * diagonal
    assert code == (0 if rep["tolerance_met"] and rep["certified_regular"] else 3)


def test_corners_as_a_numpy_array_are_given_corners():
    """``corners`` may be any sequence of four indices, a numpy array too (auto's check for automatic corners
    compared it with None and "auto" and raised numpy's truth-value error)."""
    points = domains.wiggly_rectangle().points
    given = parameterize(points, corners=np.array([0, 71, 142, 230]), tol=1e-3)
    as_list = parameterize(points, corners=[0, 71, 142, 230], tol=1e-3)
    assert given.boundary.corners.tolist() == as_list.boundary.corners.tolist() == [0, 71, 142, 230]
    assert np.array_equal(given.spline.coefficients, as_list.spline.coefficients)


def test_corners_as_a_numpy_array_with_a_split_get_the_typed_error():
    """A split face takes its patch corners from its layout: corners given as a numpy array are refused with the
    same ParameterizationError as a list (it was numpy's truth-value ValueError)."""
    from thbcad.errors import ParameterizationError

    points = domains.wiggly_rectangle().points
    for corners in (np.array([0, 71, 142, 230]), [0, 71, 142, 230]):
        with pytest.raises(ParameterizationError, match="corners= applies to one patch"):
            parameterize(points, corners=corners, split=True, tol=1e-3)
