"""The certified lower bound of the scaled Jacobian (thbcad.quality_scaled) against exact values and dense
samples: affine maps (SJ constant and known), a bilinear trapezoid (closed-form minimum), random perturbations
of the identity, folded maps (no bound), translated and nearly degenerate maps (the round-off terms)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from thbcad import THBSpace, THBSpline, quality
from thbcad.quality_scaled import MIN_SUBCELLS, UNIT_ROUNDOFF

#: how close the bound must come to a constant SJ (affine maps): the round-off terms only, which grow with the
#: degree (the evaluator model's kappa = 4 (p+1)(q+1) 2^(p+q); 5e-7 measured at degree (4, 4), 3e-12 at (1, 1))
AFFINE_RTOL = 2e-6


def refined_space(degree: tuple[int, int], elements: tuple[int, int], levels: int) -> THBSpace:
    """A THB space refined ``levels`` times towards the corner (0, 0) (the cells below u, v < 0.4)."""
    space = THBSpace(degree=degree, elements=elements)
    for _ in range(levels):
        cells = space.leaf_cells()
        b = space.cell_bounds(cells)
        mark = (cells[:, 0] == cells[:, 0].max()) & (b[:, 0] < 0.4) & (b[:, 2] < 0.4)
        space = space.refine([tuple(int(x) for x in c) for c in cells[mark]])
    return space


def fitted(space: THBSpace, func) -> THBSpline:
    """Least-squares fit of func on (p+2) x (q+2) points per leaf cell: exact (to round-off) when the space
    holds func."""
    p, q = space.degree
    xu, xv = (np.arange(p + 2) + 0.5) / (p + 2), (np.arange(q + 2) + 0.5) / (q + 2)
    pts = []
    for u0, u1, v0, v1 in space.cell_bounds(space.leaf_cells()):
        uu, vv = np.meshgrid(u0 + (u1 - u0) * xu, v0 + (v1 - v0) * xv, indexing="ij")
        pts.append(np.stack([uu.ravel(), vv.ravel()], 1))
    uv = np.concatenate(pts)
    coef, *_ = np.linalg.lstsq(space.evaluate(uv).toarray(), func(uv), rcond=None)
    return THBSpline(space, coef)


def dense_cell_minimum(spline: THBSpline, k: int = 17) -> np.ndarray:
    """Smallest SJ on a k x k grid (corners included) of each leaf cell, straight from spline.jacobian."""
    out = []
    x = np.linspace(0.0, 1.0, k)
    for u0, u1, v0, v1 in spline.space.cell_bounds(spline.space.leaf_cells()):
        uu, vv = np.meshgrid(u0 + (u1 - u0) * x, v0 + (v1 - v0) * x, indexing="ij")
        jac = spline.jacobian(np.stack([uu.ravel(), vv.ravel()], 1))
        su, sv = jac[:, :, 0], jac[:, :, 1]
        det = su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
        out.append((det / (np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1))).min())
    return np.array(out)


# ------------------------------------------------------------------------------------------- affine maps
@settings(max_examples=20, deadline=None)
@given(
    degree=st.tuples(st.integers(1, 4), st.integers(1, 4)),
    levels=st.integers(0, 2),
    angle=st.floats(0.05, np.pi - 0.05),
    rotation=st.floats(0.0, 2 * np.pi),
    stretch=st.floats(0.05, 20.0),
    size=st.floats(1e-3, 1e3),
    shift=st.floats(-100.0, 100.0),
)
@example(degree=(4, 4), levels=0, angle=0.0625, rotation=0.0, stretch=0.0625, size=1.0, shift=0.0)  # found by CI
def test_affine_map_bound_is_its_constant_scaled_jacobian(degree, levels, angle, rotation, stretch, size, shift):
    """x = A (u, v) + b (b = shift * size): SJ = det A / (|A e1| |A e2|) = sin(angle between the columns)
    everywhere; the bound is at most that (and at most the dense samples) and within AFFINE_RTOL of it, times
    1 + |b| / size (the round-off terms grow with the coefficients' size beside the map's) and times
    max(1, stretch)^2 / (stretch sin(angle)) (they are relative to the largest |s_u| |s_v|, not to det J: a thin,
    skewed map has a det J that small beside them; degree (4, 4), stretch and angle 0.0625: 2.9e-6)."""
    c, s = np.cos(rotation), np.sin(rotation)
    cols = size * np.array([[1.0, stretch * np.cos(angle)], [0.0, stretch * np.sin(angle)]])
    a = np.array([[c, -s], [s, c]]) @ cols
    exact = np.sin(angle)
    spline = fitted(refined_space(degree, (3, 2), levels), lambda uv: uv @ a.T + shift * size)
    rep = quality.assess(spline)
    assert rep.certified_regular
    bound = rep.certified_min_scaled_jacobian
    assert bound <= rep.min_scaled_jacobian
    assert bound <= exact * (1 + 1e-12)
    conditioning = max(1.0, stretch) ** 2 / (stretch * exact)
    assert bound >= exact * (1 - AFFINE_RTOL * (1 + abs(shift)) * conditioning)
    cells = rep.scaled_jacobian_bound.cell_bounds
    assert cells.shape == (spline.space.num_leaf_cells,) and np.all(cells >= bound)


# ------------------------------------------------------------------------------------- a bilinear trapezoid
@pytest.mark.parametrize("degree", [(1, 1), (3, 2)])
@pytest.mark.parametrize("a", [0.3, 2.0, 4.0])
def test_bilinear_trapezoid_closed_form_minimum(degree, a):
    """Corners (0,0), (1,0), (0,1), (a,1): s_u = (1 + (a-1) v, 0), s_v = ((a-1) u, 1), det J = 1 + (a-1) v, so
    SJ = 1 / sqrt(1 + (a-1)^2 u^2) with the minimum 1 / sqrt(1 + (a-1)^2) on the side u = 1. The default
    subdivision brings the bound within its 5 % target; more subdivision within 0.1 %."""
    def trapezoid(uv):
        u, v = uv[:, 0], uv[:, 1]
        return np.stack([u * (1 + (a - 1) * v), v], 1)

    exact = 1 / np.sqrt(1 + (a - 1) ** 2)
    spline = fitted(THBSpace(degree=degree, elements=(2, 2)), trapezoid)
    rep = quality.assess(spline)
    bound = rep.certified_min_scaled_jacobian
    assert bound <= rep.min_scaled_jacobian and bound <= exact
    assert bound >= 0.95 * exact
    tight = quality.scaled_jacobian_bound(spline, rel_gap=1e-3, max_rounds=12, budget=200)
    assert exact * (1 - 1e-3) <= tight.value <= exact
    assert tight.sampled == pytest.approx(exact, rel=1e-12)  # the minimum is at the corner (1, 0)
    assert tight.value >= bound


def test_subdivision_only_tightens_and_respects_its_budget():
    def bent(uv):
        u, v = uv[:, 0], uv[:, 1]
        return np.stack([u * (1 + v) + 0.3 * v**2, v + 0.2 * u**3], 1)

    spline = fitted(THBSpace(degree=(3, 3), elements=(2, 2)), bent)
    none = quality.scaled_jacobian_bound(spline, max_rounds=0)
    some = quality.scaled_jacobian_bound(spline)
    more = quality.scaled_jacobian_bound(spline, rel_gap=1e-3, max_rounds=10, budget=100)
    assert none.rounds == 0 and none.subcells == 0
    assert none.value <= some.value <= more.value <= dense_cell_minimum(spline, 41).min()
    assert some.subcells <= spline.space.num_leaf_cells + MIN_SUBCELLS
    assert more.subcells <= 100 * spline.space.num_leaf_cells + MIN_SUBCELLS
    assert np.all(none.cell_bounds <= more.cell_bounds)


# ------------------------------------------------------------------------- random perturbations of identity
_SPACE = refined_space((3, 3), (4, 4), 1)
_IDENTITY = fitted(_SPACE, lambda uv: uv.copy()).coefficients
_INNER = np.setdiff1d(np.arange(_SPACE.num_functions), _SPACE.boundary_functions())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), amp=st.floats(0.0, 0.2), scale=st.sampled_from([1.0, 1e-3, 1e4]))
def test_bound_never_exceeds_dense_samples_cell_by_cell(seed, amp, scale):
    """Random interior perturbations of the identity: on every leaf cell the cell's bound is at most the
    smallest SJ on a 17 x 17 grid of that cell, and the map's bound is the smallest cell bound."""
    rng = np.random.default_rng(seed)
    c = _IDENTITY.copy()
    c[_INNER] += amp * rng.uniform(-1, 1, (_INNER.size, 2))
    spline = THBSpline(_SPACE, scale * c)
    rep = quality.assess(spline)
    if not rep.certified_regular:
        assert rep.certified_min_scaled_jacobian is None
        return
    b = rep.scaled_jacobian_bound
    per_cell = dense_cell_minimum(spline)
    assert np.all(b.cell_bounds <= per_cell)
    assert b.value == b.cell_bounds.min() <= min(rep.min_scaled_jacobian, b.sampled)  # both sample the minimum
    assert b.value > 0


