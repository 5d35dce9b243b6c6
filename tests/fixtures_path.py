"""Where the shared G+Smo fixtures live (beside the project, never copied into it)."""

from pathlib import Path

import pytest

GISMO = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gismo"


def gismo_file(relative: str) -> Path:
    """Path of a G+Smo fixture, skipping the test with a reason when the shared folder is absent."""
    path = GISMO / relative
    if not path.exists():
        pytest.skip(f"G+Smo fixture {relative} not found under {GISMO} (the ../shared folder is absent)")
    return path


OUTLINES = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "outlines"


def outline(name: str):
    """(points, corners) of a real outline of ../shared/fixtures/outlines (km, CCW, its README), skipping the
    test with a reason when the shared folder is absent."""
    import json

    import numpy as np

    path = OUTLINES / f"{name}.csv"
    if not path.exists():
        pytest.skip(f"outline {name} not found under {OUTLINES} (the ../shared folder is absent)")
    meta = json.loads((OUTLINES / f"{name}.json").read_text())
    return np.loadtxt(path, delimiter=","), list(meta["corners"])
