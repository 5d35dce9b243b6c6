"""Tests of thbcad.domains (the sample-domain catalog) and of the thbcad pytest plugin.

Validity is checked independently of thbcad.boundary: simplicity with shapely, orientation with the shoelace
formula, convexity at the corners with atan2 angles. Areas and shape facts are compared with closed forms.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from thbcad import Boundary, domains
from thbcad.errors import BoundaryError

pytest_plugins = ["pytester"]

PROPERTY = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


# ---------------------------------------------------------------------------------------------- independent checks
def shoelace(p: np.ndarray) -> float:
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def interior_angles(p: np.ndarray, idx) -> np.ndarray:
    """Interior angle (degrees) of the CCW ring p at vertices idx: from the outgoing edge to the reversed
    incoming edge, counter-clockwise."""
    idx = np.asarray(idx)
    a = np.arctan2(*(p[(idx + 1) % len(p)] - p[idx])[:, ::-1].T)
    b = np.arctan2(*(p[(idx - 1) % len(p)] - p[idx])[:, ::-1].T)
    return np.degrees(np.mod(b - a, 2 * np.pi))


def assert_valid(points: np.ndarray, corners, smooth: bool = False) -> None:
    points = np.asarray(points)
    assert points.ndim == 2 and points.shape[1] == 2 and len(points) >= 4
    assert np.all(np.isfinite(points))
    assert shapely.LinearRing(points).is_simple, "boundary self-intersects"
    assert shapely.Polygon(points).is_valid
    assert shoelace(points) > 0, "boundary is clockwise"
    c = np.asarray(corners)
    assert c.shape == (4,) and c[0] == 0 and np.all(np.diff(c) > 0) and c[-1] < len(points)
    ang = interior_angles(points, c)
    assert np.all(ang > 1.0), ang
    if smooth:
        assert np.all((ang > 150.0) & (ang < 180.0)), ang  # tends to 180 under refinement
    else:
        assert np.all(ang < 179.0), ang


def assert_boundary_matches(b: Boundary, smp: domains.DomainSample) -> None:
    """Boundary.from_points kept the sampled ring and corners as they are (CCW, corner 0 first)."""
    np.testing.assert_array_equal(b.points, smp.points)
    assert b.corners.tolist() == list(smp.corners)
    np.testing.assert_allclose(b.corner_angles, interior_angles(smp.points, smp.corners), atol=1e-9)


# ---------------------------------------------------------------------------------------------- catalog
def test_catalog_lists_the_required_domains_with_tags():
    required = {
        "unit_square", "wiggly_rectangle", "quarter_annulus", "jigsaw_piece", "distorted_puzzle_piece",
        "rounded_rectangle", "hexagon", "c_channel", "airfoil_box", "gear_tooth_space", "coastline",
    }
    assert required <= set(domains.CATALOG)
    for spec in domains.list_domains():
        assert spec.difficulty in ("easy", "medium", "hard")
        assert spec.method in ("linear", "nonlinear", "indirect")
        assert spec.description and callable(spec.function)
    order = [("easy", "medium", "hard").index(s.difficulty) for s in domains.list_domains()]
    assert order == sorted(order)
    assert [s.name for s in domains.list_domains("hard")] == ["distorted_puzzle_piece", "coastline"]
    assert {s.name for s in domains.list_domains(method="linear", difficulty="easy")} == {
        "unit_square", "wiggly_rectangle", "quarter_annulus", "hexagon"}
    with pytest.raises(KeyError, match="known domains"):
        domains.get("no_such_domain")
    with pytest.raises(TypeError, match="no parameter"):
        domains.sample("hexagon", depth=3)


def test_every_catalog_domain_is_valid(thbcad_domain, thbcad_domain_spec):
    """Uses the plugin's own fixtures: one test per catalog entry."""
    smp = thbcad_domain_spec.sample()
    assert_valid(smp.points, smp.corners, smooth=thbcad_domain_spec.smooth_corners)
    assert_boundary_matches(thbcad_domain, smp)
    assert isinstance(thbcad_domain, Boundary)


SAMPLED = [name for name, spec in domains.CATALOG.items() if "n" in spec.defaults]  # coastline: its vertices


def test_only_the_coastline_has_no_density():
    assert set(domains.CATALOG) - set(SAMPLED) == {"coastline"}


