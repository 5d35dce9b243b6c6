"""Point files: one ``x,y`` or ``x y`` point a line, ``#`` comments, an optional header line such as ``x,y``
(``.csv``, ``.txt``)."""

from __future__ import annotations

import os

import numpy as np

from ..errors import BoundaryError, FormatError

__all__ = ["read_points"]


def read_points(path: str | os.PathLike) -> np.ndarray:
    """Points of a ``.csv``/``.txt`` file: ``x,y`` or ``x y`` a line; ``#`` starts a comment; a first line of two
    column names (neither a number, e.g. ``x,y``) is a header and skipped."""
    rows = []
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.readlines()
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: is a folder, not a point file") from None
    except PermissionError:
        raise FormatError(f"{path}: permission denied; make the file readable") from None
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                          "save the points as plain ASCII or UTF-8 text") from None
    first = True  # the first line with fields: it may be the header
    for lineno, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].replace(",", " ").replace(";", " ").split()
        if not text:
            continue
        header, first = first and len(text) == 2 and not any(_is_number(t) for t in text), False
        if header:
            continue
        if len(text) != 2:
            raise FormatError(f"{path}, line {lineno}: expected two coordinates 'x,y' or 'x y', got {len(text)} fields")
        try:
            rows.append([float(text[0]), float(text[1])])
        except ValueError:
            raise FormatError(f"{path}, line {lineno}: non-numeric coordinate in {line.strip()!r}") from None
    if not rows:
        raise BoundaryError(f"{path}: no points in the file")
    return np.array(rows)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
