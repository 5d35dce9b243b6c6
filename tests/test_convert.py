"""thbcad convert (issue 6): gmsh's STEP models face by face, serial / process pool / dask alike; STEP and mesh
outputs read back; build123d faces through thbcad.parameterize(face)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")

import thbcad  # noqa: E402
from thbcad.cli import main  # noqa: E402
from thbcad.errors import UnsupportedFaceError  # noqa: E402

GMSH_DOC = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples"
AS1 = GMSH_DOC / "api" / "as1-tu-203.stp"
COMPONENT8 = GMSH_DOC / "boolean" / "component8.step"
need_as1 = pytest.mark.skipif(not AS1.is_file(), reason=f"gmsh's example STEP file is absent ({AS1}); pip install gmsh")
need_c8 = pytest.mark.skipif(not COMPONENT8.is_file(), reason=f"gmsh's example STEP file is absent ({COMPONENT8})")
TOL = 1e-5

# as1-tu-203: the discs (two half-circle B-spline edges, corners at fillet points on a smooth circle) need the
# corner-aware boundary refinement of the linear method (a folded corner marks its cells); the 4 six-line
# L-shaped faces need C0 knot lines at their inner vertices (tests/test_kinks.py) and corners that put the
# reflex vertex and the other inner vertex on opposite sides (thbcad.cad.faces.choose_corners).
AS1_DISCS = {16, 17, 21, 23, 36, 38, 51, 53, 100, 102, 115, 117, 130, 132}
AS1_SIX_LINES = {71, 72, 150, 151}


def run_convert(model: Path, out: Path, *extra: str, code: int = 0) -> dict:
    """convert through the command line; ``code``: the exit status expected (3 when some face is refused)."""
    assert main(["convert", str(model), "-o", str(out), "--quiet", "--tol", str(TOL), *extra]) == code
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def as1_run(tmp_path_factory):
    if not AS1.is_file():
        pytest.skip(f"gmsh's example STEP file is absent ({AS1}); pip install gmsh")
    out = tmp_path_factory.mktemp("as1")
    # linear: "auto" would try the nonlinear and indirect methods on the 18 faces below (minutes on 2 cores);
    # --no-split: the 32 faces with holes stay refused here (split, they take 3 minutes more; tests of split
    # faces: tests/test_multipatch*.py, the whole model split: BENCHMARKS.md "Faces with holes")
    return out, run_convert(AS1, out, "--workers", "2", "--format", "step,vtu,json", "--method", "linear",
                            "--no-split", code=3)


@pytest.mark.slow
@need_as1
def test_as1_every_face_accounted_for(as1_run, capsys):
    out, summary = as1_run
    recs = summary["faces"]
    assert summary["faces_total"] == 160 and len(recs) == 160
    assert [r["index"] for r in recs] == list(range(160))
    refused = [r for r in recs if r["status"] == "refused"]
    assert all(r["error"] == "UnsupportedFaceError" for r in refused)
    assert sum("not planar" in r["reason"] for r in refused) == 70
    assert sum("hole" in r["reason"] for r in refused) == 32
    assert len(refused) == 102 and not [r for r in recs if r["status"] == "failed"]
    done = [r for r in recs if r["status"] in ("ok", "missed")]
    assert len(done) == 58
    for r in done:  # every planar face without holes: boundary error below the tolerance, files written
        assert r["fit_residual"] <= TOL and r["tolerance_met"], r["index"]  # sampled edges: their chords' sagitta
        assert r["files"] == sorted(f"face_{r['index']}{e}" for e in (".step", ".vtu", ".json", ".report.json"))
        assert all((out / f).is_file() for f in r["files"])
        assert r["coons_min_scaled_jacobian"] is None  # the Coons comparison is opt-in (--compare coons)
        assert 0 < r["min_scaled_jacobian"] <= r["mean_scaled_jacobian"] <= 1
    assert {r["method_used"] for r in done} == {"linear"}
    assert all(r["status"] == "ok" and r["certified_regular"] for r in done)  # every one of the 58
    for i in AS1_SIX_LINES:
        assert recs[i]["edge_types"] == ["Line"] * 6 and recs[i]["min_scaled_jacobian"] > 0.5
    for i in AS1_DISCS:
        assert recs[i]["corners"] == "fillet" and recs[i]["edge_types"] == ["BSplineCurve", "BSplineCurve"]
        assert recs[i]["certified_regular"]
        assert not any(recs[i]["exact_sides"]) and "rational B-spline edge" in recs[i]["sides"][0]["reason"]
    # the four-line faces keep their sides exactly (Remark 1); the others (discs, six-line faces) are sampled
    exact = [r for r in done if all(r["exact_sides"])]
    assert len(exact) == 40 and all(r["edge_types"] == ["Line"] * 4 for r in exact)
    assert all(r["exact_boundary"] and r["boundary_error"] < 1e-12 and r["certified_regular"] for r in exact)
    assert not any(r["exact_boundary"] for r in done if not all(r["exact_sides"]))
    timings = json.loads((out / "timings.json").read_text())
    assert timings["workers"] == 2 and len(timings["peak_rss_mb_per_worker"]) <= 2


@pytest.mark.slow
@need_as1
def test_as1_step_patches_reproduce_map(as1_run):
    """Re-import face_<i>.step: every B-spline patch equals the THB map placed by the face frame to 1e-9."""
    from thbcad.geometry.frame import PlaneFrame
    from thbcad.cad.surfaces import surface_to_patch
    from thbcad.cad.step_io import read_faces
    from thbcad.splines.json_format import load
    from OCP.BRep import BRep_Tool

    out, summary = as1_run
    done = [r for r in summary["faces"] if r["status"] in ("ok", "missed")]
    rng = np.random.default_rng(3)
    checked = 0
    for r in done[:: max(1, len(done) // 8)]:
        i = r["index"]
        spline = load(out / f"face_{i}.json")
        frame = PlaneFrame(*(np.array(r["frame"][k]) for k in ("origin", "x_axis", "y_axis", "normal")))
        scale = np.ptp(frame.to_3d(spline.coefficients), axis=0).max()
        for ref in read_faces(out / f"face_{i}.step"):
            patch = surface_to_patch(BRep_Tool.Surface_s(ref.face))
            (u0, u1), (v0, v1) = patch.u_range, patch.v_range
            uv = np.column_stack([rng.uniform(u0, u1, 50), rng.uniform(v0, v1, 50)])
            err = np.abs(patch.evaluate(uv) - frame.to_3d(spline.evaluate(uv))).max()
            assert err <= 1e-9 * scale, (i, err / scale)
            checked += 1
    assert checked >= 8


@pytest.mark.slow
@need_as1
def test_as1_meshes_carry_fields(as1_run):
    meshio = pytest.importorskip("meshio")
    from thbcad.geometry.frame import PlaneFrame

    out, summary = as1_run
    r = next(r for r in summary["faces"] if r["status"] == "ok")
    m = meshio.read(out / f"face_{r['index']}.vtu")
    for key in ("det_J", "scaled_jacobian", "uv"):
        assert key in m.point_data and len(m.point_data[key]) == len(m.points)
    assert m.point_data["det_J"].min() > 0  # certified regular
    frame = PlaneFrame(*(np.array(r["frame"][k]) for k in ("origin", "x_axis", "y_axis", "normal")))
    assert np.abs(frame.offset(m.points)).max() < 1e-9 * np.ptp(m.points, axis=0).max()  # in the face's plane


@pytest.mark.slow
@need_c8
def test_component8_serial_pool_dask_identical(tmp_path):
    # default method: auto; --no-split: face 0 (a hole) stays refused (split faces through convert: test_collection)
    s1 = run_convert(COMPONENT8, tmp_path / "w1", "--format", "step,ply", "--no-split", code=3)
    s2 = run_convert(COMPONENT8, tmp_path / "w2", "--workers", "2", "--format", "step,ply", "--no-split", code=3)
    assert s1 == s2
    recs = s1["faces"]
    assert len(recs) == 21
    done = [r for r in recs if r["status"] != "refused"]
    assert [r["index"] for r in done] == [2, 4, 5, 6, 7, 8]  # planar, hole-free (B-spline surfaces)
    assert all(r["status"] == "ok" and r["certified_regular"] and r["fit_residual"] <= TOL for r in done)
    refused = [r for r in recs if r["status"] == "refused"]
    assert sum("not planar" in r["reason"] for r in refused) == 14 and sum("hole" in r["reason"] for r in refused) == 1
    # the files, read back: the same surfaces and meshes whichever way the faces were run, and the face itself
    source = {ref.index: ref.face for ref in read_faces(COMPONENT8, [r["index"] for r in done])}
    written = {r["index"]: read_outputs(tmp_path / "w1", r["index"]) for r in done}
    for r in done:
        i = r["index"]
        assert_same_outputs(written[i], read_outputs(tmp_path / "w2", i), i)
        assert_outputs_are_the_face(written[i], source[i], i)
    distributed = pytest.importorskip("distributed", reason='dask.distributed not installed (pip install "thbcad[dask]")')
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        s3 = run_convert(COMPONENT8, tmp_path / "dask", "--format", "step,ply", "--no-split", "--scheduler",
                         cluster.scheduler_address, code=3)
    assert s3 == s1
    for r in done:
        assert_same_outputs(written[r["index"]], read_outputs(tmp_path / "dask", r["index"]), r["index"])


def read_faces(path, select=None):
    from thbcad.cad import read_faces as read

    return read(path, select)


def read_outputs(folder: Path, index: int) -> dict:
    """face_<index>.step as B-spline patches (with their trimmed faces' areas) and face_<index>.ply as arrays."""
    trimesh = pytest.importorskip("trimesh")
    from OCP.BRep import BRep_Tool

    from thbcad.cad import face_area
    from thbcad.cad.surfaces import surface_to_patch

    refs = read_faces(folder / f"face_{index}.step")
    mesh = trimesh.load(folder / f"face_{index}.ply", process=False)
    return {"patches": [surface_to_patch(BRep_Tool.Surface_s(ref.face)) for ref in refs],
            "patch_areas": [face_area(ref.face) for ref in refs],
            "vertices": np.asarray(mesh.vertices), "triangles": np.asarray(mesh.faces), "mesh_area": mesh.area}


def assert_same_outputs(a: dict, b: dict, index: int) -> None:
    assert len(a["patches"]) == len(b["patches"]) > 0, index
    for p, q in zip(a["patches"], b["patches"]):
        assert p.degree == q.degree and p.u_range == q.u_range and p.v_range == q.v_range, index
        assert np.array_equal(p.knots_u, q.knots_u) and np.array_equal(p.knots_v, q.knots_v), index
        assert np.array_equal(p.control_points, q.control_points), index
    assert np.array_equal(a["triangles"], b["triangles"]) and np.array_equal(a["vertices"], b["vertices"]), index


def assert_outputs_are_the_face(out: dict, face, index: int) -> None:
    """The STEP patches cover the source face (same area to 1e-5: the boundary is within the tolerance) and the
    PLY mesh lies in the face's plane with its area (to 1e-3: straight triangles under curved sides)."""
    from thbcad.cad import face_area

    area = face_area(face)
    assert sum(out["patch_areas"]) == pytest.approx(area, rel=1e-5), index
    assert out["mesh_area"] == pytest.approx(area, rel=1e-3), index
    corners = np.array([tuple(v) for v in bd.Face(face).vertices()])
    centre = corners.mean(axis=0)
    normal = np.linalg.svd(corners - centre)[2][-1]
    size = np.ptp(corners, axis=0).max()
    assert np.abs((out["vertices"] - centre) @ normal).max() < 1e-6 * size, index
    assert len(out["triangles"]) > 0 and out["triangles"].max() < len(out["vertices"]), index


def test_unreadable_input_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.step"
    bad.write_text("not a step file")
    assert main(["convert", str(bad), "-o", str(tmp_path / "o"), "--quiet"]) == 2
    assert main(["convert", str(tmp_path / "missing.step"), "-o", str(tmp_path / "o"), "--quiet"]) == 2
    assert "thbcad: error" in capsys.readouterr().err
    assert not (tmp_path / "o" / "summary.json").exists()


@need_c8
def test_bad_options_exit_2(tmp_path):
    assert main(["convert", str(COMPONENT8), "-o", str(tmp_path), "--format", "docx", "--quiet"]) == 2
    assert main(["convert", str(COMPONENT8), "-o", str(tmp_path), "--faces", "999", "--quiet"]) == 2


@need_c8
def test_info_and_parameterize_step(tmp_path, capsys):
    assert main(["info", str(COMPONENT8)]) == 0
    text = capsys.readouterr().out
    assert "21 faces, 7 planar, 1 with holes, 6 single-patch candidates" in text
    outs = [tmp_path / "f.step", tmp_path / "f.vtu", tmp_path / "f.json"]
    code = main(["parameterize", str(COMPONENT8), "--face", "2", "--quiet", "--method", "linear",
                 *sum((["-o", str(o)] for o in outs), [])])
    assert code == 0 and all(o.is_file() for o in outs)
    # read back: the STEP patches cover face 2 of the model, the VTU lies in its plane, the JSON map is the map
    # the mesh was made of (the frame is a rigid motion: same distances between the points of the same uv)
    meshio = pytest.importorskip("meshio")
    from thbcad.cad import face_area
    from thbcad.splines.json_format import load

    face = read_faces(COMPONENT8, 2)[0].face
    area = face_area(face)
    assert sum(face_area(ref.face) for ref in read_faces(outs[0])) == pytest.approx(area, rel=1e-5)
    m = meshio.read(outs[1])
    corners = np.array([tuple(v) for v in bd.Face(face).vertices()])
    centre, size = corners.mean(axis=0), np.ptp(corners, axis=0).max()
    normal = np.linalg.svd(corners - centre)[2][-1]
    assert np.abs((m.points - centre) @ normal).max() < 1e-6 * size and m.point_data["det_J"].min() > 0
    spline = load(outs[2])
    xy = spline.evaluate(m.point_data["uv"][:, :2])
    pick = np.random.default_rng(2).choice(len(xy), size=(200, 2))
    d_mesh = np.linalg.norm(m.points[pick[:, 0]] - m.points[pick[:, 1]], axis=1)
    d_map = np.linalg.norm(xy[pick[:, 0]] - xy[pick[:, 1]], axis=1)
    assert np.abs(d_mesh - d_map).max() <= 1e-9 * size
    # face 0 has a hole: split into patches by default, refused with --no-split
    assert main(["parameterize", str(COMPONENT8), "--face", "0", "-o", str(tmp_path / "h.json"), "--quiet",
                 "--method", "linear"]) in (0, 3)
    assert main(["parameterize", str(COMPONENT8), "--face", "0", "--no-split", "-o", str(tmp_path / "n.json"),
                 "--quiet"]) == 2 and not (tmp_path / "n.json").exists()


# --------------------------------------------------------------------------------------------- build123d faces
def plate_with_spline_side():
    edges = [bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)),
             bd.Edge.make_spline([(4, 2), (2, 3), (0, 2)]), bd.Edge.make_line((0, 2), (0, 0))]
    return bd.Face(bd.Wire(edges))


