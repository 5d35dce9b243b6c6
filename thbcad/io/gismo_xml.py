"""Low-level helpers for G+Smo's XML format (``<xml>`` root, ``<KnotVector>``, ``<coefs>``)."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import FormatError

__all__ = ["parse_file", "parse_numbers", "parse_knot_vector", "parse_coefs"]


def parse_file(path: str | os.PathLike) -> ET.Element:
    """Parse a G+Smo XML file and return its root element, raising :class:`FormatError` on bad XML."""
    try:
        return ET.parse(os.fspath(path)).getroot()
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except ET.ParseError as exc:
        raise FormatError(f"{path}: malformed XML ({exc}); check that the file is complete G+Smo XML") from None


def parse_numbers(element: ET.Element, what: str) -> np.ndarray:
    """Whitespace-separated numbers in ``element.text`` as a float array."""
    text = (element.text or "").split()
    try:
        return np.array([float(t) for t in text], dtype=float)
    except ValueError:
        raise FormatError(f"non-numeric entry in <{element.tag}> of {what}") from None


def parse_knot_vector(element: ET.Element, what: str) -> tuple[int, np.ndarray]:
    """``<KnotVector degree="p">k0 k1 ...</KnotVector>`` as (degree, knots)."""
    if element is None:
        raise FormatError(f"{what}: missing <KnotVector>")
    try:
        degree = int(element.get("degree"))
    except (TypeError, ValueError):
        raise FormatError(f"{what}: <KnotVector> needs an integer 'degree' attribute") from None
    return degree, parse_numbers(element, what)


def parse_coefs(element: ET.Element, what: str) -> np.ndarray:
    """``<coefs geoDim="d">...</coefs>`` as an (n, d) array."""
    if element is None:
        raise FormatError(f"{what}: missing <coefs>")
    try:
        dim = int(element.get("geoDim", "1"))
    except ValueError:
        raise FormatError(f"{what}: <coefs> has a non-integer geoDim") from None
    values = parse_numbers(element, what)
    if dim < 1 or values.size % dim:
        raise FormatError(f"{what}: {values.size} coefficient numbers do not split into rows of geoDim={dim}")
    return values.reshape(-1, dim)