@pytest.mark.parametrize("name", SAMPLED)
@pytest.mark.parametrize("n", [40, 1000])
def test_valid_at_other_densities(name, n):
    smp = domains.sample(name, n=n)
    assert_valid(smp.points, smp.corners, smooth=domains.get(name).smooth_corners)
    if n >= 1000:
        assert abs(len(smp.points) - n) <= 0.1 * n


def test_smooth_corners_are_smooth_on_the_exact_curve():
    out = domains.outline("rounded_rectangle")
    for k in out.corner_segments:
        before, after = out.segments[k - 1], out.segments[k]
        t_in = before.evaluate(np.array([1.0]))[0] - before.evaluate(np.array([1.0 - 1e-6]))[0]
        t_out = after.evaluate(np.array([1e-6]))[0] - after.evaluate(np.array([0.0]))[0]
        cross = t_in[0] * t_out[1] - t_in[1] * t_out[0]
        assert abs(cross) / (np.linalg.norm(t_in) * np.linalg.norm(t_out)) < 1e-5
        assert np.dot(t_in, t_out) > 0
    # on the polygon the corner angle tends to 180 from below as the sampling gets denser
    a1 = interior_angles(domains.sample("rounded_rectangle", n=200).points, domains.sample("rounded_rectangle", n=200).corners)
    s2 = domains.sample("rounded_rectangle", n=800)
    a2 = interior_angles(s2.points, s2.corners)
    assert np.all(a1 < a2) and np.all(a2 < 180.0)
    np.testing.assert_allclose(180.0 - a2, (180.0 - a1) / 4, rtol=0.1)


# ---------------------------------------------------------------------------------------------- closed forms
def test_areas_match_closed_forms():
    big = dict(n=20000)
    cases = {
        ("unit_square", ()): 1.0,
        ("hexagon", (("radius", 2.0),)): 1.5 * math.sqrt(3) * 4.0,
        ("quarter_annulus", ()): math.pi / 4 * (4.0 - 1.0),
        ("c_channel", ()): math.pi * (1.0 - 0.36) * 300 / 360,
        ("rounded_rectangle", ()): 2.0 * 1.0 - (4 - math.pi) * 0.09,
        ("wiggly_rectangle", (("waves", 5), ("amplitude", 0.2))): 1.0,  # the taper times the sine integrates to 0
        ("jigsaw_piece", (("sides", ("tab", "blank", "flat", "flat")),)): 1.0,  # tab and blank cancel
    }
    for (name, sizes), exact in cases.items():
        area = shoelace(domains.sample(name, **dict(sizes), **big).points)
        assert area == pytest.approx(exact, rel=2e-7), name


def test_polygon_area_converges_at_second_order():
    exact = 2.0 - (4 - math.pi) * 0.09
    err = [exact - shoelace(domains.sample("rounded_rectangle", n=n).points) for n in (400, 800, 1600)]
    assert err[0] > 0  # the polygon is inscribed in the convex outline
    rates = [math.log2(err[i] / err[i + 1]) for i in range(2)]
    assert rates == pytest.approx([2.0, 2.0], abs=0.05)


def test_jigsaw_knob_area_is_linear_in_depth():
    knob = [shoelace(domains.sample("jigsaw_piece", depth=d, sides=("tab", "flat", "flat", "flat"), n=20000).points)
            - 1.0 for d in (0.1, 0.2, 0.3)]
    assert knob[0] > 0.01
    np.testing.assert_allclose(np.array(knob) / np.array([0.1, 0.2, 0.3]), knob[0] / 0.1, rtol=1e-6)
    blank = shoelace(domains.sample("jigsaw_piece", depth=0.2, sides=("blank", "flat", "flat", "flat"),
                                    n=20000).points) - 1.0
    assert blank == pytest.approx(-knob[1], rel=1e-6)
    # the default boundary piece has one flat side: its points on side 0 all have y == 0
    smp = domains.sample("jigsaw_piece")
    assert np.all(smp.points[: smp.corners[1] + 1, 1] == 0.0)
    assert smp.points[:, 1].min() == 0.0 and smp.points[:, 0].max() == pytest.approx(1.25, abs=1e-3)


