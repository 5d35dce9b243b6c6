"""Issue 17: every failure a clear exit 2 or 3, nothing half-written, interruptible, bounded in time.

Each item through the command line (a subprocess of ``python -m thbcad``; the fuzz test calls
:func:`thbcad.cli.main` in this process to stay quick). Item 8 (far-off coordinates) through the API as well:
the same blob at the origin, offset and scaled, gives the same map in the user's coordinates.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from thbcad import domains

from fixtures_path import gismo_file

GMSH_DOC = Path(sys.prefix) / "share" / "doc" / "gmsh" / "examples"
AS1 = GMSH_DOC / "api" / "as1-tu-203.stp"
COMPONENT8 = GMSH_DOC / "boolean" / "component8.step"
need_c8 = pytest.mark.skipif(not COMPONENT8.is_file(), reason=f"gmsh's example STEP file is absent ({COMPONENT8})")
need_as1 = pytest.mark.skipif(not AS1.is_file(), reason=f"gmsh's example STEP file is absent ({AS1})")


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "thbcad", *map(str, args)], capture_output=True, text=True, **kw)


def run_patched(patch: str, *args):
    """The command line in a subprocess after ``patch`` (Python source) ran in it: a method made to fail."""
    code = f"import sys\n{patch}\nfrom thbcad.cli import main\nsys.exit(main({[str(a) for a in args]!r}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


def one_line(res, *words):
    """Exit 2, one line on stderr (the only one), no traceback, naming ``words``."""
    assert res.returncode == 2, (res.returncode, res.stderr)
    err = res.stderr.strip()
    assert err.count("\n") == 0 and err.startswith("thbcad: error:") and "Traceback" not in err, err
    for w in words:
        assert w in err, err


@pytest.fixture(scope="module")
def wiggly(tmp_path_factory):
    b = domains.wiggly_rectangle(n=200)
    path = tmp_path_factory.mktemp("in") / "wiggly.csv"
    np.savetxt(path, b.points, delimiter=",")
    return path, ",".join(str(int(i)) for i in b.corners)


# ------------------------------------------------------------------------------------------- item 1: auto
FAIL_NONLINEAR = """
import thbcad.methods.registry as r
from thbcad.errors import BoundaryError
def _boom(*a, **k):
    raise RuntimeError("internal failure (test)")
def _refuse(*a, **k):
    raise BoundaryError("indirect refused the boundary (test)")
r.improve_nonlinear = _boom
r.indirect = _refuse
"""


def test_auto_keeps_the_linear_result_when_later_attempts_fail(tmp_path):
    """AustriaSmooth as one patch (``--no-split``: the split, whose patches are untangled after snapping, would
    be certified): linear meets the tolerance but folds; nonlinear and indirect made to fail (an internal error,
    a typed error): auto still writes the linear map, exits 3 and lists the attempts with their errors."""
    src = gismo_file("paper-era/AustriaSmooth.xml")
    out, rep = tmp_path / "m.json", tmp_path / "r.json"
    res = run_patched(FAIL_NONLINEAR, "parameterize", src, "-o", out, "--report", rep, "--method", "auto", "--quiet",
                      "--no-split")
    assert res.returncode == 3, res.stderr
    report = json.loads(rep.read_text())
    assert out.is_file() and report["chosen_method"] == "linear"
    attempts = {a["method"]: a for a in report["tried"]}
    assert "RuntimeError: internal failure" in attempts["nonlinear"]["error"]
    assert "BoundaryError: indirect refused" in attempts["indirect"]["error"]
    assert "error" not in attempts["linear"] and not report["certified_regular"]


def test_auto_with_no_result_exits_2_with_every_reason(wiggly, tmp_path):
    src, _ = wiggly
    patch = FAIL_NONLINEAR + "r.linear = _boom\n"
    res = run_patched(patch, "parameterize", src, "-o", tmp_path / "m.json", "--method", "auto", "--quiet",
                      "--samples-of-curves")  # a polyline's single patch would end at its linear map
    one_line(res, "no method gave a map", "linear: RuntimeError", "indirect: BoundaryError")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------- item 2: I/O
def test_bad_files_and_output_paths_exit_2_before_computing(wiggly, tmp_path):
    src, _ = wiggly
    bad = tmp_path / "latin1.csv"
    bad.write_bytes(b"0,0\n1,0\n1,1\n0,1 # caf\xe9\n")
    one_line(run("parameterize", bad, "-o", tmp_path / "m.json"), "not UTF-8")
    (tmp_path / "x.csv").mkdir()
    one_line(run("parameterize", tmp_path / "x.csv", "-o", tmp_path / "m.json"), "is a folder")
    (tmp_path / "d.json").mkdir()
    one_line(run("parameterize", src, "-o", tmp_path / "d.json"), "is an existing folder")
    one_line(run("parameterize", src, "-o", tmp_path / "m.json", "--report", tmp_path / "d.json"), "--report",
             "is an existing folder")
    one_line(run("parameterize", src, "-o", tmp_path / "no" / "m.json"), "does not exist")
    (tmp_path / "file").write_text("")
    one_line(run("parameterize", src, "-o", tmp_path / "file" / "m.json"), "is a file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json", "file", "latin1.csv", "x.csv"]


def _make_unwritable(folder: Path) -> bool:
    """Read-only for a normal user; immutable for root (chattr +i), which ignores permissions."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return True
    return subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0