def test_build123d_faces_certified(tmp_path):
    tilt = bd.Rot(30, 20, 0)
    for face in (plate_with_spline_side(), tilt * plate_with_spline_side(), bd.RegularPolygon(1.0, 6).faces()[0]):
        r = thbcad.parameterize(face, tol=TOL, method="linear")
        assert r.ok and r.quality.certified_regular and r.quality.boundary_error <= TOL
        assert r.frame is not None
        # back in the face's own plane
        xyz = r.to_mesh(per_cell=2).points
        assert np.abs(r.frame.offset(xyz)).max() < 1e-9 * np.ptp(xyz, axis=0).max()
        faces = r.to_faces()
        assert abs(sum(f.area for f in faces) - face.area) < 1e-3 * face.area
    r.to_step(tmp_path / "hex.step")
    assert len(bd.import_step(tmp_path / "hex.step").faces()) == len(faces)


def test_rounded_rectangle_certified():
    """All corners filleted: the automatic corners sit at fillet points where the sampled boundary turns by
    only ~5.6 degrees. A plain boundary fit there makes det J < 0 at the four parameter corners; the linear
    method refines a folded corner until the map keeps the input's corner, and the result is certified."""
    face = bd.RectangleRounded(4, 2, 0.5).faces()[0]
    r = thbcad.parameterize(face, tol=TOL, method="linear")
    q = r.quality.to_dict()
    assert r.tolerance_met and q["certified_regular"] and r.ok
    assert (r.spline.det_jacobian(np.array([[0.0, 0.0], [1, 0], [1, 1], [0, 1]])) > 0).all()


