"""The documented viewer one-liner: ``show(result.to_faces())`` of ocp_vscode (the OCP CAD Viewer). The viewer
itself is a VS Code extension; here its tessellation pipeline runs without it (ocp_viewer_core's offline
converter, the same ``_convert`` that ``show`` calls before sending)."""

from __future__ import annotations

import pytest

bd = pytest.importorskip("build123d", reason="build123d (the CAD extra) is not installed")
pytest.importorskip("ocp_vscode", reason="ocp_vscode (the OCP CAD Viewer's package) is not installed")

import thbcad  # noqa: E402


def test_result_faces_tessellate_for_the_ocp_viewer(monkeypatch):
    monkeypatch.setenv("OCP_VIEWER_PYTEST", "1")  # the offline converter returns its raw tuple
    from ocp_viewer_core.offline import _convert
    from ocp_vscode import show  # noqa: F401 -- the documented import works

    face = bd.Polygon((0, 0), (24, 0), (24, 10), (12, 14), (8, 26), (0, 26), align=None).faces()[0]
    faces = thbcad.parameterize(face, method="linear", tol=1e-5).to_faces()
    instances, shapes, _config, count = _convert(faces)[0]
    assert count == len(faces) == 3 and len(instances) == 3
    assert len(shapes["parts"]) == 3
