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

from ..atomic import write_text
from ..errors import FormatError, ThbcadError
from .bspline import KnotLevels
from .hierarchy import Hierarchy
from .thb import JSON_FORMAT, THBSpace, THBSpline

__all__ = ["save", "load", "made_by", "space_from_dict", "save_multipatch", "load_multipatch", "MULTIPATCH_FORMAT"]

#: the "format" of a multi-patch document
MULTIPATCH_FORMAT = "thbcad-multipatch-1"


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


def save(obj: THBSpline | THBSpace, path: str | os.PathLike, made_by: dict | None = None) -> None:
    """Write a THB spline or space to ``path`` (atomically); ``made_by`` (e.g. the method that made a map) is
    kept in the document's ``"made_by"`` entry, which :func:`made_by` reads back and :func:`load` ignores."""
    if made_by is None:
        obj.save(path)
    else:
        write_text(path, json.dumps({**obj.to_document(), "made_by": dict(made_by)}))


def made_by(path: str | os.PathLike) -> dict | None:
    """The ``"made_by"`` entry of a file written by :func:`save` (None if it has none)."""
    entry = _read_document(path, JSON_FORMAT, "THB").get("made_by")
    return entry if isinstance(entry, dict) else None


def _read_document(path: str | os.PathLike, fmt: str, what: str) -> dict:
    """The JSON document of ``path``, refused unless its "format" is ``fmt``."""
    try:
        with open(os.fspath(path), encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise FormatError(f"{path}: not a thbcad {what} file (expected \"format\": \"{fmt}\")")
    return doc


def load(path: str | os.PathLike) -> THBSpline | THBSpace:
    """Read a file written by :func:`save`: a :class:`THBSpline` if it has coefficients, else a space."""
    doc = _read_document(path, JSON_FORMAT, "THB")
    try:
        space = space_from_dict(doc["space"])
        if "coefficients" in doc:
            return THBSpline(space, np.asarray(doc["coefficients"], dtype=float))
        return space
    except ThbcadError as exc:
        raise FormatError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{path}: malformed THB file ({exc})") from None


def save_multipatch(splines, interfaces, path: str | os.PathLike) -> None:
    """Write patches (atomically) as one JSON document: ``{"format": MULTIPATCH_FORMAT, "patches": [THB
    documents], "interfaces": [[patch_a, side_a, patch_b, side_b], ...]}`` (sides 0: v=0, 1: u=1, 2: v=1, 3: u=0;
    side_a of patch_a is side_b of patch_b, run the other way). The document's many small lists are made with the
    cyclic garbage collector paused (:mod:`thbcad.collector`: west_virginia's 15,448 patches 2.9 -> 1.6 s)."""
    from ..atomic import write_text
    from ..collector import collector_paused

    with collector_paused():
        doc = {"format": MULTIPATCH_FORMAT, "patches": [s.to_document() for s in splines],
               "interfaces": [[int(x) for x in f] for f in interfaces]}
        write_text(path, json.dumps(doc))


def load_multipatch(path: str | os.PathLike) -> tuple[list[THBSpline], list[tuple[int, int, int, int]]]:
    """Read a file of :func:`save_multipatch`: (patches, interfaces)."""
    doc = _read_document(path, MULTIPATCH_FORMAT, "multi-patch")
    try:
        splines = [THBSpline(space_from_dict(d["space"]), np.asarray(d["coefficients"], dtype=float))
                   for d in doc["patches"]]
        interfaces = [tuple(int(x) for x in f) for f in doc["interfaces"]]
    except ThbcadError as exc:
        raise FormatError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{path}: malformed multi-patch file ({exc})") from None
    return splines, interfaces
