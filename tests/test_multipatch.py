"""Faces with holes: the patch layout, the straight interfaces, the multi-patch result and its outputs."""

from __future__ import annotations

import collections
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import thbcad
from thbcad.errors import BoundaryError, ParameterizationError
from thbcad.layout import Region, snap_straight_sides, split_region

from fixtures_path import gismo_file


def _densified(poly: np.ndarray, per_edge: int = 12) -> np.ndarray:
    t = np.arange(per_edge)[:, None] / per_edge
    return np.vstack([poly[i] + (poly[(i + 1) % len(poly)] - poly[i]) * t for i in range(len(poly))])


def _circle(cx: float, cy: float, r: float, n: int = 96) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _check_layout(layout) -> None:
    """Properties every layout must have, checked independently of the layout code."""
    import shapely

    region = layout.region.polygon()
    polys = [shapely.Polygon(p.ring()[0]) for p in layout.patches]
    assert all(p.is_valid and p.area > 0 for p in polys)
    assert sum(p.area for p in polys) == pytest.approx(region.area, rel=1e-9)
    assert shapely.union_all(polys).symmetric_difference(region).area <= 1e-9 * region.area
    # every straight side is the reversed straight side of exactly one other patch, point for point
    straight = {(i, k): s.points for i, p in enumerate(layout.patches) for k, s in enumerate(p.sides) if s.straight}
    assert 2 * len(layout.interfaces) == len(straight)
    for f in layout.interfaces:
        a, b = straight[(f.patch_a, f.side_a)], straight[(f.patch_b, f.side_b)]
        assert f.patch_a != f.patch_b and np.array_equal(a, b[::-1])
    # the boundary sides cover every ring sample exactly once; a side point that is no sample (the middle of a
    # single segment that had to be halved) lies on the ring's polyline
    counts = collections.Counter()
    for p in layout.patches:
        for s in p.sides:
            if not s.straight:
                counts.update(map(tuple, s.points[:-1]))
    samples = {tuple(x) for r in layout.region.rings for x in r}
    assert all(counts[x] == 1 for x in samples)
    extra = np.array([x for x in counts if x not in samples]).reshape(-1, 2)
    assert all(counts[tuple(x)] == 1 for x in extra)
    rings = shapely.MultiLineString([np.vstack([r, r[:1]]) for r in layout.region.rings])
    assert np.all(shapely.distance(shapely.points(extra), rings) <= 1e-12 * layout.region.diagonal)
    # patch corners are convex (a regular map cannot have a reflex parameter corner)
    for p in layout.patches:
        assert np.all(p.boundary().corner_angles < 180.0)


@st.composite
def _plates(draw):
    w, h = draw(st.floats(1.0, 4.0)), draw(st.floats(1.0, 4.0))
    holes = []
    for _ in range(draw(st.integers(1, 3))):
        r = draw(st.floats(0.05, 0.3)) * min(w, h)
        cx, cy = draw(st.floats(r * 1.3, w - r * 1.3)), draw(st.floats(r * 1.3, h - r * 1.3))
        if all(np.hypot(cx - x, cy - y) > 1.3 * (r + s) for x, y, s in holes):
            holes.append((cx, cy, r))
    outer = _densified(np.array([[0, 0], [w, 0], [w, h], [0, h]], float), 24)
    return Region.from_rings(outer, [_circle(*c) for c in holes])


@given(_plates())
@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
def test_layout_tiles_random_plates(region):
    _check_layout(split_region(region))


def test_layout_of_an_l_shape_with_a_square_hole():
    outer = _densified(np.array([[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]], float))
    hole = np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5]])
    layout = split_region(Region.from_rings(outer, [_densified(hole)]))
    _check_layout(layout)
    assert layout.region.num_holes == 1 and len(layout.region.features[0]) == 6  # the L's corners


def test_region_refuses_a_hole_outside_and_overlapping_holes():
    outer = _densified(np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float))
    with pytest.raises(BoundaryError, match="not inside"):
        Region.from_rings(outer, [_circle(3, 3, 0.2)])
    with pytest.raises(BoundaryError, match="overlap"):
        Region.from_rings(outer, [_circle(1, 1, 0.3), _circle(1.2, 1, 0.3)])


def test_snap_reproduces_a_segment_on_a_refined_space():
    space = thbcad.THBSpace(degree=(3, 3), elements=(4, 4)).refine([[0, 0, 0], [0, 1, 0], [0, 1, 1]])
    rng = np.random.default_rng(3)
    spline = thbcad.THBSpline(space, rng.normal(size=(space.num_functions, 2)))
    a, b = np.array([0.3, -1.0]), np.array([2.0, 0.5])
    snapped = snap_straight_sides(spline, {0: (a, b)})
    t = rng.uniform(0, 1, 200)
    assert np.abs(snapped.evaluate(np.column_stack([t, np.zeros_like(t)])) - (a + t[:, None] * (b - a))).max() < 1e-12
    changed = np.flatnonzero(np.any(snapped.coefficients != spline.coefficients, axis=1))
    assert set(changed) <= set(space.edge_functions(0).tolist())
    inside = np.column_stack([t, 0.5 + 0.5 * t])  # away from side 0 the map is untouched
    assert np.array_equal(snapped.evaluate(inside), spline.evaluate(inside))


@pytest.fixture(scope="module")
def plate_result():
    """A plate with two round holes (their samples those of circles, not a polyline: the patches along them are
    fitted)."""
    outer = _densified(np.array([[0, 0], [8, 0], [8, 5], [0, 5]], float), 16)
    region = Region.from_rings(outer, [_circle(2, 2.5, 0.8, 48), _circle(6, 3.5, 0.5, 48)], polyline=False)
    return thbcad.parameterize(region, method="linear", tol=1e-3)


def test_plate_with_two_holes_is_certified_and_conforming(plate_result):
    r = plate_result
    assert isinstance(r, thbcad.MultiPatchResult) and r.ok
    assert all(p.quality.certified_regular for p in r.patches)
    rep = r.report()
    assert rep["holes"] == 2 and rep["patches"] == len(r.patches) and rep["certified_regular"]
    assert rep["interface_gap_relative"] < 1e-12
    assert rep["area"]["relative_gap"] < 1e-12
    json.dumps(rep)
    # the interfaces, checked here by evaluating both sides at random parameters
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, 50)
    from thbcad.geometry.square import side_points

    for f in r.layout.interfaces:
        xa = r.patches[f.patch_a].spline.evaluate(side_points(f.side_a, t))
        xb = r.patches[f.patch_b].spline.evaluate(side_points(f.side_b, 1 - t))
        assert np.abs(xa - xb).max() < 1e-12 * r.diagonal


def _straight_convex(points: np.ndarray, corners: list[int]) -> bool:
    """Independent test of a patch boundary: every sample on its side's chord and the corners convex."""
    import shapely

    c = points[corners]
    if not shapely.Polygon(c).convex_hull.equals(shapely.Polygon(c)) or shapely.Polygon(c).area <= 0:
        return False
    ends = corners + [len(points)]
    ring = np.vstack([points, points[:1]])
    for k in range(4):
        side = ring[ends[k]:ends[k + 1] + 1]
        d, e = side - side[0], side[-1] - side[0]
        if np.abs(d[:, 0] * e[1] - d[:, 1] * e[0]).max() > 1e-12 * np.linalg.norm(e) ** 2:
            return False
    return True


