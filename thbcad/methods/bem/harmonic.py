"""The harmonic map h: Omega -> [0, 1]^2 of the indirect method, computed by the BEM (paper section 5.2).

h solves Laplace h = 0 in Omega with h on the boundary a homeomorphism onto the boundary of the unit square
(corners to corners); by Rado-Kneser-Choquet it is univalent.  :func:`harmonic_map` takes a sampled boundary
ring and its images, :func:`harmonic_map_from_curves` four exact polynomial side curves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ...errors import BoundaryError, SpaceError
from ...geometry.polygon import box_diagonal, signed_area
from ...geometry.square import CORNERS
from ...tolerances import TINY
from .assembly import LaplaceBEM
from .evaluation import LaplaceSolution
from .periodic_spline import fit_periodic
from .spaces import corner_fix, curve_boundary_space, periodic_space

__all__ = ["HarmonicMap", "harmonic_map", "harmonic_map_from_curves"]

#: A boundary segment shorter than this times the longest one joins coinciding points.
COINCIDENT_SEGMENT = 1e-14
#: Largest distance of a target from the boundary of the unit square, and of a corner target from its corner.
SQUARE_TOL = 1e-9
#: Samples per side at which the exact curves are compared with rho (fit_deviation).
DEVIATION_SAMPLES = 256


@dataclass(frozen=True, eq=False)
class HarmonicMap:
    """The harmonic map h: Omega -> [0, 1]^2 computed by :class:`LaplaceBEM` (paper section 5.2).

    ``bem`` is the solved BEM, ``corner_parameters`` the BEM parameters of the four corners,
    ``sample_parameters`` those of the boundary samples (the breakpoints for exact curves).  From exact side
    curves also: ``kink_parameters`` (kinks inside sides), ``side_breaks`` (side k is [s_k, s_k+1]) and
    ``fit_deviation``, the largest distance (relative to the diagonal) between rho and the curves at check
    points (round-off).
    """

    bem: LaplaceSolution
    corner_parameters: np.ndarray
    sample_parameters: np.ndarray
    kink_parameters: np.ndarray | None = None
    side_breaks: np.ndarray | None = None
    fit_deviation: float | None = None

    def evaluate(self, xy: np.ndarray) -> np.ndarray:
        """h at interior points xy (m, 2) -> (m, 2) points of the unit square."""
        return self.bem.evaluate(xy)

    __call__ = evaluate

    def boundary(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fitted boundary rho(u) and its image f(u) on the square: two (m, 2) arrays."""
        return self.bem.boundary(u), self.bem.dirichlet(u)


