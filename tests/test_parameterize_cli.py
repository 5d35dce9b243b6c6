"""``thbcad parameterize`` and ``thbcad info --domains``: exit codes 0/2/3, outputs, the report's keys."""

import json
import subprocess
import sys

import numpy as np
import pytest

from thbcad import domains, load, read_gismo
from thbcad.cli import main

from fixtures_path import gismo_file

DESIGN_KEYS = {"method", "degree", "levels", "dofs", "tensor_product_dofs", "boundary_error", "fit_residual", "regular",
               "certified_regular", "min_det_j", "negative_jacobian_area_fraction", "min_scaled_jacobian",
               "certified_min_scaled_jacobian", "iterations", "seconds"}
MORE_KEYS = {"corners", "tolerance_met", "stopped_by", "history", "lambda", "functional", "timings"}


@pytest.fixture(scope="module")
def wiggly_csv(tmp_path_factory):
    b = domains.wiggly_rectangle(n=200)
    path = tmp_path_factory.mktemp("in") / "wiggly.csv"
    np.savetxt(path, b.points, delimiter=",")
    return path, [int(i) for i in b.corners]


def run(*args):
    return subprocess.run([sys.executable, "-m", "thbcad", *map(str, args)], capture_output=True, text=True)


def test_success_writes_outputs_and_report(wiggly_csv, tmp_path):
    src, corners = wiggly_csv
    out_json, out_xml, rep = tmp_path / "m.json", tmp_path / "m.xml", tmp_path / "r.json"
    res = run("parameterize", src, "-o", out_json, "-o", out_xml, "--report", rep, "--tol", "1e-5",
              "--method", "linear", "--corners", ",".join(map(str, corners)), "--samples-of-curves")
    assert res.returncode == 0, res.stderr
    report = json.loads(rep.read_text())
    assert DESIGN_KEYS | MORE_KEYS <= set(report)
    assert report["corners"] == corners and report["tolerance_met"] and report["certified_regular"]
    assert report["iterations"] == len(report["history"]) and report["stopped_by"] == "tolerance"
    a, b = load(out_json), read_gismo(out_xml)
    uv = np.random.default_rng(0).random((50, 2))
    assert np.allclose(a.evaluate(uv), b.evaluate(uv), rtol=0, atol=1e-12)
    assert a.space.num_functions == report["dofs"]
    # the written map against the source file: its corners are the chosen corner points, and every point of
    # the CSV lies within the tolerance (relative to the bounding-box diagonal) of the map's boundary curve
    import shapely

    points = np.loadtxt(src, delimiter=",")
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    diagonal = np.linalg.norm(np.ptp(points, axis=0))
    assert np.abs(a.evaluate(square) - points[corners]).max() <= 1e-5 * diagonal
    t = np.linspace(0.0, 1.0, 4001)[:-1]
    sides = [np.column_stack([t, 0 * t]), np.column_stack([1 + 0 * t, t]), np.column_stack([1 - t, 1 + 0 * t]),
             np.column_stack([0 * t, 1 - t])]
    curve = shapely.LinearRing(a.evaluate(np.vstack(sides)))
    distance = shapely.distance(curve, shapely.points(points))
    assert distance.max() <= 1.01e-5 * diagonal, distance.max() / diagonal
    assert shapely.Polygon(curve).area == pytest.approx(shapely.Polygon(points).area, rel=1e-4)
    assert "levels=" in res.stderr and "fit_error=" in res.stderr  # the progress line


def test_missed_tolerance_exits_3_and_still_writes(wiggly_csv, tmp_path, capsys):
    src, _ = wiggly_csv
    out, rep = tmp_path / "m.json", tmp_path / "r.json"
    code = main(["parameterize", str(src), "-o", str(out), "--report", str(rep), "--tol", "1e-9", "--method", "linear",
                 "--max-levels", "2", "--quiet"])
    assert code == 3 and out.exists()
    report = json.loads(rep.read_text())
    assert not report["tolerance_met"] and report["stopped_by"] == "max_levels" and report["levels"] == 2
    assert capsys.readouterr().err == ""  # --quiet