def _make_writable(folder: Path) -> None:
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
    folder.chmod(0o755)


def test_unwritable_output_folder_exits_2(wiggly, tmp_path):
    src, _ = wiggly
    locked = tmp_path / "locked"
    locked.mkdir()
    if not _make_unwritable(locked):
        pytest.skip("cannot make a folder unwritable here (no chattr +i for root)")
    try:
        one_line(run("parameterize", src, "-o", locked / "m.json", "--quiet"), "cannot write into")
        if COMPONENT8.is_file():
            one_line(run("convert", COMPONENT8, "-o", locked, "--quiet"), "cannot write into")
        assert list(locked.iterdir()) == []
    finally:
        _make_writable(locked)


@need_c8
def test_convert_bad_paths_exit_2(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    one_line(run("convert", COMPONENT8, "-o", tmp_path / "file.txt", "--quiet"), "is a file")
    (tmp_path / "m.step").mkdir()
    one_line(run("convert", tmp_path / "m.step", "-o", tmp_path / "o", "--quiet"), "is a folder")
    one_line(run("parameterize", tmp_path / "m.step", "-o", tmp_path / "m.json", "--quiet"), "is a folder")
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------------------- item 3: all or none
def test_a_failing_later_output_leaves_no_earlier_one(wiggly, tmp_path):
    src, corners = wiggly
    patch = ("import thbcad.outputs as o\n"
             "def _fail(*a, **k):\n    raise OSError(28, 'No space left on device (test)')\n"
             "o.result_to_mesh = _fail\n")
    res = run_patched(patch, "parameterize", src, "-o", tmp_path / "a.json", "-o", tmp_path / "b.vtu", "--report",
                      tmp_path / "r.json", "--corners", corners, "--quiet")
    assert res.returncode != 0 and "No space left" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # neither a.json nor r.json nor a temporary
    (tmp_path / "dir.vtu").mkdir()
    one_line(run("parameterize", src, "-o", tmp_path / "a.json", "-o", tmp_path / "dir.vtu"), "dir.vtu")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.vtu"]


def test_all_outputs_written_together(wiggly, tmp_path):
    src, corners = wiggly
    outs = [tmp_path / "a.json", tmp_path / "a.xml", tmp_path / "a.vtu"]
    res = run("parameterize", src, *sum((["-o", o] for o in outs), []), "--report", tmp_path / "r.json",
              "--corners", corners, "--quiet")
    assert res.returncode in (0, 3), res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "a.vtu", "a.xml", "r.json"]


# ------------------------------------------------------------------------------------------- item 4: convert's codes
@need_c8
@pytest.mark.parametrize("extra, message", [(["--tol", "-1"], "tol"), (["--degree", "9"], "degree"),
                                            (["--max-levels", "0"], "max_levels"),
                                            (["--face-timeout", "-5"], "--face-timeout")])