def harmonic_map(points: np.ndarray, targets: np.ndarray, corners: Sequence[int], elements: int | None = None,
                 degree: int = 2, **kwargs) -> HarmonicMap:
    """Harmonic map of the domain bounded by the CCW ring ``points`` onto [0, 1]^2 (paper section 5).

    ``points`` (n, 2) is the boundary ring without a repeated closing point, ``targets`` (n, 2) the images of
    the points on the boundary of the unit square and ``corners`` the 4 indices of the points mapped to
    (0, 0), (1, 0), (1, 1), (0, 1).  The boundary and the data are fitted by least squares at chord-length
    parameters (u = 0 at the first corner) in a periodic spline space of ``degree`` with ``elements`` panels
    (default ``clip(n // 2, 16, 1000)``), interpolating at the corners.  Extra keyword arguments go to
    :class:`LaplaceBEM`.
    """
    X = np.asarray(points, float)
    Tg = np.asarray(targets, float)
    seg = _check_ring(X, Tg)
    n = X.shape[0]
    ci = _check_corners(corners, Tg, n)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    u = np.mod((cum[:-1] - cum[ci[0]]) / total, 1.0)
    uc = np.mod((cum[ci] - cum[ci[0]]) / total, 1.0)
    if elements is None:
        elements = int(np.clip(n // 2, 16, 1000))
    space = periodic_space(uc, elements, degree)
    e, _ = space.locate(u)
    if np.bincount(e, minlength=space.num_panels).min() < 1:
        raise BoundaryError(f"{elements} elements are too many for {n} boundary points (an element holds no "
                            "sample); pass fewer elements")
    fr, ff = corner_fix(space, lambda c: X[ci], lambda c: Tg[ci])
    try:
        R = fit_periodic(space, u, X, fr)
        F = fit_periodic(space, u, Tg, ff)
    except SpaceError as exc:
        raise BoundaryError(str(exc)) from exc
    return HarmonicMap(LaplaceBEM(R, F, **kwargs).solve(), uc, u)


def _check_ring(X: np.ndarray, Tg: np.ndarray) -> np.ndarray:
    """Check the ring and its targets (finite, no repeated points, counter-clockwise, targets on the square's
    boundary); return the segment lengths."""
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 8:
        raise BoundaryError(f"boundary points must be an (n, 2) array with n >= 8, got shape {X.shape}")
    if Tg.shape != X.shape:
        raise BoundaryError(f"targets must have the shape of points {X.shape}, got {Tg.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Tg))):
        raise BoundaryError("boundary points and targets must be finite")
    n = X.shape[0]
    seg = np.hypot(*np.diff(np.vstack([X, X[:1]]), axis=0).T)
    if np.any(seg <= COINCIDENT_SEGMENT * max(seg.max(), TINY)):
        i = int(np.argmin(seg))
        raise BoundaryError(f"boundary points {i} and {(i + 1) % n} coincide; remove repeated points "
                            "(the ring must not repeat its first point at the end)")
    area = signed_area(X)
    if area <= 0:
        raise BoundaryError("boundary points must be ordered counter-clockwise (signed area "
                            f"{area:.3g} <= 0); reverse them")
    on_side = np.min(np.stack([Tg[:, 0], 1 - Tg[:, 0], Tg[:, 1], 1 - Tg[:, 1]]), axis=0)
    if np.max(np.abs(on_side)) > SQUARE_TOL or Tg.min() < -SQUARE_TOL or Tg.max() > 1 + SQUARE_TOL:
        raise BoundaryError("targets must lie on the boundary of the unit square [0, 1]^2")
    return seg


def _check_corners(corners: Sequence[int], Tg: np.ndarray, n: int) -> np.ndarray:
    """The 4 corner indices as an array: distinct, in counter-clockwise order, with the square's corners as
    targets."""
    ci = np.asarray(corners).ravel()
    if ci.size != 4 or not np.issubdtype(ci.dtype, np.integer) or np.any(ci < 0) or np.any(ci >= n) \
            or np.unique(ci).size != 4:
        raise BoundaryError(f"corners must be 4 distinct point indices in 0..{n - 1}, got {corners!r}")
    shifted = np.mod(ci - ci[0], n)
    if np.any(np.diff(shifted) <= 0):
        raise BoundaryError("corner indices must follow the counter-clockwise order of the points "
                            "((0,0), (1,0), (1,1), (0,1))")
    if not np.allclose(Tg[ci], CORNERS, atol=SQUARE_TOL):
        raise BoundaryError("targets of the corners must be (0,0), (1,0), (1,1), (0,1) in this order")
    return ci


def harmonic_map_from_curves(curves: Sequence, elements: int = 400, degree: int = 2, grading: int = 4,
                             **kwargs) -> HarmonicMap:
    """Harmonic map onto [0, 1]^2 of the domain bounded by four exact polynomial side curves (paper section 5).

    The BEM geometry and data are the curves themselves (:func:`curve_boundary_space`): no fitting error, and
    kinks inside sides are breakpoints where the flux may jump.  Extra keyword arguments go to
    :class:`LaplaceBEM`.
    """
    cb = curve_boundary_space(curves, elements, degree, grading)
    s_k = cb.side_breaks
    tt = np.linspace(0, 1, DEVIATION_SAMPLES + 1)[:-1]
    uc = np.concatenate([s_k[k] + (s_k[k + 1] - s_k[k]) * tt for k in range(4)])
    exact = np.vstack([np.asarray(c.evaluate(tt), float)[:, :2] for c in curves])
    deviation = float(np.max(np.linalg.norm(cb.rho(uc) - exact, axis=1)) / box_diagonal(exact))
    return HarmonicMap(LaplaceBEM(cb.rho, cb.f, **kwargs).solve(), cb.corner_u, cb.space.breaks,
                       kink_parameters=cb.kink_u, side_breaks=s_k, fit_deviation=deviation)