def test_symmetric_domains_are_mirror_symmetric():
    """Shapes that should be symmetric about a vertical line are (shapely symmetric difference of the mirror)."""
    for name, sizes, axis in [
        ("jigsaw_piece", {"sides": ("flat", "tab", "flat", "tab"), "n": 8000}, 0.5),
        ("jigsaw_piece", {"sides": ("blank", "flat", "tab", "flat"), "n": 8000}, 0.5),
        ("gear_tooth_space", {"n": 8000}, 0.0),
        ("hexagon", {}, 0.0),
    ]:
        p = domains.sample(name, **sizes).points
        poly, mirror = shapely.Polygon(p), shapely.Polygon(np.column_stack([2 * axis - p[:, 0], p[:, 1]]))
        assert poly.symmetric_difference(mirror).area < 1e-6 * poly.area, name
    p = domains.sample("jigsaw_piece", sides=("tab", "flat", "flat", "flat")).points
    poly = shapely.Polygon(p)
    assert poly.symmetric_difference(shapely.Polygon(np.column_stack([p[:, 1], p[:, 0]]))).area > 0.01


def test_naca_0012_thickness():
    """NACA 0012: half thickness 0.0600 c at 30 % chord, leading edge at the origin, symmetric about y = 0."""
    smp = domains.sample("airfoil_box", naca="0012", chord=2.0, n=4000)
    foil = smp.points[: smp.corners[1] + 1]
    i = np.argmax(foil[:, 1])
    assert foil[i, 0] / 2.0 == pytest.approx(0.30, abs=0.01)
    assert foil[i, 1] / 2.0 == pytest.approx(0.0600, abs=2e-4)
    assert np.all(np.diff(foil[:, 0]) > 0) and foil[0].tolist() == [0.0, 0.0]
    assert foil[-1, 0] == pytest.approx(2.0) and foil[-1, 1] == pytest.approx(2 * 0.00126, abs=1e-4)


def test_gear_flanks_are_involutes():
    m, z, alpha = 2.0, 24, 20.0
    smp = domains.sample("gear_tooth_space", module=m, teeth=z, pressure_angle=alpha, n=3000)
    p, c = smp.points, smp.corners
    rb = m * z / 2 * math.cos(math.radians(alpha))
    r = np.linalg.norm(p, axis=1)
    assert r[c[0]] == pytest.approx(m * z / 2 - 1.25 * m) and r[c[2]] == pytest.approx(m * z / 2 + m)
    flank = p[c[1]: c[2] + 1]
    rf = np.linalg.norm(flank, axis=1)
    inv = flank[rf > rb * 1.001]
    d = np.gradient(inv, axis=0)
    # the normal of an involute is tangent to the base circle: |p . t| / |t| = rb
    np.testing.assert_allclose(np.abs((inv * d).sum(axis=1)) / np.linalg.norm(d, axis=1), rb, rtol=2e-3)
    # tooth and space are equally wide on the pitch circle: the space spans pi / z there
    left = p[c[3]:][::-1]
    angle = [np.interp(m * z / 2, np.linalg.norm(f, axis=1), np.arctan2(f[:, 1], f[:, 0])) for f in (flank, left)]
    assert angle[1] - angle[0] == pytest.approx(math.pi / z, rel=1e-4)


# ---------------------------------------------------------------------------------------------- coastline
def test_coastline_is_deterministic_and_sized():
    a = domains.sample("coastline", seed=11, depth=6)
    b = domains.sample("coastline", seed=11, depth=6)
    c = domains.sample("coastline", seed=12, depth=6)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.allclose(a.points, c.points)
    assert len(a.points) == 4 * 2**6 and a.corners == (0, 64, 128, 192)
    np.testing.assert_array_equal(a.points[list(a.corners)], [[0, 0], [1, 0], [1, 1], [0, 1]])
    flat = domains.sample("coastline", roughness=0.0, depth=4).points
    on_square = np.isclose(flat, 0).any(axis=1) | np.isclose(flat, 1).any(axis=1)
    assert on_square.all() and shoelace(flat) == pytest.approx(1.0)


def test_coastline_roughness_lengthens_the_outline():
    def perimeter(rough: float) -> float:
        p = domains.sample("coastline", seed=5, roughness=rough, depth=7).points
        return float(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum())

    lengths = [perimeter(r) for r in (0.0, 0.3, 0.6, 0.9)]
    assert lengths[0] == pytest.approx(4.0)
    assert all(a < b for a, b in zip(lengths, lengths[1:])), lengths


