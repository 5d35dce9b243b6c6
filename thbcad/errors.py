"""Typed errors of thbcad: every error a user can cause derives from :class:`ThbcadError`.

Each message says what was wrong with the input and what to do about it; the command line prints the message
(no traceback) and exits with status 2.
"""

from __future__ import annotations

__all__ = ["ThbcadError", "SpaceError", "FormatError", "BoundaryError", "SinglePatchError", "ReflexCornerError",
           "TriangleError", "UnsupportedFaceError", "ParameterizationError"]


class ThbcadError(Exception):
    """Base class of every error thbcad raises on purpose."""


class SpaceError(ThbcadError, ValueError):
    """A spline space was asked for with invalid data (degree, knots, cells, evaluation points)."""


class FormatError(ThbcadError, ValueError):
    """A file could not be read: unknown type, malformed XML/JSON, missing fields."""


class BoundaryError(ThbcadError, ValueError):
    """A boundary cannot be parameterized as given (too few points, self-intersection, bad corners...)."""


class SinglePatchError(BoundaryError):
    """No single four-sided patch exists for this boundary, though the face may still be split into patches
    (``auto`` then splits it)."""


class ReflexCornerError(SinglePatchError):
    """A corner going to a corner of the square is reflex (interior angle above 180 degrees): no single regular
    patch exists with these corners, though the face may still be split into patches."""


class TriangleError(SinglePatchError):
    """The boundary has three distinct points (a triangle): one patch needs four corners; a split into patches
    does not."""


class UnsupportedFaceError(ThbcadError, ValueError):
    """A CAD face cannot be turned into one patch (holes, not planar)."""


class ParameterizationError(ThbcadError, RuntimeError):
    """A parameterization method could not produce a result."""