def test_convert_bad_options_exit_2_before_computing(tmp_path, extra, message):
    res = run("convert", COMPONENT8, "-o", tmp_path / "o", *extra)
    one_line(res, message)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@need_c8
def test_convert_missed_and_refused_faces_exit_3(tmp_path):
    res = run("convert", COMPONENT8, "-o", tmp_path / "o", "--faces", "0,2", "--method", "linear", "--tol", "1e-12",
              "--max-levels", "2", "--format", "json", "--no-split", "--quiet")  # face 0 (a hole) refused
    assert res.returncode == 3, res.stderr
    last = res.stdout.strip().splitlines()[-1]
    assert "2 faces of 21: 0 ok, 1 missed, 1 refused, 0 failed, 0 timed out" in last
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["counts"]["missed"] == 1 and summary["counts"]["refused"] == 1


@pytest.mark.slow
@need_c8
def test_convert_all_ok_exits_0(tmp_path):
    res = run("convert", COMPONENT8, "-o", tmp_path / "o", "--faces", "2", "--method", "linear", "--format", "json",
              "--quiet")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "1 faces of 21: 1 ok" in res.stdout.strip().splitlines()[-1]


# ------------------------------------------------------------------------------------------- item 5: interrupts
def _group_gone(pgid: int, within: float = 3.0) -> bool:
    end = time.monotonic() + within
    while time.monotonic() < end:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
@need_as1
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_multi_worker_convert_stops_and_summarises(tmp_path, request, sig, status):
    """as1-tu-203 (160 faces) on 2 workers, signalled once the first face is done: the process group is gone
    within a few seconds (workers, fork server, resource tracker), exit 130/143, the summary lists the faces
    done and marks the others interrupted, and no temporary folder of the run is left."""
    import shutil
    import tempfile

    out = tmp_path / "out"
    # the run's own temporary folder (other tests, in parallel workers, make theirs in the shared one meanwhile);
    # short, because the fork server's socket lives in it and AF_UNIX paths have at most 107 bytes
    tmp = Path(tempfile.mkdtemp(prefix="thb-"))
    request.addfinalizer(lambda: shutil.rmtree(tmp, ignore_errors=True))
    proc = subprocess.Popen([sys.executable, "-m", "thbcad", "convert", str(AS1), "-o", str(out), "--workers", "2",
                             "--method", "linear", "--format", "json", "--quiet"], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(tmp)})
    try:
        deadline = time.monotonic() + 120
        while not (out.is_dir() and any(p.name.endswith(".report.json") for p in out.iterdir())):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else ""
            time.sleep(0.05)
        t0 = time.monotonic()
        os.kill(proc.pid, sig)
        stdout, stderr = proc.communicate(timeout=30)
        seconds = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == status, stderr
    assert seconds < 5, seconds
    assert _group_gone(proc.pid), subprocess.run(["ps", "-o", "pid,stat,cmd", "-g", str(proc.pid)],
                                                 capture_output=True, text=True).stdout
    assert "Traceback" not in stderr and f"interrupted by {sig.name}" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == sig.name and summary["faces_selected"] == 160
    counts = summary["counts"]
    assert counts["interrupted"] > 0 and counts["ok"] + counts["refused"] >= 1
    assert sum(counts.values()) == 160
    assert summary["files"] == sorted(p.name for p in out.iterdir())
    assert f"interrupted ({sig.name})" in stdout.strip().splitlines()[-1]
    left = [p.name for p in tmp.iterdir() if p.name.startswith(("pymp-", "thbcad-"))]
    assert not left, left
    print(f"{sig.name}: exit {proc.returncode} after {seconds:.2f} s")