def test_coastline_repair_is_needed_and_works():
    """Without the repair rough outlines cross themselves: check the raw displacement of one level does."""
    from thbcad.domains import crossing_vertices

    crossings = 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        ring = domains.sample("coastline", seed=seed, roughness=1.0, depth=4).points
        assert_valid(ring, domains.sample("coastline", seed=seed, roughness=1.0, depth=4).corners)
        nxt = np.roll(ring, -1, axis=0)
        d = nxt - ring
        raw = np.empty((2 * len(ring), 2))
        raw[0::2], raw[1::2] = ring, 0.5 * (ring + nxt) + rng.uniform(-0.5, 0.5, len(ring))[:, None] * np.column_stack([-d[:, 1], d[:, 0]])
        crossings += int(not shapely.LinearRing(raw).is_simple)
        assert crossing_vertices(raw).size == 0 or not shapely.LinearRing(raw).is_simple
    assert crossings > 0


@PROPERTY
@given(seed=st.integers(0, 2**31 - 1), roughness=st.floats(0.0, 1.0), depth=st.integers(0, 6))
def test_coastline_always_valid(seed, roughness, depth):
    smp = domains.sample("coastline", seed=seed, roughness=roughness, depth=depth)
    assert len(smp.points) == 4 * 2**depth
    assert_valid(smp.points, smp.corners)
    assert np.all((interior_angles(smp.points, smp.corners) >= 45.0 - 1e-9)
                  & (interior_angles(smp.points, smp.corners) <= 150.0 + 1e-9))
    assert_boundary_matches(domains.coastline(seed=seed, roughness=roughness, depth=depth), smp)


# ---------------------------------------------------------------------------------------------- parameter sweeps
side_kinds = st.sampled_from(["flat", "tab", "blank"])


@PROPERTY
@given(depth=st.floats(0.01, 0.3), sides=st.tuples(side_kinds, side_kinds, side_kinds, side_kinds),
       size=st.floats(0.01, 100.0), n=st.integers(40, 800))
def test_jigsaw_always_valid(depth, sides, size, n):
    smp = domains.sample("jigsaw_piece", depth=depth, sides=sides, size=size, n=n)
    assert_valid(smp.points, smp.corners)
    np.testing.assert_allclose(interior_angles(smp.points, smp.corners), 90.0, atol=1e-9)
    assert_boundary_matches(domains.jigsaw_piece(depth=depth, sides=sides, size=size, n=n), smp)


@PROPERTY
@given(distortion=st.floats(0.0, 1.0), depth=st.floats(0.05, 0.3), n=st.integers(60, 800))
def test_distorted_puzzle_always_valid(distortion, depth, n):
    smp = domains.sample("distorted_puzzle_piece", distortion=distortion, depth=depth, n=n)
    assert_valid(smp.points, smp.corners)


@PROPERTY
@given(teeth=st.integers(8, 120), pressure=st.floats(14.5, 25.0), module=st.floats(0.1, 10.0))
def test_gear_always_valid(teeth, pressure, module):
    smp = domains.sample("gear_tooth_space", teeth=teeth, pressure_angle=pressure, module=module)
    assert_valid(smp.points, smp.corners)


@PROPERTY
@given(m=st.integers(0, 9), p=st.integers(1, 9), t=st.integers(6, 30), height=st.floats(0.4, 3.0),
       front=st.floats(0.05, 1.0))
def test_airfoil_always_valid(m, p, t, height, front):
    code = f"{m}{p if m else 0}{t:02d}"
    smp = domains.sample("airfoil_box", naca=code, height=height, front=front)
    assert_valid(smp.points, smp.corners)


@PROPERTY
@given(width=st.floats(0.2, 5.0), height=st.floats(0.2, 5.0), frac=st.floats(0.01, 0.99),
       waves=st.integers(1, 8), amp=st.floats(0.0, 0.95))
def test_shapes_with_sizes_always_valid(width, height, frac, waves, amp):
    smp = domains.sample("rounded_rectangle", width=width, height=height, radius=frac * min(width, height) / 2)
    assert_valid(smp.points, smp.corners, smooth=True)
    smp = domains.sample("wiggly_rectangle", width=width, height=height, amplitude=amp * height, waves=waves)
    assert_valid(smp.points, smp.corners)
    smp = domains.sample("c_channel", inner=frac * width, outer=width, sweep=10 + 340 * frac)
    assert_valid(smp.points, smp.corners)


