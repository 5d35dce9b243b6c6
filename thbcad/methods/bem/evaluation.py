"""The solved BEM: the flux and the potential h at interior points by the representation formula (7).

    h(y) = int G(x, y) g(x) ds_x - int f(x) dG/dn_x(x, y) ds_x      (alpha = 1 inside the domain)

Far panels use the panel Gauss rule, summed directly (O(m n)) or by the tree code (:mod:`.tree`, O(m log n));
panels within ``near_factor`` panel lengths of a point use the nearly singular rules: the product rule of
:mod:`.near_field` (default) or the graded subdivision of :func:`.kernels.near_integrals`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ...errors import ParameterizationError
from .kernels import CHUNK_ENTRIES, TWO_PI, far_kernels, near_integrals
from .near_field import HO_NODES, NearInterpolants, near_values
from .panels import BoundaryPanels
from .periodic_spline import PeriodicSpline, PeriodicSplineSpace
from .tree import PanelTree

if TYPE_CHECKING:
    from .assembly import LaplaceBEM

__all__ = ["LaplaceSolution", "TREE_MIN_PANELS", "TREE_MIN_WORK"]

#: "auto" evaluation takes the tree code from this many panels on ...
TREE_MIN_PANELS = 16
#: ... when points x panels x Gauss points exceed this.
TREE_MIN_WORK = 4 * CHUNK_ENTRIES


@dataclass(frozen=True, eq=False)
class LaplaceSolution:
    """The solution of a :class:`LaplaceBEM` problem: ``flux(u)`` and ``evaluate(points)``.

    ``A``, ``B`` are the collocation system ``A c = B`` of eq. (10) and ``flux_coefficients`` its solution c,
    the flux of the internally scaled problem in the flux space.  Returned by :meth:`LaplaceBEM.solve`.
    """

    problem: "LaplaceBEM"
    A: np.ndarray
    B: np.ndarray
    flux_coefficients: np.ndarray

    # ------------------------------------------------------------------ the problem's data
    @property
    def panels(self) -> BoundaryPanels:
        """The problem's scaled boundary at the Gauss points."""
        return self.problem.panels

    @property
    def boundary(self) -> PeriodicSpline:
        """The boundary spline rho (original coordinates)."""
        return self.problem.boundary

    @property
    def dirichlet(self) -> PeriodicSpline:
        """The Dirichlet data f."""
        return self.problem.dirichlet

    @property
    def space_f(self) -> PeriodicSplineSpace:
        """The space of the boundary and the data."""
        return self.problem.space_f

    @property
    def corner_angles(self) -> np.ndarray:
        """Interior angles (radians) at the corners."""
        return self.problem.corner_angles

    @property
    def num_unknowns(self) -> int:
        """Number of flux coefficients n (size of the dense system)."""
        return self.problem.num_unknowns

    # ------------------------------------------------------------------ derived values (computed once)
    @cached_property
    def flux_spline(self) -> PeriodicSpline:
        """The flux g of the scaled problem as a spline over the flux space."""
        return PeriodicSpline(self.problem.space_g, self.flux_coefficients)

    @cached_property
    def charges(self) -> tuple[np.ndarray, np.ndarray]:
        """g ds and f ds at the panel Gauss points: two (E, Q, d) arrays."""
        pn = self.panels
        gq = np.einsum("eqa,ead->eqd", pn.basis_g, self.flux_coefficients[pn.space_g.idx]) * pn.weights[..., None]
        fq = np.einsum("eqa,ead->eqd", pn.basis_f, self.dirichlet.coefficients[pn.space_f.idx]) \
            * pn.weights[..., None]
        return gq, fq

    @cached_property
    def near_interpolants(self) -> NearInterpolants:
        """The panel interpolants of the product rule (built at the first near point)."""
        return NearInterpolants.build(self.panels, self.dirichlet.coefficients, self.flux_coefficients)

    @cached_property
    def tree(self) -> PanelTree:
        """The tree code's panel tree (built at the first tree evaluation)."""
        pn = self.panels
        z = pn.points[..., 0] + 1j * pn.points[..., 1]  # (E, Q)
        tau = (-pn.normals[..., 1] + 1j * pn.normals[..., 0])  # unit tangent (n = -i tau)
        gq, fq = self.charges
        return PanelTree.build(z, tau, gq, fq)

    # ------------------------------------------------------------------ flux and potential
    def flux(self, u: np.ndarray) -> np.ndarray:
        """The flux g(u) = dh/dn(rho(u)) (outward normal) at parameters u: (m, components)."""
        return self.flux_spline(u) * self.problem.scale

    def evaluate(self, points: np.ndarray, method: str = "auto") -> np.ndarray:
        """h at interior points by the representation formula (7) with alpha = 1: (m, components).

        ``method="direct"`` sums over all quadrature points (chunked over points, O(m n)); ``method="tree"``
        uses the tree code for far panels, O(m log n); ``"auto"`` takes the tree when m n is large.  Points
        outside the domain give meaningless values; points exactly on the boundary are not supported.
        """
        Y = (np.asarray(points, float).reshape(-1, 2) - self.problem.x0) * self.problem.scale
        E, Q = self.panels.weights.shape
        if method == "auto":
            method = "tree" if Y.shape[0] * E * Q > TREE_MIN_WORK and E >= TREE_MIN_PANELS else "direct"
        if method == "direct":
            return self._evaluate_direct(Y)
        if method == "tree":
            return self._evaluate_tree(Y)
        raise ParameterizationError(f"method must be 'auto', 'direct' or 'tree', got {method!r}")

    def _evaluate_direct(self, Y: np.ndarray) -> np.ndarray:
        m = Y.shape[0]
        E, Q = self.panels.weights.shape
        gq, fq = self.charges
        ncomp = gq.shape[-1]
        out = np.zeros((m, ncomp))
        gq = gq.reshape(E * Q, ncomp)
        fq = fq.reshape(E * Q, ncomp)
        chunk = max(1, CHUNK_ENTRIES // (E * Q))
        for r0 in range(0, m, chunk):
            r1 = min(m, r0 + chunk)
            G, Dn, near = far_kernels(self.panels, Y[r0:r1], self.problem.near_factor)
            out[r0:r1] = G.reshape(r1 - r0, -1) @ gq - Dn.reshape(r1 - r0, -1) @ fq
            kk, ee = np.nonzero(near)
            if kk.size:
                out += self._near_contrib(Y[r0:r1][kk], ee, r0 + kk, m)
        return out

    def _evaluate_tree(self, Y: np.ndarray) -> np.ndarray:
        out, pp, ee = self.tree.far_field(Y, self.charges[0].shape[-1])
        if pp.size:
            out += self._direct_pairs(Y, pp, ee, Y.shape[0])
        return out

    def _near_contrib(self, y: np.ndarray, e: np.ndarray, target: np.ndarray, m: int) -> np.ndarray:
        """Nearly singular contributions of panels e to h at points y, summed per target index.

        ``near_method="interp"`` (default): the product rule (:func:`.near_field.near_values`); ``"graded"``:
        the graded subdivision of :func:`.kernels.near_integrals` (slower; kept as a reference).
        """
        if self.problem.near_method == "graded":
            SG, SD = near_integrals(self.panels, y, e)
            cg = self.flux_coefficients[self.panels.space_g.idx[e]]
            cf = self.dirichlet.coefficients[self.panels.space_f.idx[e]]
            val = np.einsum("ka,kad->kd", SG, cg) - np.einsum("ka,kad->kd", SD, cf)
        else:
            val = np.zeros((e.size, self.charges[0].shape[-1]))
            step = max(1, CHUNK_ENTRIES // (4 * HO_NODES))
            for s0 in range(0, e.size, step):
                val[s0:s0 + step] = near_values(self.near_interpolants, y[s0:s0 + step], e[s0:s0 + step])
        return np.stack([np.bincount(target, weights=val[:, d], minlength=m) for d in range(val.shape[1])], axis=1)

    def _direct_pairs(self, Y: np.ndarray, pp: np.ndarray, ee: np.ndarray, m: int) -> np.ndarray:
        """Contributions of single panels ee to points pp (Gauss rule, or the near rule when near)."""
        pn = self.panels
        gq, fq = self.charges
        ncomp = gq.shape[-1]
        out = np.zeros((m, ncomp))
        step = max(1, CHUNK_ENTRIES // pn.weights.shape[1])
        for s0 in range(0, pp.size, step):
            p_, e_ = pp[s0:s0 + step], ee[s0:s0 + step]
            dx = pn.points[e_, :, 0] - Y[p_, 0][:, None]
            dy = pn.points[e_, :, 1] - Y[p_, 1][:, None]
            r2 = dx * dx + dy * dy
            near = r2.min(axis=1) < (self.problem.near_factor * pn.lengths[e_]) ** 2
            r2[near] = 1.0
            G = -np.log(r2) / (2 * TWO_PI)
            Dn = -(dx * pn.normals[e_, :, 0] + dy * pn.normals[e_, :, 1]) / r2 / TWO_PI
            val = np.einsum("kq,kqd->kd", G, gq[e_]) - np.einsum("kq,kqd->kd", Dn, fq[e_])
            val[near] = 0.0
            for d in range(ncomp):
                out[:, d] += np.bincount(p_, weights=val[:, d], minlength=m)
            if np.any(near):
                out += self._near_contrib(Y[p_[near]], e_[near], p_[near], m)
        return out
