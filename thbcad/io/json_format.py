"""thbcad's lossless JSON format for THB spaces and splines.

A document holds the bidegree, the level-0 knot vectors, the cells of every domain F_l (their keys
``j * nu_l + i``, see :mod:`thbcad.splines.hierarchy`) and, for a spline, the coefficients. Floats are written
with Python's shortest round-trip representation, so reading a file back gives bit-identical arrays.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..errors import FormatError, ThbcadError
from ..splines.bspline import KnotLevels
from ..splines.hierarchy import Hierarchy
from ..splines.thb import THBSpace, THBSpline
from .atomic import write_text

FORMAT = "thbcad-thb"
VERSION = 1


def space_to_dict(space: THBSpace) -> dict:
    """The JSON-ready description of a THB space."""
    h = space.hierarchy
    return {
        "degree": list(space.degree),
        "knots": [space.knots[0].tolist(), space.knots[1].tolist()],
        "domains": [d.tolist() for d in h.domains[1:]],
    }


def space_from_dict(data: dict) -> THBSpace:
    """Rebuild a space written by :func:`space_to_dict`."""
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
    space = obj.space if isinstance(obj, THBSpline) else obj
    doc = {"format": FORMAT, "version": VERSION, "space": space_to_dict(space)}
    if isinstance(obj, THBSpline):
        doc["coefficients"] = obj.coefficients.tolist()
    write_text(path, json.dumps(doc))


def load(path: str | os.PathLike) -> THBSpline | THBSpace:
    """Read a file written by :func:`save`: a :class:`THBSpline` if it has coefficients, else a space."""
    try:
        with open(os.fspath(path), encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise FormatError(f"{path}: not a thbcad THB file (expected \"format\": \"{FORMAT}\")")
    try:
        space = space_from_dict(doc["space"])
        if "coefficients" in doc:
            return THBSpline(space, np.asarray(doc["coefficients"], dtype=float))
        return space
    except ThbcadError as exc:
        raise FormatError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{path}: malformed THB file ({exc})") from None