@pytest.mark.parametrize(
    "name, sizes",
    [
        ("jigsaw_piece", {"depth": 0.31}),
        ("jigsaw_piece", {"sides": ("flat", "tab", "hole", "tab")}),
        ("rounded_rectangle", {"radius": 0.5}),
        ("wiggly_rectangle", {"amplitude": 1.0}),
        ("c_channel", {"sweep": 360}),
        ("quarter_annulus", {"inner": 2.0}),
        ("airfoil_box", {"naca": "24120"}),
        ("airfoil_box", {"height": 0.05}),
        ("gear_tooth_space", {"teeth": 5}),
        ("coastline", {"roughness": 1.5}),
    ],
)
def test_invalid_sizes_raise_boundary_error(name, sizes):
    with pytest.raises(BoundaryError, match=name.split("_")[0]):
        domains.sample(name, **sizes)


# ---------------------------------------------------------------------------------------------- build123d faces
@pytest.fixture(scope="module")
def bd():
    return pytest.importorskip("build123d", reason="face tests need build123d")


def wire_points(bd, face, per_edge: int = 50) -> np.ndarray:
    """Points along the face's outer wire in order (straight edges by their end points only)."""
    pts = []
    for e in face.outer_wire().edges():  # in construction order for these faces (order_edges is slow)
        m = 2 if e.geom_type.name == "LINE" else per_edge
        pts += [tuple(v) for v in e.positions(np.linspace(0, 1, m))[:-1]]
    return np.array(pts)


@pytest.mark.parametrize("name", list(domains.CATALOG))
def test_face_matches_boundary_in_a_tilted_plane(bd, name):
    origin, normal = np.array([1.0, -2.0, 3.0]), np.array([1.0, -1.0, 2.0]) / math.sqrt(6.0)
    plane = bd.Plane(origin=tuple(origin), z_dir=tuple(normal))
    f = domains.face(name, plane=plane)
    assert isinstance(f, bd.Face) and f.is_valid and len(f.inner_wires()) == 0
    assert np.dot(tuple(f.normal_at()), normal) == pytest.approx(1.0, abs=1e-9)
    # the outer wire lies in the plane
    w = wire_points(bd, f)
    assert np.abs((w - origin) @ normal).max() < 1e-9
    # area: the face against the polygon of a dense boundary sample; OCC's face.area is only good to ~1e-4 in a
    # tilted plane, so the exact comparison uses the wire itself (dense points in the plane's coordinates)
    dense = domains.sample(name, n=6000) if "n" in domains.get(name).defaults else domains.sample(name)
    x, y = np.array(tuple(plane.x_dir)), np.array(tuple(plane.y_dir))
    fine = wire_points(bd, f, per_edge=1500)
    local = np.column_stack([(fine - origin) @ x, (fine - origin) @ y])
    assert shoelace(local) == pytest.approx(shoelace(dense.points), rel=1e-5)
    assert f.area == pytest.approx(shoelace(dense.points), rel=1e-4)
    # the Boundary's points, mapped into the plane, lie on the face's outer wire
    b = domains.boundary(name)
    p3 = origin + b.points[::7, :1] * x + b.points[::7, 1:] * y
    wire = f.outer_wire()
    dist = max(wire.distance_to(bd.Vector(*q)) for q in p3)
    assert dist < 1e-6 * b.diagonal, dist


def test_face_plane_forms_and_edge_types(bd):
    a = domains.face("c_channel", plane=((0, 0, 5), (0, 1, 1)), sweep=270)
    assert a.area == pytest.approx(math.pi * 0.64 * 0.75, rel=1e-9)
    assert np.allclose(np.array(tuple(a.normal_at())), [0, 2**-0.5, 2**-0.5])
    b = domains.face("hexagon", plane="XZ")
    assert np.allclose(np.array(tuple(b.normal_at())), tuple(bd.Plane.XZ.z_dir))
    assert np.abs(wire_points(bd, b)[:, 1]).max() < 1e-12
    kinds = {e.geom_type.name for e in domains.face("jigsaw_piece").edges()}
    assert kinds == {"LINE", "BEZIER"}
    kinds = {e.geom_type.name for e in domains.face("gear_tooth_space").edges()}
    assert kinds == {"LINE", "CIRCLE", "BSPLINE"}
    out = domains.outline("unit_square", size=2.0)
    assert domains.face(out).area == pytest.approx(4.0) and out.face().area == pytest.approx(4.0)


