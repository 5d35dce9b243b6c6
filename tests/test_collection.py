"""``thbcad convert``'s ParaView collection (<model>.vtm) of the faces' VTU files, the VTU fields, the overview
sheet (``--plot``) and the opt-in Coons comparison (``--compare coons``), through the command line."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
meshio = pytest.importorskip("meshio")

POINT_FIELDS = {"det_J", "scaled_jacobian", "uv"}
CELL_FIELDS = {"min_scaled_jacobian", "element_quality", "leaf"}


def run(*args):
    return subprocess.run([sys.executable, "-m", "thbcad", *map(str, args)], capture_output=True, text=True)


def one_line(res, *words):
    err = res.stderr.strip()
    assert res.returncode == 2 and err.count("\n") == 0 and err.startswith("thbcad: error:"), (res.returncode, err)
    for w in words:
        assert w in err, err


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A BREP compound of three planar faces: a general quadrilateral, a plate with a spline side, a square with
    a hole (split into patches: one conforming mesh)."""
    from OCP.BRepTools import BRepTools

    quad = bd.Polygon((0, 0), (3, 0.5), (2.5, 2), (0.2, 1.5), align=None).faces()[0]
    top = bd.Edge.make_spline([(4, 2), (3, 2.8), (2, 3), (1, 2.5), (0, 2)])
    plate = bd.Face(bd.Wire([bd.Edge.make_line((0, 0), (4, 0)), bd.Edge.make_line((4, 0), (4, 2)), top,
                             bd.Edge.make_line((0, 2), (0, 0))]))
    holed = bd.Face(bd.Wire.make_rect(2, 2), [bd.Wire.make_circle(0.4)])
    path = tmp_path_factory.mktemp("model") / "plates.brep"
    BRepTools.Write_s(bd.Compound([quad, plate.translate((0, 0, 1)), holed]).wrapped, str(path))
    return path


@pytest.fixture(scope="module")
def converted(model, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    res = run("convert", model, "-o", out, "--format", "vtu,json", "--method", "linear", "--tol", "1e-4",
              "--plot", out / "sheet.png", "--quiet")
    assert res.returncode in (0, 3), res.stdout + res.stderr  # 3: a face missed the tolerance
    return out, res, json.loads((out / "summary.json").read_text())


@pytest.mark.slow  # the convert run: 8-14 s, most of it importing build123d
def test_collection_lists_exactly_this_runs_vtu_files(converted):
    out, _, summary = converted
    root = ET.parse(out / "plates.vtm").getroot()
    assert root.tag == "VTKFile" and root.get("type") == "vtkMultiBlockDataSet"
    blocks = root.find("vtkMultiBlockDataSet").findall("DataSet")
    with_vtu = [r["index"] for r in summary["faces"] if f"face_{r['index']}.vtu" in r["files"]]
    assert with_vtu[:2] == [0, 1]  # the quadrilateral and the plate; the holed face only if it got a map
    assert [(b.get("name"), b.get("file")) for b in blocks] == [(f"face_{i}", f"face_{i}.vtu") for i in with_vtu]
    assert [b.get("index") for b in blocks] == [str(k) for k in range(len(with_vtu))]
    assert sorted(b.get("file") for b in blocks) == sorted(p.name for p in out.glob("*.vtu"))
    assert summary["collection"] == "plates.vtm"
    assert summary["files"] == sorted(p.name for p in out.iterdir())
    assert {"plates.vtm", "sheet.png"} <= set(summary["files"])
    for b in blocks:
        m = meshio.read(out / b.get("file"))
        # only the fields that mean something: no constant gmsh:* tags
        multipatch = "patch" in m.cell_data  # a face with holes: one conforming mesh of its patches
        cells = CELL_FIELDS - {"leaf"} | {"patch"} if multipatch else CELL_FIELDS
        assert set(m.point_data) == POINT_FIELDS and set(m.cell_data) == cells, (m.point_data, m.cell_data)
        assert len(m.points) > 50 and m.point_data["det_J"].min() > 0
        for name in ("det_J", "scaled_jacobian"):
            assert np.ptp(m.point_data[name]) > 0, name  # not a constant array (the faces are not affine images)


@pytest.mark.slow
def test_collection_loads_in_vtk(converted):
    vtk = pytest.importorskip("vtkmodules.vtkIOXML", reason="VTK is not installed")
    out, _, _ = converted
    reader = vtk.vtkXMLMultiBlockDataReader()
    reader.SetFileName(str(out / "plates.vtm"))
    reader.Update()
    data = reader.GetOutput()
    assert data.GetNumberOfBlocks() >= 2
    names = [data.GetMetaData(i).Get(data.NAME()) for i in range(2)]
    assert names == ["face_0", "face_1"]
    assert all(data.GetBlock(i).GetNumberOfPoints() == len(meshio.read(out / f"face_{i}.vtu").points) > 50
               for i in range(2))


@pytest.mark.slow
def test_overview_sheet_and_table_without_coons(converted):
    from matplotlib.image import imread

    out, res, summary = converted
    img = imread(out / "sheet.png")
    assert img.shape[0] > 150 and img.shape[1] > 400
    assert len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
    head = res.stdout.splitlines()[0]
    assert "min SJ" in head and "mean SJ" in head and "Coons" not in head  # the comparison is opt-in
    faces = [r for r in summary["faces"] if r["status"] in ("ok", "missed")]
    assert len(faces) >= 2 and all(r["coons_min_scaled_jacobian"] is None for r in faces)
    assert all(0 < r["min_scaled_jacobian"] <= r["mean_scaled_jacobian"] <= 1 for r in faces)
    assert summary["options"]["coons"] is False
    assert json.loads((out / "timings.json").read_text())["stage_seconds"]["coons"] == 0


def test_bad_plot_and_compare_exit_2_before_computing(model, tmp_path, capsys):
    """--plot is checked before computing: one line, exit 2, no output folder made (in this process: the checks
    come before the fork server and the model's reading; one run through a subprocess)."""
    from thbcad.cli import main

    one_line(run("convert", model, "-o", tmp_path / "o", "--plot", tmp_path / "sheet.jpg"), "--plot", "PNG")
    (tmp_path / "dir.png").mkdir()
    for bad, words in (("nope/sheet.png", "does not exist"), ("dir.png", "existing folder"),
                       ("o/face_0.png", "convert writes a file of this name")):
        assert main(["convert", str(model), "-o", str(tmp_path / "o"), "--plot", str(tmp_path / bad), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "--plot" in err and words in err, err
        assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit) as stop:
        main(["convert", str(model), "-o", str(tmp_path / "o"), "--compare", "gordon"])
    assert stop.value.code == 2 and "--compare" in capsys.readouterr().err


def test_compare_coons_column(model):
    from thbcad.convert import ConvertOptions, ConvertRun, format_table, prepare_faces, process_face

    _, faces = prepare_faces(model, "0")
    options = ConvertOptions(method="linear", tol=1e-4, formats=("json",), coons=True)
    outcome = process_face(*faces[0], options)
    r = outcome.record
    assert r["status"] == "ok" and -1 <= r["coons_min_scaled_jacobian"] <= 1 and r["coons_mean_scaled_jacobian"] > 0
    assert outcome.timings["coons"] > 0
    table = format_table(ConvertRun("plates.brep", "out", 3, [outcome], options, 1, None, 1.0, 0.1))
    head, _, row = table.splitlines()[:3]
    assert "Coons min SJ" in head and "Coons mean SJ" in head
    assert f"{r['coons_min_scaled_jacobian']:.3f}" in row and f"{r['mean_scaled_jacobian']:.3f}" in row