# ------------------------------------------------------------------------------------- no bound, reasons
def test_folded_map_has_no_bound_and_says_why():
    """x = u^3 - 1.5 (a + b) u^2 + 3 a b u, y = v: det J = 3 (u - a)(u - b) < 0 between a and b."""
    def fold(uv):
        u, v = uv[:, 0], uv[:, 1]
        return np.stack([u**3 - 1.5 * 0.9 * u**2 + 3 * 0.2 * u, v], 1)

    rep = quality.assess(fitted(THBSpace(degree=(3, 3), elements=(4, 4)), fold))
    assert not rep.certified_regular and rep.certified_min_scaled_jacobian is None
    d = rep.to_dict()
    assert d["certified_min_scaled_jacobian"] is None
    assert "not certified regular" in d["scaled_jacobian_bound"]["reason"]
    assert "with det J <= 0 found" in d["scaled_jacobian_bound"]["reason"]
    assert np.isnan(rep.scaled_jacobian_bound.cell_bounds).all()


def test_report_shows_the_bound_beside_the_sampled_minimum():
    spline = fitted(refined_space((2, 2), (3, 3), 1), lambda uv: np.stack([uv[:, 0] + 0.1 * uv[:, 1] ** 2,
                                                                           uv[:, 1]], 1))
    d = quality.assess(spline).to_dict()
    assert 0 < d["certified_min_scaled_jacobian"] <= d["min_scaled_jacobian"]
    info = d["scaled_jacobian_bound"]
    assert info["reason"] is None and info["value"] == d["certified_min_scaled_jacobian"]
    assert d["certified_min_scaled_jacobian"] <= info["sampled"] and 0 <= info["roundoff"] < 1e-6


