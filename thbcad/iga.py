"""Galerkin isogeometric analysis (IGA) on a THB-spline parameterization s: [0, 1]^2 -> Omega.

The paper (Falini, Speh & Juttler 2015, section 6) closes by solving the heat equation

    u_t = Delta u + f  on Omega x [0, T],      u = g  on dOmega x [0, T]

on its parameterizations (Figures 3 and 12).  This module does that with the THB space of the map (or a
refinement of it) as the discrete space, in the isoparametric fashion of Hughes, Cottrell & Bazilevs (2005):
a discrete function is u_h(s(u, v)) = sum_i c_i N_i(u, v), with N_i the THB functions on the parameter domain.

Assembly (every integral is pulled back to [0, 1]^2 and summed by Gauss rules on the leaf cells, where both
the map and the N_i are polynomials):

    grad_x N_i = J^{-T} (dN_i/du, dN_i/dv),      dx = |det J| du dv,
    K = Bx^T W Bx + By^T W By   (stiffness,  K_ij = int grad N_i . grad N_j dx),
    M = B^T W B                 (mass,       M_ij = int N_i N_j dx),
    F = B^T W f(s(uv))          (load,       F_i  = int f N_i dx),

with B, Bx, By the sparse (points x functions) matrices of the values and physical derivatives at the Gauss
points and W = diag(w_k |det J(uv_k)|).  Dirichlet data are imposed strongly: the coefficients of the
functions that do not vanish on the boundary of [0, 1]^2 are the L2 projection of g onto their traces (1-D
Gauss rules on the leaf-cell edges on the boundary, arc-length weights |s_u| or |s_v|); the other
(interior) coefficients are the unknowns.

Time stepping of M u' + K u = F is the theta scheme (theta = 1 implicit Euler, theta = 1/2 Crank-Nicolson)
on the interior block, with one sparse LU factorisation of M_II + theta dt K_II reused for every step.

A map that folds (det J <= 0 somewhere) does not parameterize its image; the Galerkin system on it has no
meaning, so :class:`IGAProblem` refuses it (Bernstein certificate of :func:`thbcad.quality.certify_regularity`,
with a dense det J sampling where the certificate is undecided).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, NamedTuple, Sequence, Union

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ParameterizationError, SpaceError
from .splines import THBSpace, THBSpline
from .splines.quadrature import gauss_rule
from .tolerances import STRICT_RTOL

__all__ = [
    "IGAProblem",
    "PoissonResult",
    "HeatResult",
    "Errors",
    "check_regular",
    "poisson",
    "heat",
    "solution_at",
    "march_theta",
]

#: A datum of the PDE: a constant, or a vectorised callable of the physical coordinates f(x, y)
#: (for the heat equation also f(x, y, t)).
Datum = Union[float, Callable[..., np.ndarray]]

_FOLD_HINT = "analysis on it is meaningless; repair it with --method nonlinear/indirect"
#: Relative accuracy of the Lanczos estimates (``eigsh``) of the extreme eigenvalues in the condition number:
#: a condition number is an order of magnitude, six digits are plenty.
EIGEN_RTOL = 1e-6


class Errors(NamedTuple):
    """Errors of a discrete solution against an exact one: L2 norm, H1 seminorm and full H1 norm."""

    l2: float
    h1_seminorm: float
    h1: float


# --------------------------------------------------------------------------------------------------------
# data helpers
# --------------------------------------------------------------------------------------------------------


def _arity(fn: Callable) -> int:
    """Number of positional parameters a callable accepts (2 or 3 here); 2 when it cannot be told."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return 2
    if any(p.kind == p.VAR_POSITIONAL for p in params):
        return 3
    return sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty for p in params)


