"""thbcad's lossless JSON format for THB spaces and splines.

A document holds the bidegree, the level-0 knot vectors, the cells of every domain F_l (their keys
``j * nu_l + i``, see :mod:`thbcad.splines.hierarchy`) and, for a spline, the coefficients. Floats are written
with Python's shortest round-trip representation, so reading a file back gives bit-identical arrays.
:meth:`THBSpace.to_document` and :meth:`THBSpline.to_document` write it; :func:`load` reads it.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..errors import FormatError, ThbcadError
from .bspline import KnotLevels
from .hierarchy import Hierarchy
from .thb import JSON_FORMAT, THBSpace, THBSpline

__all__ = ["save", "load", "space_from_dict"]


def space_from_dict(data: dict) -> THBSpace:
    """Rebuild a space from the ``"space"`` entry of a document (:meth:`THBSpace.to_document`)."""
    try:
        p, q = (int(d) for d in data["degree"])
        ku, kv = (np.asarray(k, dtype=float) for k in data["knots"])
        domains = [np.asarray(d, dtype=np.int64) for d in data.get("domains", [])]
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"THB space description is incomplete or malformed ({exc})") from None
    u, v = KnotLevels(ku, p), KnotLevels(kv, q)
    full = Hierarchy.full(u, v)
    for level, keys in enumerate(domains, start=1):
        nu, nv = full.shape(level)
        if keys.size and (keys.min() < 0 or keys.max() >= nu * nv):
            raise FormatError(f"domain of level {level} has a cell key outside its {nu} x {nv} grid")
    return THBSpace(_hierarchy=Hierarchy.from_domains(u, v, [full.domains[0], *domains]))


def save(obj: THBSpline | THBSpace, path: str | os.PathLike) -> None:
    """Write a THB spline or space to ``path`` (atomically)."""
    obj.save(path)


def load(path: str | os.PathLike) -> THBSpline | THBSpace:
    """Read a file written by :func:`save`: a :class:`THBSpline` if it has coefficients, else a space."""
    try:
        with open(os.fspath(path), encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != JSON_FORMAT:
        raise FormatError(f"{path}: not a thbcad THB file (expected \"format\": \"{JSON_FORMAT}\")")
    try:
        space = space_from_dict(doc["space"])
        if "coefficients" in doc:
            return THBSpline(space, np.asarray(doc["coefficients"], dtype=float))
        return space
    except ThbcadError as exc:
        raise FormatError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{path}: malformed THB file ({exc})") from None
