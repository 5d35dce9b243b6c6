"""``auto`` keeps the best certified map it found (certified min scaled Jacobian, then the sampled one), not the
first; which methods it runs; what its report lists for each attempt."""

from __future__ import annotations

import time
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from thbcad import THBSpline, domains, parameterize
from thbcad.methods import registry
from thbcad.methods.options import MethodSettings

ATTEMPT_FIGURES = {"method", "certified_regular", "certified_min_scaled_jacobian", "min_scaled_jacobian",
                   "boundary_error", "fit_residual", "negative_jacobian_area_fraction", "dofs",
                   "seconds"}


def outcome(certified: bool, bound: float | None = None, sampled: float = 0.5, error: float = 1e-5,
            folded: float = 0.0) -> SimpleNamespace:
    q = SimpleNamespace(certified_regular=certified, certified_min_scaled_jacobian=bound, min_scaled_jacobian=sampled,
                        boundary_error=error, negative_jacobian_area_fraction=folded)
    return SimpleNamespace(quality=q)


def test_rank_orders_certified_then_tolerance_then_certified_bound_then_samples():
    tol = 1e-4
    ordered = [  # worst first
        outcome(False, folded=0.2),
        outcome(False, folded=0.01),
        outcome(True, 0.9, error=1e-3),  # certified, misses the tolerance
        outcome(True, 0.01, sampled=0.9),
        outcome(True, 0.3, sampled=0.31),
        outcome(True, 0.3, sampled=0.4),  # same bound: the sampled minimum decides
    ]
    ranks = [registry._rank(o, tol) for o in ordered]
    assert ranks == sorted(ranks) and len(set(ranks)) == len(ranks)


@pytest.mark.parametrize("angles, target", [([90, 90, 90, 90], 0.05), ([90, 90, 90, 4], 0.5 * np.sin(np.radians(4))),
                                            ([176.5] * 4, 0.5 * np.sin(np.radians(176.5))), ([90, 90, 90, 180], 0.0)])
def test_target_is_capped_by_the_sharpest_corner(angles, target):
    assert registry._scaled_jacobian_target(SimpleNamespace(corner_angles=angles)) == pytest.approx(target, abs=1e-15)


def test_a_good_certified_linear_map_ends_auto_at_once():
    r = parameterize(domains.quarter_annulus(), method="auto", tol=1e-3, improve=False)  # the method's own map
    rep = r.report()
    assert [a["method"] for a in rep["tried"]] == ["linear"] and rep["chosen_method"] == "linear"
    (a,) = rep["tried"]
    assert set(a) == ATTEMPT_FIGURES and a["seconds"] > 0
    assert rep["auto_scaled_jacobian_target"] <= a["certified_min_scaled_jacobian"] <= a["min_scaled_jacobian"]
    assert a["certified_min_scaled_jacobian"] == r.quality.certified_min_scaled_jacobian


def _squeezed(spline: THBSpline) -> THBSpline:
    """The map with its inner control points pulled 3 % of the way towards one corner: on the quarter annulus
    still certified regular, with a lower scaled Jacobian (once 0.78, twice 0.22; linear: 0.94)."""
    inner = np.setdiff1d(np.arange(spline.space.num_functions), spline.space.boundary_functions())
    c = spline.coefficients.copy()
    c[inner] += 0.03 * (c[0] - c[inner])
    return THBSpline(spline.space, c)


@pytest.fixture
def squeezed_linear(monkeypatch):
    """linear gives the squeezed map (worse, certified), the 'nonlinear step' gives the linear map itself
    (better), both below a target of 0.999; the indirect method, tried after them under a time budget, is
    made to spend it (an iteration of 0.1 s each, reported through the progress callback)."""
    real_linear, seen = registry.linear, {}

    def linear(boundary, settings):
        out = real_linear(boundary, settings)
        seen["good"] = out
        return replace(out, spline=_squeezed(out.spline))

    def improve(start, settings):
        return replace(seen["good"], quality=None)

    def indirect(boundary, settings):
        for k in range(1000):
            time.sleep(0.1)
            settings.callback(SimpleNamespace(iteration=k))
        raise AssertionError("the time budget did not stop the indirect method")

    monkeypatch.setattr(registry, "linear", linear)
    monkeypatch.setattr(registry, "improve_nonlinear", improve)
    monkeypatch.setattr(registry, "indirect", indirect)
    monkeypatch.setattr(registry, "_scaled_jacobian_target", lambda boundary: 0.999)  # the squeezed map is below