def test_straight_convex_patches_get_their_bilinear_map(plate_result):
    """The patches whose four sides are segments of a convex quadrilateral (found independently here) and
    only those are made by the bilinear map: their values are the bilinear formula of their corners, their
    geometric error is round-off, they are certified, and the interfaces stay conforming."""
    r = plate_result
    expected = [_straight_convex(*p.ring()) for p in r.layout.patches]
    made = [p.method == "bilinear" for p in r.patches]
    assert made == expected and 0 < sum(made) < len(made)
    assert r.method == "linear+bilinear" and r.report()["method"] == r.method
    rng = np.random.default_rng(1)
    uv = rng.uniform(0, 1, (100, 2))
    u, v = uv[:, :1], uv[:, 1:]
    for patch, result in zip(r.layout.patches, r.patches):
        if result.method != "bilinear":
            continue
        c = patch.corners
        formula = (1 - u) * (1 - v) * c[0] + u * (1 - v) * c[1] + u * v * c[2] + (1 - u) * v * c[3]
        assert np.abs(result.spline.evaluate(uv) - formula).max() < 1e-12 * r.diagonal
        assert result.quality.certified_regular and result.quality.geometric_boundary_error < 1e-12
        assert result.dofs == thbcad.THBSpace(degree=result.degree, elements=(4, 4)).num_functions


def test_convex_quadrilateral_refuses_bent_sides_and_darts():
    from thbcad.boundary import Boundary
    from thbcad.methods.quadrilateral import convex_quadrilateral

    quad = np.array([[0, 0], [3, 0], [3.5, 2], [0, 1.5]], float)
    points = _densified(quad, 5)
    found = convex_quadrilateral(Boundary.from_points(points, corners=[0, 5, 10, 15]))
    assert found is not None and {tuple(p) for p in found} == {tuple(p) for p in quad}
    bent = points.copy()
    bent[2] += [0.0, 1e-6]
    assert convex_quadrilateral(Boundary.from_points(bent, corners=[0, 5, 10, 15])) is None
    dart = _densified(np.array([[0, 0], [3, 1], [0, 3], [1, 1]], float), 5)
    with pytest.warns(UserWarning, match="reflex corner"):
        forced = Boundary.from_points(dart, corners=[0, 5, 10, 15], force=True)
    assert convex_quadrilateral(forced) is None


def test_plate_mesh_has_no_duplicated_nodes(plate_result, tmp_path):
    from scipy.spatial import cKDTree

    mesh = plate_result.to_mesh(per_cell=2)
    assert not cKDTree(mesh.points).query_pairs(1e-9 * plate_result.diagonal)
    edges = collections.Counter(tuple(sorted((c[k], c[(k + 1) % 4]))) for c in mesh.cells for k in range(4))
    assert max(edges.values()) == 2
    boundary = [e for e, n in edges.items() if n == 1]
    length = sum(np.linalg.norm(mesh.points[a] - mesh.points[b]) for a, b in boundary)
    perimeter = plate_result.layout.region.polygon().length
    assert length == pytest.approx(perimeter, rel=1e-3)
    assert sorted(set(mesh.cell_data["patch"].tolist())) == list(map(float, range(len(plate_result.patches))))
    assert (mesh.point_data["det_J"] > 0).all()
    import meshio

    mesh.write(tmp_path / "plate.vtu")
    back = meshio.read(tmp_path / "plate.vtu")
    assert back.points.shape[0] == mesh.num_points and "patch" in back.cell_data


def test_patch_fields_of_mixed_spaces_equal_each_patch_alone(monkeypatch):
    """The mesh's fields, computed once per space for all its patches (in chunks), equal every patch's own
    map_fields: patches of three spaces interleaved, a chunk smaller than a space's patches."""
    from thbcad.export import patch_mesh
    from thbcad.export.mesh import map_fields
    from thbcad.splines import THBSpace, THBSpline

    rng = np.random.default_rng(3)
    spaces = [THBSpace(degree=(3, 3), elements=(4, 4)), THBSpace(degree=(2, 2), elements=(3, 5)),
              THBSpace(degree=(3, 3), elements=(4, 4)).refine([(0, 0, 0), (0, 1, 0), (0, 1, 1)])]
    splines = [THBSpline(space, THBSpline.fit_identity(space).coefficients * [2.0, 1.0] + 0.01 * rng.normal(
        size=(space.num_functions, 2))) for space in spaces * 3]
    monkeypatch.setattr(patch_mesh, "PATCH_CHUNK", 2)
    k = 5
    u = np.linspace(0.0, 1.0, k + 1)
    uv = np.column_stack([np.tile(u, k + 1), np.repeat(u, k + 1)])
    quads = patch_mesh._grid_cells(k)
    together = patch_mesh._patch_fields(splines, uv, quads)
    for i, spline in enumerate(splines):
        for alone, batch in zip(map_fields(spline, uv, quads), together):
            np.testing.assert_allclose(batch[i], alone, rtol=1e-13, atol=1e-13)


def test_plate_xml_and_json_round_trip(plate_result, tmp_path):
    from thbcad.io.gismo import read_gismo_multipatch
    from thbcad.splines.json_format import load_multipatch

    plate_result.save(tmp_path / "p.xml")
    plate_result.save(tmp_path / "p.json")
    splines, interfaces, boundary = read_gismo_multipatch(tmp_path / "p.xml")
    again, interfaces_json = load_multipatch(tmp_path / "p.json")
    expected = [(f.patch_a, f.side_a, f.patch_b, f.side_b) for f in plate_result.layout.interfaces]
    assert interfaces == expected and interfaces_json == expected
    assert sorted(boundary) == sorted(plate_result.layout.boundary_sides())
    for mine, xml, js in zip(plate_result.splines, splines, again):
        assert np.array_equal(mine.coefficients, js.coefficients)
        assert np.allclose(mine.coefficients, xml.coefficients, rtol=1e-15, atol=0)


def test_split_false_refuses_holes_and_split_true_splits_a_square():
    outer = _densified(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float))
    region = Region.from_rings(outer, [_circle(0.5, 0.5, 0.2)])
    with pytest.raises(ParameterizationError, match="hole"):
        thbcad.parameterize(region, split=False)
    r = thbcad.parameterize(outer, method="linear", split=True, tol=1e-4)
    assert isinstance(r, thbcad.MultiPatchResult) and r.ok and r.layout.region.num_holes == 0


@pytest.mark.slow
def test_build123d_plate_with_holes_to_step(tmp_path):
    bd = pytest.importorskip("build123d")
    with bd.BuildPart() as part:
        bd.Box(80, 50, 5)
        with bd.Locations((-20, 0, 0)):
            bd.Hole(8)
        with bd.Locations((20, 10, 0)):
            bd.Hole(5)
    face = part.part.faces().sort_by(bd.Axis.Z)[-1]
    r = thbcad.parameterize(face, method="linear", tol=1e-4)
    assert r.ok and r.layout.region.num_holes == 2
    r.to_step(tmp_path / "plate.step")
    back = bd.import_step(tmp_path / "plate.step")
    assert len(back.faces()) == sum(len(thbcad.cad.surfaces.to_faces(s)) for s in r.splines)
    assert back.area == pytest.approx(face.area, rel=1e-4)  # the edges' sampling tolerance, not the export


def test_gismo_domain_with_hole_is_split(tmp_path):
    path = gismo_file("paper-era/austria1_pdomain.xml")
    from thbcad.geometry.curves import loop_samples
    from thbcad.io.gismo_curves import read_curves

    loops = read_curves(path).loops
    layout = split_region(Region.from_rings(loop_samples(loops[0]), [loop_samples(h) for h in loops[1:]]))
    _check_layout(layout)
    assert layout.region.num_holes == 1


