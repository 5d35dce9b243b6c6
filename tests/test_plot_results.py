"""Pictures of results: the scaled-Jacobian colour scale follows the values, the axes say which coordinates they
are, Result figures and PNGs (thbcad.plot.result_figure / result_png), the overview sheet of many faces, and
``thbcad parameterize --plot`` through the command line."""

from __future__ import annotations

import io
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import thbcad
from thbcad import THBSpace, THBSpline, domains, plot
from thbcad.geometry.frame import PlaneFrame


def run(*args):
    return subprocess.run([sys.executable, "-m", "thbcad", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def annulus():
    """A certified map whose scaled Jacobian stays well inside (0, 1]: the quarter annulus, linear method."""
    r = thbcad.parameterize(domains.boundary("quarter_annulus"), method="linear", tol=1e-3, max_levels=3)
    assert r.quality.certified_regular
    return r


@pytest.fixture(scope="module")
def folded():
    """A map with a fold: the identity on the square with one inner control point pulled across."""
    space = THBSpace(degree=(2, 2), elements=(3, 3))
    s = THBSpline.fit_identity(space)
    c = np.array(s.coefficients, dtype=float)
    centre = np.argmin(np.linalg.norm(c - 0.5, axis=1))
    c[centre] = [1.6, 1.6]
    return THBSpline(space, c)


def _image(png: bytes) -> np.ndarray:
    from matplotlib.image import imread

    return imread(io.BytesIO(png), format="png")


def _sj_mappable(ax):
    return next(c for c in ax.collections if c.get_array() is not None and c.get_array().size > 100)


def test_colour_scale_follows_positive_values():
    from matplotlib.colors import TwoSlopeNorm

    cmap, norm, zero = plot.colour_scale(np.linspace(0.05, 1.0, 50))
    assert (norm.vmin, norm.vmax) == (0.05, 1.0) and not zero and not isinstance(norm, TwoSlopeNorm)
    # the colours of 0.05 and 1 are far apart (a -1..1 scale gave them nearly the same colour)
    assert np.abs(np.subtract(cmap(norm(0.05)), cmap(norm(1.0)))).max() > 0.5
    cmap, norm, zero = plot.colour_scale([-0.2, 0.3, 1.0])
    assert zero and isinstance(norm, TwoSlopeNorm) and norm.vcenter == 0 and (norm.vmin, norm.vmax) == (-0.2, 1.0)
    _, norm, zero = plot.colour_scale([0.0, 0.5, 1.0])  # zero (a flat corner) counts as non-positive
    assert zero and norm.vmin < 0 == norm.vcenter
    _, norm, _ = plot.colour_scale(np.ones(10))  # constant: a range of its own, no division by zero
    assert norm.vmin < norm.vmax == 1.0


def test_jacobian_scale_from_the_data(annulus, folded):
    ax = plot.jacobian(annulus.spline)
    pm = _sj_mappable(ax)
    values = pm.get_array()
    assert pm.norm.vmin == pytest.approx(values.min()) and pm.norm.vmax == pytest.approx(values.max())
    assert 0 < pm.norm.vmin < 0.99  # not a fixed -1..1 scale
    assert not ax.figure.axes[-1].lines  # no 0 to mark: every value is positive
    assert "sampled min" in ax.get_title()
    ax = plot.jacobian(folded)
    pm = _sj_mappable(ax)
    assert pm.get_array().min() < 0 and pm.norm.vcenter == 0  # diverging only now, around 0
    cb = ax.figure.axes[-1]
    assert 0.0 in cb.get_yticks() and len(cb.lines) == 1  # 0 marked on the colour bar


def test_result_figure_axes_and_png(annulus):
    fig = plot.result_figure(annulus)
    main = [a for a in fig.axes if a.get_xlabel()]
    assert len(main) == 2 and {a.get_xlabel() for a in main} == {"x"}
    assert "DOFs" in fig._suptitle.get_text() and annulus.method in fig._suptitle.get_text()
    frame = PlaneFrame(np.array([0.0, 0, 5]), np.array([0.0, 1, 0]), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]))
    placed = replace(annulus, frame=frame)
    fig = plot.result_figure(placed, "bracket")
    main = [a for a in fig.axes if a.get_xlabel()]
    assert [a.get_xlabel() for a in main] == ["local x in the face plane"] * 2
    assert [a.get_ylabel() for a in main] == ["local y in the face plane"] * 2
    head = fig._suptitle.get_text()
    assert head.startswith("bracket - linear") and "face plane: origin (0, 0, 5), local x axis (0, 1, 0)" in head
    png = plot.result_png(placed)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = _image(png)
    assert img.shape[1] > 600 and img.shape[0] > 250
    assert len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 100


