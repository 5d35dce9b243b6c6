"""Small frictions a new user meets, each with its test: header lines in point files, wires for faces, face
numbers, the messages of bad input (what types are read, OCC's parse errors, command-line names), and short
reprs."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import thbcad
from thbcad.cli import main
from thbcad.errors import FormatError, UnsupportedFaceError

SQUARE = "0,0\n1,0\n1,1\n0,1\n"


def run(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "thbcad", *map(str, args)], capture_output=True, text=True, **kw)


def test_a_csv_header_line_is_skipped(tmp_path):
    plain, headed = tmp_path / "plain.csv", tmp_path / "headed.csv"
    plain.write_text(SQUARE)
    headed.write_text("x,y\n" + SQUARE)
    a = thbcad.parameterize(plain, method="linear", tol=1e-3)
    b = thbcad.parameterize(headed, method="linear", tol=1e-3)
    assert np.array_equal(a.boundary.points, b.boundary.points) and b.ok
    twice = tmp_path / "twice.csv"
    twice.write_text("x,y\nx,y\n" + SQUARE)  # only the first line can be a header
    with pytest.raises(FormatError, match="line 2: non-numeric"):
        thbcad.parameterize(twice)


def test_a_closed_wire_is_the_face_it_bounds():
    bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
    corners = [(0, 0), (3, 0), (3, 2), (0, 2)]
    r = thbcad.parameterize(bd.Wire.make_polygon(corners, close=True), method="linear", tol=1e-4)
    assert r.ok and sum(f.area for f in r.to_faces()) == pytest.approx(6.0, rel=1e-9)
    with pytest.raises(UnsupportedFaceError, match="open wire: close it"):
        thbcad.parameterize(bd.Wire.make_polygon(corners, close=False))


def test_a_whole_part_gets_told_how_to_pick_a_face():
    bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
    with pytest.raises(UnsupportedFaceError, match=r"Box with 6 faces: .*face=N in Python or --face N .*0\.\.5"):
        thbcad.parameterize(bd.Box(1, 2, 3))
    assert thbcad.parameterize(bd.Box(1, 2, 3), face=5, method="linear", tol=1e-4).ok


def test_negative_face_numbers_are_refused(tmp_path, capsys):
    bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
    model = tmp_path / "box.step"
    bd.export_step(bd.Box(1, 2, 3), str(model))
    assert main(["parameterize", str(model), "--face", "-1", "-o", str(tmp_path / "m.json"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "face index -1 out of range" in err and "no negative numbers" in err
    with pytest.raises(FormatError, match="numbered 0..5"):
        thbcad.parameterize(bd.Box(1, 2, 3), face=-1)


def test_the_unknown_type_message_names_every_type_read(tmp_path):
    (tmp_path / "a.dat").write_text(SQUARE)
    res = run("parameterize", tmp_path / "a.dat", "-o", tmp_path / "m.json")
    assert res.returncode == 2 and res.stderr.count("\n") == 1
    assert all(ext in res.stderr for ext in (".csv", ".txt", ".xml", ".step", ".stp", ".brep"))
    res = run("info", tmp_path / "a.dat")
    assert res.returncode == 2 and all(ext in res.stderr for ext in (".json", ".xml", ".step", ".brep"))


def test_occ_parse_errors_go_into_the_one_line_on_stderr(tmp_path):
    bad = tmp_path / "bad.step"
    bad.write_text("ISO-10303-21;\nHEADER;\ngarbage here\nENDSEC;\n")
    res = run("info", bad)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and "\x1b" not in res.stderr
    assert "not a readable STEP file" in res.stderr and "Incorrect syntax" in res.stderr


def test_info_says_no_such_file_before_loading_the_cad_stack(tmp_path):
    code = ("import sys\nfrom thbcad.cli import main\n"
            f"assert main(['info', {str(tmp_path / 'nosuch.step')!r}]) == 2\n"
            "assert 'OCP' not in sys.modules and 'build123d' not in sys.modules\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stderr.strip().endswith("nosuch.step: no such file")


def test_messages_name_the_command_line_options(tmp_path):
    bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
    model = tmp_path / "cyl.step"
    bd.export_step(bd.Cylinder(1, 2), str(model))
    side = next(i for i, f in enumerate(bd.import_step(str(model)).faces()) if f.geom_type == bd.GeomType.CYLINDER)
    res = run("parameterize", model, "--face", side, "-o", tmp_path / "m.json", "--quiet")
    assert res.returncode == 2 and "not planar" in res.stderr and "--faces planar" in res.stderr
    arrow = tmp_path / "arrow.csv"
    arrow.write_text("0,0\n2,0\n2,2\n1,0.5\n0,2\n")
    res = run("parameterize", arrow, "--corners", "0,1,2,3", "-o", tmp_path / "m.json", "--quiet")
    assert res.returncode == 2 and "reflex corner" in res.stderr and "--force" in res.stderr


def test_mesh_repr_is_one_short_line():
    r = thbcad.parameterize(thbcad.domains.unit_square(), method="linear", tol=1e-3)
    mesh = r.to_mesh()
    text = repr(mesh)
    assert text.startswith(f"Mesh({mesh.num_points} points, {mesh.num_cells} quad cells") and "scaled_jacobian" in text
    assert "\n" not in text and len(text) < 200