def test_auto_keeps_the_better_later_map_not_the_first(squeezed_linear):
    t0 = time.perf_counter()
    r = parameterize(domains.quarter_annulus(), method="auto", tol=1e-3, improve=False)  # the method's own map
    seconds = time.perf_counter() - t0
    rep = r.report()
    lin, non, ind = rep["tried"]
    assert [a["method"] for a in rep["tried"]] == ["linear", "nonlinear", "indirect"]
    assert lin["certified_regular"] and non["certified_regular"]
    assert lin["certified_min_scaled_jacobian"] < non["certified_min_scaled_jacobian"]
    assert rep["chosen_method"] == "nonlinear"
    assert r.quality.certified_min_scaled_jacobian == non["certified_min_scaled_jacobian"]
    for a in (lin, non):
        assert set(a) == ATTEMPT_FIGURES and a["certified_min_scaled_jacobian"] <= a["min_scaled_jacobian"]
    # the indirect attempt was stopped by its budget: twice the time before it, plus one iteration
    assert ind["error"].startswith("AutoTimeBudget: stopped after iteration") and set(ind) == {"method", "error",
                                                                                               "seconds"}
    before = lin["seconds"] + non["seconds"]
    assert ind["seconds"] <= registry.AUTO_INDIRECT_TIME_FACTOR * before + 0.1 + 1.0 and seconds < 10


def test_auto_keeps_the_first_map_when_the_later_one_is_worse(monkeypatch, squeezed_linear):
    monkeypatch.setattr(registry, "improve_nonlinear", lambda start, settings: replace(
        start, spline=_squeezed(start.spline), quality=None))  # squeezed twice: worse again
    r = parameterize(domains.quarter_annulus(), method="auto", tol=1e-3, improve=False)  # the method's own map
    rep = r.report()
    lin, non, _ = rep["tried"]
    assert lin["certified_regular"] and non["certified_regular"]
    assert lin["certified_min_scaled_jacobian"] > non["certified_min_scaled_jacobian"]
    assert rep["chosen_method"] == "linear"
    assert r.quality.certified_min_scaled_jacobian == lin["certified_min_scaled_jacobian"]


def test_deadline_callback_passes_every_iteration_on_and_raises_when_the_time_is_spent():
    seen = []
    settings = registry._with_deadline(MethodSettings(callback=seen.append), 0.2, "a test's budget")
    settings.callback(SimpleNamespace(iteration=0))  # in time
    time.sleep(0.25)
    with pytest.raises(registry.AutoTimeBudget, match=r"after iteration 2: its time budget of 0.2 s \(a test's budget\) was spent"):
        settings.callback(SimpleNamespace(iteration=1))
    assert [e.iteration for e in seen] == [0, 1]


def test_without_a_certified_map_the_indirect_method_has_no_deadline(monkeypatch):
    """A fold everywhere (linear and nonlinear made uncertified): indirect runs with the caller's settings."""
    seen = {}

    def indirect(boundary, settings):
        seen["callback"] = settings.callback
        raise registry.ParameterizationError("indirect (test)")

    monkeypatch.setattr(registry, "improve_nonlinear", lambda start, settings: replace(start, quality=None))
    monkeypatch.setattr(registry, "indirect", indirect)
    real_linear = registry.linear
    monkeypatch.setattr(registry, "linear", lambda b, s: _folded(real_linear, b, s))
    r = parameterize(domains.quarter_annulus(), method="auto", tol=1e-3, split=False)  # one patch: no split
    assert [a["method"] for a in r.report()["tried"]] == ["linear", "nonlinear", "indirect"]
    assert not r.quality.certified_regular and seen["callback"] is None


