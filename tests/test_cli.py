"""The command line: exit codes, messages, the built-in sample."""

import subprocess
import sys

import pytest

from thbcad.cli import main

from fixtures_path import gismo_file


def run(*args):
    return subprocess.run([sys.executable, "-m", "thbcad", *args], capture_output=True, text=True)


def test_info_builtin_sample(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "functions       385  per level [25, 32, 64, 264]" in out
    assert "1225 functions at the finest level" in out


def test_info_gismo_file(capsys):
    assert main(["info", str(gismo_file("thbbasis/simple.xml"))]) == 0
    assert "per level [36, 3, 16]" in capsys.readouterr().out


def test_info_gismo_curve_file_describes_its_loops(capsys):
    assert main(["info", str(gismo_file("paper-era/austria1_pdomain.xml"))]) == 0
    out = capsys.readouterr().out
    assert out.startswith("G+Smo curves (PlanarDomain): the outer boundary and 1 hole\n")
    assert "outer loop      1 curve, degree 2, 34 control points" in out and "hole 1          1 curve" in out
    assert "CurveSet(" not in out and "array(" not in out


def test_info_shows_the_method_that_made_a_map(tmp_path, capsys):
    import numpy as np

    from thbcad import domains

    points = tmp_path / "b.csv"
    for domain, method in ((domains.wiggly_rectangle(), "linear"), (domains.unit_square(), "bilinear")):
        np.savetxt(points, domain.points, delimiter=",")
        assert main(["parameterize", str(points), "-o", str(tmp_path / "m.json"), "--tol", "1e-3", "--quiet"]) == 0
        assert main(["info", str(tmp_path / "m.json")]) == 0
        assert f"method          {method} (chosen by auto)\n" in capsys.readouterr().out


def test_bad_input_exits_2_with_one_line(tmp_path):
    missing = run("info", str(tmp_path / "nope.xml"))
    assert missing.returncode == 2
    assert missing.stderr.strip().count("\n") == 0 and "no such file" in missing.stderr
    (tmp_path / "a.dat").write_text("0 0\n")
    unknown = run("info", str(tmp_path / "a.dat"))
    assert unknown.returncode == 2 and "unknown input type" in unknown.stderr
    usage = run("frobnicate")
    assert usage.returncode == 2 and "Traceback" not in usage.stderr


def test_written_files_have_the_usual_permissions(tmp_path):
    import os
    import stat

    from thbcad.atomic import write_text

    write_text(tmp_path / "a.json", "{}")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(os.stat(tmp_path / "a.json").st_mode) == 0o666 & ~mask


def test_version_and_bare_command(capsys):
    import thbcad

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"thbcad {thbcad.__version__}"
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: thbcad") and "parameterize" in out and "convert" in out


def test_the_package_says_it_is_typed():
    from importlib.resources import files

    assert files("thbcad").joinpath("py.typed").is_file()
