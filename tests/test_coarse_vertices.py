"""The coarse vertices of a region's rings (:class:`thbcad.layout.triangulation.CoarseVertices`)."""

from __future__ import annotations

import numpy as np

from thbcad.layout import Region
from thbcad.layout.triangulation import CoarseVertices


def test_bisecting_several_single_segments_of_a_ring_halves_each_of_them():
    """Every coarse vertex of a 12-gon is a sample, so every arc is one segment: bisecting three of them inserts
    the three midpoints and makes each a coarse vertex, whatever the order (the starts of the later arcs move
    with the earlier insertions), and leaves the other arcs as they were."""
    angles = 2 * np.pi * np.arange(12) / 12
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    targets = [9, 2, 5]
    expected = {tuple(np.round(0.5 * (ring[k] + ring[k + 1]), 12)) for k in targets}
    coarse = CoarseVertices(Region.from_rings(ring), [np.arange(12)])
    assert coarse.bisect_all([(0, k) for k in targets])
    vertices = coarse.polygon_rings()[0]
    assert coarse.region.rings[0].shape[0] == 15 and vertices.shape[0] == 15
    assert expected <= {tuple(p) for p in np.round(vertices, 12).tolist()}
    assert {tuple(p) for p in ring.tolist()} <= {tuple(p) for p in vertices.tolist()}