def test_fold_exits_3(tmp_path):
    """AustriaSmooth: the linear method folds (paper section 6); it meets the tolerance at the samples of the
    curves, not between them."""
    src = gismo_file("paper-era/AustriaSmooth.xml")
    rep = tmp_path / "r.json"
    code = main(["parameterize", str(src), "-o", str(tmp_path / "a.json"), "--report", str(rep), "--quiet",
                 "--method", "linear"])
    report = json.loads(rep.read_text())
    assert code == 3 and not report["regular"] and report["fit_residual"] <= 1e-5 and not report["tolerance_met"]


def test_kink_lines_and_no_kinks(tmp_path):
    """curvedL: a kink inside two sides. By default the map follows it with a C0 knot line (exit 0, certified,
    the line in the report); --no-kinks gives the smooth map, which folds there (exit 3)."""
    src = gismo_file("paper-era/curvedL.xml")
    reports = {}
    for name, extra in (("kinks", []), ("smooth", ["--no-kinks"])):
        rep = tmp_path / f"{name}.json"
        code = main(["parameterize", str(src), "-o", str(tmp_path / f"{name}.thb.json"), "--report", str(rep),
                     "--quiet", "--max-levels", "8", "--method", "linear", *extra])
        reports[name] = (code, json.loads(rep.read_text()))
    code, report = reports["kinks"]
    assert code == 0 and report["certified_regular"]
    assert report["kink_lines"]["u"] == [0.5] and report["kink_lines"]["enabled"]
    code, report = reports["smooth"]
    assert code == 3 and not report["certified_regular"] and not report["kink_lines"]["enabled"]


@pytest.mark.parametrize("extra, message", [
    (["-o", "{tmp}/m.dat"], "cannot write"),
    (["-o", "{tmp}/m.json", "--corners", "1,2,3"], "four"),
    (["-o", "{tmp}/m.json", "--corners", "0,5000,6000,7000"], "corner"),
    (["-o", "{tmp}/m.json", "--method", "nonlinear", "--weights", "s=one"], "weights"),
    (["-o", "{tmp}/m.json", "--method", "magic"], "invalid choice"),
    (["-o", "{tmp}/m.json", "--lambda", "-1"], "lambda"),
    (["-o", "{tmp}/m.json", "--degree", "9"], "degree"),
])
def test_bad_input_exits_2_without_output(wiggly_csv, tmp_path, extra, message):
    src, _ = wiggly_csv
    args = [a.format(tmp=tmp_path) for a in extra]
    res = run("parameterize", src, *args, "--quiet")
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().count("\n") == 0 and message in res.stderr and "Traceback" not in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_missing_input_and_bad_points(tmp_path):
    res = run("parameterize", tmp_path / "nope.csv", "-o", tmp_path / "m.json")
    assert res.returncode == 2 and "no such file" in res.stderr
    bad = tmp_path / "line.csv"
    bad.write_text("0,0\n1,0\n2,0\n3,0\n")  # zero area
    res = run("parameterize", bad, "-o", tmp_path / "m.json", "--quiet")
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line.csv"]


def test_info_lists_the_domain_catalog(capsys):
    from thbcad.domains import CATALOG

    assert main(["info", "--domains"]) == 0
    out = capsys.readouterr().out
    for name, spec in CATALOG.items():
        line = next(ln for ln in out.splitlines() if ln.startswith(name + " "))
        assert spec.difficulty in line and spec.method in line
        assert all(f"{k}={v}" in line for k, v in spec.defaults.items())


def test_a_missed_tolerance_says_which_figure_and_by_how_much(wiggly_csv, tmp_path, capsys):
    """The wiggly rectangle's samples as a polyline (the default), one linear patch of 5 levels at 1e-4: the
    summary line names the figure that missed (the geometric boundary error against the polyline) and its ratio
    to the tolerance."""
    src, _ = wiggly_csv
    code = main(["parameterize", str(src), "-o", str(tmp_path / "m.json"), "--tol", "1e-4", "--method", "linear",
                 "--no-split", "--max-levels", "5", "--report", str(tmp_path / "r.json")])
    report = json.loads((tmp_path / "r.json").read_text())
    assert code == 3 and not report["tolerance_met"] and report["boundary_error"] > 1e-4
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"NOT met: boundary error {report['boundary_error']:.3g}, {report['boundary_error'] / 1e-4:.3g} x tol" in line