def test_with_a_split_to_follow_the_indirect_method_has_a_deadline_even_without_a_certified_map(monkeypatch):
    """auto on a face parameterize may split: with the linear map folded (and its tolerance missed) the
    nonlinear step is skipped and indirect gets the least time before a split as its budget."""
    seen = {}

    def indirect(boundary, settings):
        seen["callback"] = settings.callback
        t0 = time.perf_counter()
        with monkeypatch.context() as m, pytest.raises(
                registry.AutoTimeBudget, match=r"budget of 30.0 s \(the least time before a split\)"):
            m.setattr(time, "perf_counter", lambda: t0 + 31.0)
            settings.callback(SimpleNamespace(iteration=0))
        raise registry.ParameterizationError("indirect (test)")

    real_linear = registry.linear
    monkeypatch.setattr(registry, "indirect", indirect)
    monkeypatch.setattr(registry, "linear", lambda b, s: _folded(real_linear, b, s))
    out = registry.auto(domains.quarter_annulus(), MethodSettings(split_follows=True))
    assert [a["method"] for a in out.details["tried"]] == ["linear", "indirect"]
    assert not out.quality.certified_regular and seen["callback"] is not None


def test_with_a_split_to_follow_a_map_that_misses_the_tolerance_gets_no_nonlinear_step(monkeypatch):
    """The nonlinear step keeps the boundary: a linear map that misses the tolerance would miss it still."""
    calls = []
    monkeypatch.setattr(registry, "improve_nonlinear", lambda start, settings: calls.append("nonlinear") or start)
    monkeypatch.setattr(registry, "indirect", lambda b, s: calls.append("indirect") or registry.linear(b, s))
    monkeypatch.setattr(registry, "_scaled_jacobian_target", lambda boundary: 0.999)  # never good enough
    tight = MethodSettings(fit=replace(MethodSettings().fit, tol=1e-12, max_levels=1), split_follows=True)
    out = registry.auto(domains.quarter_annulus(), tight)
    assert calls == ["indirect"] and [a["method"] for a in out.details["tried"]] == ["linear", "indirect"]
    calls.clear()
    registry.auto(domains.quarter_annulus(), replace(tight, split_follows=False))  # no split: the step is tried
    assert calls == ["nonlinear", "indirect"]


def _folded(linear, boundary, settings):
    """The linear map with two corner coefficients swapped: folded."""
    out = linear(boundary, settings)
    c = out.spline.coefficients.copy()
    c[[0, -1]] = c[[-1, 0]]  # two corners swapped: folded
    return replace(out, spline=THBSpline(out.spline.space, c))


def test_auto_splits_a_face_whose_single_patch_is_poor_for_analysis_and_keeps_the_better_map():
    """An ellipse face (build123d): its single patch is certified within the tolerance but poor for analysis (its
    four corners are points where the boundary is smooth, 179 degrees); auto then tries the split into patches,
    whose corners are the layout's, and keeps it: certified within the tolerance, a larger minimum scaled
    Jacobian, no longer poor; the report says what the single patch gave and why; split=False keeps one patch.
    With the split to follow, the single patch ends at its certified linear map (no map of it can be better than
    the corners' sine, 0.017: nonlinear and indirect are not tried); with split=False auto tries them."""
    bd = pytest.importorskip("build123d")
    from thbcad.api import _scaled_jacobian_rank

    with bd.BuildSketch() as sketch:
        bd.Ellipse(2.0, 1.0)
    face = sketch.sketch.faces()[0]
    one = parameterize(face, tol=1e-4, split=False)
    assert one.ok and "poor for analysis" in one.analysis_warning
    best = parameterize(face, tol=1e-4)
    assert best.is_multipatch and best.ok and best.analysis_warning is None
    assert _scaled_jacobian_rank(best)[0] > 0.3 > 0.01 > _scaled_jacobian_rank(one)[0]
    single = best.report()["single_patch"]
    assert single["certified_regular"] and single["tolerance_met"] and "poor for analysis" in single["analysis_warning"]
    assert single["method"] == "linear" and single["certified_min_scaled_jacobian"] < np.sin(np.radians(179.1))
    assert [t["method"] for t in one.details["tried"]][:2] == ["linear", "nonlinear"]


