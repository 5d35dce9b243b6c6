"""Numerical tolerances shared across the package, each named once with what it bounds and why.

Relative tolerances (``*_RTOL``) multiply a scale of the quantity compared (a bounding-box diagonal, the
largest coefficient, the largest value of a set); a tolerance specific to one algorithm stays a named
constant of its module. Double precision has unit round-off u = 2^-53 ~ 1.1e-16; the levels below are
chosen as multiples of u that the compared quantities' computations stay within.

This module imports nothing from :mod:`thbcad` (it is the bottom layer), so every module may import it.
"""

from __future__ import annotations

__all__ = ["TINY", "ULP_RTOL", "STRICT_RTOL", "EXACT_RTOL", "ROUNDOFF_RTOL", "CERTIFICATE_RTOL", "FIT_RTOL"]

#: Floor that keeps a division or a logarithm finite (``max(x, TINY)``) when x may be 0; it has no
#: magnitude meaning (any positive normal double far below every real scale would do).
TINY = 1e-300

#: Relative level of "equal up to a few dozen ulps": values that are exact up to their representation (a
#: parameter domain that should be [0, 1], zero-area triangles of collinear points relative to the largest
#: area). About 90 u: a handful of roundings of operands of that size.
ULP_RTOL = 1e-14

#: Relative level of "equal to round-off after a few operations": coordinates read from a file or cell bounds
#: compared with each other (e.g. a z coordinate constant up to print/parse round-off, a cell inside another
#: up to its bounds' round-off). About 1e4 u: leaves room for sums of a few thousand terms.
STRICT_RTOL = 1e-12

#: Relative deviation above which an exact construction is reported as a bug (the THB map converted to
#: tensor patches or to boundary curves must reproduce itself): exact in exact arithmetic, so only the
#: round-off of evaluating both sides remains, far below this; a real error (a wrong knot, a missing
#: function) is far above it.
EXACT_RTOL = 1e-10

#: Relative round-off level of geometric equality checks after computation (two points, curve ends or
#: coefficient sets that should coincide: segment joints of an outline, a spline restricted to a finer space,
#: an affine placement): evaluations and least-squares solves accumulate round-off of up to about 1e7 u on
#: well-scaled inputs, and a genuine difference is orders of magnitude larger.
ROUNDOFF_RTOL = 1e-9

#: Relative round-off threshold of the regularity certificate (:func:`thbcad.quality.certify_regularity`): a
#: cell is certified only if the Bernstein coefficients of det J exceed CERTIFICATE_RTOL times the largest
#: |s_u| |s_v| of the cell. Covers the derivatives' round-off on coefficients up to ~1e4 times the cell's
#: extent (a translated geometry) and of the conversion; angles below ~1e-9 rad are left undecided.
CERTIFICATE_RTOL = 1e-9

#: Default relative tolerance of an approximating export (one tensor B-spline patch fitted to the THB map,
#: :func:`thbcad.export.patches.fit_single_patch`, and the STEP/face exports built on it), relative to the
#: map's size: small beside the boundary tolerances the parameterization methods are run with (1e-3 to 1e-5
#: of the diagonal), so the fit adds little to the map's own boundary error.
FIT_RTOL = 1e-6
