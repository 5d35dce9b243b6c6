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