def test_poor_certified_map_is_flagged_in_report_summary_and_table(tmp_path, capsys):
    """A filleted rectangle: certified, but its corners sit on fillets (nearly flat), so the minimum scaled
    Jacobian is far below 0.05; the report, the summary line and the convert table say so, and why."""
    from thbcad.quality import ANALYSIS_SCALED_JACOBIAN

    step = tmp_path / "rounded.step"
    bd.export_step(bd.RectangleRounded(4, 2, 0.5).faces()[0], str(step))
    report = tmp_path / "r.json"
    assert main(["parameterize", str(step), "-o", str(tmp_path / "m.json"), "--method", "linear", "--tol", "1e-4",
                 "--report", str(report)]) == 0
    line = capsys.readouterr().err.strip().splitlines()[-1]
    rep = json.loads(report.read_text())
    assert rep["certified_regular"] and rep["certified_min_scaled_jacobian"] < ANALYSIS_SCALED_JACOBIAN
    warning = rep["analysis_warning"]
    assert warning.startswith("poor for analysis") and "at the corner going to" in warning and "sine" in warning
    assert line.endswith(warning) and "certified regular" in line
    summary = run_convert(step, tmp_path / "out", "--method", "linear", "--format", "json")
    (face,) = summary["faces"]
    assert face["status"] == "ok" and face["analysis_warning"].startswith("poor for analysis: min scaled Jacobian")
    table = capsys.readouterr().out
    assert "ok, poor for analysis" in table and f"face 0: {face['analysis_warning']}" in table
    assert "1 certified but poor for analysis" in table.splitlines()[-1]