def _children_of(pid: int) -> list[int]:
    """Linux: the processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc to see the child processes")
def test_interrupted_parameterize_writes_nothing(tmp_path):
    """SIGINT while parameterize computes (in a child with --timeout): exit 130, no output, no temporary."""
    src = gismo_file("paper-era/AustriaSmooth.xml")
    proc = subprocess.Popen([sys.executable, "-m", "thbcad", "parameterize", str(src), "-o", str(tmp_path / "m.json"),
                             "--method", "nonlinear", "--timeout", "60", "--quiet"], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(_children_of(c) for c in _children_of(proc.pid)):  # the computing child (the fork server's)
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(1.0)
    t0 = time.monotonic()
    os.kill(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert time.monotonic() - t0 < 5 and _group_gone(proc.pid)
    assert list(tmp_path.iterdir()) == [] and "Traceback" not in stderr


# ------------------------------------------------------------------------------------------- item 6: timeouts
@need_c8
def test_face_timeout_records_timeout_and_goes_on(tmp_path):
    res = run("convert", COMPONENT8, "-o", tmp_path / "o", "--faces", "0,2,4", "--face-timeout", "0.01",
              "--format", "json", "--quiet")
    assert res.returncode == 3, res.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    status = {r["index"]: r["status"] for r in summary["faces"]}
    assert status == {0: "timeout", 2: "timeout", 4: "timeout"} or (status[0] == "refused" and
                                                                     {status[2], status[4]} == {"timeout"})
    assert all("face timeout" in r["reason"] for r in summary["faces"] if r["status"] == "timeout")
    assert "timed out" in res.stdout.strip().splitlines()[-1]
    assert summary["files"] == sorted(p.name for p in (tmp_path / "o").iterdir())


def test_parameterize_timeout_exits_3_writing_nothing(tmp_path):
    src = gismo_file("paper-era/AustriaSmooth.xml")
    t0 = time.monotonic()
    res = run("parameterize", src, "-o", tmp_path / "m.json", "--report", tmp_path / "r.json", "--method",
              "nonlinear", "--timeout", "1", "--quiet")
    assert res.returncode == 3 and "timeout" in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert time.monotonic() - t0 < 15
    assert list(tmp_path.iterdir()) == []
    one_line(run("parameterize", src, "-o", tmp_path / "m.json", "--timeout", "-1"), "--timeout")


# ------------------------------------------------------------------------------------------- item 7: output folder
@need_c8
def test_convert_refuses_a_non_empty_folder_or_one_another_convert_writes(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "face_99.json").write_text("{}")  # another run's file
    one_line(run("convert", COMPONENT8, "-o", out, "--faces", "2", "--quiet"), "not empty", "--overwrite")
    (out / ".thbcad-convert.lock").write_text(str(os.getpid()))  # a live process holds the folder
    one_line(run("convert", COMPONENT8, "-o", out, "--faces", "2", "--overwrite", "--quiet"), "another thbcad convert")
    assert sorted(p.name for p in out.iterdir()) == [".thbcad-convert.lock", "face_99.json"]


@pytest.mark.slow
@need_c8
def test_convert_overwrite_lists_exactly_this_runs_files(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "face_99.json").write_text("{}")  # an earlier run's file
    (out / ".thbcad-convert.lock").write_text("999999999")  # its process is gone: a stale lock is taken over
    res = run("convert", COMPONENT8, "-o", out, "--faces", "2", "--method", "linear", "--format", "json",
              "--overwrite", "--quiet")
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"] == sorted(p.name for p in out.iterdir())
    assert summary["files"] == ["face_2.json", "face_2.report.json", "summary.json", "timings.json"]


# ------------------------------------------------------------------------------------------- item 8: far-off
def _blob(n: int = 200) -> np.ndarray:
    """A smooth star-like closed curve of diagonal 2.7 about the origin (benchmarks/bench_linear.py's blob)."""
    t = np.arange(n) / n * 2 * np.pi
    r = 1.0 + 0.15 * np.cos(5 * t) + 0.05 * np.sin(3 * t)
    return np.column_stack([r * np.cos(t), 0.7 * r * np.sin(t)])


@pytest.fixture(scope="module")
def blob_at_origin():
    from thbcad import parameterize

    # samples of a smooth curve (as the polyline through them its chords' sagitta, 1.1e-3, is far above the
    # tolerance); one patch (auto splits it: 0.34 against 0.027)
    return parameterize(_blob(), tol=1e-5, split=False, samples_of_curves=True)


@pytest.mark.parametrize("offset, scale", [(1e6, 1.0), (1e9, 1.0), (0.0, 1e-6), (0.0, 1e6), (-3e7, 1e3)])
def test_far_off_and_scaled_blob_gives_the_same_map(blob_at_origin, tmp_path, offset, scale):
    """Item 8: the same DOFs, relative errors equal up to the input's own rounding (half a unit in the last place
    of its largest coordinate, relative to the diagonal), certified with the same bound; det J and absolute
    errors in the user's units; the map's corners, its JSON and its mesh in the user's coordinates."""
    from thbcad import parameterize
    from thbcad.splines.json_format import load

    o = blob_at_origin
    pts = _blob() * scale + offset
    r = parameterize(pts, tol=1e-5, split=False, samples_of_curves=True)
    q, q0 = r.quality, o.quality
    rounding = float(np.spacing(np.abs(pts).max())) / r.boundary.diagonal  # the input's relative rounding
    assert r.dofs == o.dofs and r.levels == o.levels and r.ok and o.ok
    assert q.boundary_error == pytest.approx(q0.boundary_error, abs=4 * rounding + 1e-12)
    assert q.geometric_boundary_error == pytest.approx(q0.geometric_boundary_error, abs=4 * rounding + 1e-9)
    assert q.boundary_error_absolute == pytest.approx(q.boundary_error * r.boundary.diagonal, rel=1e-9)
    assert q.certified_min_scaled_jacobian == pytest.approx(q0.certified_min_scaled_jacobian, rel=1e-2)
    assert q.min_det_j == pytest.approx(q0.min_det_j * scale**2, rel=1e-2)
    corners = r.spline.evaluate(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
    assert np.abs(corners - pts[r.corners]).max() <= q.boundary_error_absolute * (1 + 1e-9) + 4 * rounding
    r.save(tmp_path / "m.json")
    assert np.array_equal(load(tmp_path / "m.json").coefficients, r.spline.coefficients)
    mesh = r.to_mesh(per_cell=2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert np.all(mesh.points[:, :2] >= lo - 0.05 * (hi - lo)) and np.all(mesh.points[:, :2] <= hi + 0.05 * (hi - lo))


def test_far_off_exact_curves_stay_exact():
    """G+Smo curves (deformedSquare, quadratic sides kept exactly in a degree-2 space, Remark 1) offset by 1e6 and
    1e9: the boundary stays exact and the certified bound that of the origin's (before: neither)."""
    from thbcad import Boundary, parameterize
    from thbcad.io.gismo_curves import read_curves

    curves = read_curves(gismo_file("paper-era/deformedSquare.xml")).curves
    runs = {}
    for offset in (0.0, 1e6, 1e9):
        b = Boundary.from_curves([c.transformed(np.eye(2), np.array([offset, -offset])) for c in curves])
        runs[offset] = r = parameterize(b, degree=2, tol=1e-5)
        assert r.exact_boundary and r.ok and r.dofs == runs[0.0].dofs
        # the curves' own distance: round-off of the map written at the offset (a few units in the last place)
        assert r.quality.geometric_boundary_error < 16 * np.spacing(max(offset, 1.0)) / b.diagonal + 1e-14
        assert r.quality.certified_min_scaled_jacobian == pytest.approx(
            runs[0.0].quality.certified_min_scaled_jacobian, rel=1e-5)


def test_far_off_face_with_a_hole():
    """A square plate with a round hole offset by 1e6 (before: its layout failed, the Delaunay triangulation of
    far-off points): the same patches and DOFs as at the origin, certified, interfaces closed to round-off."""
    from thbcad import parameterize
    from thbcad.layout import Region

    a = 2 * np.pi * np.arange(96) / 96
    hole = np.column_stack([0.5 + 0.2 * np.cos(a), 0.5 + 0.2 * np.sin(a)])
    t = np.arange(12)[:, None] / 12
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    outer = np.vstack([square[i] + (square[(i + 1) % 4] - square[i]) * t for i in range(4)])
    origin = parameterize(Region.from_rings(outer, [hole]), tol=1e-3)
    far = parameterize(Region.from_rings(outer + 1e6, [hole + 1e6]), tol=1e-3)
    assert far.ok and origin.ok and len(far.patches) == len(origin.patches) and far.dofs == origin.dofs
    assert far.boundary_error == pytest.approx(origin.boundary_error, abs=1e-9)
    assert far.interface_gap < 64 * np.spacing(1e6) and far.area_check["relative_gap"] < 1e-9
    for ring, expected in zip(far.layout.region.rings, (outer + 1e6, hole + 1e6)):  # the layout in the user's coordinates
        assert np.abs(ring.min(axis=0) - expected.min(axis=0)).max() < 1e-9
        assert np.abs(ring.max(axis=0) - expected.max(axis=0)).max() < 1e-9


def test_far_off_tolerance_below_the_doubles_exits_2_and_a_looser_one_works(tmp_path):
    """The blob offset by 1e12 (doubles 1.2e-4 apart there, 4.5e-5 of the diagonal): the default tol 1e-5 is
    refused at once with one line (before: 131 s, 11,083 DOFs, folded); tol 1e-3 gives a certified map whose
    corners are at 1e12 in the written file."""
    src = tmp_path / "far.csv"
    src.write_text("".join(f"{x!r},{y!r}\n" for x, y in (_blob() + 1e12).tolist()))
    t0 = time.monotonic()
    one_line(run("parameterize", src, "-o", tmp_path / "m.json"), "below what the input's coordinates can represent",
             "loosen tol to at least")
    assert time.monotonic() - t0 < 10 and sorted(p.name for p in tmp_path.iterdir()) == ["far.csv"]
    res = run("parameterize", src, "-o", tmp_path / "m.json", "--report", tmp_path / "r.json", "--tol", "1e-3",
              "--quiet")
    assert res.returncode == 0, res.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["certified_regular"] and report["tolerance_met"]
    from thbcad.splines.json_format import load

    corners = load(tmp_path / "m.json").evaluate(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert np.all(np.abs(corners - 1e12) < 2.0)


def _ellipse_face(offset: float):
    """A planar ellipse face of build123d (diagonal 4.5) at (offset, offset, 3) in 3-D."""
    bd = pytest.importorskip("build123d")
    with bd.BuildSketch(bd.Plane.XY.offset(3.0).shift_origin((offset, offset, 3.0))) as sketch:
        bd.Ellipse(2.0, 1.0)
    return sketch.sketch.faces()[0]


def test_far_off_cad_face(tmp_path):
    """A CAD face's plane frame takes it to small 2-D coordinates, the working coordinates centre those again
    (no harm: the same DOFs and certified bound at 1e6 as at the origin, the map placed back at the offset in
    3-D); at 1e12 the model's own doubles are 1.2e-4 apart, so tol 1e-4 is refused by parameterize and by
    convert alike, although the face's 2-D coordinates are small."""
    from thbcad import parameterize
    from thbcad.convert import ConvertOptions, face_to_bytes, process_face
    from thbcad.errors import BoundaryError

    # one patch (auto would split the ellipse: its single patch has nearly flat corners, poor for analysis)
    runs = [parameterize(_ellipse_face(offset), tol=1e-4, split=False) for offset in (0.0, 1e6)]
    assert runs[0].dofs == runs[1].dofs and runs[0].ok and runs[1].ok
    assert runs[1].quality.certified_min_scaled_jacobian == pytest.approx(
        runs[0].quality.certified_min_scaled_jacobian, rel=1e-3)
    uv = np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]])
    placed = [r.frame.to_3d(r.spline.evaluate(uv)) for r in runs]
    assert np.abs(placed[1] - placed[0] - [1e6, 1e6, 0.0]).max() < 1e-6
    far = _ellipse_face(1e12)
    with pytest.raises(BoundaryError, match="below what the input's coordinates can represent"):
        parameterize(far, tol=1e-4)
    record = process_face(0, face_to_bytes(far.wrapped), ConvertOptions(tol=1e-4, formats=("json",))).record
    assert record["status"] == "refused" and "loosen tol" in record["reason"]


def test_check_representable_threshold():
    """tol x diagonal must be at least REPRESENTABLE_ULPS units in the last place of the largest coordinate."""
    from thbcad.errors import BoundaryError
    from thbcad.geometry.local import REPRESENTABLE_ULPS, LocalCoordinates, check_representable

    pts = _blob() + 1e12
    floor = REPRESENTABLE_ULPS * np.spacing(np.abs(pts).max()) / 2.5
    check_representable(pts, floor, 2.5)
    with pytest.raises(BoundaryError, match="shift the coordinates"):
        check_representable(pts, floor * 0.99, 2.5)
    local = LocalCoordinates.of(pts * 3.0)
    assert np.log2(local.scale) == round(np.log2(local.scale))  # a power of two: scaling is exact
    x_hat = local.to_local(pts * 3.0)
    assert 2**-0.5 <= np.linalg.norm(np.ptp(x_hat, axis=0)) < 2**0.5 and np.abs(x_hat.mean(axis=0)).max() < 0.1
    assert np.array_equal(local.to_user(x_hat), pts * 3.0)  # far off, x - centre is exact: so is the round trip


# ------------------------------------------------------------------------------------------- item 9: small ones
def test_small_ones(wiggly, tmp_path):
    src, _ = wiggly
    for n in ("0", "-3"):
        one_line(run("parameterize", src, "-o", tmp_path / "m.json", "--method", "indirect", "--bem-elements", n),
                 "bem_elements")
    one_line(run("parameterize", src, "-o", tmp_path / "m.json", "--corners", "-1,2,3,4"), "corner")
    line = tmp_path / "line.csv"
    line.write_text("0,0\n1,0\n2,0\n3,0\n")
    one_line(run("parameterize", line, "-o", tmp_path / "m.json"))  # no --quiet: still the one line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line.csv"]


def test_box_oriented_is_rotation_invariant(wiggly, tmp_path):
    src, corners = wiggly
    pts = np.loadtxt(src, delimiter=",")
    a = math.radians(30)
    rot = tmp_path / "rot.csv"
    np.savetxt(rot, pts @ np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]]), delimiter=",")
    reports = {}
    for name, path in (("plain", src), ("rotated", rot)):
        rep = tmp_path / f"{name}.json"
        res = run("parameterize", path, "-o", tmp_path / f"{name}.thb.json", "--report", rep, "--box", "oriented",
                  "--corners", corners, "--tol", "1e-4", "--samples-of-curves")
        assert res.returncode in (0, 3) and "oriented box" in res.stderr, res.stderr
        reports[name] = json.loads(rep.read_text())
    p, r = reports["plain"], reports["rotated"]
    assert p["boundary_error_box"] == r["boundary_error_box"] == "oriented"
    assert p["dofs"] == r["dofs"] and p["boundary_error"] == pytest.approx(r["boundary_error"], rel=1e-3)