def test_overview_sheet_one_scale_and_titles(annulus, folded):
    panels = [{**plot.face_panel(annulus.spline), "label": "face 3", "min_scaled_jacobian": 0.412},
              {**plot.face_panel(folded), "label": "face 7", "min_scaled_jacobian": -0.5, "ok": False}]
    fig = plot.overview_sheet(panels, "model.step: 2 faces")
    titled = [a for a in fig.axes if a.get_title()]
    assert [a.get_title() for a in titled] == ["face 3\nmin SJ 0.412", "face 7\nmin SJ -0.500"]
    assert titled[0].title.get_color() == "k" and titled[1].title.get_color() == "tab:red"
    norms = {id(a.collections[0].norm) for a in titled}
    assert len(norms) == 1  # one colour scale for all panels
    norm = titled[0].collections[0].norm
    assert norm.vcenter == 0 and norm.vmin == pytest.approx(min(p["sj"].min() for p in panels), rel=1e-6)
    assert fig._suptitle.get_text() == "model.step: 2 faces"


def test_parameterize_plot_through_the_cli(tmp_path, capsys):
    src = tmp_path / "annulus.csv"
    np.savetxt(src, domains.boundary("quarter_annulus").points, delimiter=",")
    png = tmp_path / "map.png"
    res = run("parameterize", src, "-o", tmp_path / "m.json", "--plot", png, "--tol", "1e-3", "--max-levels", "3",
              "--method", "linear", "--quiet")
    assert res.returncode == 0, res.stderr
    img = _image(png.read_bytes())
    assert img.shape[1] > 600 and len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annulus.csv", "m.json", "map.png"]  # no temporaries left
    # bad --plot paths: one line, exit 2, before computing, nothing written (in this process: quick)
    from thbcad.cli import main

    (tmp_path / "dir.png").mkdir()
    for bad, words in ((tmp_path / "map.jpg", "PNG"), (tmp_path / "nope" / "map.png", "does not exist"),
                       (tmp_path / "dir.png", "existing folder"), (tmp_path / "m.json", "PNG")):
        assert main(["parameterize", str(src), "-o", str(tmp_path / "n.json"), "--plot", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "--plot" in err and words in err, err
    assert not (tmp_path / "n.json").exists()


def test_result_figure_of_a_face_in_patches(annulus):
    """A face split into patches (a result with ``patches``): every patch drawn, one colour scale."""
    from types import SimpleNamespace

    shifted = replace(annulus, spline=THBSpline(annulus.spline.space, annulus.spline.coefficients + [3.0, 0.0]))
    multi = SimpleNamespace(patches=(annulus, shifted), method="linear", frame=None, dofs=2 * annulus.dofs,
                            boundary_error=1e-4, geometric_boundary_error=2e-4, min_scaled_jacobian=annulus.quality.min_scaled_jacobian,
                            certified_regular=True)
    fig = plot.result_figure(multi, "two patches")
    lines_ax, sj_ax = [a for a in fig.axes if a.get_xlabel()]
    assert lines_ax.get_xlim()[1] > 3.5  # both patches in view
    tri = [c for c in sj_ax.collections if c.get_array() is not None and c.get_array().size > 100]
    assert len(tri) == 2 and tri[0].norm is tri[1].norm
    assert len(fig.axes) == 4  # two panels, one colour bar each
    assert "patches 2" in fig._suptitle.get_text()