def test_hole_split_or_refused_and_cylinder_refused():
    holed = (bd.Rectangle(4, 4) - bd.Circle(1)).faces()[0]
    with pytest.raises(thbcad.ParameterizationError, match="1 hole"):
        thbcad.parameterize(holed, split=False)
    r = thbcad.parameterize(holed, tol=1e-3)
    assert isinstance(r, thbcad.MultiPatchResult) and r.ok and r.layout.region.num_holes == 1
    with pytest.raises(UnsupportedFaceError, match="not planar"):
        thbcad.parameterize(bd.Cylinder(1, 2).faces().filter_by(bd.GeomType.CYLINDER)[0])


def test_cadquery_face():
    """CadQuery input (Workplane, Face, Sketch) gives CadQuery faces back from to_faces(), build123d input
    build123d faces, single patch or split."""
    cq = pytest.importorskip("cadquery", reason="CadQuery is not installed in this environment (see the cad extra)")
    plate = cq.Workplane("XY").rect(4, 2).extrude(1).faces(">Z")
    r = thbcad.parameterize(plate, tol=TOL)
    assert r.ok and np.allclose(r.frame.normal, [0, 0, 1]) and r.details["cad_library"] == "cadquery"
    faces = r.to_faces()
    assert faces and all(type(f) is cq.Face for f in faces)
    assert sum(f.Area() for f in faces) == pytest.approx(8.0, rel=1e-9)
    assert all(type(f) is cq.Face for f in thbcad.parameterize(plate.val(), tol=TOL).to_faces())
    sketch = cq.Sketch().rect(3, 1)
    assert all(type(f) is cq.Face for f in thbcad.parameterize(sketch, tol=TOL).to_faces(single_patch=True))
    assert all(type(f) is bd.Face for f in thbcad.parameterize(bd.Rectangle(4, 2), tol=TOL).to_faces())
    holed = cq.Workplane("XY").rect(4, 4).extrude(1).faces(">Z").workplane().hole(1).faces(">Z")
    with pytest.raises(thbcad.ParameterizationError, match="1 hole"):
        thbcad.parameterize(holed, split=False)
    r = thbcad.parameterize(holed, tol=1e-3)
    assert r.ok and r.layout.region.num_holes == 1 and np.allclose(r.frame.normal, [0, 0, 1])
    assert all(type(f) is cq.Face for f in r.to_faces())