# ------------------------------------------------------------------------------------------- fuzz
hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


def _star(radii: list[float], scale: float, dx: float, dy: float) -> np.ndarray:
    """A simple polygon: radii over equal angles (star-shaped about the origin, so never self-intersecting)."""
    t = np.linspace(0.0, 2 * np.pi, len(radii), endpoint=False)
    r = np.asarray(radii)
    return np.column_stack([r * np.cos(t), r * np.sin(t)]) * scale + [dx, dy]


HOSTILE_FILES = [b"", b"\n\n", b"# only a comment\n", b"nan,nan\n1,0\n1,1\n0,1\n", b"inf,0\n1,0\n1,1\n0,1\n",
                 b"0,0\n1,0\n", b"0,0\n1,0\n1,1\n0,1\n0,0\n1,0\n", b"1e400,0\n1,0\n1,1\n0,1\n",
                 b"0,0\n1\n1,1\n", b"\xff\xfe\x00\x01", b"0,0,0\n1,0,0\n", b"a,b\nc,d\n", b"0,0\n1,0\n1,1\n0,1\n" * 2,
                 b"0,0\n2,2\n2,0\n0,2\n", b"1e-300,0\n2e-300,0\n2e-300,1e-300\n0,1e-300\n"]


def _fuzz_case(tmp, data: bytes, extra=()) -> tuple[int, str, list[str]]:
    from thbcad.cli import main

    src = tmp / "in.csv"
    src.write_bytes(data)
    for p in tmp.iterdir():
        if p.name != "in.csv":
            p.unlink()
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["parameterize", str(src), "-o", str(tmp / "m.json"), "--report", str(tmp / "r.json"),
                     "--method", "auto", "--tol", "1e-3", "--max-levels", "5", "--quiet", *extra])
    return code, err.getvalue(), sorted(p.name for p in tmp.iterdir() if p.name != "in.csv")


