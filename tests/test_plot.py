"""thbcad.plot: titles carry the key figures, colour bars and equal axes, level colours, PNGs written."""

from __future__ import annotations

import numpy as np
import pytest

from thbcad import THBSpace, THBSpline, ThbcadError, plot


@pytest.fixture
def square():
    space = THBSpace(degree=(2, 2), elements=(4, 4)).refine([(0, 0, 0), (0, 1, 0)])
    return THBSpline.fit_identity(space)


def test_title_figures():
    t = plot.title("case", "linear", dofs=97, boundary_error=1.234e-6, min_scaled_jacobian=0.5)
    assert t.splitlines()[0] == "case - linear"
    assert "DOFs 97" in t and "bdry err 1.23e-06" in t and "min SJ 0.5" in t


def test_hierarchical_mesh_levels(square):
    ax = plot.hierarchical_mesh(square.space, title_text="m")
    coll = ax.collections[0]
    assert len(coll.get_paths()) == square.space.num_leaf_cells == 16 - 2 + 8
    assert sorted(set(coll.get_array().tolist())) == [0, 1]
    assert ax.get_aspect() == 1.0
    assert ax.figure.axes[-1].get_ylabel() == "level"


def test_jacobian_and_field(square, tmp_path):
    ax = plot.jacobian(square, kind="det_J", title_text="identity")
    tri = ax.collections[0]
    assert np.allclose(tri.get_array(), 1.0)  # det J of the identity map
    assert ax.figure.axes[-1].get_ylabel() == "det J"
    width, height = ax.figure.get_size_inches() * ax.figure.dpi
    plot.save(ax, tmp_path / "j.png")
    from matplotlib.image import imread

    img = imread(tmp_path / "j.png")  # a PNG of the figure (save may crop the margins), not blank
    assert img.ndim == 3 and 0.5 * height <= img.shape[0] <= 4 * height and 0.5 * width <= img.shape[1] <= 4 * width
    assert len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
    ax = plot.field(square, lambda x, y: x + y, name="x + y")
    assert np.allclose(np.sort(ax.collections[0].get_array())[[0, -1]], [0, 2])
    with pytest.raises(ThbcadError):
        plot.jacobian(square, kind="area")


def test_parameter_lines_bounds(square):
    ax = plot.parameter_lines(square, lines=5, points=np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]))
    x0, x1 = ax.get_xlim()
    assert x0 < 0 < 1 < x1


def test_overview_of_a_split_face_draws_every_patch(tmp_path):
    """overview() of a face split into patches (auto splits a face whose single patch is poor for analysis) is
    the split's picture (every patch, one colour scale), written as a PNG, not an AttributeError."""
    import matplotlib.image

    from thbcad import parameterize
    from thbcad.layout import Region

    square = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)  # an L: split
    r = parameterize(Region.from_rings(square), method="linear", tol=1e-3)
    assert r.is_multipatch
    fig = plot.overview(r, "an L-shape", tmp_path / "l.png")
    image = matplotlib.image.imread(tmp_path / "l.png")
    assert min(image.shape[:2]) > 200 and float(image[..., :3].std()) > 0.05  # not blank
    assert len(fig.axes) >= 2 and "patches" in fig.axes[0].get_title()