# ------------------------------------------------------------------ exact CAD sides (Remark 1), sampling tolerance
SQUARE_SIDE = (lambda t: np.column_stack([t, 0 * t]), lambda t: np.column_stack([1 + 0 * t, t]),
               lambda t: np.column_stack([1 - t, 1 + 0 * t]), lambda t: np.column_stack([0 * t, 1 - t]))


def wire_edges(face):
    """The outer wire's edges in walk order (BRepTools_WireExplorer), independent of thbcad."""
    from OCP.BRepTools import BRepTools, BRepTools_WireExplorer

    ex = BRepTools_WireExplorer(BRepTools.OuterWire_s(face.wrapped), face.wrapped)
    out = []
    while ex.More():
        out.append(ex.Current())
        ex.Next()
    return out


def occ_points(edge, u):
    from OCP.BRepAdaptor import BRepAdaptor_Curve

    a = BRepAdaptor_Curve(edge)
    return np.array([(p.X(), p.Y(), p.Z()) for p in (a.Value(float(x)) for x in u)])


def edge_error(result, face, rng=np.random.default_rng(1)) -> float:
    """Largest distance, relative to the face's bounding box, between the map on each side of the square at
    random t and the OCC edge of that side at u_start + t (u_end - u_start), mapped to 3-D by the result's
    frame."""
    edges = wire_edges(face)
    worst = 0.0
    for side in result.details["cad_sides"]:
        (e,), (u0, u1) = side["edges"], side["edge_range"]
        t = np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 60)])
        xyz = result.frame.to_3d(result.spline.evaluate(SQUARE_SIDE[side["side"]](t)))
        worst = max(worst, float(np.abs(xyz - occ_points(edges[e], u0 + t * (u1 - u0))).max()))
    return worst / np.ptp(np.array([tuple(v) for v in face.vertices()]), axis=0).max()