# ------------------------------------------------------------------------------------- round-off terms
def test_nearly_degenerate_affine_map():
    """Columns 1e-7 rad apart: SJ = sin(1e-7). The round-off terms are ~1e-9 of |s_u| |s_v|, so ~1e-2 of det J
    here: the bound stays below sin(1e-7) and within 5 % of it, and says how much round-off took."""
    t = 1e-7
    a = np.array([[1.0, np.cos(t)], [0.0, np.sin(t)]])
    spline = fitted(THBSpace(degree=(3, 3), elements=(3, 3)), lambda uv: uv @ a.T)
    b = quality.scaled_jacobian_bound(spline)
    assert np.sin(t) * 0.95 <= b.value <= np.sin(t)
    assert 1e-3 < b.roundoff < 0.05 and b.value <= np.sin(t) * (1 - b.roundoff) * (1 + 1e-9)


@pytest.mark.parametrize("degree", [(1, 1), (3, 3), (5, 5), (2, 5)])
def test_evaluator_round_off_model_holds_on_translated_maps(degree):
    """The one modelled quantity, the basis evaluation's error (E): the node values of s_u, s_v of a map
    translated by 1e6 differ from those of the map itself (equal in exact arithmetic) by at most
    (kappa u + gamma_m) S, S from CellPolynomials.roundoff_scales. (Measured: at most 1.4, 19, 794, 29 u S for
    these degrees, 46 to 215 times below the model.)"""
    spline = fitted(refined_space(degree, (3, 3), 2),
                    lambda uv: np.stack([uv[:, 0] + 0.1 * uv[:, 1] ** 2, uv[:, 1] - 0.05 * uv[:, 0] ** 3], 1))
    here = quality.CellPolynomials(spline)
    moved = quality.CellPolynomials(THBSpline(spline.space, spline.coefficients + 1e6))
    p, q = degree
    scale_u, scale_v, terms = moved.roundoff_scales
    factor = (4 * (p + 1) * (q + 1) * 2 ** (p + q) + terms) * UNIT_ROUNDOFF
    for a, b, scale in zip(here.node_values, moved.node_values, (scale_u, scale_v)):
        diff = np.abs(a - b).max(axis=-1)
        assert np.all(diff <= factor * scale)
        assert diff.max() > 0.1 * UNIT_ROUNDOFF * scale.max()  # the translation does cost round-off: the test sees it


def test_translation_costs_only_its_round_off():
    rng = np.random.default_rng(3)
    c = _IDENTITY.copy()
    c[_INNER] += 0.03 * rng.uniform(-1, 1, (_INNER.size, 2))
    here = quality.scaled_jacobian_bound(THBSpline(_SPACE, c))
    moved = quality.scaled_jacobian_bound(THBSpline(_SPACE, c + 1e4))
    assert moved.roundoff > here.roundoff
    assert here.value * (1 - 1e-3) <= moved.value <= here.value * (1 + 1e-12)
