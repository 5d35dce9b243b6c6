"""Every sample runs at reduced resolution (THBCAD_QUICK=1) and writes non-trivial PNGs; run_demo runs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from fixtures_path import gismo_file

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"sample_{name}", SAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def assert_picture(path: Path, min_side: int = 300) -> None:
    """A real PNG, not tiny, with many distinct colours (not blank)."""
    from matplotlib.image import imread

    assert path.exists(), path
    img = imread(path)
    assert img.shape[0] >= min_side and img.shape[1] >= min_side, img.shape
    rgb = (img[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    assert len(np.unique(rgb, axis=0)) > 50
    assert rgb.std() > 10


@pytest.fixture(autouse=True)
def quick(monkeypatch):
    monkeypatch.setenv("THBCAD_QUICK", "1")


@pytest.mark.slow
def test_fig6_table1_dofs(tmp_path):
    rows = load("fig6_table1").main(outdir=tmp_path)
    assert [r["bspline_dofs"] for r in rows] == [49, 121, 361, 1225]
    assert [r["thb_dofs"] for r in rows] == [49, 97, 193, 385]
    # same boundary traces, hence (almost) the same boundary error, falling with refinement
    errs = [r["thb_error"] for r in rows]
    assert all(b < a for a, b in zip(errs, errs[1:]))
    assert np.allclose(errs, [r["bspline_error"] for r in rows], rtol=0.05)
    assert_picture(tmp_path / "fig6_table1.png")


def test_fig5_basis(tmp_path):
    space = load("fig5_thb_basis").main(outdir=tmp_path)
    assert space.num_levels == 3 and space.degree == (2, 2)
    assert_picture(tmp_path / "fig5_thb_basis.png")


@pytest.mark.slow
def test_fig1_indiana(tmp_path):
    gismo_file("paper-era/indiana_thb.xml")
    r = load("fig1_indiana").main(outdir=tmp_path)
    # the paper's figure, the residual at the samples (quick: 150 a side, tol 1e-4; that map folds, and its
    # boundary strays from the samples' polyline by 5e-3 somewhere between them: not within the tolerance)
    assert r.quality.boundary_error <= r.tol and r.levels >= 4
    assert_picture(tmp_path / "fig1_indiana.png")


@pytest.mark.parametrize("name, fixture", [("fig2_jigsaw_methods", "jigsaw01.xml"),
                                           ("fig11_austria", "AustriaSmooth.xml")])
@pytest.mark.slow
def test_method_figures(tmp_path, name, fixture):
    gismo_file(f"paper-era/{fixture}")
    results = load(name).main(outdir=tmp_path)
    assert "linear" in results
    assert_picture(tmp_path / f"{name}.png")


@pytest.mark.slow
def test_fig10_puzzle(tmp_path):
    gismo_file("paper-era/planarDomainPuzzle1.xml")
    load("fig10_puzzle_indirect").main(outdir=tmp_path)
    assert_picture(tmp_path / "fig10_puzzle_indirect.png")
    assert_picture(tmp_path / "gismo_thbPuzzlePiece.png")


@pytest.mark.slow
def test_fig3_heat(tmp_path):
    gismo_file("paper-era/thbPuzzlePiece.xml")
    res = load("fig3_heat_puzzle").main(outdir=tmp_path)
    centre = [float(s.evaluate(np.array([[0.5, 0.5]]))[0, 0]) for s in res.solutions]
    assert list(res.steps) == [10, 100, 1000]
    assert 0 <= centre[0] < centre[1] < centre[2] <= 1 + 1e-6  # warming up monotonically towards 1
    assert_picture(tmp_path / "fig3_heat_puzzle.png")


@pytest.mark.slow
def test_fig12_linz_projection_and_heat(tmp_path):
    gismo_file("paper-era/AustriaSmooth.xml")
    mod = load("fig12_heat_linz")
    # the projection sends the extreme longitudes/latitudes onto the outline's bounding box
    pts = np.array([[0.0, 0.0], [4.0, 2.0], [1.0, 3.0]])
    scale, offset = mod.projection(pts)
    assert np.allclose(scale * np.array([mod.EXTREMES["west"], mod.EXTREMES["south"]]) + offset, [0, 0])
    assert np.allclose(scale * np.array([mod.EXTREMES["east"], mod.EXTREMES["north"]]) + offset, [4, 3])
    res = mod.main(outdir=tmp_path)
    assert res.solutions[-1].evaluate(np.array([[0.5, 0.5]])).shape == (1, 1)
    assert_picture(tmp_path / "fig12_heat_linz.png")


@pytest.mark.slow
def test_bracket(tmp_path):
    results = load("bracket_heat").main(outdir=tmp_path)
    assert sum(r.quality.certified_regular for r in results.values()) >= 6  # the rectangular faces
    for f in ("bracket.step", "end_face.step", "end_face.vtu"):
        assert (tmp_path / f).stat().st_size > 1000
    import meshio

    m = meshio.read(tmp_path / "end_face.vtu")
    t = m.point_data["temperature"]
    assert t.min() > -0.05 and abs(t.max() - 1) < 0.05
    assert_picture(tmp_path / "bracket_heat.png")


@pytest.mark.slow
def test_run_demo(tmp_path, capsys):
    from thbcad.demo import run_demo

    out = run_demo(tmp_path / "demo")
    for key in ("step", "vtu", "png", "json", "report"):
        assert Path(out["files"][key]).stat().st_size > 500
    report = json.loads(Path(out["files"]["report"]).read_text())
    assert report["method"] == out["method"] and report["dofs"] > 16
    # sampled edges: the geometric figure against their polyline holds the sampler's chord height (1e-3 of the size)
    assert report["fit_residual"] <= 1e-4 and report["boundary_error"] <= 1e-3
    assert "thbcad demo" in capsys.readouterr().out
    assert_picture(Path(out["files"]["png"]))
    # the files read back against the face the demo starts from (made here again from the catalog)
    import build123d as bd
    import meshio

    from thbcad import domains, load
    from thbcad.demo import DEMO_DOMAIN, DEMO_PLANE

    face = domains.face(DEMO_DOMAIN, plane=DEMO_PLANE)
    origin, normal = np.array(DEMO_PLANE[0], dtype=float), np.array(DEMO_PLANE[1], dtype=float)
    normal /= np.linalg.norm(normal)
    size = np.sqrt(face.area)
    assert report["face"]["area"] == pytest.approx(face.area, rel=1e-9)
    patches = bd.import_step(out["files"]["step"]).faces()
    assert len(patches) >= 1 and sum(f.area for f in patches) == pytest.approx(face.area, rel=1e-3)
    m = meshio.read(out["files"]["vtu"])
    assert np.abs((m.points - origin) @ normal).max() < 1e-9 * size  # in the tilted plane
    assert m.point_data["det_J"].min() > 0 or not report["certified_regular"]
    spline = load(out["files"]["json"])
    assert spline.space.num_functions == report["dofs"]
    xy = spline.evaluate(m.point_data["uv"][:, :2])  # the mesh is the JSON map placed in the plane
    assert np.allclose(np.linalg.norm(m.points - m.points[0], axis=1), np.linalg.norm(xy - xy[0], axis=1),
                       rtol=0, atol=1e-9 * size)
