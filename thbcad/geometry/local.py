"""Working coordinates: the input centred at the origin and scaled to a diagonal near 1.

Every computation on a map runs in these coordinates, whatever the user's: a boundary far from the origin
(offset by 1e12, say) would otherwise be fitted, differentiated and certified on coefficients of size 1e12 whose
differences carry only the last few bits of their doubles. :class:`LocalCoordinates` is the one transform

    x = centre + scale * x_hat,

``centre`` the centre of the axis-aligned bounding box and ``scale`` the power of two nearest to its diagonal
(the diagonal in working coordinates lies in [1/sqrt 2, sqrt 2)). THB functions form a partition of unity, so
the map with coefficients ``centre + scale * c_hat`` is exactly ``centre + scale * s_hat``: det J scales by
scale^2, absolute errors by scale, relative errors not at all.

Why a power of two and not the diagonal itself: multiplying or dividing by 2^k is exact in binary floating
point (short of overflow or underflow), so the only rounding between the two systems is that of adding or
subtracting the centre, and an input scaled by 2^k gives bit for bit the same working coordinates.

:func:`check_representable` refuses a tolerance finer than what the input's doubles can hold.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import BoundaryError

__all__ = ["LocalCoordinates", "REPRESENTABLE_ULPS", "check_representable", "power_of_two_scale"]

#: A relative tolerance ``tol`` of a boundary with bounding-box diagonal D is refused when tol * D is below
#: this many units in the last place u = ``np.spacing(M)`` of the largest coordinate magnitude M of the input.
#: The input points are rounded to u / 2 there already, the map's coefficients written in the user's
#: coordinates to u / 2 as well, and evaluating the map in those coordinates adds about u: about 2 u of the
#: boundary error are round-off, a quarter of the tolerance at 8 u. Measured (a smooth blob of diagonal 2.7
#: offset by 1e12, u = 1.2e-4): the tolerance is met and the map certified down to tol * D = u; below that
#: the fit stalls at about 0.6 u (the input's own rounding) and misses the tolerance.
REPRESENTABLE_ULPS = 8


@dataclass(frozen=True)
class LocalCoordinates:
    """x = centre + scale * x_hat (``scale`` a power of two; see the module docstring)."""

    centre: np.ndarray
    scale: float

    @classmethod
    def of(cls, points: Any, exact_scale: bool = True) -> "LocalCoordinates":
        """The working coordinates of ``points`` (n, 2): centre of their axis-aligned box, and scale the power
        of two nearest to its diagonal D (``exact_scale``) or D itself (for a method whose unit is D = 1).

        Raises:
            BoundaryError: the points have a zero or non-finite bounding box.
        """
        pts = np.asarray(points, dtype=float)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        diagonal = float(np.linalg.norm(hi - lo))
        if not (np.isfinite(diagonal) and diagonal > 0.0):
            raise BoundaryError("the points have a zero or non-finite bounding box")
        return cls((lo + hi) / 2.0, float(power_of_two_scale(diagonal)) if exact_scale else diagonal)

    def to_local(self, x: Any) -> np.ndarray:
        """x_hat = (x - centre) / scale."""
        return (np.asarray(x, dtype=float) - self.centre) / self.scale

    def to_user(self, x_hat: Any) -> np.ndarray:
        """x = centre + scale * x_hat."""
        return np.asarray(x_hat, dtype=float) * self.scale + self.centre

    def spline_to_user(self, spline: Any) -> Any:
        """The map centre + scale * s_hat: the same spline type and space, coefficients mapped (partition of
        unity makes this exact)."""
        return type(spline)(spline.space, self.to_user(spline.coefficients))

    def spline_to_local(self, spline: Any) -> Any:
        """The map (s - centre) / scale in working coordinates."""
        return type(spline)(spline.space, self.to_local(spline.coefficients))

    def curves_to_local(self, curves: Any) -> list:
        """B-spline curves (:class:`~thbcad.geometry.curves.BSplineCurve`) in working coordinates (control points
        mapped: exact for NURBS too)."""
        return [c.transformed(np.eye(2) / self.scale, -self.centre / self.scale) for c in curves]

    def boundary_to_local(self, boundary: Any) -> Any:
        """The :class:`thbcad.Boundary` in working coordinates: points, exact side curves, diagonal and sampling
        deviation mapped; corners, parameters, angles and notes unchanged (they are invariant under the
        similarity)."""
        curves = None if boundary.curves is None else self.curves_to_local(boundary.curves)
        return dataclasses.replace(boundary, points=self.to_local(boundary.points), curves=curves,
                                   diagonal=float(boundary.diagonal) / self.scale,
                                   sampling_deviation=float(boundary.sampling_deviation) / self.scale)


def power_of_two_scale(diagonal: Any) -> np.ndarray:
    """The power of two nearest to each positive ``diagonal`` (in ratio: 2^k with diagonal / 2^k in
    [1/sqrt 2, sqrt 2)), the scale of :class:`LocalCoordinates`."""
    mantissa, exponent = np.frexp(np.asarray(diagonal, dtype=float))  # diagonal = mantissa 2^exponent, [1/2, 1)
    return np.ldexp(1.0, np.where(mantissa >= math.sqrt(0.5), exponent, exponent - 1))


def check_representable(points: Any, tol: float, diagonal: float, frame: Any = None) -> None:
    """Refuse a relative tolerance ``tol`` (of a box ``diagonal``) finer than the input's doubles can hold:
    tol * diagonal < REPRESENTABLE_ULPS * spacing(M), M the largest coordinate magnitude of ``points`` (n, 2), or
    with the ``frame`` of a CAD face (:class:`~thbcad.geometry.frame.PlaneFrame`) of their 3-D places
    ``frame.to_3d(points)``: the face's 2-D coordinates are small, the model's doubles may not be.

    Raises:
        BoundaryError: saying how far apart the doubles are there and what to do.
    """
    xyz = np.asarray(points if frame is None else frame.to_3d(points), dtype=float)
    magnitude = float(np.abs(xyz).max())
    floor = REPRESENTABLE_ULPS * float(np.spacing(magnitude)) / float(diagonal)
    if tol < floor:
        raise BoundaryError(
            f"tol {tol:g} is below what the input's coordinates can represent: they reach {magnitude:.3g}, where "
            f"doubles are {float(np.spacing(magnitude)):.2g} apart, and tol x diagonal ({diagonal:.3g}) is "
            f"{tol * diagonal:.2g}, less than {REPRESENTABLE_ULPS} of those steps; shift the coordinates near "
            f"the origin (subtract the centre of the part) or loosen tol to at least {floor:.2g}")