@pytest.mark.slow  # 5-20 s
def test_cli_parameterize_writes_a_multipatch_report(tmp_path):
    outer = _densified(np.array([[0, 0], [3, 0], [3, 2], [0, 2]], float), 20)
    hole = _circle(1.5, 1.0, 0.4)
    xml = tmp_path / "plate.xml"
    from thbcad.geometry.curves import BSplineCurve
    from thbcad.io.gismo import write_gismo
    from thbcad.geometry.curves import CurveSet

    def polyline(points):
        closed = np.vstack([points, points[:1]])
        n = len(closed)
        knots = np.concatenate([[0.0], np.linspace(0, 1, n), [1.0]])
        return BSplineCurve(1, knots, closed)

    write_gismo(CurveSet([[polyline(outer)], [polyline(hole)]]), xml)
    out = tmp_path / "plate.vtu"
    report = tmp_path / "r.json"
    res = subprocess.run([sys.executable, "-m", "thbcad", "parameterize", str(xml), "--tol", "1e-4", "--method", "linear",
                          "-o", str(out), "--report", str(report), "--quiet"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rep = json.loads(report.read_text())
    assert rep["holes"] == 1 and rep["certified_regular"] and out.exists()


def test_cli_split_and_no_split(tmp_path, capsys):
    from thbcad.cli import main

    points = tmp_path / "l.csv"
    outer = _densified(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float), 8)
    points.write_text("\n".join(f"{x},{y}" for x, y in outer))
    report = tmp_path / "r.json"
    out = tmp_path / "l.json"
    assert main(["parameterize", str(points), "--split", "--tol", "1e-3", "--method", "linear", "-o", str(out),
                 "--report", str(report)]) == 0
    assert out.is_file()
    rep = json.loads(report.read_text())
    assert rep["patches"] > 1 and rep["holes"] == 0 and rep["certified_regular"]
    assert "patches" in capsys.readouterr().err  # the summary line names them
    with pytest.raises(SystemExit):
        main(["parameterize", str(points), "--split", "--no-split", "-o", str(out)])


def _dented_triangle() -> np.ndarray:
    """A triangle whose sides bulge inwards: three convex vertices, so every choice of four corners has a
    reflex one and no single patch exists."""
    tri = np.array([[0, 0], [4, 0], [2, 3.4]], float)
    pts = []
    for a, b in zip(tri, np.roll(tri, -1, axis=0)):
        inward = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        pts += [a + t * (b - a) + 0.12 * np.sin(np.pi * t) * inward for t in np.linspace(0, 1, 6)[:-1]]
    return np.array(pts)


def _comb(teeth: int) -> np.ndarray:
    """A comb: a 1-high base, ``teeth`` teeth 1 wide and 3 high with gaps of 1 (counter-clockwise)."""
    top = []
    for i in range(teeth):
        top += [[2 * i, 4], [2 * i + 1, 4]] + ([[2 * i + 1, 1], [2 * i + 2, 1]] if i < teeth - 1 else [])
    return np.array([[0, 0], [2 * teeth - 1, 0], *top[::-1]], float)


def test_auto_splits_a_face_whose_every_single_patch_has_a_reflex_corner():
    pts = _dented_triangle()
    with pytest.raises(BoundaryError, match="reflex corner"):
        thbcad.parameterize(pts, method="linear", tol=1e-4)
    r = thbcad.parameterize(pts, method="auto", tol=1e-4)
    assert r.is_multipatch and r.ok and len(r.patches) >= 3
    assert "ReflexCornerError" in r.report()["single_patch"]["error"]
    _check_layout(r.layout)
    with pytest.raises(BoundaryError, match="reflex corner"):  # corners of the user's: no split
        thbcad.parameterize(pts, method="auto", tol=1e-4, corners=[0, 5, 10, 12])
    with pytest.raises(BoundaryError, match="reflex corner"):
        thbcad.parameterize(pts, method="auto", tol=1e-4, split=False)


def test_auto_splits_a_triangle_of_three_points():
    """Three points are a valid simple polygon: auto splits it (one patch needs four corners); the other
    methods, or no split, refuse it with the typed error that says so."""
    from thbcad.errors import TriangleError

    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.3, 0.8]])
    r = thbcad.parameterize(tri, tol=1e-4)
    assert r.is_multipatch and r.ok and "TriangleError" in r.report()["single_patch"]["error"]
    _check_layout(r.layout)
    for keywords in ({"method": "linear"}, {"split": False}):
        with pytest.raises(TriangleError, match="method auto splits a triangle"):
            thbcad.parameterize(tri, tol=1e-4, **keywords)


def test_auto_splits_a_face_whose_single_patch_is_not_certified(monkeypatch):
    # auto's single-patch methods reduced to the linear one (fast); the comb's single linear map folds
    from thbcad.methods import registry

    monkeypatch.setitem(registry.METHODS, "auto", registry.METHODS["linear"])
    pts = _comb(3)
    single = thbcad.parameterize(pts, method="linear", tol=1e-4)
    assert not single.ok
    r = thbcad.parameterize(pts, method="auto", tol=1e-4)
    assert r.is_multipatch and r.ok and r.min_scaled_jacobian > 0.5
    assert r.report()["single_patch"]["certified_regular"] is False
    assert r.report()["area"]["patch_area_sum"] == pytest.approx(5 * 1 + 3 * 3, rel=1e-12)


def test_auto_keeps_the_single_patch_when_the_split_is_not_certified(monkeypatch):
    from thbcad import multipatch
    from thbcad.methods import registry

    monkeypatch.setitem(registry.METHODS, "auto", registry.METHODS["linear"])
    real = multipatch.parameterize_region

    def degraded(*args, **kw):  # the split as computed, with its first patch's certificate taken away
        split = real(*args, **kw)
        first = split.patches[0]
        first = replace(first, quality=replace(first.quality, certified_regular=False))
        return replace(split, patches=(first, *split.patches[1:]))

    monkeypatch.setattr(multipatch, "parameterize_region", degraded)
    r = thbcad.parameterize(_comb(3), method="auto", tol=1e-4)
    attempt = r.report()["split_attempt"]
    assert not getattr(r, "is_multipatch", False) and not r.ok
    assert attempt["certified_patches"] == attempt["patches"] - 1 >= 2


def test_layout_of_a_real_outline_with_adjacent_kinks():
    from fixtures_path import outline

    points, _ = outline("colorado")  # sharp turns one short segment apart: arcs of a single segment
    layout = split_region(Region.from_rings(points))
    _check_layout(layout)
    assert sum(r.shape[0] for r in layout.region.rings) < 4 * points.shape[0]


