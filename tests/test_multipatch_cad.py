"""build123d faces with holes through ``thbcad.parameterize``: a flange with a bolt circle, a slotted plate, a
hole 0.3 mm from the outer edge, an L-bracket with three holes. Every patch certified, the patches tiling the
face (areas against OCC's), the interfaces shared, the STEP shell re-imported."""

from __future__ import annotations

import pytest

bd = pytest.importorskip("build123d")

import thbcad  # noqa: E402


def _top(part):
    return part.faces().sort_by(bd.Axis.Z)[-1]


def flange():
    with bd.BuildPart() as p:
        bd.Cylinder(30, 5)
        bd.Hole(10)
        with bd.PolarLocations(20, 6):
            bd.Hole(2.5)
    return _top(p.part)


def slotted_plate():
    with bd.BuildPart() as p:
        bd.Box(60, 30, 4)
        with bd.BuildSketch(bd.Plane.XY.offset(2)):
            bd.SlotCenterToCenter(25, 6)
        bd.extrude(amount=-4, mode=bd.Mode.SUBTRACT)
    return _top(p.part)


def hole_near_the_edge():
    with bd.BuildPart() as p:
        bd.Box(40, 20, 3)
        with bd.Locations((0, 10 - 2.3, 0)):
            bd.Hole(2)  # 0.3 mm of material between the hole and the edge
    return _top(p.part)


def l_bracket():
    with bd.BuildPart() as p:
        with bd.BuildSketch():
            with bd.BuildLine():
                bd.Polyline((0, 0), (60, 0), (60, 20), (20, 20), (20, 50), (0, 50), close=True)
            bd.make_face()
        bd.extrude(amount=4)
        with bd.Locations((10, 10, 4), (45, 10, 4), (10, 40, 4)):
            bd.Hole(3)
    return _top(p.part)


@pytest.mark.slow
@pytest.mark.parametrize("make, holes", [(flange, 7), (slotted_plate, 1), (hole_near_the_edge, 1), (l_bracket, 3)])
def test_cad_faces_with_holes(make, holes, tmp_path):
    face = make()
    assert len(face.inner_wires()) == holes
    r = thbcad.parameterize(face, method="linear", tol=1e-3)
    assert isinstance(r, thbcad.MultiPatchResult) and r.ok, r.summary()
    assert r.layout.region.num_holes == holes
    assert r.report()["interface_gap_relative"] < 1e-12
    # the region is the sampled face (chords of its arcs, within the sampling tolerance 1e-3 of its size)
    assert r.area_check["region_area"] == pytest.approx(face.area, rel=2e-3)
    assert r.area_check["relative_gap"] < 1e-12
    r.to_step(tmp_path / "face.step")
    back = bd.import_step(tmp_path / "face.step")
    assert back.area == pytest.approx(r.area_check["region_area"], rel=1e-3)


def test_a_boundary_of_sampled_curves_is_split_as_curves_not_as_a_polyline():
    """thbcad convert hands parameterize the face's Boundary (its edges sampled), not the face: auto's split of
    it must treat the points as samples of curves (features at 30 degrees, the fit residual at the samples),
    as for the face itself, not as a polyline (a corner at every 5-degree turn, fitted along every segment).
    A Boundary of given points stays a polyline; one of exact curves is sampled curves."""
    import numpy as np

    from thbcad.api import InputOptions, _region_from
    from thbcad.boundary import Boundary
    from thbcad.cad import face_boundary

    with bd.BuildSketch() as sketch:
        bd.Ellipse(2.0, 1.0)
    face = sketch.sketch.faces()[0]
    sampled, _ = face_boundary(face).boundary_and_sides((3, 3))
    assert sampled.sampled_curves
    region, _ = _region_from(sampled, InputOptions(split=True), 1e-4)
    assert not region.polyline and region.sampling_deviation == sampled.sampling_deviation > 0.0
    points = Boundary.from_points(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), corners=[0, 1, 2, 3])
    assert not points.sampled_curves and _region_from(points, InputOptions(split=True), 1e-4)[0].polyline
    from thbcad.api import _scaled_jacobian_rank

    one = thbcad.parameterize(sampled, tol=1e-4, split=False)
    split = thbcad.parameterize(sampled, tol=1e-4)  # its single patch is poor for analysis: auto splits
    assert one.analysis_warning is not None and split.is_multipatch and split.ok
    assert _scaled_jacobian_rank(split) > _scaled_jacobian_rank(one)
