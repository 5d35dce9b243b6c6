"""Tests of the Laplace BEM (paper section 5.2-5.3) and its periodic spline helper.

Convergence tests solve Dirichlet problems with known harmonic solutions on a disk, an ellipse, a square
(corners) and a smooth star, refine the boundary spline (16, 32, 64, 128 elements) and assert the observed
rates of the interior values and of the flux.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from thbcad.errors import BoundaryError, SpaceError
from thbcad.methods.bem import LaplaceBEM, gauss_rule01, harmonic_map, log_gauss_rule
from thbcad.methods.bem.periodic_spline import PeriodicSpline, PeriodicSplineSpace, fit_periodic

TWO_PI = 2 * np.pi
X0 = np.array([1.6, 0.9])  # singularity of the log solution, outside every test domain


# ------------------------------------------------------------------------------------------ test domains
def disk(u):
    return np.stack([np.cos(TWO_PI * u), np.sin(TWO_PI * u)], axis=1)


def ellipse(u):
    return np.stack([np.cos(TWO_PI * u), 0.6 * np.sin(TWO_PI * u)], axis=1)


def star(u):
    th = TWO_PI * u
    r = 1.0 + 0.2 * np.cos(5 * th)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def square(u):
    u = np.mod(u, 1.0) * 4
    s = np.floor(u).astype(int) % 4
    t = u - np.floor(u)
    P = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return P[s] + (P[(s + 1) % 4] - P[s]) * t[:, None]


def _tangent(curve, u, eps=1e-6):
    return (curve(u + eps) - curve(u - eps)) / (2 * eps)


def _normal(curve, u):
    d = _tangent(curve, u)
    n = np.stack([d[:, 1], -d[:, 0]], axis=1)
    return n / np.hypot(n[:, 0], n[:, 1])[:, None]


def solutions(x):
    """x^2 - y^2, e^x cos y, log|x - x0| and their gradients."""
    X, Yc = x[:, 0], x[:, 1]
    dx, dy = X - X0[0], Yc - X0[1]
    r2 = dx * dx + dy * dy
    val = np.stack([X ** 2 - Yc ** 2, np.exp(X) * np.cos(Yc), 0.5 * np.log(r2)], axis=1)
    grad = np.stack([np.stack([2 * X, -2 * Yc], 1),
                     np.stack([np.exp(X) * np.cos(Yc), -np.exp(X) * np.sin(Yc)], 1),
                     np.stack([dx / r2, dy / r2], 1)], axis=1)  # (m, 3, 2)
    return val, grad


DOMAINS = {
    "disk": (disk, ()),
    "ellipse": (ellipse, ()),
    "star": (star, ()),
    "square": (square, (0.0, 0.25, 0.5, 0.75)),
}


def _interior_points(curve, m=300, shrink=0.9, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.random(m)
    s = shrink * np.sqrt(rng.random(m))
    return s[:, None] * curve(u)  # all test domains are star-shaped w.r.t. the origin


def _rates(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


def _problem(curve, corners, n, degree=2, **kw):
    return LaplaceBEM.from_functions(curve, lambda u: solutions(curve(u))[0], corners=corners,
                                     elements=n, degree=degree, **kw)


def _solve(curve, corners, n, degree=2, **kw):
    return _problem(curve, corners, n, degree, **kw).solve()


# ------------------------------------------------------------------------------------------ quadrature
def test_log_gauss_rule_moments():
    """The -log t rule integrates t^k exactly for k < 2q: int_0^1 t^k (-log t) dt = 1/(k+1)^2."""
    for q in (4, 8, 12):
        t, w = log_gauss_rule(q)
        assert np.all((t > 0) & (t < 1)) and np.all(w > 0)
        k = np.arange(2 * q)
        got = (w[None, :] * t[None, :] ** k[:, None]).sum(axis=1)
        np.testing.assert_allclose(got, 1.0 / (k + 1.0) ** 2, rtol=1e-13, atol=1e-15)
    t, w = log_gauss_rule(4)  # a 4-point rule is not exact one degree higher
    assert abs(np.sum(w * t ** 8) - 1.0 / 81) > 1e-8
    # independent known integral: int_0^1 cos(t) (-log t) dt = Si(1)
    from scipy.special import sici
    t, w = log_gauss_rule(8)
    assert abs(np.sum(w * np.cos(t)) - sici(1.0)[0]) < 1e-14


def test_singular_single_layer_on_circle():
    """Known integral: int_{|x|=r} log|x - y| ds_x = 2 pi r log r for |y| = r, so each row of A
    (the B-splines sum to 1) equals -r log r with r the internally scaled radius."""
    for p in (1, 2, 3):
        bem = _problem(disk, (), 32, degree=p)
        A, _ = bem.assemble()
        r = bem.scale  # unit circle scaled by the bounding-box diagonal
        # the spline circle is not exact: compare with the error of its length
        err = np.max(np.abs(A.sum(axis=1) - (-r * np.log(r))))
        assert err < {1: 2e-3, 2: 2e-6, 3: 1e-6}[p], (p, err)
    # convergence with refinement shows the singular rule is not the limiting factor
    errs = []
    for n in (16, 32, 64):
        bem = _problem(disk, (), n, degree=3)
        A, _ = bem.assemble()
        r = bem.scale
        errs.append(np.max(np.abs(A.sum(axis=1) + r * np.log(r))))
    assert np.all(_rates(errs) > 3.5), errs


@pytest.mark.parametrize("flux_space", ["discontinuous", "C0"])
def test_double_layer_and_corner_alpha(flux_space):
    """alpha(v) + int dG/dn ds = 0 at every collocation point (Gauss); alpha = 1/4 at square corners."""
    bem = _problem(square, DOMAINS["square"][1], 24, flux_space=flux_space)
    _, D = bem.assemble()
    np.testing.assert_allclose(D.sum(axis=1) + bem.alpha, 0.0, atol=1e-10)
    np.testing.assert_allclose(bem.corner_angles, np.pi / 2, atol=1e-12)
    at_corner = np.isclose(bem.alpha, 0.25)
    assert at_corner.sum() == (4 if flux_space == "C0" else 0)
    assert np.all(np.isclose(bem.alpha, 0.5) | at_corner)


# ------------------------------------------------------------------------------------------ convergence
# Lower bounds on the mean observed rate over 16 -> 32 -> 64 -> 128 elements, degree 2 (interior values,
# flux), and on the last rate; the boundary fit is O(h^3) in the maximum norm, which limits the asymptotic
# rate (the disk and the ellipse show O(h^4) interior values; the star's last step is slower).
# Final bounds: errors at 128 elements.
RATE_BOUNDS = {
    "disk": (3.5, 2.8, 3.5, 2e-6, 1e-4),
    "ellipse": (3.5, 2.8, 3.5, 2e-6, 1e-4),
    "star": (3.0, 2.7, 2.5, 3e-5, 3e-3),
    "square": (3.5, 2.0, 3.0, 2e-6, 2e-3),  # max-norm flux next to the corners converges more slowly
}


@pytest.mark.parametrize("name", list(DOMAINS))
def test_convergence(name):
    curve, corners = DOMAINS[name]
    Y = _interior_points(curve)
    yv, _ = solutions(Y)
    # flux checked away from corners (g is defined there only as one-sided limits)
    u = (np.arange(400) + 0.5) / 400
    xb = curve(u)
    _, gb = solutions(xb)
    gex = np.einsum("mkd,md->mk", gb, _normal(curve, u))
    ev, eg = [], []
    for n in (16, 32, 64, 128):
        bem = _solve(curve, corners, n)
        ev.append(np.max(np.abs(bem.evaluate(Y) - yv), axis=0))
        eg.append(np.max(np.abs(bem.flux(u) - gex), axis=0))
    ev, eg = np.array(ev), np.array(eg)
    if name == "square":  # x^2 - y^2: flux piecewise linear, reproduced up to round-off
        assert ev[:, 0].max() < 1e-9 and eg[:, 0].max() < 1e-8
        ev, eg = ev[:, 1:], eg[:, 1:]
    rv = _rates(ev).mean(axis=0)
    rg = _rates(eg).mean(axis=0)
    print(f"\n{name}: interior errors\n{ev}\nrates {_rates(ev)}\nflux errors\n{eg}\nrates {_rates(eg)}")
    b_v, b_g, b_last, e_v, e_g = RATE_BOUNDS[name]
    assert np.all(rv > b_v), (rv, ev)
    assert np.all(rg > b_g), (rg, eg)
    assert np.all(_rates(ev)[-1] > b_last), ev
    assert ev[-1].max() < e_v and eg[-1].max() < e_g, (ev[-1], eg[-1])


def test_degrees_rates_on_ellipse():
    """Degree 1 (a polygon: every collocation point is a kink with its own alpha) converges at rate 2,
    degree 3 at rate 4 in the interior."""
    Y = _interior_points(ellipse)
    yv, _ = solutions(Y)
    for p, bound in ((1, 1.8), (3, 3.7)):
        ev = [np.max(np.abs(_solve(ellipse, (), n, degree=p).evaluate(Y) - yv)) for n in (16, 32, 64)]
        r = _rates(ev)
        print(f"degree {p}: interior errors {ev} rates {r}")
        assert r.mean() > bound, (p, ev)


@pytest.mark.parametrize("name", ["ellipse", "square", "star"])
def test_near_boundary_points(name):
    """Points within 1e-3 (down to 1e-6) of the boundary are as accurate as the boundary data."""
    curve, corners = DOMAINS[name]
    bem = _solve(curve, corners, 128)
    rng = np.random.default_rng(3)
    u = rng.random(600)
    if corners:  # stay away from the corner itself, where the inward normal is undefined
        u = np.floor(u * 4) / 4 + 0.02 + 0.21 * rng.random(600)
    # offsets along the normal of the fitted boundary spline (the domain the BEM actually solves on)
    x = bem.boundary(u)
    d = bem.boundary(u, 1)
    nrm = np.stack([d[:, 1], -d[:, 0]], 1) / np.hypot(d[:, 0], d[:, 1])[:, None]
    # the Dirichlet data are a spline fit: their error bounds what any point near the boundary can achieve
    ub = np.random.default_rng(4).random(4000)
    data_err = np.max(np.abs(bem.dirichlet(ub) - solutions(curve(ub))[0]))
    inner = _interior_points(curve)
    inner_err = np.max(np.abs(bem.evaluate(inner) - solutions(inner)[0]))
    bound = 1.5 * (data_err + inner_err)
    print(f"\n{name}: data error {data_err:.2e}, interior error {inner_err:.2e}")
    for delta in (1e-3, 1e-4, 1e-6):
        Y = x - delta * nrm
        err = np.max(np.abs(bem.evaluate(Y) - solutions(Y)[0]))
        print(f"  distance {delta:.0e}: error {err:.2e}")
        assert err < bound, (name, delta, err, bound)
        assert err < {"ellipse": 1e-5, "square": 2e-5, "star": 3e-4}[name]
    # and the graded rule matters: the plain Gauss rule would be far off at 1e-4
    plain = LaplaceBEM(bem.boundary, bem.dirichlet, near_factor=0.0).solve()
    Y = x - 1e-4 * nrm
    assert np.max(np.abs(plain.evaluate(Y) - solutions(Y)[0])) > 1e-3


def test_tree_matches_direct():
    bem = _solve(star, (), 200)
    Y = _interior_points(star, m=3000, shrink=0.999, seed=5)
    a = bem.evaluate(Y, method="direct")
    b = bem.evaluate(Y, method="tree")
    assert np.max(np.abs(a - b)) < 1e-9
    assert np.max(np.abs(b - solutions(Y)[0])) < 3e-5


# ------------------------------------------------------------------------------------------ harmonic map
def _square_ring(k=20):
    t = np.arange(k) / k
    sides = [np.stack([t, 0 * t], 1), np.stack([1 + 0 * t, t], 1), np.stack([1 - t, 1 + 0 * t], 1),
             np.stack([0 * t, 1 - t], 1)]
    return np.vstack(sides), np.array([0, k, 2 * k, 3 * k])


def test_harmonic_map_of_square_is_identity():
    pts, corners = _square_ring(20)
    hm = harmonic_map(pts, pts, corners, elements=40)
    Y = np.random.default_rng(0).random((500, 2)) * 0.998 + 0.001
    np.testing.assert_allclose(hm.evaluate(Y), Y, atol=1e-10)


def test_harmonic_map_affine_and_rotated_start():
    """An affine image of the square with the induced correspondence maps back by the inverse affine map;
    the ring may start anywhere (corners need not include index 0)."""
    pts, corners = _square_ring(16)
    M = np.array([[2.0, 0.5], [-0.3, 1.2]])
    X = pts @ M.T + [3.0, -1.0]
    shift = 7
    X, T = np.roll(X, -shift, axis=0), np.roll(pts, -shift, axis=0)
    hm = harmonic_map(X, T, (corners - shift) % len(pts), elements=32, degree=3)
    uv = np.random.default_rng(1).random((300, 2)) * 0.99 + 0.005
    np.testing.assert_allclose(hm.evaluate(uv @ M.T + [3.0, -1.0]), uv, atol=1e-9)


def test_harmonic_map_disk_is_univalent_and_accurate():
    """Disk with 4 corners at the quarter points: the image of a polar grid keeps its orientation."""
    n = 400
    th = TWO_PI * np.arange(n) / n
    X = np.stack([np.cos(th), np.sin(th)], 1)
    s = (np.arange(n) % 100) / 100
    side = np.arange(n) // 100
    T = np.choose(side[:, None], [np.stack([s, 0 * s], 1), np.stack([1 + 0 * s, s], 1),
                                  np.stack([1 - s, 1 + 0 * s], 1), np.stack([0 * s, 1 - s], 1)])
    hm = harmonic_map(X, T, [0, 100, 200, 300], elements=120)
    r, a = np.meshgrid(np.linspace(0.05, 0.99, 30), np.linspace(0, TWO_PI, 121)[:-1], indexing="ij")
    h = hm.evaluate(np.stack([r * np.cos(a), r * np.sin(a)], -1).reshape(-1, 2)).reshape(30, 120, 2)
    assert h.min() > 0 and h.max() < 1
    # Jacobian sign of the map from polar grid cells: cross product of finite differences > 0
    dr = h[1:, :-1] - h[:-1, :-1]
    da = np.roll(h, -1, axis=1)[:-1, :-1] - h[:-1, :-1]
    assert np.all(dr[..., 0] * da[..., 1] - dr[..., 1] * da[..., 0] > 0)


@pytest.mark.parametrize("case", ["cw", "corners3", "order", "targets", "closing", "elements", "nan"])
def test_harmonic_map_bad_input(case):
    pts, corners = _square_ring(10)
    T = pts.copy()
    kwargs = {}
    if case == "cw":
        pts, T, corners = pts[::-1].copy(), T[::-1].copy(), (len(pts) - 1 - corners)
    elif case == "corners3":
        corners = corners[:3]
    elif case == "order":
        corners = corners[[0, 2, 1, 3]]
    elif case == "targets":
        T = T * 0.5
    elif case == "closing":
        pts, T = np.vstack([pts, pts[:1]]), np.vstack([T, T[:1]])
    elif case == "elements":
        kwargs["elements"] = 400
    elif case == "nan":
        pts[3, 0] = np.nan
    with pytest.raises(BoundaryError) as info:
        harmonic_map(pts, T, corners, **kwargs)
    assert len(str(info.value)) > 20


# ------------------------------------------------------------------------------------------ periodic splines
@settings(max_examples=25, deadline=None)
@given(p=st.integers(1, 4), seed=st.integers(0, 10_000))
def test_periodic_space_partition_of_unity_and_derivative(p, seed):
    rng = np.random.default_rng(seed)
    E = int(rng.integers(p + 2, 12))
    br = np.sort(rng.choice(np.arange(1, 200), E, replace=False)) / 200.0 - 0.3
    mult = rng.integers(1, p + 2, E)
    space = PeriodicSplineSpace(br, p, mult)
    assert space.num_functions == mult.sum()
    u = rng.random(200) * 3 - 1
    M = space.design_matrix(u).toarray()
    np.testing.assert_allclose(M.sum(axis=1), 1.0, atol=1e-12)
    assert M.min() > -1e-12
    c = rng.standard_normal((space.num_functions, 2))
    f = PeriodicSpline(space, c)
    np.testing.assert_allclose(f(u + 1.0), f(u), atol=1e-12)
    # derivative vs. central difference away from breakpoints
    e, t = space.locate(u)
    ok = (t > 0.01) & (t < 0.99)
    h = 1e-6 * space.h[e[ok]]
    fd = (f(u[ok] + h) - f(u[ok] - h)) / (2 * h)[:, None]
    np.testing.assert_allclose(f(u[ok], 1), fd, rtol=1e-5, atol=1e-5 * np.abs(c).max() / space.h.min())
    assert space.greville().size == space.num_functions


def test_fit_interpolates_corners_and_reproduces_splines():
    space = PeriodicSplineSpace(np.arange(12) / 12, 3, np.array([3, 1, 1, 3, 1, 1, 3, 1, 1, 3, 1, 1]))
    c = np.random.default_rng(0).standard_normal((space.num_functions, 2))
    f = PeriodicSpline(space, c)
    tq, _ = gauss_rule01(5)
    u = (space.a[:, None] + tq * space.h[:, None]).ravel()
    g = fit_periodic(space, u, f(u))
    np.testing.assert_allclose(g.coefficients, c, atol=1e-10)
    with pytest.raises(SpaceError):
        fit_periodic(space, u[:5], f(u[:5]))
    # as many samples as functions but badly placed (none in some supports): refused, not silently wrong
    with pytest.raises(SpaceError):
        uu = np.linspace(0, 0.5, space.num_functions + 10)
        fit_periodic(space, uu, f(uu))


# ------------------------------------------------------------------------------- nearly singular evaluation
@pytest.mark.parametrize("name", ["ellipse", "star"])
def test_product_rule_matches_graded_rule_near_the_boundary(name):
    """The complex-polynomial product rule (default) and the graded subdivision agree to 1e-7 at points
    1e-2 ... 1e-9 from the boundary, and both match the exact solution to the discretisation error."""
    geo = {"ellipse": ellipse, "star": star}[name]

    def data(u):
        x = geo(u)
        return np.stack([x[:, 0] ** 2 - x[:, 1] ** 2, np.exp(x[:, 0]) * np.cos(x[:, 1])], axis=1)

    fast = LaplaceBEM.from_functions(geo, data, elements=96, degree=3).solve()
    slow = LaplaceBEM.from_functions(geo, data, elements=96, degree=3, near_method="graded").solve()
    u = np.random.default_rng(3).random(300)
    x, d = fast.boundary(u), fast.boundary(u, 1)
    n = np.c_[d[:, 1], -d[:, 0]] / np.linalg.norm(d, axis=1)[:, None]
    for dist in (1e-2, 1e-4, 1e-6, 1e-9):
        Y = x - dist * n
        hf, hs = fast.evaluate(Y), slow.evaluate(Y)
        exact = np.stack([Y[:, 0] ** 2 - Y[:, 1] ** 2, np.exp(Y[:, 0]) * np.cos(Y[:, 1])], axis=1)
        assert np.abs(hf - hs).max() < 1e-7
        assert np.abs(hf - exact).max() < 2e-5


def test_constant_data_is_reproduced_at_near_points():
    """f = 1: the double layer's exact constant -1 (interior) and flux 0 give h = 1 to round-off, also at
    points 1e-10 from the boundary (the product rule's 2 pi i branch correction between panel and chord)."""
    bem = LaplaceBEM.from_functions(star, lambda u: np.ones((u.size, 1)), elements=64, degree=2).solve()
    u = np.random.default_rng(4).random(2000)
    x, d = bem.boundary(u), bem.boundary(u, 1)
    n = np.c_[d[:, 1], -d[:, 0]] / np.linalg.norm(d, axis=1)[:, None]
    for dist in (1e-3, 1e-6, 1e-10):
        assert np.abs(bem.evaluate(x - dist * n) - 1.0).max() < 1e-9


# ------------------------------------------------------------------------------------- exact side curves
def _square_curves(A, c):
    from thbcad.geometry.curves import BSplineCurve

    P = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], float) @ np.asarray(A).T + c
    return [BSplineCurve(1, [0, 0, 1, 1], P[k:k + 2]) for k in range(4)]