def _values(datum: Datum | None, x: np.ndarray, t: float | None = None) -> np.ndarray:
    """Values of a datum (constant, f(x, y) or f(x, y, t)) at physical points x (n, 2)."""
    n = x.shape[0]
    if datum is None:
        return np.zeros(n)
    if not callable(datum):
        return np.full(n, float(datum))
    if t is not None and _arity(datum) >= 3:
        out = datum(x[:, 0], x[:, 1], t)
    else:
        out = datum(x[:, 0], x[:, 1])
    out = np.broadcast_to(np.asarray(out, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(out)):
        raise ParameterizationError("a PDE datum returned NaN or infinite values: check f, g or the initial state")
    return out


def _time_dependent(datum: Datum | None) -> bool:
    return callable(datum) and _arity(datum) >= 3


# --------------------------------------------------------------------------------------------------------
# regularity check
# --------------------------------------------------------------------------------------------------------


def check_regular(geometry: THBSpline, samples: int = 8) -> int:
    """Refuse a folded map; return the orientation (+1 or -1) of a regular one.

    det J of a THB map is a polynomial on every leaf cell; :func:`thbcad.quality.certify_regularity` proves
    its sign from the Bernstein coefficients.  A map whose det J is negative everywhere (a mirrored but
    injective map) is accepted with orientation -1 (the assembly uses |det J|).  Where the certificate is
    undecided (det J tiny against |s_u||s_v|), a dense ``samples`` x ``samples`` grid per leaf cell decides.

    Raises:
        ParameterizationError: det J <= 0 somewhere (the map folds or degenerates).
    """
    from . import quality

    if not isinstance(geometry, THBSpline) or geometry.dim != 2:
        raise SpaceError("the geometry must be a planar THBSpline map (dim 2)")
    stats = quality.sample_jacobian(geometry, samples=samples)
    orientation = -1 if stats.max_det_j < 0 else 1
    mapped = geometry if orientation == 1 else THBSpline(geometry.space, geometry.coefficients[:, ::-1])
    cert = quality.certify_regularity(mapped)
    if cert.certified_regular:
        return orientation
    n_leaf = geometry.space.num_leaf_cells
    if np.any(cert.proven_singular):
        k = int(np.argmin(cert.witness_values))
        u, v = cert.witnesses[k]
        raise ParameterizationError(
            f"the map folds (det J <= 0 at (u, v) = ({u:.6g}, {v:.6g}), det J = "
            f"{orientation * cert.witness_values[k]:.3g}; {int(np.count_nonzero(cert.proven_singular))} of "
            f"{n_leaf} leaf cells are singular), {_FOLD_HINT}"
        )
    dense = quality.sample_jacobian(mapped, samples=max(samples, 4 * (max(geometry.space.degree) + 1)))
    if dense.num_nonpositive:
        u, v = dense.argmin
        raise ParameterizationError(
            f"the map folds (det J <= 0 at (u, v) = ({u:.6g}, {v:.6g}), det J = "
            f"{orientation * dense.min_det_j:.3g}; {dense.num_nonpositive} of {dense.num_samples} samples), "
            f"{_FOLD_HINT}"
        )
    return orientation


# --------------------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------------------


def solution_at(solution: THBSpline, params: np.ndarray) -> np.ndarray:
    """Values (n,) of a scalar THB field at parameter points (n, 2) of [0, 1]^2."""
    if solution.dim != 1:
        raise SpaceError(f"solution_at needs a scalar field (dim 1); got dim {solution.dim}")
    return solution.evaluate(np.asarray(params, dtype=float))[:, 0]


@dataclass
class PoissonResult:
    """Solution of -Delta u = f, u = g: ``solution`` is a scalar THBSpline on the parameter domain."""

    problem: "IGAProblem"
    solution: THBSpline

    @property
    def condition_number(self) -> float:
        """Spectral condition number of the interior stiffness block K_II (see :attr:`IGAProblem.condition_number`)."""
        return self.problem.condition_number

    def solution_at(self, params: np.ndarray) -> np.ndarray:
        """u_h at parameter points (n, 2); the physical points are ``problem.geometry.evaluate(params)``."""
        return solution_at(self.solution, params)


@dataclass
class HeatResult:
    """Snapshots of the heat equation: ``solutions[k]`` (scalar THBSpline) at ``times[k]`` after ``steps[k]`` steps."""

    problem: "IGAProblem"
    times: np.ndarray
    steps: np.ndarray
    solutions: list[THBSpline] = field(repr=False)
    method: str = "implicit_euler"

    @property
    def final(self) -> THBSpline:
        return self.solutions[-1]

    @property
    def condition_number(self) -> float:
        return self.problem.condition_number

    def solution_at(self, params: np.ndarray, index: int = -1) -> np.ndarray:
        """Snapshot ``index`` (default the last) at parameter points (n, 2)."""
        return solution_at(self.solutions[index], params)


# --------------------------------------------------------------------------------------------------------
# the discretisation
# --------------------------------------------------------------------------------------------------------


class IGAProblem:
    """Galerkin IGA on a regular THB map: stiffness, mass, load, Dirichlet projection and solvers (section 6).

    Args:
        geometry: the planar THB map s (dim 2).
        space: the discrete space (default the map's own space); it must refine the map's space, i.e. every
            leaf cell of ``space`` lies inside one leaf cell of the map, and have the same degree.
        order: Gauss points per direction and leaf cell (default (p + 1, q + 1)).
        check: certify the map first and refuse a folded one (:func:`check_regular`).

    Example:
        >>> from thbcad import THBSpace, THBSpline
        >>> square = THBSpline.fit_identity(THBSpace(degree=(2, 2), elements=(4, 4)))
        >>> result = IGAProblem(square).solve_poisson(f=-4.0, g=lambda x, y: x**2 + y**2)
        >>> bool(abs(result.solution_at([[0.5, 0.5]])[0] - 0.5) < 1e-10)
        True
    """

    def __init__(
        self,
        geometry: THBSpline,
        space: THBSpace | None = None,
        order: Sequence[int] | None = None,
        check: bool = True,
    ):
        if not isinstance(geometry, THBSpline) or geometry.dim != 2:
            raise SpaceError("the geometry must be a planar THBSpline map (dim 2)")
        self.geometry = geometry
        self.space = geometry.space if space is None else space
        if self.space is not geometry.space:
            self._check_nested()
        p, q = self.space.degree
        self.order = (p + 1, q + 1) if order is None else (int(order[0]), int(order[1]))
        self.orientation = check_regular(geometry) if check else 1
        n = self.space.num_functions
        self.boundary = self.space.boundary_functions()
        mask = np.ones(n, dtype=bool)
        mask[self.boundary] = False
        self.interior = np.flatnonzero(mask)
        self._assemble()

    # ---- set-up ---------------------------------------------------------------------------------------
    def _check_nested(self) -> None:
        space, gspace = self.space, self.geometry.space
        if tuple(space.degree) != tuple(gspace.degree):
            raise SpaceError(
                f"the analysis space has degree {space.degree} but the map {gspace.degree}: use the map's degree"
            )
        b = space.cell_bounds(space.leaf_cells())
        centre = np.column_stack([(b[:, 0] + b[:, 1]) / 2, (b[:, 2] + b[:, 3]) / 2])
        g = gspace.cell_bounds(gspace.leaf_cells())[gspace.locate(centre)]
        tol = STRICT_RTOL  # bounds of cells in [0, 1]^2 of two spaces: equal up to the knots' round-off
        inside = (b[:, 0] >= g[:, 0] - tol) & (b[:, 1] <= g[:, 1] + tol) & (b[:, 2] >= g[:, 2] - tol) & (
            b[:, 3] <= g[:, 3] + tol
        )
        if not np.all(inside):
            raise SpaceError(
                f"{int(np.count_nonzero(~inside))} leaf cells of the analysis space cross cells of the map: "
                "pass a refinement of the map's space (space.refine(...)), not a coarser or different mesh"
            )

    def _geometry_terms(self, uv: np.ndarray):
        """Physical points, det J and the derivatives of s at parameter points."""
        su, sv = self.geometry.derivatives(uv, ((1, 0), (0, 1)))
        det = su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
        return su, sv, det

    def _assemble(self) -> None:
        uv, w = gauss_rule(self.space, self.order)
        B, Bu, Bv = self.space.basis(uv, ((0, 0), (1, 0), (0, 1)))
        su, sv, det = self._geometry_terms(uv)
        if np.any(self.orientation * det <= 0):
            k = int(np.argmin(self.orientation * det))
            raise ParameterizationError(
                f"the map folds (det J <= 0 at (u, v) = ({uv[k, 0]:.6g}, {uv[k, 1]:.6g}), det J = {det[k]:.3g}), "
                f"{_FOLD_HINT}"
            )
        # J^{-T} (d/du, d/dv): d/dx = (y_v d/du - y_u d/dv) / det,  d/dy = (-x_v d/du + x_u d/dv) / det
        Bx = sp.diags(sv[:, 1] / det) @ Bu - sp.diags(su[:, 1] / det) @ Bv
        By = sp.diags(-sv[:, 0] / det) @ Bu + sp.diags(su[:, 0] / det) @ Bv
        wd = w * np.abs(det)
        W = sp.diags(wd)
        self.stiffness: sp.csr_matrix = (Bx.T @ W @ Bx + By.T @ W @ By).tocsr()
        self.mass: sp.csr_matrix = (B.T @ W @ B).tocsr()
        self._quad = (uv, wd, B)
        self._points = self.geometry.evaluate(uv)

    @cached_property
    def _boundary_rule(self):
        """1-D Gauss points on the leaf-cell edges on the boundary of [0, 1]^2 with arc-length weights."""
        space = self.space
        b = space.cell_bounds(space.leaf_cells())
        k = max(space.degree) + 2
        x, wx = np.polynomial.legendre.leggauss(k)
        pts, wts, along = [], [], []
        # (fixed coordinate index, fixed value, bound columns of the running coordinate)
        for fixed, value, (lo_c, hi_c), sel in (
            (1, 0.0, (0, 1), b[:, 2] == 0.0),
            (0, 1.0, (2, 3), b[:, 1] == 1.0),
            (1, 1.0, (0, 1), b[:, 3] == 1.0),
            (0, 0.0, (2, 3), b[:, 0] == 0.0),
        ):
            lo, hi = b[sel, lo_c], b[sel, hi_c]
            s = (lo[:, None] + (hi - lo)[:, None] * (x[None, :] + 1) / 2).ravel()
            ws = ((hi - lo)[:, None] / 2 * wx[None, :]).ravel()
            p = np.empty((s.size, 2))
            p[:, fixed] = value
            p[:, 1 - fixed] = s
            pts.append(p)
            wts.append(ws)
            along.append(np.full(s.size, 1 - fixed))
        uv = np.concatenate(pts)
        w = np.concatenate(wts)
        along = np.concatenate(along)
        su, sv = self.geometry.derivatives(uv, ((1, 0), (0, 1)))
        speed = np.where(along == 0, np.linalg.norm(su, axis=1), np.linalg.norm(sv, axis=1))
        E = space.evaluate(uv)[:, self.boundary].tocsc()
        Wb = sp.diags(w * speed)
        lhs = (E.T @ Wb @ E).tocsc()
        return self.geometry.evaluate(uv), E.T @ Wb, spla.splu(lhs)

    # ---- public pieces --------------------------------------------------------------------------------
    @property
    def num_dofs(self) -> int:
        """Number of unknown (interior) coefficients."""
        return int(self.interior.size)

    @property
    def num_functions(self) -> int:
        """Number of coefficients, boundary ones included."""
        return int(self.space.num_functions)

    def load_vector(self, f: Datum | None, t: float | None = None) -> np.ndarray:
        """F_i = int_Omega f N_i dx (f a constant or f(x, y) / f(x, y, t) at physical points)."""
        uv, wd, B = self._quad
        return B.T @ (wd * _values(f, self._points, t))

    def dirichlet_coefficients(self, g: Datum | None, t: float | None = None) -> np.ndarray:
        """Coefficients of the boundary functions: the L2 projection of g onto their traces on dOmega."""
        if g is None:
            return np.zeros(self.boundary.size)
        if not callable(g):
            return np.full(self.boundary.size, float(g))  # partition of unity: exact for a constant
        x, EtW, lu = self._boundary_rule
        return lu.solve(EtW @ _values(g, x, t))

    def project(self, u0: Datum, boundary: np.ndarray | None = None) -> np.ndarray:
        """L2 projection of u0 (constant, u0(x, y) or u0(x, y, t) at t = 0) onto the space; with ``boundary``
        coefficients given, onto the interior functions only (the boundary ones fixed)."""
        if not callable(u0) and boundary is None:
            return np.full(self.space.num_functions, float(u0))
        rhs = self.load_vector(u0, 0.0)
        c = np.zeros(self.space.num_functions)
        if boundary is None:
            c[:] = spla.spsolve(self.mass.tocsc(), rhs)
            return c
        c[self.boundary] = boundary
        I = self.interior
        if I.size:
            rhs_i = rhs[I] - self.mass[I][:, self.boundary] @ boundary
            c[I] = spla.spsolve(self.mass[I][:, I].tocsc(), rhs_i)
        return c

    @cached_property
    def _blocks(self):
        I, Bd = self.interior, self.boundary
        K, M = self.stiffness, self.mass
        return K[I][:, I].tocsc(), K[I][:, Bd].tocsr(), M[I][:, I].tocsc(), M[I][:, Bd].tocsr()

    @cached_property
    def condition_number(self) -> float:
        """Spectral condition number lambda_max / lambda_min of the interior stiffness block K_II.

        Both extreme eigenvalues by Lanczos (scipy eigsh): the largest of K_II, the smallest as the inverse of
        the largest of K_II^{-1} applied through one sparse LU factorisation.  Dense for tiny systems.
        """
        Kii = self._blocks[0]
        n = Kii.shape[0]
        if n == 0:
            return 1.0
        if n <= 200:
            ev = np.linalg.eigvalsh(Kii.toarray())
            return float(ev[-1] / ev[0])
        lmax = spla.eigsh(Kii, k=1, which="LA", return_eigenvectors=False, tol=EIGEN_RTOL)[0]
        lu = spla.splu(Kii)
        inv = spla.LinearOperator(Kii.shape, matvec=lambda x: lu.solve(np.asarray(x, dtype=float).ravel()))
        mu = spla.eigsh(inv, k=1, which="LA", return_eigenvectors=False, tol=EIGEN_RTOL)[0]
        return float(lmax * mu)

    def field(self, coefficients: np.ndarray) -> THBSpline:
        """A scalar THBSpline of the analysis space with these coefficients."""
        return THBSpline(self.space, np.asarray(coefficients, dtype=float)[:, None])

    # ---- solvers ----------------------------------------------------------------------------------------
    def solve_poisson(self, f: Datum | None = 0.0, g: Datum | None = 0.0) -> PoissonResult:
        """-Delta u = f in Omega, u = g on dOmega: solve K_II c_I = F_I - K_IB c_B (sparse direct)."""
        Kii, Kib, _, _ = self._blocks
        c = np.zeros(self.space.num_functions)
        c[self.boundary] = cb = self.dirichlet_coefficients(g)
        if self.interior.size:
            rhs = self.load_vector(f)[self.interior] - Kib @ cb
            c[self.interior] = spla.spsolve(Kii, rhs)
        return PoissonResult(self, self.field(c))

    def solve_heat(
        self,
        dt: float,
        steps: int,
        f: Datum | None = 0.0,
        g: Datum | None = 0.0,
        initial: Datum = 0.0,
        method: str = "implicit_euler",
        save: Sequence[int] | None = None,
    ) -> HeatResult:
        """u_t = Delta u + f, u = g on dOmega, u(0) = initial: theta scheme on M c' + K c = F.

        (M_II + theta dt K_II) c_I^{n+1} = (M_II - (1 - theta) dt K_II) c_I^n
            + dt (theta F_I^{n+1} + (1 - theta) F_I^n) - M_IB (c_B^{n+1} - c_B^n)
            - dt K_IB (theta c_B^{n+1} + (1 - theta) c_B^n),

        theta = 1 for ``method="implicit_euler"``, 1/2 for ``"crank_nicolson"``; one LU factorisation.  f and g
        may depend on time (callables f(x, y, t)).  The initial state is the L2 projection of ``initial`` with
        the boundary coefficients of g(0).  ``save``: the step numbers to keep (default: only the last; 0 is
        the initial state).
        """
        states, times, keep, scheme = march_theta(self, dt, steps, f, g, initial, method, save)
        return HeatResult(self, times, keep, [self.field(c) for c in states], scheme)

    # ---- error norms --------------------------------------------------------------------------------------
    def _error_rule(self, extra_order: int) -> tuple:
        """(points, weights times |det J|, physical points, s_u, s_v, det J, the analysis basis and its
        derivatives) of the error rule with ``extra_order`` more Gauss points: made once per order, as the
        errors of many fields (the steps of a heat run) are taken on the same rule."""
        rules = self._error_rules
        if extra_order not in rules:
            p, q = self.order
            uv, w = gauss_rule(self.space, (p + extra_order, q + extra_order))
            su, sv, det = self._geometry_terms(uv)
            rules[extra_order] = (uv, w * np.abs(det), self.geometry.evaluate(uv), su, sv, det,
                                  self.space.basis(uv, ((0, 0), (1, 0), (0, 1))))
        return rules[extra_order]

    @cached_property
    def _error_rules(self) -> dict:
        return {}

    def errors(
        self,
        solution: THBSpline,
        exact: Callable[[np.ndarray, np.ndarray], np.ndarray],
        gradient: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
        extra_order: int = 2,
    ) -> Errors:
        """||u_h - u||_L2(Omega), |u_h - u|_H1(Omega) and the H1 norm by a Gauss rule of ``extra_order`` more
        points per direction than the assembly rule (``gradient(x, y) -> (u_x, u_y)``; without it, H1 = nan)."""
        uv, wd, x, su, sv, det, basis = self._error_rule(int(extra_order))
        # the analysis space's basis at the rule is kept with it (a field of this problem is in that space)
        matrices = basis if solution.space is self.space else solution.space.basis(uv, ((0, 0), (1, 0), (0, 1)))
        uh, uh_u, uh_v = (m @ solution.coefficients[:, 0] for m in matrices)
        e0 = uh - exact(x[:, 0], x[:, 1])
        l2 = float(np.sqrt(wd @ e0**2))
        if gradient is None:
            return Errors(l2, float("nan"), float("nan"))
        ux = (sv[:, 1] * uh_u - su[:, 1] * uh_v) / det
        uy = (-sv[:, 0] * uh_u + su[:, 0] * uh_v) / det
        gx, gy = gradient(x[:, 0], x[:, 1])
        h1s = float(np.sqrt(wd @ ((ux - gx) ** 2 + (uy - gy) ** 2)))
        return Errors(l2, h1s, float(np.hypot(l2, h1s)))


# --------------------------------------------------------------------------------------------------------
# one-call front ends
# --------------------------------------------------------------------------------------------------------


def march_theta(problem, dt: float, steps: int, f: Datum | None, g: Datum | None, initial: Datum, method: str,
                save: Sequence[int] | None) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, str]:
    """The theta scheme of :meth:`IGAProblem.solve_heat` on any discretisation that offers ``_blocks`` (K_II,
    K_IB, M_II, M_IB), ``interior``, ``boundary``, ``num_functions``, ``dirichlet_coefficients(g, t)``,
    ``load_vector(f, t)`` and ``project(u0, boundary)``: (full coefficient vectors at the kept steps, their
    times, the kept step numbers, the scheme's name)."""
    theta = {"implicit_euler": 1.0, "euler": 1.0, "crank_nicolson": 0.5, "cn": 0.5}.get(method)
    if theta is None:
        raise ParameterizationError(f"unknown time scheme {method!r}: use 'implicit_euler' or 'crank_nicolson'")
    dt = float(dt)
    steps = int(steps)
    if not dt > 0 or steps < 0:
        raise ParameterizationError(f"need dt > 0 and steps >= 0; got dt={dt}, steps={steps}")
    keep = sorted({int(s) for s in (save if save is not None else [steps])})
    if keep and (keep[0] < 0 or keep[-1] > steps):
        raise ParameterizationError(f"save steps must lie between 0 and {steps}; got {keep}")
    Kii, Kib, Mii, Mib = problem._blocks
    I, Bd = problem.interior, problem.boundary
    g_t, f_t = _time_dependent(g), _time_dependent(f)
    cb = problem.dirichlet_coefficients(g, 0.0)
    ci = problem.project(initial, boundary=cb)[I]
    F = problem.load_vector(f, 0.0)[I]
    lhs = spla.splu((Mii + theta * dt * Kii).tocsc())
    rhs_op = (Mii - (1.0 - theta) * dt * Kii).tocsr()
    out, times = [], []

    def snapshot(n: int, ci: np.ndarray, cb: np.ndarray) -> None:
        full = np.empty(problem.num_functions)
        full[I], full[Bd] = ci, cb
        out.append(full)
        times.append(n * dt)

    if keep and keep[0] == 0:
        snapshot(0, ci, cb)
    for n in range(1, steps + 1):
        t = n * dt
        cb_new = problem.dirichlet_coefficients(g, t) if g_t else cb
        F_new = problem.load_vector(f, t)[I] if f_t else F
        rhs = rhs_op @ ci + dt * (theta * F_new + (1.0 - theta) * F)
        rhs -= dt * (Kib @ (theta * cb_new + (1.0 - theta) * cb))
        if g_t:
            rhs -= Mib @ (cb_new - cb)
        ci = lhs.solve(rhs) if I.size else ci
        cb, F = cb_new, F_new
        if n in keep:
            snapshot(n, ci, cb)
    return out, np.array(times), np.array(keep, dtype=np.int64), ("implicit_euler" if theta == 1.0 else "crank_nicolson")


def poisson(
    geometry: THBSpline, f: Datum | None = 0.0, g: Datum | None = 0.0, space: THBSpace | None = None
) -> PoissonResult:
    """Solve -Delta u = f on s([0,1]^2), u = g on the boundary, with the map's THB space (or ``space``)."""
    return IGAProblem(geometry, space).solve_poisson(f, g)


def heat(geometry: THBSpline, dt: float, steps: int, space: THBSpace | None = None, **options) -> HeatResult:
    """The heat equation u_t = Delta u + f, u = g on the boundary (paper section 6, Figures 3 and 12).

    ``options`` are those of :meth:`IGAProblem.solve_heat`: f, g, initial, method, save.
    """
    return IGAProblem(geometry, space).solve_heat(dt, steps, **options)
