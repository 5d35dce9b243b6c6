"""The quality stage (:mod:`thbcad.methods.improve`): boundary coefficients bit for bit, certified at every
accepted step, the certified minimum scaled Jacobian never lower (higher on real inputs), the wiring into
``parameterize``, multi-patch results and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

import thbcad
from thbcad import THBSpace, THBSpline, domains
from thbcad.cli import main
from thbcad.errors import ParameterizationError
from thbcad.layout import Region
from thbcad.methods import improve as stage_module
from thbcad.methods.improve import MIN_CAP_SECONDS, _Functional, describe, improve, time_cap
from thbcad.methods.options import ImproveOptions
from thbcad.methods.residuals import Residuals
from thbcad.quality import assess, certify_regularity

from fixtures_path import gismo_file


def _boundary_kept(before: THBSpline, after: THBSpline) -> bool:
    rows = before.space.boundary_functions()
    return after.space == before.space and np.array_equal(after.coefficients[rows], before.coefficients[rows])


def _check_improved(before: THBSpline, out, strictly: bool) -> None:
    assert _boundary_kept(before, out.spline)
    assert certify_regularity(out.spline).certified_regular
    q0, q1 = assess(before), assess(out.spline)
    assert q1.certified_min_scaled_jacobian >= q0.certified_min_scaled_jacobian
    if strictly:
        assert out.accepted and out.after.certified_min_scaled_jacobian > out.before.certified_min_scaled_jacobian
        assert q1.certified_min_scaled_jacobian > q0.certified_min_scaled_jacobian


def _bent() -> THBSpline:
    space = THBSpace(degree=(2, 2), elements=(3, 3))
    c = THBSpline.fit_identity(space).coefficients
    return THBSpline(space, c + 0.1 * np.sin(3 * c[:, ::-1]) * c * (1 - c))


@pytest.mark.parametrize("lobatto", [False, True])
def test_gradient_matches_finite_differences(lobatto):
    s = _bent()
    space = s.space
    free = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    res = Residuals(space, s.coefficients, free, {"l": 1.0}, order=(3, 3), lobatto=lobatto)
    energy = _Functional(res, 3.0, 0.7, 4)
    x = res.pack(s.coefficients[free])
    dx = np.random.default_rng(1).standard_normal(x.size)
    h = 1e-6
    fd = (energy.value(res.unpack(x + h * dx)) - energy.value(res.unpack(x - h * dx))) / (2 * h)
    assert energy.gradient(res.unpack(x)) @ dx == pytest.approx(fd, rel=1e-6)


def test_gismo_male_nonlinear_map_is_improved():
    r = thbcad.parameterize(gismo_file("barrier-era/male_bdry.xml"), method="nonlinear", tol=1e-3, improve=False)
    out = improve(r.spline)
    _check_improved(r.spline, out, strictly=True)
    assert out.after.det_j_ratio < out.before.det_j_ratio  # more uniform too
    assert out.after.certified_min_scaled_jacobian > 0.6 > out.before.certified_min_scaled_jacobian


def test_the_stage_sees_the_reflex_vertex_of_curvedL(monkeypatch):
    """G+Smo's curvedL is an L whose reflex vertex lies inside a side, (0.5, 0), on a C0 kink line.  The stage's
    Lobatto nodes include that vertex: its certified bound rises past splipy's Coons patch (0.58).  With
    Gauss-Legendre nodes, which never sample a cell's corner, the iterates turn s_v there toward the boundary
    while the functional falls, and no iterate is as good as the input (the bound 0.52 -> 0.000)."""
    r = thbcad.parameterize(gismo_file("paper-era/curvedL.xml"), method="linear", tol=1e-5, improve=False)
    out = improve(r.spline)
    _check_improved(r.spline, out, strictly=True)
    assert out.after.certified_min_scaled_jacobian > 0.62 > 0.53 > out.before.certified_min_scaled_jacobian

    real = stage_module.Residuals
    monkeypatch.setattr(stage_module, "Residuals", lambda *a, **k: real(*a, **{**k, "lobatto": False}))
    gauss = improve(r.spline)
    assert not gauss.accepted and min(h["certified_min_scaled_jacobian"] for h in gauss.history) < 0.01


def test_linear_map_of_the_wiggly_rectangle_is_improved():
    r = thbcad.parameterize(domains.wiggly_rectangle(), method="linear", tol=1e-3, improve=False)
    out = improve(r.spline)
    _check_improved(r.spline, out, strictly=True)


def test_linear_map_of_a_star_polygon_is_not_harmed():
    """The star's minimum lies at its corners, where the boundary alone fixes s_u and s_v."""
    n, inner = 5, 0.7
    angle = np.arange(2 * n) * np.pi / n
    radius = np.where(np.arange(2 * n) % 2 == 0, 1.0, inner)
    r = thbcad.parameterize(np.column_stack([radius * np.cos(angle), radius * np.sin(angle)]), method="linear",
                            tol=1e-3, improve=False)
    out = improve(r.spline)
    _check_improved(r.spline, out, strictly=False)