def plate(top):
    return bd.Face(bd.Wire([bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)), top,
                            bd.Edge.make_line((0, 2), (0, 0))]))


TOP = [(4, 2), (3, 2.8), (2, 3), (1, 2.5), (0, 2)]


def builder_spline_plate():
    with bd.BuildLine() as top:
        bd.Spline(*TOP)
    return plate(top.edges()[0])


def test_exact_cad_sides_reproduce_edges():
    """Line and B-spline sides go in as exact curves: the map's boundary is the CAD edges to round-off (checked
    against BRepAdaptor_Curve at random parameters); sampled, the same faces miss them by ~1e-6."""
    tilt = bd.Location((1, -2, 3), (1, 2, 0.5), 37)
    quad = bd.Polygon((0, 0), (3, 0.5), (2.5, 2), (0.2, 1.5), align=None).faces()[0]
    chord = plate(bd.Edge.make_spline(TOP))  # interior knots at chord lengths: the space takes them in
    aligned = plate(bd.Edge.make_spline(TOP, parameters=[0, 0.25, 0.5, 0.75, 1]))  # knots on the 4x4 grid
    cases = {"quad": (quad, 49), "tilted quad": (tilt * quad, 49), "chord knots": (chord, 70),
             "grid knots": (aligned, 49), "tilted spline": (tilt * chord, 70), "Spline": (builder_spline_plate(), 70)}
    for name, (face, dofs) in cases.items():
        r = thbcad.parameterize(face, tol=TOL, method="linear")
        assert r.exact_boundary and all(s["exact"] for s in r.details["cad_sides"]), name
        err = edge_error(r, face)
        assert err < 1e-12, (name, err)
        assert r.quality.boundary_error < 1e-12 and r.ok and r.dofs == dofs, (name, r.dofs)
        if "spline" in name.lower() or "knots" in name:
            sampled = thbcad.parameterize(face, tol=TOL, method="linear", exact=False)
            assert not sampled.exact_boundary and "cad_sides" not in sampled.details and sampled.ok
            assert 1e-8 < sampled.quality.boundary_error <= TOL and sampled.dofs > r.dofs, name


def test_sampled_cad_sides_fall_back():
    arc = plate(bd.Edge.make_three_point_arc((4, 2), (2, 3), (0, 2)))
    for face, exact in ((arc, [True, True, False, True]), (bd.RectangleRounded(4, 2, 0.5).faces()[0], [False] * 4)):
        r = thbcad.parameterize(face, tol=TOL, method="linear")
        sides = r.details["cad_sides"]
        assert [s["exact"] for s in sides] == exact and not r.exact_boundary and r.ok
        assert all(s["reason"] for s in sides if not s["exact"])
        assert any(n.startswith("boundary sampled") for n in r.report()["notes"])


