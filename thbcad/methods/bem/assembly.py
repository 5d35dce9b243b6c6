"""The collocation BEM system for the 2-D Laplace-Dirichlet problem (paper section 5.2-5.3, eqs. (5)-(10)).

Direct formulation, eqs. (5)-(8): for y on the boundary

    alpha(y) h(y) = int G(x, y) dh/dn(x) ds_x - int h(x) dG/dn_x(x, y) ds_x,   G = -log|x - y| / (2 pi),

with ``alpha = 1/2`` at smooth points and ``alpha = theta / (2 pi)`` at a corner of interior angle theta (the
paper's footnote 1).  The boundary ``rho(u)`` and the Dirichlet data ``f(u) = h(rho(u))`` are 1-periodic
splines of degree p (corners are knots of multiplicity p); the flux ``g(u) = dh/dn(rho(u))`` is sought in a
periodic spline space over the same panels.

* **Flux space.**  By default (``flux_space="discontinuous"``) the corner knots of the flux space have
  multiplicity p + 1, so g may jump at corners (it does: the normal turns there).  The two flux B-splines
  that meet at a corner would share the Greville abscissa at the corner; their collocation points are moved
  into their own elements by ``h / (2 p)`` (smooth points, alpha = 1/2).  With ``flux_space="C0"`` the flux
  is continuous, the corner itself is a collocation point and the corner coefficient alpha = theta / (2 pi)
  is used there.
* **Scaling.**  The geometry is translated and scaled internally to a bounding-box diagonal of 1, so the
  logarithmic capacity is below 1 and the single-layer operator is invertible (for the unit circle it would
  not be).  The solution's ``flux`` is the flux of the original problem.

The linear system ``A c = B`` (eq. (10)) is dense with one right-hand side per data component and solved by
one LU factorisation.  Assembly is numpy array arithmetic over (points x panels x quadrature points), in row
chunks so that memory stays bounded; the kernel integrals are in :mod:`.kernels`.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ...errors import BoundaryError, ParameterizationError, SpaceError
from ...geometry.polygon import angle_between
from .evaluation import LaplaceSolution
from .kernels import CHUNK_ENTRIES, TWO_PI, far_kernels, near_integrals, self_integrals
from .panels import BoundaryPanels
from .periodic_spline import AT_BREAK, PeriodicSpline, PeriodicSplineSpace, fit_periodic
from .quadrature import gauss_rule01
from .spaces import corner_fix, periodic_space

__all__ = ["LaplaceBEM"]

#: Smallest signed area (boundary scaled to diagonal 1) of an acceptable counter-clockwise boundary.
MIN_SCALED_AREA = 1e-8
#: A Greville abscissa or knot this close to a corner parameter is at the corner.
AT_CORNER = 1e-13
#: Collocation points this close to a breakpoint are moved onto it (so that the self panels are found exactly).
SNAP_TO_BREAK = 1e-11


class LaplaceBEM:
    """Collocation BEM for ``Laplace h = 0`` in the domain bounded by ``rho``, ``h = f`` on the boundary.

    Parameters
    ----------
    boundary : :class:`PeriodicSpline` rho(u) with values in R^2, counter-clockwise.  Breakpoints of
        multiplicity >= degree are corners (rho may have a kink there), unless the space lists its corners.
    dirichlet : :class:`PeriodicSpline` f(u) (any number of components) over the same space as ``boundary``.
    flux_space : "discontinuous" (default: g may jump at corners) or "C0" (g continuous, corners collocated
        with alpha = interior angle / (2 pi)).
    quad_order : Gauss points per panel (default max(6, p + 4)).
    near_factor : a point closer than ``near_factor`` panel lengths to a panel gets the nearly singular rule.
    near_method : the nearly singular rule of the representation formula, "interp" (product rule) or "graded".

    Construction checks the input and sets up the spaces, the panel quadrature and the collocation points
    (linear in the number of panels).  :meth:`assemble` forms the dense matrices and :meth:`solve` returns
    the :class:`LaplaceSolution` (``flux(u)``, ``evaluate(points)``).  :meth:`from_functions` builds the
    splines from callables.
    """

    def __init__(self, boundary: PeriodicSpline, dirichlet: PeriodicSpline, *, flux_space: str = "discontinuous",
                 quad_order: int | None = None, near_factor: float = 1.5,
                 near_method: str = "interp") -> None:
        space = boundary.space
        _check_input(boundary, dirichlet, flux_space, near_method)
        p = space.degree
        self.degree = p
        self.flux_space_kind = flux_space
        self.near_factor = float(near_factor)
        self.near_method = near_method
        self.quad_order = int(quad_order or max(6, p + 4))
        self.corners = space.corner_parameters()
        self.x0, self.scale = _scaling(boundary)
        self.boundary = boundary
        self.dirichlet = dirichlet
        self.space_f = space
        self.rho = PeriodicSpline(space, (boundary.coefficients - self.x0) * self.scale)
        _check_area(self.rho)
        mult_g = space.multiplicities.copy()
        if flux_space == "discontinuous":
            mult_g[np.isin(space.breaks, self.corners)] = p + 1
        self.space_g = PeriodicSplineSpace(space.breaks, p, mult_g)
        self.panels = BoundaryPanels.tabulate(self.rho, self.space_g, self.quad_order)
        self.collocation = collocation_points(self.space_g, self.corners, flux_space == "discontinuous")
        self.alpha = _interior_angles(self.rho, self.collocation) / TWO_PI
        self.corner_angles = _interior_angles(self.rho, self.corners) if self.corners.size else np.zeros(0)

    @classmethod
    def from_functions(cls, rho: Callable[[np.ndarray], np.ndarray], f: Callable[[np.ndarray], np.ndarray],
                       corners: Sequence[float] = (), elements: int = 64, degree: int = 2,
                       **kwargs) -> "LaplaceBEM":
        """Fit rho and f (callables of u in [0, 1), 1-periodic) by least squares in a periodic spline space.

        The space has ``elements`` panels, distributed over the arcs between consecutive ``corners``
        (parameters) in proportion to their parameter length, uniform on each arc; corner knots have
        multiplicity ``degree`` and the fits interpolate rho and f there.
        """
        space = periodic_space(corners, elements, degree)
        q = 2 * (degree + 1)
        tq, _ = gauss_rule01(q)
        u = (space.a[:, None] + tq[None, :] * space.h[:, None]).ravel()
        fixed_r, fixed_f = corner_fix(space, lambda c: np.asarray(rho(c), float), lambda c: np.asarray(f(c), float))
        R = fit_periodic(space, u, np.asarray(rho(u), float), fixed_r)
        F = fit_periodic(space, u, np.asarray(f(u), float).reshape(u.size, -1), fixed_f)
        return cls(R, F, **kwargs)

    @property
    def num_unknowns(self) -> int:
        """Number of flux coefficients n (size of the dense system)."""
        return self.space_g.num_functions

    # ------------------------------------------------------------------ assembly and solve
    def assemble(self) -> tuple[np.ndarray, np.ndarray]:
        """Collocation matrices: A (single layer on the flux space) and D (double layer on the data space)."""
        sg, sf, pn = self.space_g, self.space_f, self.panels
        Y = self.rho(self.collocation)
        n = Y.shape[0]
        E, Q = pn.weights.shape
        A = np.zeros((n, sg.num_functions))
        D = np.zeros((n, sf.num_functions))
        ks, es, ts = self._self_pairs()
        self_mask = sp.coo_matrix((np.ones(ks.size), (ks, es)), shape=(n, E)).toarray() > 0
        near_k, near_e = [], []
        chunk = max(1, CHUNK_ENTRIES // (E * Q))
        for r0 in range(0, n, chunk):
            r1 = min(n, r0 + chunk)
            G, Dn, near = far_kernels(pn, Y[r0:r1], self.near_factor, skip=self_mask[r0:r1])
            kk, ee = np.nonzero(near)
            near_k.append(kk + r0)
            near_e.append(ee)
            A[r0:r1] = (pn.weighted_g.T @ G.reshape(r1 - r0, -1).T).T
            D[r0:r1] = (pn.weighted_f.T @ Dn.reshape(r1 - r0, -1).T).T
        SG, SD = self_integrals(pn, es, ts)
        np.add.at(A, (ks[:, None], sg.idx[es]), SG)
        np.add.at(D, (ks[:, None], sf.idx[es]), SD)
        nk, ne = np.concatenate(near_k), np.concatenate(near_e)
        if nk.size:
            SG, SD = near_integrals(pn, Y[nk], ne)
            np.add.at(A, (nk[:, None], sg.idx[ne]), SG)
            np.add.at(D, (nk[:, None], sf.idx[ne]), SD)
        return A, D

    def _self_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(collocation index, panel, local parameter) of every collocation point on its own panel(s): a
        point at a breakpoint lies on two panels (t = 0 of the right one, t = 1 of the left one)."""
        e, t = self.space_f.locate(self.collocation)
        k = np.arange(e.size)
        at_start = t < AT_BREAK
        ks = np.concatenate([k, k[at_start]])
        es = np.concatenate([e, (e[at_start] - 1) % self.space_f.num_panels])
        ts = np.concatenate([t, np.ones(at_start.sum())])
        return ks, es, ts

    def solve(self) -> LaplaceSolution:
        """Assemble eq. (10), ``A c = alpha f(v) + D d_f``, and solve all right-hand sides with one LU."""
        A, D = self.assemble()
        fv = self.dirichlet(self.collocation)
        B = self.alpha[:, None] * fv + D @ self.dirichlet.coefficients
        try:
            lu = sla.lu_factor(A, check_finite=True)
        except ValueError as exc:
            raise ParameterizationError("BEM matrix contains non-finite entries; the boundary spline is "
                                        "degenerate (check for repeated or crossing points)") from exc
        c = sla.lu_solve(lu, B, check_finite=False)
        if not np.all(np.isfinite(c)):
            raise ParameterizationError("BEM system is singular; refine the boundary or check the input curve")
        return LaplaceSolution(self, A, B, c)