def test_thbcad_face_fixture(thbcad_face, thbcad_domain, bd):
    assert isinstance(thbcad_face, bd.Face)
    # default sampling: the polygon misses the face's area only by O(h^2) (at most 0.3 % here)
    assert thbcad_face.area == pytest.approx(shoelace(np.asarray(thbcad_domain.points)), rel=3e-3)


# ---------------------------------------------------------------------------------------------- the pytest plugin
DOWNSTREAM = """
    import shapely

    def test_my_code_on_every_domain(thbcad_domain):          # one test per catalog domain, ids by name
        ring = shapely.LinearRing(thbcad_domain.points)        # (n, 2) counter-clockwise points
        assert ring.is_simple and len(thbcad_domain.corners) == 4

    def test_custom_size(thbcad_domain_factory):
        assert len(thbcad_domain_factory("coastline", seed=7, depth=5)) == 128
"""


def test_plugin_downstream_test_file(pytester):
    pytester.makepyfile(test_downstream=textwrap.dedent(DOWNSTREAM))
    result = pytester.runpytest("-v", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=len(domains.CATALOG) + 1)
    result.stdout.fnmatch_lines(["*test_my_code_on_every_domain[[]jigsaw_piece[]] PASSED*",
                                 "*test_my_code_on_every_domain[[]coastline[]] PASSED*"])


def test_plugin_marker_faces_and_shared_parameter(pytester, bd):
    pytester.makepyfile(test_marked="""
        import pytest

        @pytest.mark.thbcad_domains(difficulty="easy")
        def test_easy(thbcad_domain, thbcad_domain_spec):
            assert thbcad_domain_spec.difficulty == "easy"

        @pytest.mark.thbcad_domains("hexagon", "c_channel")
        def test_pair(thbcad_face, thbcad_domain, thbcad_domain_name):
            assert thbcad_face.area == pytest.approx(abs(__import__("shapely").Polygon(thbcad_domain.points).area), rel=1e-2)

        @pytest.mark.parametrize("thbcad_domain_name", ["unit_square"], indirect=True)
        def test_own_choice(thbcad_domain):
            assert len(thbcad_domain.points) == 200

        def test_factory_face(thbcad_domain_factory):
            assert thbcad_domain_factory.face("unit_square", size=3.0).area == pytest.approx(9.0)
    """)
    result = pytester.runpytest("-v", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=4 + 2 + 1 + 1)
    result.stdout.fnmatch_lines(["*test_easy[[]hexagon[]] PASSED*", "*test_pair[[]c_channel[]] PASSED*"])


def test_plugin_unknown_marker_name_is_a_usage_error(pytester):
    pytester.makepyfile(test_bad="""
        import pytest

        @pytest.mark.thbcad_domains("no_such_domain")
        def test_x(thbcad_domain):
            pass
    """)
    result = pytester.runpytest("-p", "no:cacheprovider")
    assert result.ret != 0
    result.stdout.fnmatch_lines(["*unknown domain*no_such_domain*"])


def test_plugin_skips_faces_without_build123d(pytester):
    pytester.makeconftest("import sys\nsys.modules['build123d'] = None\n")
    pytester.makepyfile(test_faces="""
        def test_face(thbcad_face):
            raise AssertionError("must be skipped")
    """)
    result = pytester.runpytest_subprocess("-rs", "-p", "no:cacheprovider")
    result.assert_outcomes(skipped=len(domains.CATALOG))
    result.stdout.fnmatch_lines(["*thbcad_face needs build123d*pip install build123d*"])


def test_plugin_imports_nothing_heavy():
    code = (
        "import sys, thbcad.pytest_plugin\n"
        "heavy = {'numpy', 'scipy', 'shapely', 'build123d', 'OCP', 'thbcad.domains', 'thbcad.boundary'}\n"
        "print(sorted(m for m in sys.modules if m in heavy or m.split('.')[0] in heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    # and the plugin is registered through the pytest11 entry point of the installed package
    from importlib.metadata import entry_points

    assert any(e.value == "thbcad.pytest_plugin" for e in entry_points(group="pytest11"))
