"""Shared fixtures of thbcad's own tests: G+Smo's THB maps, read once per session."""

import pytest

import thbcad
from fixtures_path import gismo_file


@pytest.fixture(scope="session")
def puzzle():
    """G+Smo's regular THB map of the jigsaw puzzle piece (paper-era/thbPuzzlePiece.xml)."""
    return thbcad.read_gismo(gismo_file("paper-era/thbPuzzlePiece.xml"))


@pytest.fixture(scope="session")
def indiana():
    """G+Smo's THB parameterization of Indiana (paper-era/indiana_thb.xml)."""
    return thbcad.read_gismo(gismo_file("paper-era/indiana_thb.xml"))