def test_scaled_jacobian_rank_is_certified_then_sampled_over_every_patch():
    from thbcad.api import _scaled_jacobian_rank

    def result(bound, sampled):
        return SimpleNamespace(quality=SimpleNamespace(certified_min_scaled_jacobian=bound,
                                                       min_scaled_jacobian=sampled))

    assert _scaled_jacobian_rank(result(0.3, 0.4)) == (0.3, 0.4)
    split = SimpleNamespace(is_multipatch=True, patches=[result(0.5, 0.6), result(0.2, 0.9)])
    assert _scaled_jacobian_rank(split) == (0.2, 0.6)  # the smallest over the patches
    unbounded = SimpleNamespace(is_multipatch=True, patches=[result(0.5, 0.6), result(None, 0.9)])
    assert _scaled_jacobian_rank(unbounded) == (-np.inf, 0.6)


def _quadrilateral_samples(corners: np.ndarray, per_side: int = 17) -> np.ndarray:
    """Points along the four segments between ``corners``, crowded towards each side's end (t^2 spacing: a
    non-uniform parameterization of straight sides)."""
    t = (np.arange(per_side) / per_side) ** 2
    return np.concatenate([corners[k] + t[:, None] * (corners[(k + 1) % 4] - corners[k]) for k in range(4)])


def test_auto_gives_a_straight_sided_quadrilateral_its_bilinear_map():
    """No fit: the bilinear map of the corners, whose minimum scaled Jacobian is the smallest sine of the corner
    angles (no map with these sides has more), assessed at the samples' chord-length parameters."""
    corners = np.array([[0.0, 0.0], [2.0, 0.0], [2.5, 1.0], [0.0, 1.2]])
    points = _quadrilateral_samples(corners)
    result = parameterize(points, tol=1e-5)
    assert result.method == "bilinear" and result.ok and result.details["tried"][0]["method"] == "bilinear"
    assert [a["method"] for a in result.details["tried"]] == ["bilinear"]  # nothing else was tried
    assert "improvement" not in result.details  # the stage cannot raise the corners' bound
    np.testing.assert_allclose(result.spline.evaluate(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]])),
                               result.boundary.corner_points, atol=1e-14)
    assert {tuple(c) for c in result.boundary.corner_points} == {tuple(c) for c in corners}
    edges = np.roll(corners, -1, axis=0) - corners
    incoming = np.roll(edges, 1, axis=0)
    turn = incoming[:, 0] * edges[:, 1] - incoming[:, 1] * edges[:, 0]
    sines = np.abs(turn) / (np.linalg.norm(edges, axis=1) * np.linalg.norm(incoming, axis=1))
    q = result.quality
    assert q.min_scaled_jacobian == pytest.approx(sines.min(), rel=1e-9)
    assert sines.min() * (1 - 0.05) <= q.certified_min_scaled_jacobian <= sines.min() + 1e-12
    assert q.boundary_error < 1e-14 and q.geometric_boundary_error <= 1e-3 * 1e-5  # the bound's floor
    # the linear method's fit of the same points has no larger minimum: the corner's sine bounds every map's
    linear = parameterize(points, method="linear", tol=1e-5)
    assert linear.quality.min_scaled_jacobian <= sines.min() + 1e-6  # its corners within its boundary error


def test_a_side_bent_beyond_half_the_tolerance_is_fitted():
    """A sample CHORD_SHARE x tol x 3 off its side's chord: no bilinear map, the linear method's."""
    from thbcad.methods.quadrilateral import CHORD_SHARE

    corners = np.array([[0.0, 0.0], [2.0, 0.0], [2.5, 1.0], [0.0, 1.2]])
    points = _quadrilateral_samples(corners)
    tol = 1e-4
    diagonal = float(np.hypot(*(points.max(axis=0) - points.min(axis=0))))
    within, beyond = points.copy(), points.copy()
    within[8, 1] -= 0.5 * CHORD_SHARE * tol * diagonal  # outward, below side 0
    beyond[8, 1] -= 3.0 * CHORD_SHARE * tol * diagonal
    near = parameterize(within, tol=tol)
    assert near.method == "bilinear" and near.ok and near.quality.geometric_boundary_error <= tol
    far = parameterize(beyond, tol=tol)
    assert far.method == "linear" and "bilinear" not in [a["method"] for a in far.details["tried"]]