# ---------------------------------------------------------------------------------------------- set-up
def _check_input(boundary: PeriodicSpline, dirichlet: PeriodicSpline, flux_space: str, near_method: str) -> None:
    space = boundary.space
    if dirichlet.space is not space and not (
            np.array_equal(dirichlet.space.breaks, space.breaks)
            and np.array_equal(dirichlet.space.multiplicities, space.multiplicities)
            and dirichlet.space.degree == space.degree):
        raise SpaceError("boundary and Dirichlet data must be splines over the same periodic space")
    if boundary.coefficients.shape[1] != 2:
        raise BoundaryError("the boundary spline must have values in R^2 (coefficients of shape (n, 2))")
    if flux_space not in ("discontinuous", "C0"):
        raise ParameterizationError(f"flux_space must be 'discontinuous' or 'C0', got {flux_space!r}")
    if near_method not in ("interp", "graded"):
        raise ParameterizationError(f"near_method must be 'interp' or 'graded', got {near_method!r}")


def _scaling(boundary: PeriodicSpline) -> tuple[np.ndarray, float]:
    """Centre x0 and factor of the internal scaling: the box of 9 samples per panel to diagonal 1."""
    space = boundary.space
    uu = space.a[:, None] + np.linspace(0, 1, 9)[None, :] * space.h[:, None]
    pts = boundary(uu.ravel())
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    # np.hypot rather than geometry.polygon.box_diagonal (a norm): the two can differ in the last bit, which
    # would change every result at round-off level
    return 0.5 * (lo + hi), 1.0 / float(np.hypot(*(hi - lo)))