def _check_fuzz(code, err, files, valid: bool):
    assert code in (0, 2, 3), (code, err)
    if code == 2:
        assert not valid, f"a valid simple polygon refused: {err}"
        assert err.strip().count("\n") == 0 and err.startswith("thbcad: error:") and files == [], (err, files)
    else:
        assert files == ["m.json", "r.json"], files


#: THBCAD_FUZZ_EXAMPLES=2000 for the long run; THBCAD_FUZZ_LOG=path.jsonl records each case's exit status. The
#: quick run's 6 cases take about 45 s on 2 busy cores: a polygon that auto cannot certify as one patch is split
FUZZ_EXAMPLES = int(os.environ.get("THBCAD_FUZZ_EXAMPLES", "6"))


def _log_case(kind: str, code: int, err: str) -> None:
    log = os.environ.get("THBCAD_FUZZ_LOG")
    if log:
        with open(log, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"kind": kind, "code": code, "error": err.strip()[:200]}) + "\n")


# the quick run draws the same cases every time (its time stays that of the suite's budget); the long run
# (THBCAD_FUZZ_EXAMPLES set) draws new ones
@settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize="THBCAD_FUZZ_EXAMPLES" not in os.environ,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(radii=st.lists(st.floats(0.3, 1.0), min_size=8, max_size=60),
       scale=st.sampled_from([1e-9, 1e-3, 1.0, 7.5, 1e4, 1e9]),
       dx=st.floats(-10, 10), dy=st.floats(-10, 10),
       hostile=st.one_of(st.none(), st.sampled_from(HOSTILE_FILES)))  # about half polygons, half files