def test_cli_auto_splits_a_face_without_a_single_patch(tmp_path):
    csv = tmp_path / "dented.csv"
    np.savetxt(csv, _dented_triangle(), delimiter=",")
    out, report = tmp_path / "dented.json", tmp_path / "r.json"
    base = [sys.executable, "-m", "thbcad", "parameterize", str(csv), "--tol", "1e-4", "--quiet"]
    res = subprocess.run(base + ["--method", "auto", "-o", str(out), "--report", str(report)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rep = json.loads(report.read_text())
    assert rep["patches"] >= 3 and rep["certified_regular"] and "reflex corner" in rep["single_patch"]["error"]
    assert len(json.loads(out.read_text())["patches"]) == rep["patches"]
    res = subprocess.run(base + ["--method", "auto", "--no-split", "-o", str(tmp_path / "x.json")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "reflex corner" in res.stderr and not (tmp_path / "x.json").exists()


def test_split_polyline_meets_the_tolerance_geometrically():
    # a square with a zigzag top: kinks of 14 degrees inside the patches' sides (below the layout's 30)
    top = np.array([[4 - 0.4 * k, 4 + 0.05 * (k % 2)] for k in range(11)])
    ring = np.vstack([[0, 0], [4, 0], top, [0, 4]])
    tol = 1e-4
    r = thbcad.parameterize(ring, method="linear", split=True, tol=tol)
    assert r.layout.region.polyline and r.ok
    assert r.report()["boundary_error"] <= tol
    # the rings taken as samples of a curve (no sampling deviation known): the fits at the vertices round the
    # kinks by more than the tolerance, which the patches' figure sees, so they are fitted again with points
    # between the vertices (on the chords: no deviation allowed) and meet it too
    samples = thbcad.parameterize(Region.from_rings(ring, polyline=False), method="linear", tol=tol)
    assert samples.ok and samples.report()["boundary_error"] <= tol
    assert any(p.details.get("refits") for p in samples.patches)
    # independently: the map's boundary sides, densely sampled, against the polygon (shapely)
    import shapely

    t = np.linspace(0, 1, 801)
    from thbcad.geometry.square import side_points

    images = np.vstack([r.patches[i].spline.evaluate(side_points(k, t)) for i, k in r.layout.boundary_sides()])
    polygon = shapely.LinearRing(ring)
    diagonal = np.hypot(4, 4.05)
    assert shapely.distance(polygon, shapely.points(images)).max() <= tol * diagonal * (1 + 1e-9)
    assert shapely.distance(shapely.MultiPoint(images), shapely.points(ring)).max() <= tol * diagonal


def test_auto_splits_a_boundary_with_more_kinks_than_knot_lines_without_trying_one_patch():
    a = np.pi * np.arange(24) / 12  # a 12-pointed star: 20 kinks of over 45 degrees inside the sides
    radius = np.where(np.arange(24) % 2 == 0, 1.0, 0.6)
    star = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    r = thbcad.parameterize(star, tol=1e-4)  # auto, the default
    assert r.is_multipatch and r.ok
    assert "20 kinks inside the sides" in r.report()["single_patch"]["skipped"]
    one = thbcad.parameterize(star, tol=1e-2, split=False, max_levels=2, max_iter=2)  # one patch when asked
    assert not getattr(one, "is_multipatch", False)


@settings(max_examples=40, deadline=None)
@given(st.integers(4, 24), st.floats(0.05, 0.6), st.integers(0, 2**31 - 1))
def test_matching_by_components_equals_networkx_on_the_whole_graph(nodes, density, seed):
    """The layout's pairing matches each connected component alone (rustworkx, integer weights); on random
    weighted graphs (several components, some isolated nodes) it has the same cardinality and weight (to the
    integers' resolution) as networkx's matching of the whole graph, an independent implementation, and it is a
    matching of the graph's edges, its pairs sorted."""
    import networkx as nx

    from thbcad.layout.patches import max_weight_matching

    rng = np.random.default_rng(seed)
    graph = nx.gnp_random_graph(nodes, density, seed=int(seed))
    for a, b in graph.edges:
        graph[a][b]["weight"] = float(rng.uniform(0.01, 1.0))
    edges = list(graph.edges)
    ours = max_weight_matching(nodes, edges, [graph[a][b]["weight"] for a, b in edges])
    whole = nx.max_weight_matching(graph, maxcardinality=True)
    assert all(graph.has_edge(a, b) for a, b in ours)
    touched = [v for pair in ours for v in pair]
    assert len(touched) == len(set(touched))
    assert len(ours) == len(whole)
    weight = lambda m: sum(graph[a][b]["weight"] for a, b in m)  # noqa: E731
    assert weight(ours) == pytest.approx(weight(whole), rel=1e-9)
    assert ours == sorted(ours) and all(a < b for a, b in ours)



@pytest.mark.slow
def test_matching_in_blocks_is_a_matching_close_to_the_largest(seed=0):
    """A component above MATCHING_BLOCK nodes (the dual graph of a quality triangulation of a square, Triangle,
    about 3,000 triangles, random weights) is matched block by block along the Z-order of the triangles' centres,
    then grown along augmenting paths: a matching of the graph's edges, the same
    on every call, its pairs sorted, with at most 1 % fewer
    pairs than rustworkx's matching of the whole graph (an exact one) and at most 5 % less weight (3 % measured
    with these uniformly random weights)."""
    import rustworkx as rx
    import triangle

    from thbcad.layout.patches import MATCHING_BLOCK, WEIGHT_SCALE, max_weight_matching

    square = {"vertices": np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
              "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]])}
    mesh = triangle.triangulate(square, "pq30a0.0003nQ")
    tris, neighbours = mesh["triangles"], mesh["neighbors"]
    assert len(tris) > 2 * MATCHING_BLOCK
    edges = sorted({(min(t, int(u)), max(t, int(u))) for t in range(len(tris)) for u in neighbours[t] if u >= 0})
    weights = np.random.default_rng(seed).uniform(0.01, 1.0, len(edges)).tolist()
    ours = max_weight_matching(len(tris), edges, weights, mesh["vertices"][tris].mean(axis=1))
    for _ in range(3):  # the same pairs every time (rustworkx lists a node's neighbours in no fixed order)
        assert max_weight_matching(len(tris), edges, weights, mesh["vertices"][tris].mean(axis=1)) == ours
    graph = rx.PyGraph()
    graph.add_nodes_from(range(len(tris)))
    graph.add_edges_from([(a, b, int(round(w * WEIGHT_SCALE))) for (a, b), w in zip(edges, weights)])
    whole = rx.max_weight_matching(graph, max_cardinality=True, weight_fn=int)
    weight_of = dict(zip(edges, weights))
    touched = [v for pair in ours for v in pair]
    assert all(pair in weight_of for pair in ours) and len(touched) == len(set(touched))
    assert ours == sorted(ours)
    assert len(ours) >= 0.99 * len(whole)
    weight = lambda m: sum(weight_of[tuple(sorted(p))] for p in m)  # noqa: E731
    assert weight(ours) >= 0.95 * weight(whole)

@settings(max_examples=40, deadline=None)
@given(st.integers(2, 40), st.floats(0.05, 0.6), st.integers(0, 2**32 - 1))
def test_augmenting_paths_grow_a_matching_and_leave_no_two_adjacent_singles(nodes, density, seed):
    """_augmented on a random graph from a random maximal-or-not matching: still a matching of the graph's
    edges, with at least as many pairs, no edge left between two unmatched nodes (a path of one edge is always
    found), and on the path 0-1-2-3 matched as (1, 2) the augmenting path's swap (0, 1), (2, 3)."""
    import rustworkx as rx

    from thbcad.layout.patches import _augmented

    rng = np.random.default_rng(seed)
    edges = [(a, b) for a in range(nodes) for b in range(a + 1, nodes) if rng.random() < density]
    graph = rx.PyGraph()
    graph.add_nodes_from(range(nodes))
    graph.add_edges_from_no_data(edges)
    start, used = [], set()
    for a, b in rng.permutation(np.array(edges, dtype=int).reshape(-1, 2)).tolist():
        if a not in used and b not in used and rng.random() < 0.5:
            start.append((a, b))
            used.update((a, b))
    grown = _augmented(graph, list(range(nodes)), start)
    touched = [v for pair in grown for v in pair]
    assert len(touched) == len(set(touched)) and all(tuple(sorted(p)) in set(edges) for p in grown)
    assert len(grown) >= len(start)
    assert not any(a not in touched and b not in touched for a, b in edges)
    path = rx.PyGraph()
    path.add_nodes_from(range(4))
    path.add_edges_from_no_data([(0, 1), (1, 2), (2, 3)])
    assert sorted(_augmented(path, [0, 1, 2, 3], [(1, 2)])) == [(0, 1), (2, 3)]


@st.composite
def _noisy_regions(draw):
    """A star with a zigzag of tiny steps along its edges (1e-5 to 1e-2 of its size) and, sometimes, a square
    hole near its centre."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(5, 12))
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = rng.uniform(0.7, 1.0, n)
    star = np.column_stack([r * np.cos(t), r * np.sin(t)])
    size = draw(st.floats(1e-5, 1e-2))
    out = []
    for k in range(n):
        a, b = star[k], star[(k + 1) % n]
        d = b - a
        normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        m = int(rng.integers(0, 30))
        s = np.sort(rng.uniform(0.01, 0.99, m))
        out.append(a)
        out.extend(a + si * d + rng.uniform(-1, 1) * size * normal for si in s)
    holes = [0.15 * np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]], float)] if draw(st.booleans()) else []
    return np.array(out), holes


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_noisy_regions(), st.floats(1e-5, 3e-2))
def test_simplified_region_is_within_its_bound_of_the_input(data, distance):
    """The simplified rings keep a subsequence of the input's vertices, the same holes, and lie within the
    reported bound of the input (shapely's Hausdorff distance, both ways, densely sampled), which is itself within
    the distance asked for."""
    import shapely

    from thbcad.layout import simplified

    from hypothesis import assume

    outer, holes = data
    try:
        region = Region.from_rings(outer, holes)
    except BoundaryError:  # a zigzag crossing a neighbouring edge near a sharp vertex: not a region
        assume(False)
    simple = simplified(region, distance)
    out = simple.region
    assert out.num_holes == region.num_holes and simple.bound <= distance * (1 + 1e-12)
    before, after = simple.vertices
    assert before == sum(len(r) for r in region.rings) and after == sum(len(r) for r in out.rings) <= before
    vertices = {tuple(p) for r in region.rings for p in r.tolist()}
    assert all(tuple(p) in vertices for r in out.rings for p in r.tolist())
    step = 1e-3 * region.diagonal
    for ring in region.rings:
        original = shapely.segmentize(shapely.LinearRing(ring), step)
        near = [shapely.segmentize(shapely.LinearRing(s), step) for s in out.rings]
        seen = min(shapely.hausdorff_distance(original, s) for s in near)
        assert seen <= simple.bound + 1e-12 * region.diagonal
    assert out.area == pytest.approx(region.area, abs=distance * region.polygon().length)


def test_interface_mismatch_equals_the_difference_side_by_side():
    """interface_mismatch evaluates every function once for all its interfaces (splines of one space object with
    one basis evaluation); it gives the largest of the differences computed here interface by interface (a
    patch's interface with itself included), for splines of a shared space, of a space of their own, and
    functions that only evaluate."""
    from types import SimpleNamespace

    from thbcad.geometry.square import interface_mismatch, side_points

    rng = np.random.default_rng(5)
    space = thbcad.THBSpace(degree=(2, 3), elements=(3, 2))
    splines = [thbcad.THBSpline(space, rng.normal(size=(space.num_functions, 2))) for _ in range(2)]
    other = thbcad.THBSpace(degree=(2, 2), elements=(2, 2)).refine([(0, 0, 0)])
    splines.append(thbcad.THBSpline(other, rng.normal(size=(other.num_functions, 2))))
    plain = thbcad.THBSpline(space, rng.normal(size=(space.num_functions, 2)))
    splines.append(SimpleNamespace(evaluate=plain.evaluate))
    interfaces = [(0, 1, 1, 3), (1, 2, 2, 0), (2, 1, 3, 3), (3, 0, 3, 2), (0, 2, 3, 0)]
    t = np.linspace(0.0, 1.0, 17)
    expected = max(float(np.linalg.norm(splines[a].evaluate(side_points(sa, t))
                                        - splines[b].evaluate(side_points(sb, 1 - t)), axis=1).max())
                   for a, sa, b, sb in interfaces)
    assert interface_mismatch(splines, interfaces, samples=17) == pytest.approx(expected, rel=1e-14)


def test_interface_gap_of_bilinear_patches_is_taken_at_the_ends_and_equals_the_sampled_one():
    """Two bilinear patches whose shared side does not match (one corner moved): interface_gap measures their
    interface at its two ends only, and gets the largest difference over 33 samples (the traces are affine, so
    the end is where it is largest); a patch of another method is sampled as before."""
    from types import SimpleNamespace

    from thbcad.geometry.square import interface_mismatch
    from thbcad.multipatch import interface_gap

    space = thbcad.THBSpace(degree=(3, 3), elements=(4, 4))
    left = thbcad.THBSpline.bilinear(space, np.array([[0.0, 0.0], [1.0, 0.0], [1.1, 1.0], [0.0, 1.0]]))
    right = thbcad.THBSpline.bilinear(space, np.array([[1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.3]]))
    interface = (SimpleNamespace(patch_a=0, side_a=1, patch_b=1, side_b=3),)
    sampled = interface_mismatch([left, right], [(0, 1, 1, 3)], samples=33)
    assert sampled == pytest.approx(np.hypot(0.1, 0.3), rel=1e-12)
    patches = [SimpleNamespace(method="bilinear", spline=s) for s in (left, right)]
    assert interface_gap(patches, interface) == pytest.approx(sampled, rel=1e-12)
    bent = thbcad.THBSpline(space, right.coefficients + 0.01 * np.sin(7 * right.coefficients))
    mixed = [patches[0], SimpleNamespace(method="linear", spline=bent)]
    assert interface_gap(mixed, interface) == interface_mismatch([left, bent], [(0, 1, 1, 3)], samples=33)


def test_a_simplified_outline_that_cannot_be_split_falls_back_to_the_outline_as_given(monkeypatch):
    """Where the simplified rings cannot be cut into patches, the face is split as given: the report says that
    nothing was simplified, and the map is certified within the tolerance."""
    import thbcad.layout as layout_module
    import thbcad.multipatch as multipatch

    outer = _densified(np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float), 40)
    outer[1::2] += np.array([0.0, 1e-5])  # a zigzag far below the tolerance: removed by the simplification
    calls = []
    real = layout_module.split_region

    def refuse_simplified(region, *args):
        calls.append(sum(len(r) for r in region.rings))
        if len(calls) == 1:
            raise BoundaryError("the face could not be cut into valid patches (refused by the test)")
        return real(region, *args)

    monkeypatch.setattr(layout_module, "split_region", refuse_simplified)
    r = thbcad.parameterize(outer, method="linear", split=True, tol=1e-3)
    assert calls[0] < calls[1] == len(outer)
    assert r.report()["simplification"] == {"vertices_before": len(outer), "vertices_after": len(outer),
                                            "hausdorff_bound": 0.0}
    assert r.ok and multipatch.MultiPatchResult is type(r)


#: a hypothesis example (rounded to 4 digits): shapely simplifies it at 0.0078125 leaving an input vertex
#: 0.0098 from the result, across the ring's seam
SEAM_POLYGON = np.array([
    [0.9754, 0.1735], [0.9689, 0.1735], [0.9754, 0.1837], [0.9665, 0.1811], [0.9515, 0.1925], [0.9373, 0.2036],
    [0.9343, 0.2071], [0.9355, 0.218], [0.9093, 0.2292], [0.9103, 0.2371], [0.9145, 0.2419], [0.9039, 0.2492],
    [0.8954, 0.2486], [0.8973, 0.2582], [0.8874, 0.2572], [0.8822, 0.2677], [0.8764, 0.2624], [0.8647, 0.2813],
    [0.856, 0.2914], [0.8446, 0.2962], [0.8285, 0.3136], [0.8306, 0.3157], [0.8273, 0.3155], [0.8119, 0.3275],
    [0.8107, 0.3303], [0.8062, 0.3459], [0.7929, 0.353], [0.793, 0.3569], [0.7635, 0.3683], [0.6884, 0.3911],
    [0.6773, 0.3946], [0.661, 0.3949], [0.5988, 0.4202], [0.5104, 0.44], [0.4783, 0.4564], [0.4344, 0.4593],
    [0.4116, 0.4655], [0.3504, 0.478], [0.2692, 0.5069], [0.0102, 0.591], [-0.0451, 0.609], [-0.0602, 0.6014],
    [-0.067, 0.6097], [-0.0843, 0.6155], [-0.1098, 0.6137], [-0.1217, 0.6211], [-0.1859, 0.6379],
    [-0.2324, 0.6539], [-0.2858, 0.6656], [-0.3168, 0.6758], [-0.3973, 0.7094], [-0.4271, 0.7102],
    [-0.4984, 0.729], [-0.5208, 0.7472], [-0.5901, 0.7598], [-0.6005, 0.7059], [-0.6061, 0.7033],
    [-0.6068, 0.6656], [-0.6127, 0.6503], [-0.6172, 0.6311], [-0.613, 0.6064], [-0.6284, 0.5637],
    [-0.6311, 0.5609], [-0.6315, 0.5499], [-0.6359, 0.5091], [-0.6642, 0.3659], [-0.6742, 0.3639],
    [-0.6686, 0.3182], [-0.6946, 0.2131], [-0.698, 0.1892], [-0.7213, 0.1101], [-0.7111, 0.1047],
    [-0.7246, 0.0699], [-0.7115, 0.0588], [-0.705, 0.0509], [-0.656, -0.0013], [-0.6544, -0.0023],
    [-0.6275, -0.0437], [-0.6272, -0.0457], [-0.5934, -0.0703], [-0.5994, -0.0812], [-0.5271, -0.1483],
    [-0.513, -0.1661], [-0.4507, -0.2344], [-0.3679, -0.3339], [-0.3613, -0.3487], [-0.3332, -0.3781],
    [-0.2969, -0.408], [-0.2876, -0.4316], [-0.2572, -0.4667], [-0.1978, -0.5282], [-0.1899, -0.5307],
    [-0.182, -0.5393], [-0.1795, -0.5411], [-0.1774, -0.5467], [-0.1719, -0.5627], [-0.1287, -0.6074],
    [-0.1003, -0.6316], [-0.0057, -0.7436], [0.001, -0.7502], [0.0729, -0.83], [0.0775, -0.8257], [0.0928, -0.808],
    [0.1124, -0.8122], [0.1085, -0.8059], [0.1126, -0.8112], [0.1092, -0.8003], [0.1177, -0.7958],
    [0.1294, -0.7882], [0.1478, -0.7733], [0.1793, -0.7568], [0.1772, -0.7509], [0.1817, -0.7518],
    [0.1977, -0.7463], [0.2037, -0.7434], [0.2129, -0.7391], [0.2201, -0.7311], [0.2659, -0.6757],
    [0.3693, -0.5451], [0.3814, -0.5429], [0.409, -0.5105], [0.4061, -0.4984], [0.4603, -0.4499], [0.5462, -0.347],
    [0.555, -0.3199], [0.6086, -0.2555], [0.6424, -0.2234], [0.6608, -0.2101], [0.7699, -0.0783],
    [0.7824, -0.0654], [0.7805, -0.0624], [0.7997, -0.0348]
]).reshape(-1, 2)


def test_simplification_that_moves_farther_than_asked_is_refused():
    """GEOS's topology-preserving simplifier can leave a vertex farther from its result than the distance asked
    for (across a ring's seam); the simplification then keeps the region as it is, so the bound never exceeds
    the distance and the patches' share of the tolerance stays positive."""
    import shapely

    from thbcad.layout import simplified

    region = Region.from_rings(SEAM_POLYGON)
    raw = np.asarray(region.polygon().simplify(0.0078125, preserve_topology=True).exterior.coords)[:-1]
    moved = float(shapely.distance(shapely.points(region.rings[0]), shapely.LinearRing(raw)).max())
    simple = simplified(region, 0.0078125)
    assert simple.bound <= 0.0078125
    if moved > 0.0078125:  # what GEOS 3.x does here: refused
        assert simple.region is region and simple.vertices == (len(SEAM_POLYGON), len(SEAM_POLYGON))


def test_simplification_may_sharpen_a_turn_but_never_to_a_needle():
    """Dropping a vertex of a blunt apex makes the sharpest turn a little sharper: kept while it stays at or
    above SHARPEST_KEPT_DEG (a 45-degree corner becomes 44.7 degrees); dropping a vertex of a thin spike's
    blunted tip leaves a needle far sharper than any turn of the input: refused, the region kept as it is."""
    from thbcad.geometry.polygon import turning_angles
    from thbcad.layout import simplified
    from thbcad.layout.simplify import SHARPEST_KEPT_DEG

    def sharpest(rings):
        return min(float(np.degrees(np.min(np.pi - np.abs(turning_angles(r))))) for r in rings)

    blunt = Region.from_rings(np.array([[0.0, 0.0], [10.0, 0.0], [5.05, 4.95], [4.95, 5.0]]))
    simple = simplified(blunt, 0.1)
    assert simple.vertices == (4, 3) and 0.0 < simple.bound <= 0.1
    assert SHARPEST_KEPT_DEG <= sharpest(simple.region.rings) < sharpest(blunt.rings)
    spike = Region.from_rings(np.array([[0.5, -0.01], [1.0, 0.0], [0.51, 10.0], [0.49, 10.0], [0.0, 0.0]]))
    raw = spike.polygon().simplify(0.05, preserve_topology=True)  # what GEOS makes of it: a 5.7-degree needle
    assert len(raw.exterior.coords) == 4
    kept = simplified(spike, 0.05)
    assert kept.region is spike and kept.vertices == (5, 5) and kept.bound == 0.0


def test_patch_boundaries_by_the_shortcut_equal_the_validated_ones(plate_result):
    """Boundary.of_patch_ring (the layout's rings, simple by construction) gives the Boundary that
    from_points gives, field by field, for every patch (also densified for a fit); a ring that breaks the
    shortcut's conditions (clockwise, a repeated point) takes the validated route and gets its notes; and so
    does Boundary.of_patch_rings of all rings at once, those two among them."""
    from thbcad.boundary import Boundary

    fields = ("points", "corners", "parameters", "corner_angles", "source_indices")
    for patch in plate_result.layout.patches:
        for gap in (None, 0.05):
            fast = patch.boundary(max_gap=gap)
            points, corners = fast.points, fast.corners.tolist()
            slow = Boundary.from_points(points, corners=corners)
            assert all(np.array_equal(getattr(fast, f), getattr(slow, f)) for f in fields)
            assert (fast.diagonal, fast.notes, fast.corners_automatic) == (slow.diagonal, slow.notes, False)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    repeated = Boundary.of_patch_ring(np.insert(square, 1, square[0], axis=0), [0, 2, 3, 4])
    assert repeated.points.shape == (4, 2) and any("repeated" in note for note in repeated.notes)
    clockwise = Boundary.of_patch_ring(square[::-1], [0, 1, 2, 3])
    assert any("reversed" in note for note in clockwise.notes)
    # all rings at once, the ones that break the shortcut among them: each as from_points gives it
    rings = [patch.ring() for patch in plate_result.layout.patches]
    rings[3:3] = [(np.insert(square, 1, square[0], axis=0), [0, 2, 3, 4]), (square[::-1], [0, 1, 2, 3])]
    together = Boundary.of_patch_rings(rings)
    assert len(together) == len(rings)
    for (points, corners), fast in zip(rings, together):
        slow = Boundary.from_points(points, corners=corners)
        assert all(np.array_equal(getattr(fast, f), getattr(slow, f)) for f in fields)
        assert (fast.diagonal, fast.notes, fast.corners_automatic) == (slow.diagonal, slow.notes, False)


def test_area_check_is_made_once_and_carried_to_the_user_coordinates():
    """split_region checks the tiling once, in working coordinates; the layout it returns (in the region's
    coordinates) carries that check with the areas scaled, equal to a check made there afresh, and the patches'
    rings, mapped."""
    from dataclasses import replace

    from thbcad.layout import split_region

    outer = _densified(np.array([[0, 0], [8, 0], [8, 5], [0, 5]], float), 8) * 3.0 + [1000.0, -250.0]
    layout = split_region(Region.from_rings(outer, [_circle(1004.0, -242.5, 2.0, 24)]))
    assert "_areas" in layout.__dict__  # made before the layout was mapped back, not on request
    carried, fresh = layout.check(), replace(layout).check()
    assert "_areas" not in replace(layout).__dict__
    for key in ("region_area", "patch_area_sum", "union_area"):
        assert carried[key] == pytest.approx(fresh[key], rel=1e-9)
    assert carried["region_area"] == pytest.approx(24.0 * 15.0 - np.pi * 4.0, rel=1e-2)
    # the patches' rings, stacked for the check, are carried too: each the stack of its mapped sides
    for patch in layout.patches:
        assert "_ring" in patch.__dict__
        assert np.array_equal(patch.ring()[0], np.vstack([side.points[:-1] for side in patch.sides]))


def _rectangle_patch(x0: float, x1: float, y0: float, y1: float):
    """A rectangle as a four-sided patch, its sides straight."""
    from thbcad.layout import PatchSide
    from thbcad.layout.patches import Patch

    c = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return Patch(tuple(PatchSide(c[[k, (k + 1) % 4]], True) for k in range(4)), (0, 1, 2, 3))


def test_area_check_decides_without_the_coverage_shortcut_and_finds_an_overlap(plate_result):
    """Where the patches make a valid coverage (no overlaps, neighbours' edges vertex for vertex, as the
    layout's are: GEOS's coverage validation) the tiling check takes the sum of their areas as their union's
    (equal to the general union's area, computed here independently); where they do not, the general union
    decides: a tiling with a T-junction passes, patches whose areas add up to the region's but overlap (and leave
    a gap) are refused."""
    from dataclasses import replace

    import shapely

    from thbcad.layout.patches import _polygons

    polygons = _polygons(plate_result.layout.patches)
    assert shapely.coverage_is_valid(polygons)
    fresh = replace(plate_result.layout).check()
    assert fresh["union_area"] == pytest.approx(float(shapely.union_all(polygons).area), rel=1e-12)
    region = Region.from_rings(np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float))
    tiling = (_rectangle_patch(0, 1, 0, 1), _rectangle_patch(1, 2, 0, 0.5), _rectangle_patch(1, 2, 0.5, 1))
    assert not shapely.coverage_is_valid(_polygons(tiling))  # (1, 0.5) is no vertex of the left square
    check = replace(plate_result.layout, region=region, patches=tiling).check()
    assert check["union_area"] == pytest.approx(2.0, rel=1e-15) and check["relative_gap"] < 1e-15
    overlapping = (_rectangle_patch(0, 1.2, 0, 0.5), _rectangle_patch(1, 2, 0, 0.5), _rectangle_patch(0, 1.8, 0.5, 1))
    assert float(shapely.area(_polygons(overlapping)).sum()) == pytest.approx(2.0)
    with pytest.raises(BoundaryError, match="do not tile"):
        replace(plate_result.layout, region=region, patches=overlapping).check()


def test_bad_patches_are_the_rings_a_patch_cannot_have():
    """The layout's test of its patches (all at once) against the definition ring by ring: a clockwise ring, one
    crossing itself and one with a reflex corner are bad, a convex one and one with a reflex turn between its
    corners (a wiggly side) are not."""
    from thbcad.layout import PatchSide
    from thbcad.layout.patches import Patch, _bad_patches

    def patch(points, corners):
        closed = np.vstack([points, points[:1]]).astype(float)
        ends = list(corners) + [len(points)]
        return Patch(tuple(PatchSide(closed[ends[k]:ends[k + 1] + 1], True) for k in range(4)), (0, 1, 2, 3))

    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    wiggly = [[0, 0], [0.5, 0.1], [1, 0], [1, 1], [0, 1]]  # a reflex turn at (0.5, 0.1), inside side 0
    dart = [[0, 0], [1, 0], [0.3, 0.3], [0, 1]]  # corner 2 reflex
    crossed = [[0, 0], [1, 0], [0, 1], [1, 1]]  # a bow tie
    cases = [patch(square, [0, 1, 2, 3]), patch(square[::-1], [0, 1, 2, 3]), patch(wiggly, [0, 2, 3, 4]),
             patch(dart, [0, 1, 2, 3]), patch(crossed, [0, 1, 2, 3])]
    assert [p.ring()[0].shape[0] for p in cases] == [4, 4, 5, 4, 4]
    assert _bad_patches(cases) == ([1, 3, 4], None)


def _bumped_star(amplitudes, inner: int = 9) -> np.ndarray:
    """A star (radii 1 and 0.6 in turn) whose edge i bulges outwards by ``amplitudes[i]`` of its length (a sine
    arch through ``inner`` vertices, each turning by a few degrees at most: no features)."""
    k = len(amplitudes)
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    radius = np.where(np.arange(k) % 2 == 0, 1.0, 0.6)
    corners = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    pieces = []
    for i in range(k):
        p, d = corners[i], corners[(i + 1) % k] - corners[i]
        normal = np.array([d[1], -d[0]]) / np.linalg.norm(d)
        t = np.linspace(0, 1, inner + 2)[:-1]
        pieces.append(p + t[:, None] * d + (amplitudes[i] * np.linalg.norm(d) * np.sin(np.pi * t))[:, None] * normal)
    return np.vstack(pieces)


@pytest.mark.parametrize("tol", [1e-3, 1e-2])
def test_patches_whose_border_is_within_the_tolerance_of_its_chords_get_the_bilinear_map(tol):
    """A patch whose sides on the face's border stray from their chords by at most CHORD_SHARE of the
    tolerance gets the bilinear map of its corners: measured here patch by patch (shapely distances of the ring's
    points from the chords), the patches well below that share are bilinear, those well above it fitted; a
    bilinear patch's geometric error is its largest distance from the chords (shapely's Hausdorff distance of
    the ring and the quadrilateral), within the tolerance."""
    import shapely

    from thbcad.methods.quadrilateral import CHORD_SHARE

    r = thbcad.parameterize(_bumped_star([1e-4, 0.1] * 6), method="linear", tol=tol, split=True)
    assert r.ok and r.certified_regular
    tol_absolute = tol * r.diagonal - r.report()["simplification"]["hausdorff_bound"] * r.diagonal
    kinds = []
    for patch, result in zip(r.layout.patches, r.patches):
        points, corners = patch.ring()
        quad = shapely.LinearRing(points[corners])
        away = float(shapely.hausdorff_distance(shapely.LinearRing(points), quad))
        if away < 0.9 * CHORD_SHARE * tol_absolute:
            assert result.method == "bilinear"
            error = result.quality.geometric_boundary_error_absolute
            assert away * (1 - 1e-9) <= error <= away + 1e-12 * r.diagonal and error <= tol_absolute
        elif away > 1.1 * CHORD_SHARE * tol_absolute:
            assert result.method != "bilinear"
        kinds.append(result.method == "bilinear")
    if tol == 1e-3:
        assert 0 < sum(kinds) < len(kinds)  # both kinds
    else:
        assert all(kinds)


def test_a_split_face_says_it_has_no_single_spline(plate_result):
    with pytest.raises(AttributeError, match=r"no single spline: use \.splines or \.patches.*split=False"):
        plate_result.spline
    assert not hasattr(plate_result, "spline") and len(plate_result.splines) == len(plate_result.patches)


def test_a_map_folded_by_snapping_is_untangled_with_its_boundary_kept():
    """_untangle: an identity map with one inner coefficient next to a corner pushed across the boundary folds;
    the untangling moves inner coefficients only and is certified."""
    from thbcad.multipatch import _untangle
    from thbcad.quality import certify_regularity

    space = thbcad.THBSpace(degree=(3, 3), elements=(4, 4))
    c = thbcad.THBSpline.fit_identity(space).coefficients.copy()
    inner = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    nearest = inner[np.argmin(np.hypot(*c[inner].T))]  # the inner coefficient nearest the corner (0, 0)
    c[nearest] = [-0.2, -0.2]
    folded = thbcad.THBSpline(space, c)
    assert not certify_regularity(folded).certified_regular
    untangled = _untangle(folded)
    assert untangled is not None and certify_regularity(untangled).certified_regular
    rows = space.boundary_functions()
    assert np.array_equal(untangled.coefficients[rows], folded.coefficients[rows])


@pytest.mark.slow  # about 5 s
def test_butterfly_split_is_certified_where_a_snapped_patch_folded():
    """One of butterfly's 756 patches (an 8-degree turn of the border four samples from its corner) was certified
    before its straight sides were snapped and folded after (min SJ -0.20): the split was refused and auto
    raised the single patch's reflex corner; it was then untangled after the snapping, later fitted again
    between its samples. With Triangle's layout (every triangle at least 30 degrees) no patch needs either
    (``_untangle`` keeps its own test above): the split is certified, and its minimum is a patch corner's."""
    result = thbcad.parameterize(gismo_file("barrier-era/butterfly_bdry.xml"), improve=False)
    assert result.is_multipatch and result.certified_regular and result.ok


@pytest.mark.slow  # about 5 s
def test_heart2p_split_meets_the_tolerance_after_snapping():
    """heart2p at 1e-5: a patch fitted at 3.07e-5 of its tolerance 3.49e-5 was at 3.61e-5 once its three straight
    sides were snapped (their corners with the border arc move); fitted again with half the residual tolerance,
    every patch is certified within the tolerance. Its certified minimum scaled Jacobian was 0.031 at a patch
    corner of 178 degrees (an ear of two arcs of the smooth border whose Steiner apex fell outside the heart:
    both arcs are now bisected instead); 0.39 measured."""
    result = thbcad.parameterize(gismo_file("paper-era/heart2p.xml"), tol=1e-5, improve=False)
    assert result.is_multipatch and result.ok and result.tolerance_met and result.boundary_error <= 1e-5
    assert any(p.details.get("refits") for p in result.patches)
    assert min(p.quality.certified_min_scaled_jacobian for p in result.patches) > 0.3


def test_auto_splits_a_face_of_curves_again_with_flatter_arcs_and_keeps_the_better(monkeypatch):
    """With the bar raised to 1 (every split counts as poor), auto splits G+Smo's rotor twice, its patches'
    boundary arcs turning by at most 90 and then 45 degrees, reports both with their figures, and keeps the one
    with the larger certified minimum scaled Jacobian (here the first: 24 patches, 0.445, against 0.338); a
    polyline face is split once whatever the bar."""
    import thbcad.api as api

    monkeypatch.setattr(api, "FLATTER_LAYOUT_BELOW", 1.0)
    result = thbcad.parameterize(gismo_file("barrier-era/rotor_bdry.xml"), tol=1e-5, split=True)
    tried = result.report()["layouts_tried"]
    assert [t["max_arc_turn_deg"] for t in tried] == [90.0, 45.0] and all(t["ok"] for t in tried)
    best = max(tried, key=lambda t: (t["certified_min_scaled_jacobian"], t["min_scaled_jacobian"]))
    assert len(result.patches) == best["patches"] and tried[0]["patches"] != tried[1]["patches"]
    assert api._scaled_jacobian_rank(result)[0] == best["certified_min_scaled_jacobian"]
    octagon = np.array([[np.cos(a), np.sin(a)] for a in np.pi / 4 * np.arange(8)])
    assert "layouts_tried" not in thbcad.parameterize(octagon, split=True).report()


@pytest.mark.slow
def test_puzzle1_split_with_flatter_arcs_is_fit_for_analysis():
    """planarDomainPuzzle1's split (tol 1e-5): the default layout's worst patch, along a tab's arc turning by
    up to 90 degrees, has a certified minimum scaled Jacobian of 0.064; auto tries the layout with arcs of at most
    45 degrees too and keeps it (0.109)."""
    import thbcad.api as api

    result = thbcad.parameterize(gismo_file("paper-era/planarDomainPuzzle1.xml"), tol=1e-5, split=True)
    tried = result.report()["layouts_tried"]
    assert tried[0]["certified_min_scaled_jacobian"] < 0.08 and result.ok
    assert api._scaled_jacobian_rank(result)[0] == tried[1]["certified_min_scaled_jacobian"] > 0.1


def test_a_patch_with_a_flat_corner_is_bad_and_a_bent_one_is_not():
    """_bad_patches flags a patch whose corner is flatter than 180 - MIN_CORNER_TURN_DEG (det J is zero at a
    180-degree corner, so no map of it is certified), besides reflex corners; a 178-degree corner passes; and it
    gives the smallest corner turn of the bad ones where they are bad for flat corners only (then the layout
    is kept if bisection cannot help), else None."""
    from thbcad.layout.patches import MIN_CORNER_TURN_DEG, Patch, PatchSide, _bad_patches

    def patch(corners):
        c = np.asarray(corners, dtype=float)
        return Patch(tuple(PatchSide(np.array([c[k], c[(k + 1) % 4]]), True) for k in range(4)), (0, 1, 2, 3))

    def corner_at(angle_deg):  # corner 1 at (1, 0) between (0, 0) and a point at that interior angle
        a = np.radians(180.0 - angle_deg)
        return patch([[0.0, 0.0], [1.0, 0.0], [1.0 + np.cos(a), np.sin(a)], [0.5, 2.0]])

    assert MIN_CORNER_TURN_DEG == 1.0
    bad, flatness = _bad_patches([corner_at(180.0), corner_at(179.5), corner_at(178.0), corner_at(90.0)])
    assert bad == [0, 1] and flatness == pytest.approx(0.0, abs=1e-12)
    reflex = patch([[0.0, 0.0], [1.0, 0.0], [0.5, 0.2], [0.5, 1.0]])
    assert _bad_patches([corner_at(180.0), reflex]) == ([0, 1], None)


def _random_star(seed: int, draw: int) -> tuple[np.ndarray, float]:
    """The ``draw``-th (from 1) random star polygon of ``seed`` as the session's fuzz run made them: 3-400
    vertices at random angles, radii 0.3-1 times a wave, scaled by 1e-3 to 1e3 and offset by up to 1e3; and its
    tolerance (1e-3, 1e-4 or 1e-5)."""
    rng = np.random.default_rng(seed)
    for _ in range(draw):
        n = int(rng.integers(3, 400))
        a = np.unique(np.sort(rng.uniform(0, 2 * np.pi, n)))
        r = rng.uniform(0.3, 1.0, a.size) * (1 + 0.2 * np.sin(rng.integers(1, 8) * a))
        points = np.column_stack([r * np.cos(a), r * np.sin(a)]) * 10 ** rng.uniform(-3, 3) + rng.uniform(-1e3, 1e3, 2)
        tol = float(rng.choice([1e-3, 1e-4, 1e-5]))
    return points, tol


@pytest.mark.slow
def test_random_polygon_whose_layout_had_a_flat_corner_is_certified():
    """A random 176-gon (``_random_star(1, 14)``) split at tol 1e-4: its layout had a fan patch whose centroid
    lay in line with the middles of the two bent arcs of its ear (a 180-degree corner, min scaled Jacobian
    -2e-12, the one patch of 2,800 not certified, so auto kept a folded single patch); that patch is now bad
    and its arcs bisected."""
    points, tol = _random_star(seed=1, draw=14)
    assert (len(points), tol) == (176, 1e-4)
    result = thbcad.parameterize(points, tol=tol, split=True)
    assert result.certified_regular and result.ok and result.min_scaled_jacobian > 0.0


@pytest.mark.slow
def test_random_polygon_whose_flat_corners_stay_keeps_a_valid_layout():
    """A random 335-gon of diagonal 4e-3 at offset (924, -629) (``_random_star(2, 1)``)
    at tol 1e-5: its layout has patches with corners flatter than 179 degrees before and after a round of
    bisections; the less flat layout is kept (not refused: refusing it sent auto to a single patch that took 468
    s and folded), and its split is certified within the tolerance."""
    points, tol = _random_star(seed=2, draw=1)
    assert (len(points), tol) == (335, 1e-5)
    result = thbcad.parameterize(points, tol=tol, split=True)
    assert result.certified_regular and result.ok