@pytest.mark.parametrize("shear", [0.0, 0.6])
def test_an_affine_map_is_returned_unchanged(shear):
    space = THBSpace(degree=(3, 3), elements=(4, 4)).refine([(0, 0, 0), (0, 1, 0)])
    c = THBSpline.fit_identity(space).coefficients @ np.array([[2.0, 0.0], [shear, 1.0]]) + [5.0, -3.0]
    affine = THBSpline(space, c)
    out = improve(affine)
    assert out.spline is affine and not out.accepted and out.reason == "converged"
    assert out.after == out.before


def test_an_uncertified_step_is_rejected(monkeypatch):
    """The certificate passes the input and fails every later map: the stage returns the input itself."""
    real, calls = stage_module.quality.certify_regularity, []

    def failing(spline, **kwargs):
        cert = real(spline, **kwargs)
        calls.append(spline)
        if len(calls) > 1:
            cert.certified_regular = False
        return cert

    monkeypatch.setattr(stage_module.quality, "certify_regularity", failing)
    bent = _bent()
    out = improve(bent)
    assert len(calls) > 1 and out.spline is bent and not out.accepted
    assert out.reason == "no_certified_step" and out.rejected_steps > 0 and out.iterations == 0


def test_uncertified_input_is_returned_with_the_reason():
    space = THBSpace(degree=(2, 2), elements=(2, 2))
    c = THBSpline.fit_identity(space).coefficients.copy()
    inner = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    c[inner] = [1.5, 1.5]  # the inner control point far outside: folded
    folded = THBSpline(space, c)
    out = improve(folded)
    assert out.spline is folded and not out.accepted and out.reason == "input not certified regular"


def test_bad_input_and_settings_are_refused():
    space = THBSpace(degree=(2, 2), elements=(2, 2))
    with pytest.raises(ParameterizationError, match="planar"):
        improve(THBSpline(space, np.zeros((space.num_functions, 3))))
    with pytest.raises(ParameterizationError, match="max_iter"):
        improve(_bent(), max_iter=-1)
    with pytest.raises(ParameterizationError, match="improve"):
        thbcad.parameterize(domains.unit_square(), improve="yes")
    with pytest.raises(ParameterizationError, match="improve_time_factor"):
        thbcad.parameterize(domains.unit_square(), improve_time_factor=-1)


def test_parameterize_reports_the_stage_and_keeps_the_method():
    b = domains.wiggly_rectangle()
    plain = thbcad.parameterize(b, method="linear", tol=1e-3)
    assert "improvement" not in plain.report()  # off by default for a named method
    better = thbcad.parameterize(b, method="linear", tol=1e-3, improve=True, improve_time_factor=20)
    rep = better.report()
    entry = rep["improvement"]
    assert entry["accepted"] and rep["method"] == "linear" and better.method == "linear"
    assert entry["after"]["certified_min_scaled_jacobian"] > entry["before"]["certified_min_scaled_jacobian"]
    assert rep["certified_min_scaled_jacobian"] > plain.quality.certified_min_scaled_jacobian
    assert entry["iterations"] >= 1 and entry["seconds"] > 0 and "improve" in rep["timings"]
    assert _boundary_kept(plain.spline, better.spline)
    assert rep["boundary_error"] == pytest.approx(plain.report()["boundary_error"], rel=1e-12)


def test_multipatch_stage_per_patch_keeps_interfaces_conforming():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    hole = np.column_stack([0.5 + 0.2 * np.cos(t), 0.5 + 0.2 * np.sin(t)])[::-1]
    region = Region.from_rings(np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]), [hole], polyline=False)  # a circle
    plain = thbcad.parameterize(region, method="linear", tol=1e-3, improve=False)
    better = thbcad.parameterize(region, method="linear", tol=1e-3, improve=True, improve_time_factor=20)
    rep = better.report()
    fitted = [p.method != "bilinear" for p in better.patches]
    assert 0 < sum(fitted) < len(fitted)  # bilinear patches are left as they are (their minimum is the best)
    assert rep["improvement"]["patches"] == sum(fitted) and rep["improvement"]["accepted"] >= 1
    assert rep["improvement"]["certified_min_scaled_jacobian_after"] == min(
        p.quality.certified_min_scaled_jacobian for p in better.patches)
    assert better.interface_gap <= 1e-12 * better.diagonal
    for p0, p1, entry, fit in zip(plain.patches, better.patches, rep["patch_reports"], fitted):
        assert _boundary_kept(p0.spline, p1.spline) and p1.quality.certified_regular
        assert p1.quality.certified_min_scaled_jacobian >= p0.quality.certified_min_scaled_jacobian
        if fit:
            assert entry["improvement"]["accepted"] == (not np.array_equal(p0.spline.coefficients,
                                                                            p1.spline.coefficients))
        else:
            assert "improvement" not in entry and np.array_equal(p0.spline.coefficients, p1.spline.coefficients)