def test_fuzz_parameterize_auto(tmp_path_factory, radii, scale, dx, dy, hostile):
    """Random simple polygons at hostile scales, and hostile files, through ``parameterize --method auto``: never
    a traceback, never exit 2 for a valid simple polygon, exit 3 always with the files and a reason."""
    tmp = tmp_path_factory.mktemp("fuzz")
    if hostile is not None:
        code, err, files = _fuzz_case(tmp, hostile)
        _log_case("hostile file", code, err)
        _check_fuzz(code, err, files, valid=False)
        return
    pts = _star(radii, scale, dx * scale, dy * scale)
    data = "\n".join(f"{float(x)!r},{float(y)!r}" for x, y in pts).encode()
    code, err, files = _fuzz_case(tmp, data)
    _log_case("polygon", code, err)
    _check_fuzz(code, err, files, valid=True)
    if code == 3:
        report = json.loads((tmp / "r.json").read_text())
        assert not (report["tolerance_met"] and report["certified_regular"])


@pytest.fixture(scope="module")
def coarse_blob_at_origin():
    from thbcad import parameterize

    return parameterize(_blob(), tol=1e-3, split=False)  # one patch (auto splits it: a better minimum)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ux=st.floats(-1e6, 1e6), uy=st.floats(-1e6, 1e6), scale=st.floats(1e-4, 1e4))
def test_random_offsets_and_scales_give_the_same_map(coarse_blob_at_origin, ux, uy, scale):
    """Item 8 as a property: the blob scaled by 1e-4 ... 1e4 and moved by up to 1e6 times its size gives the
    origin's DOFs and certificate, and its relative boundary error up to the input's own rounding (below 1e-10 of
    the diagonal there; further off, the rounded input is another input, and the DOFs may differ)."""
    from thbcad import parameterize

    o = coarse_blob_at_origin
    pts = _blob() * scale + np.array([ux, uy]) * scale
    r = parameterize(pts, tol=1e-3, split=False)
    rounding = float(np.spacing(np.abs(pts).max())) / r.boundary.diagonal
    assert r.dofs == o.dofs and r.quality.certified_regular == o.quality.certified_regular
    assert r.quality.boundary_error == pytest.approx(o.quality.boundary_error, abs=4 * rounding + 1e-12)
