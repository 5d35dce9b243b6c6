"""thbcad: analysis-suitable THB-spline parameterizations of planar CAD faces.

The public names are imported lazily, so ``import thbcad`` stays cheap (no build123d, OCP or matplotlib).
"""

from __future__ import annotations

import importlib

from .errors import (
    BoundaryError,
    FormatError,
    ParameterizationError,
    SpaceError,
    ThbcadError,
    UnsupportedFaceError,
)

__version__ = "0.1.0"

_LAZY = {
    "THBSpace": "thbcad.splines.thb",
    "THBSpline": "thbcad.splines.thb",
    "load": "thbcad.splines.json_format",
    "read_gismo": "thbcad.io.gismo",
    "write_gismo": "thbcad.io.gismo",
    "Boundary": "thbcad.boundary",
    "Region": "thbcad.layout",
    "MultiPatchResult": "thbcad.multipatch",
    "quality": "thbcad.quality",
    "domains": "thbcad.domains",
    "iga": "thbcad.iga",
    "mesh": "thbcad.export.mesh",
    "plot": "thbcad.plot",
    "cad": "thbcad.cad",
    "parameterize": "thbcad.api",
    "Result": "thbcad.api",
}

__all__ = [
    "ThbcadError",
    "SpaceError",
    "FormatError",
    "BoundaryError",
    "UnsupportedFaceError",
    "ParameterizationError",
    *_LAZY,
]


def __getattr__(name: str):
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'thbcad' has no attribute {name!r}")
    module = importlib.import_module(module_name)
    value = module if module_name.endswith("." + name) else getattr(module, name)
    globals()[name] = value
    return value
