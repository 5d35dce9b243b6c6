"""The scaled boundary at the panels' Gauss points: the data every kernel integral of the BEM reads.

Panel e is the knot span e of the boundary space; on it the boundary rho, the unit outward normal, the
arc-length weights and the local B-splines of the data space (f) and of the flux space (g) are tabulated at
the panel Gauss rule (paper section 5.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ...errors import BoundaryError
from .periodic_spline import PeriodicSpline, PeriodicSplineSpace, eval_poly
from .quadrature import gauss_rule01

__all__ = ["BoundaryPanels", "MIN_SPEED"]

#: |rho'(u)| below this at a Gauss point (boundary scaled to diagonal 1) is a cusp or repeated points.
MIN_SPEED = 1e-12


@dataclass(frozen=True, eq=False)
class BoundaryPanels:
    """The boundary rho (scaled) tabulated at ``quad_order`` Gauss points per panel.

    Attributes (E panels, Q points): ``rho`` the scaled boundary, ``space_f`` its space (and the data's),
    ``space_g`` the flux space; ``tq`` the Gauss nodes on [0, 1]; ``points`` (E, Q, 2) and ``normals`` (E, Q,
    2) the boundary points and unit outward normals; ``weights`` (E, Q) the arc-length weights and ``lengths``
    (E,) the panel lengths; ``centres`` and ``radii`` (E,) a disk enclosing each panel; ``basis_g`` and
    ``basis_f`` (E, Q, p+1) the local B-splines; ``weighted_g`` and ``weighted_f`` the sparse (E Q, n) matrices
    of B-spline times weight, which map kernel values at the Gauss points to collocation-matrix rows.
    """

    rho: PeriodicSpline
    space_f: PeriodicSplineSpace
    space_g: PeriodicSplineSpace
    quad_order: int
    tq: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    lengths: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    basis_g: np.ndarray
    basis_f: np.ndarray
    weighted_g: sp.csc_matrix
    weighted_f: sp.csc_matrix

    @classmethod
    def tabulate(cls, rho: PeriodicSpline, space_g: PeriodicSplineSpace, quad_order: int) -> "BoundaryPanels":
        """Tabulate the scaled boundary ``rho`` and the two spaces at the ``quad_order``-point Gauss rule."""
        sg, sf, P = space_g, rho.space, rho.poly
        tq, wq = gauss_rule01(quad_order)
        E, Q = sf.num_panels, tq.size
        t = np.broadcast_to(tq, (E, Q))
        e = np.broadcast_to(np.arange(E)[:, None], (E, Q))
        xq = eval_poly(P[e], t)  # (E, Q, 2)
        d = eval_poly(P[e], t, sf.h[e], 1)
        speed = np.hypot(d[..., 0], d[..., 1])
        if np.any(speed < MIN_SPEED):
            raise BoundaryError("the boundary spline has a vanishing derivative (a cusp or repeated points); "
                                "remove duplicate boundary points")
        nq = np.stack([d[..., 1], -d[..., 0]], axis=-1) / speed[..., None]
        jw = speed * sf.h[:, None] * wq[None, :]  # arc-length weights
        ends = np.stack([eval_poly(P, np.zeros(E)), eval_poly(P, np.ones(E))], axis=1)  # (E, 2, 2)
        pc = 0.5 * (ends[:, 0] + ends[:, 1])
        pr = np.max(np.hypot(*(np.concatenate([xq, ends], axis=1) - pc[:, None]).transpose(2, 0, 1)), axis=1)
        Bg = sg.local_basis(e, t)  # (E, Q, p+1)
        Bf = sf.local_basis(e, t)
        return cls(rho=rho, space_f=sf, space_g=sg, quad_order=int(quad_order), tq=tq, points=xq, normals=nq,
                   weights=jw, lengths=jw.sum(axis=1), centres=pc, radii=pr, basis_g=Bg, basis_f=Bf,
                   weighted_g=_weighted_basis(Bg, jw, sg), weighted_f=_weighted_basis(Bf, jw, sf))


def _weighted_basis(B: np.ndarray, jw: np.ndarray, space: PeriodicSplineSpace) -> sp.csc_matrix:
    """Sparse (E Q, n) matrix: row (e, q) holds the local B-splines of panel e at node q times the weight."""
    E, Q = jw.shape
    rows = np.repeat(np.arange(E * Q), space.degree + 1)
    return sp.csc_matrix(((B * jw[..., None]).ravel(), (rows, np.repeat(space.idx, Q, axis=0).ravel())),
                         shape=(E * Q, space.num_functions))
