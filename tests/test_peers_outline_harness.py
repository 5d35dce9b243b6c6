"""The peer harness's helpers for the real outlines (benchmarks/peers, run in its own environment): the polygon's
sides as degree 1 curves, the exact regularity of a bilinear control net, the boundary of a quad mesh and the
Hausdorff distance of two rings. numpy, shapely and thbcad only (no peer is imported); well under a second."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.peers.gmsh_mesh import boundary_ring, ring_hausdorff  # noqa: E402
from benchmarks.peers.surfaces import (  # noqa: E402
    TensorPatch,
    bilinear_net_quality,
    load_sides,
    map_quality,
    polyline_sides,
    tensor_sides,
)
from fixtures_path import OUTLINES  # noqa: E402


def _boundary():
    from thbcad import Boundary

    pts = [[0, 0], [1, 0], [3, 0.2], [4, 0], [4.2, 1.5], [4, 3], [2, 3.4], [0, 3], [-0.3, 1]]
    return Boundary.from_points(pts, corners=[0, 3, 5, 7])


def test_polyline_sides_are_the_polygon():
    b = _boundary()
    sides = polyline_sides(b)
    for k, c in enumerate(sides):
        idx = b.side_indices(k)
        assert c.degree == 1 and c.domain == (0.0, 1.0)
        np.testing.assert_array_equal(c.control_points, b.points[idx])
        knots = np.asarray(c.knots)[1:-1]
        np.testing.assert_allclose(c.evaluate(knots)[:, :2], b.points[idx], atol=1e-14)
        mid = 0.5 * (knots[:-1] + knots[1:])  # the curve is straight between vertices: the midpoints of segments
        np.testing.assert_allclose(c.evaluate(mid)[:, :2], 0.5 * (b.points[idx][:-1] + b.points[idx][1:]), atol=1e-14)
    south, east, north, west = tensor_sides(sides)
    assert south.num_control_points == north.num_control_points == 5  # the union of 4 and 3 vertices
    assert east.num_control_points == west.num_control_points == 4


def test_bilinear_net_quality_matches_dense_sampling():
    rng = np.random.default_rng(3)
    u, v = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 6), indexing="ij")
    base = np.stack([u, v], axis=-1)
    ku, kv = np.r_[0, np.linspace(0, 1, 7), 1], np.r_[0, np.linspace(0, 1, 6), 1]
    seen = set()
    for scale in (0.0, 0.05, 0.12, 0.2, 0.3):
        pts = base + scale * rng.standard_normal(base.shape) / 6
        net = bilinear_net_quality(pts)
        patch = TensorPatch((1, 1), ku, kv, pts)
        s = np.linspace(0, 1, 301)
        _, xu, xv = patch.grid(s, s)
        det = xu[..., 0] * xv[..., 1] - xu[..., 1] * xv[..., 0]
        if net["net_regular"]:  # exact: no sample of a regular net's map can have det J of the other sign
            assert np.all(det > 0) or np.all(det < 0)
        else:
            assert net["net_min_sj"] <= 0 and net["net_nonpositive_corners"] > 0
        seen.add(net["net_regular"])
    assert seen == {True, False}
    # orientation: the mirrored net is regular too (the sign of the sum decides)
    assert bilinear_net_quality(base[::-1])["net_regular"] and bilinear_net_quality(base)["net_min_sj"] == 1.0


def test_boundary_ring_and_hausdorff():
    n = 5
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 2, n + 1), indexing="ij")
    xy = np.column_stack([x.ravel(), y.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    quads = np.column_stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()])
    ring = boundary_ring(xy, quads)
    assert len(ring) == 4 * n
    square = np.array([[0, 0], [1, 0], [1, 2], [0, 2]], dtype=float)
    assert ring_hausdorff(square, ring, 0.01) == pytest.approx(0.0, abs=1e-12)
    bumped = square.copy()
    bumped = np.insert(bumped, 1, [0.5, -0.1], axis=0)  # a bump of 0.1 below the bottom side
    assert ring_hausdorff(bumped, ring, 0.001) == pytest.approx(0.1, abs=1e-3)


def test_outline_sides_and_map_quality_of_coons_net():
    path = OUTLINES / "colorado.csv"
    if not path.exists():
        pytest.skip(f"outline fixture not found under {OUTLINES}")
    import json

    b, loop = load_sides(path)
    assert b.corners.tolist() == json.loads(path.with_suffix(".json").read_text())["corners"]
    assert sum(c.num_control_points for c in loop) == len(b) + 4
    # the bilinear Coons net of the four sides, by hand: interpolates the polygon at every vertex
    south, east, north, west = tensor_sides(loop)
    gu = np.asarray(south.knots)[1:-1]
    gv = np.asarray(east.knots)[1:-1]
    S, N = south.control_points[:, :2], north.control_points[:, :2]
    W, E = west.control_points[:, :2], east.control_points[:, :2]
    U, V = gu[:, None, None], gv[None, :, None]
    pts = ((1 - V) * S[:, None] + V * N[:, None] + (1 - U) * W[None] + U * E[None]
           - ((1 - U) * (1 - V) * S[0] + U * (1 - V) * S[-1] + (1 - U) * V * N[0] + U * V * N[-1]))
    patch = TensorPatch((1, 1), south.knots, east.knots, pts)
    q = map_quality(patch.grid, patch.evaluate, b, samples=101)
    assert q["boundary_error"] < 1e-12
    assert bilinear_net_quality(pts)["net_cells"] == (len(gu) - 1) * (len(gv) - 1)