def test_gismo_deformed_square_gets_the_bilinear_map_and_its_exact_curves_when_kept():
    """deformedSquare is the unit square with a non-uniform parameterization of its sides: the bilinear map
    (min SJ 1; the linear fit of the curves' parameters had 0.987).  In a space that keeps its quadratic side
    curves exactly (degree 2, Remark 1) the curves stay the map's sides."""
    from fixtures_path import gismo_file

    path = gismo_file("paper-era/deformedSquare.xml")
    square = parameterize(path, tol=1e-5)
    assert square.method == "bilinear" and square.ok
    assert square.quality.certified_min_scaled_jacobian > 0.9999 and square.quality.geometric_boundary_error < 1e-8
    kept = parameterize(path, tol=1e-5, degree=2)
    assert kept.method == "linear" and kept.exact_boundary and kept.ok


def _zigzag_quadrilateral(tol: float) -> np.ndarray:
    """A quadrilateral whose side 0 zigzags within half the tolerance of its chord on its first half (400 points)
    and runs straight on its second: straight by the chord test, but its chord-length parameters run ahead of the
    position along the side, so the bilinear map misses the tolerance at the samples."""
    from thbcad.methods.quadrilateral import CHORD_SHARE

    corners = np.array([[0.0, 0.0], [2.0, 0.0], [2.5, 1.0], [0.0, 1.2]])
    diagonal = float(np.hypot(2.5, 1.2))
    x = np.linspace(0.0, 1.0, 400, endpoint=False)
    zigzag = np.column_stack([x, np.where(np.arange(x.size) % 2 == 0, 1.0, -1.0) * 0.4 * CHORD_SHARE * tol * diagonal])
    straight = np.column_stack([np.linspace(1.0, 2.0, 5, endpoint=False), np.zeros(5)])
    others = [corners[k] + (np.arange(16) / 16)[:, None] * (corners[(k + 1) % 4] - corners[k]) for k in (1, 2, 3)]
    return np.vstack([zigzag, straight, *others])


def test_a_bilinear_map_that_misses_the_tolerance_does_not_end_the_search(monkeypatch):
    """The zigzag side strays from its chord by less than the tolerance, so as a polyline the bilinear map meets
    it (the geometric figure) and ends auto, although its residual at the samples misses it (a bilinear map runs
    at constant speed, the samples' parameters do not). As samples of curves the residual counts: the bilinear
    attempt is listed, and the fitted maps compete without it (its certified bound, a corner's sine, is above the
    target, which would end auto after the linear attempt although it misses the tolerance). With the linear
    and indirect methods made to fail, auto still tries the indirect method and returns the bilinear map (the
    only map made), not within the tolerance."""
    tol = 1e-4
    points = _zigzag_quadrilateral(tol)
    polyline = parameterize(points, tol=tol)
    assert polyline.method == "bilinear" and polyline.ok and polyline.quality.boundary_error > tol
    assert [a["method"] for a in polyline.details["tried"]] == ["bilinear"]
    result = parameterize(points, tol=tol, samples_of_curves=True)
    attempts = [a["method"] for a in result.details["tried"]]
    assert attempts[0] == "bilinear" and result.details["tried"][0]["fit_residual"] > tol
    assert result.method == "linear" and result.ok

    def boom(*args, **kwargs):
        raise RuntimeError("made to fail")

    monkeypatch.setattr(registry, "linear", boom)
    monkeypatch.setattr(registry, "indirect", boom)
    fallback = parameterize(points, tol=tol, split=False, samples_of_curves=True)
    assert [a["method"] for a in fallback.details["tried"]] == ["bilinear", "linear", "indirect"]
    assert fallback.method == "bilinear" and fallback.quality.certified_regular and not fallback.tolerance_met


def test_the_bilinear_result_is_measured_against_its_own_boundary():
    """The result's boundary is the input's samples at chord-length parameters (its exact side curves kept), so
    the report is what an assessment of the returned map against the returned boundary gives."""
    from fixtures_path import gismo_file
    from thbcad.quality import assess

    result = parameterize(gismo_file("paper-era/deformedSquare.xml"), tol=1e-5)
    assert result.method == "bilinear" and result.boundary.parameterization == "chord"
    assert result.boundary.curves is not None
    again = assess(result.spline, result.boundary, tol=1e-5)
    assert again.boundary_error == pytest.approx(result.quality.boundary_error, abs=1e-15)
    assert again.geometric_boundary_error == pytest.approx(result.quality.geometric_boundary_error, rel=1e-9)
    assert result.quality.boundary_error < 1e-14