def test_parameterize_sample_tol():
    face = bd.RectangleRounded(4, 2, 0.5).faces()[0]
    n = [len(thbcad.parameterize(face, tol=1e-3, method="linear", sample_tol=t).boundary) for t in (1e-4, 1e-6)]
    assert n[1] > 3 * n[0]
    with pytest.raises(thbcad.errors.BoundaryError, match="from 1e-07 to 0.1"):
        thbcad.parameterize(face, sample_tol=0.0)
    with pytest.raises(thbcad.errors.ParameterizationError, match="no CAD face"):
        thbcad.parameterize([[0, 0], [1, 0], [1, 1], [0, 1]], sample_tol=1e-4)


@pytest.fixture(scope="module")
def mixed_brep(tmp_path_factory):
    """A BREP compound: quad, spline plate, plate with an arc side (faces 0..2)."""
    from OCP.BRepTools import BRepTools

    faces = [bd.Polygon((0, 0), (3, 0.5), (2.5, 2), (0.2, 1.5), align=None).faces()[0], plate(bd.Edge.make_spline(TOP)),
             plate(bd.Edge.make_three_point_arc((4, 2), (2, 3), (0, 2)))]
    path = tmp_path_factory.mktemp("mixed") / "mixed.brep"
    BRepTools.Write_s(bd.Compound(faces).wrapped, str(path))
    return path


def test_convert_sample_tol_and_exact_sides(mixed_brep, tmp_path):
    runs = {t: run_convert(mixed_brep, tmp_path / t, "--format", "json", "--method", "linear", "--sample-tol", t)
            for t in ("1e-4", "1e-6")}
    coarse, fine = (runs[t]["faces"] for t in ("1e-4", "1e-6"))
    assert [runs[t]["options"]["sample_tolerance"] for t in runs] == [1e-4, 1e-6]
    assert all(r["status"] == "ok" for r in coarse + fine)
    # curved edges: more samples at the finer tolerance (the arc: 192 -> 1152 measured, chord rule ~ tol**-0.5)
    assert fine[1]["boundary_points"] > coarse[1]["boundary_points"]
    assert fine[2]["boundary_points"] > 3 * coarse[2]["boundary_points"]
    # the geometric figure is measured against the samples' polyline: at 1e-4 it holds the arc's chords' sagitta
    # (a sampling deviation the tolerance allows), at 1e-6 it is within the tolerance
    assert coarse[2]["fit_residual"] <= TOL < coarse[2]["boundary_error"] and fine[2]["boundary_error"] <= TOL
    for recs in (coarse, fine):
        assert [r["exact_sides"] for r in recs] == [[True] * 4, [True] * 4, [True, True, False, True]]
        assert [r["exact_boundary"] for r in recs] == [True, True, False]
        assert recs[0]["boundary_error"] < 1e-12 and recs[1]["boundary_error"] < 1e-12
        assert "Circle edge" in recs[2]["sides"][2]["reason"]
    plain = run_convert(mixed_brep, tmp_path / "plain", "--format", "json", "--method", "linear", "--no-exact",
                        "--faces", "1")["faces"][0]
    assert plain["sides"] is None and not plain["exact_boundary"] and 1e-8 < plain["fit_residual"] <= TOL


@pytest.mark.parametrize("bad", ["0", "-1e-3", "1", "1e-9", "nan", "abc"])
def test_convert_bad_sample_tol_exits_2(mixed_brep, tmp_path, capsys, bad):
    assert main(["convert", str(mixed_brep), "-o", str(tmp_path / "o"), "--quiet", f"--sample-tol={bad}"]) == 2
    err = capsys.readouterr().err
    assert f"--sample-tol {bad}: give a number from 1e-07 to 0.1" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()
    from thbcad.convert import ConvertOptions, convert

    value = bad if bad == "abc" else float(bad)
    with pytest.raises(thbcad.errors.BoundaryError, match="sample_tolerance"):
        convert(mixed_brep, tmp_path / "p", options=ConvertOptions(sample_tolerance=value), progress=False)
    assert not (tmp_path / "p").exists()