def _check_area(rho: PeriodicSpline) -> None:
    """The signed area 1/2 int (x y' - y x') du of the scaled boundary must be positive (counter-clockwise)."""
    tq, wq = gauss_rule01(8)
    sp_ = rho.space
    u = (sp_.a[:, None] + tq[None, :] * sp_.h[:, None]).ravel()
    w = (wq[None, :] * sp_.h[:, None]).ravel()
    x, d = rho(u), rho(u, 1)
    area = 0.5 * np.sum(w * (x[:, 0] * d[:, 1] - x[:, 1] * d[:, 0]))
    if not area > MIN_SCALED_AREA:
        raise BoundaryError("the boundary curve must be counter-clockwise and enclose a positive area "
                            f"(signed area {area:.3g} after scaling); reverse the point order")


def collocation_points(sg: PeriodicSplineSpace, corners: np.ndarray, discontinuous: bool) -> np.ndarray:
    """Collocation points: the Greville abscissae of the flux space ``sg``, wrapped into the period.

    With a discontinuous flux the two B-splines that meet at a corner share the abscissa at the corner; the
    one that ends there moves by h / (2 p) into its left element, the one that starts there into its right.
    Points within :data:`SNAP_TO_BREAK` of a breakpoint are put on it.
    """
    p = sg.degree
    v = sg.greville()
    if discontinuous:
        T = sg.extended_knots
        j = np.arange(sg.num_functions)
        for c in corners:
            at = np.isclose(sg.wrap(v - c + 0.5) - 0.5, 0.0, atol=AT_CORNER)
            if not np.any(at):
                continue
            ends_here = np.isclose(sg.wrap(T[j + p + 1] - c + 0.5) - 0.5, 0.0, atol=AT_CORNER)
            e_c, _ = sg.locate(np.array([c]))
            h_right = sg.h[e_c[0]]
            h_left = sg.h[(e_c[0] - 1) % sg.num_panels]
            v = np.where(at & ends_here, c - h_left / (2 * p), np.where(at, c + h_right / (2 * p), v))
    v = sg.wrap(v)
    brk = np.append(sg.breaks, sg.breaks[0] + 1.0)
    j = np.clip(np.searchsorted(brk, v), 1, brk.size - 1)
    near_lo = np.abs(v - brk[j - 1]) < SNAP_TO_BREAK
    near_hi = np.abs(v - brk[j]) < SNAP_TO_BREAK
    return sg.wrap(np.where(near_lo, brk[j - 1], np.where(near_hi, brk[j], v)))


def _interior_angles(rho: PeriodicSpline, u: np.ndarray) -> np.ndarray:
    """Interior angle pi - turning angle of rho at parameters u, from its one-sided tangents (pi where rho
    is C1)."""
    left, right = rho.one_sided(u, 1)
    return np.pi - angle_between(left, right)