def test_curves_affine_square_gives_affine_map_near_boundary():
    """Four straight sides (an affine image of the square): h is the inverse affine map, also 1e-7 from sides."""
    from thbcad.methods.bem import harmonic_map_from_curves

    A, c = np.array([[2.0, 0.5], [0.3, 1.5]]), np.array([3.0, -1.0])
    hm = harmonic_map_from_curves(_square_curves(A, c), elements=64, degree=2)
    assert hm.fit_deviation < 1e-13 and hm.kink_parameters.size == 0
    assert np.allclose(np.degrees(hm.bem.corner_angles).sum(), 360.0)
    rng = np.random.default_rng(5)
    uv = np.vstack([rng.random((500, 2)), np.c_[rng.random(200), np.full(200, 1e-7)],
                    np.c_[np.full(200, 1 - 1e-7), rng.random(200)]])
    x = uv @ A.T + c
    assert np.abs(hm.evaluate(x) - uv).max() < 1e-6


def test_curves_austria_exact_with_kink():
    """AustriaSmooth: rho reproduces the curves to round-off; the double knot inside side 2 is a kink
    (interior angle 206.57 degrees) and a corner of the BEM."""
    from fixtures_path import gismo_file
    from thbcad.boundary import Boundary
    from thbcad.methods.bem import harmonic_map_from_curves

    b = Boundary.from_file(gismo_file("paper-era/AustriaSmooth.xml"))
    hm = harmonic_map_from_curves(b.curves, elements=200, degree=2)
    assert hm.fit_deviation < 1e-13
    assert hm.kink_parameters.size == 1
    ang = np.degrees(hm.bem.corner_angles)
    assert ang.size == 5 and np.isclose(ang.max(), 206.565, atol=1e-2)
    # h at points 1e-7 diagonals inside sides 0..3 is f (the side of the square) up to the BEM's discretisation
    # error, which falls as the panels are refined
    errs = []
    for el in (200, 400):
        hm = harmonic_map_from_curves(b.curves, elements=el, degree=2)
        s = hm.side_breaks
        t = np.linspace(0.01, 0.99, 150)
        u = np.concatenate([s[k] + (s[k + 1] - s[k]) * t for k in range(4)])
        x, d = hm.bem.boundary(u), hm.bem.boundary(u, 1)
        n = np.c_[d[:, 1], -d[:, 0]] / np.linalg.norm(d, axis=1)[:, None]
        errs.append(np.abs(hm.evaluate(x - 1e-7 * b.diagonal * n) - hm.bem.dirichlet(u)).max())
    print("Austria |h - f| at 1e-7 from the boundary, 200 / 400 elements:", errs)
    assert errs[0] < 6e-4 and errs[1] < 1.5e-4 and errs[1] < errs[0] / 3