def test_cli_no_improve_gives_the_map_without_the_stage(tmp_path):
    csv = tmp_path / "wiggly.csv"
    np.savetxt(csv, domains.wiggly_rectangle().points, delimiter=",")
    for flag in ("--no-improve", "--improve"):
        code = main(["parameterize", str(csv), "-o", str(tmp_path / f"{flag}.json"), "--method", "linear",
                     "--tol", "1e-3", "--report", str(tmp_path / f"{flag}-report.json"), "--quiet", flag])
        assert code == 0
    old = thbcad.parameterize(str(csv), method="linear", tol=1e-3, improve=False)
    from thbcad.splines.json_format import load

    assert np.array_equal(load(tmp_path / "--no-improve.json").coefficients, old.spline.coefficients)
    assert "improvement" not in json.loads((tmp_path / "--no-improve-report.json").read_text())
    assert "improvement" in json.loads((tmp_path / "--improve-report.json").read_text())


def test_defaults_stop_on_iterations_not_on_time():
    """The normal stop is the iteration count or convergence; the time factor is only a safety cap."""
    options = ImproveOptions()
    assert options.improve_max_iter == stage_module.DEFAULT_MAX_ITER == 20
    assert options.improve_time_factor == stage_module.DEFAULT_TIME_FACTOR == 10
    assert time_cap(0.001) == MIN_CAP_SECONDS and time_cap(2.0) == 20.0 and time_cap(2.0, 0.0) == 0.0
    assert options.enabled("auto") and not options.enabled("linear")
    assert not options.enabled("auto", patch=True)  # off per patch of a split face by default
    assert ImproveOptions(improve=True).enabled("linear", patch=True)
    assert not ImproveOptions(improve=False).enabled("auto")


def test_the_stage_is_the_same_at_any_load():
    """Two runs, one with a generous cap and one with none at all, give the same map bit for bit."""
    r = thbcad.parameterize(domains.wiggly_rectangle(), method="linear", tol=1e-3, improve=False)
    a, b = improve(r.spline, seconds=time_cap(r.seconds)), improve(r.spline)
    assert a.reason == b.reason != "time" and a.iterations == b.iterations
    assert np.array_equal(a.spline.coefficients, b.spline.coefficients)


def test_split_face_has_no_stage_by_default():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    hole = np.column_stack([0.5 + 0.2 * np.cos(t), 0.5 + 0.2 * np.sin(t)])[::-1]
    region = Region.from_rings(np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]), [hole], polyline=False)  # a circle
    r = thbcad.parameterize(region, tol=1e-3)  # method auto, improve None
    rep = r.report()
    assert "improvement" not in rep and all("improvement" not in p for p in rep["patch_reports"])


def test_describe_the_stage_for_the_summary_line():
    entry = {"accepted": False, "reason": "converged", "iterations": 3, "seconds": 0.25,
             "before": {"certified_min_scaled_jacobian": 0.5}, "after": {"certified_min_scaled_jacobian": 0.5}}
    assert describe(None) is None
    assert describe(entry) == "quality stage: no better map (certified min SJ 0.5) in 0.25 s (3 iterations, converged)"
    assert describe({"accepted": False, "reason": "input not certified regular", "before": None}) == (
        "quality stage not run (input not certified regular)")
    assert describe({"patches": 4, "accepted": 2, "seconds": 1.0, "certified_min_scaled_jacobian_before": 0.1,
                     "certified_min_scaled_jacobian_after": 0.2}) == (
        "quality stage: 2 of 4 patches improved, smallest certified min SJ 0.1 -> 0.2 in 1.00 s")


def test_cli_summary_line_shows_the_stage(tmp_path, capsys):
    csv = tmp_path / "wiggly.csv"
    np.savetxt(csv, domains.wiggly_rectangle().points, delimiter=",")
    assert main(["parameterize", str(csv), "-o", str(tmp_path / "w.json"), "--method", "linear", "--tol", "1e-3",
                 "--improve"]) == 0
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "; improved: certified min SJ " in line and " -> " in line
    assert main(["parameterize", str(csv), "-o", str(tmp_path / "v.json"), "--method", "linear", "--tol", "1e-3"]) == 0
    assert "improved" not in capsys.readouterr().err
