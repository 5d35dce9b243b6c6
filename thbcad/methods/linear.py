"""The linear direct method (Falini, Speh, Juttler 2015, section 3): boundary least squares plus a quadratic
functional, one sparse symmetric positive definite solve per space.

Objective (the paper's equation (2), with the boundary integral discretised at the input samples):

    E(c) = sum_i w_i |s(t_i) - b_i|^2 + lambda Q(c),     s = sum_j c_j tau_j,

t_i the parameters of the samples b_i on the boundary of [0,1]^2, w_i the trapezoidal weights of the samples
along that boundary (sum w_i = 4, the length of the boundary of [0,1]^2), so that the first term approximates
the paper's int_{d[0,1]^2} |s - b|^2 whatever the sampling density, and Q = Q_u or Q_l
(:mod:`thbcad.methods.functionals`). Setting the gradient to zero gives the normal equations

    (A^T W A + lambda K) c = A^T W b,      A_ij = tau_j(t_i),  W = diag(w_i),

the same sparse SPD matrix for both coordinates. They are solved after a symmetric diagonal (Jacobi)
scaling by a sparse LU factorisation (scipy's SuperLU; the matrices have blocks of very different size when
lambda is small).

Units and lambda: both terms of E are quadratic in s, so the minimiser does not change when the input is
translated, rotated or scaled: lambda is a dimensionless number, relative to the boundary term integrated
over the parameter boundary. The computation itself works in coordinates normalised by the input's bounding
box (centre at the origin, divided by the diagonal) for conditioning, and maps the coefficients back (THB
functions form a partition of unity, so an affine map of the coefficients is the same map of s).
The paper's lambda = 1e-12 for Indiana (section 3.3) is for its own (unstated) weighting of a plain sum over
its samples; for a plain sum over N samples, sum_i |.|^2 ~ (N/4) int |.|^2, so the paper's lambda corresponds
to about 4 lambda / N here, smaller still.

Exact boundaries (the paper's Remark 1): when the four side curves are polynomial B-splines of the space's
degree whose knots are knots of the space along the boundary, the boundary coefficients are fitted to the
curves exactly (checked to round-off) and kept fixed; only the interior coefficients are unknowns, and lambda
cancels out of their equations.

Kinks and the functional's weight: on a leaf cell of width h, the thin plate energy of a bend of the boundary
through an angle theta is about theta^2 whatever h, while the boundary term the bend saves shrinks with h. A
fixed lambda therefore holds the residual at a kink at a floor that refinement does not lower, and the adaptive
loop stalls there (real outlines, kinks at every vertex: colorado stalls at a fit error of 8.4e-5, tol 1e-5).
``scaled_energy=True`` weighs each cell's energy by 4^-level, so the floor falls with the cell size
(colorado meets 1e-5 at 8 levels); the interior, at level 0, keeps the paper's weight, but the boundary strip
gets less regularisation, and the maps fold more often (the wiggly rectangle at 1e-6 is certified with the
fixed weight and folds with the scaled one), so it is not the default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterizationError
from ..splines.knots import MAX_KINK_LINES, curve_base_knots, kink_lines, level0_knots, side_knot_data
from ..splines.thb import THBSpace, THBSpline
from .functionals import functional_matrix, level_weights
from ..geometry.local import LocalCoordinates
from .linalg import solve_spd

__all__ = [
    "LinearProblem",
    "initial_space",
    "boundary_weights",
    "exact_boundary_coefficients",
]

#: Default regularisation weight lambda (dimensionless, see the module docstring).
DEFAULT_LAMBDA = 1e-10
#: An exact boundary fit is accepted when its residual is below this fraction of the diagonal.
EXACT_TOLERANCE = 1e-11



def boundary_weights(parameters: np.ndarray) -> np.ndarray:
    """Trapezoidal weights of samples along the boundary of [0,1]^2 (CCW order, cyclic), summing to 4.

    The position of a sample along the boundary is r = k + t on side k (t its side parameter); the weight of
    sample i is (r_{i+1} - r_{i-1}) / 2 with the differences taken modulo 4.
    """
    uv = np.asarray(parameters, dtype=float)
    u, v = uv[:, 0], uv[:, 1]
    r = np.where(v == 0.0, u, np.where(u == 1.0, 1.0 + v, np.where(v == 1.0, 3.0 - u, 4.0 - v)))
    r = np.where((u == 0.0) & (v == 0.0), 0.0, r)
    nxt = np.mod(np.roll(r, -1) - r, 4.0)
    prv = np.mod(r - np.roll(r, 1), 4.0)
    w = 0.5 * (nxt + prv)
    total = w.sum()
    if not np.isfinite(total) or total <= 0.0:
        raise ParameterizationError("boundary parameters are degenerate (all samples at one parameter)")
    return w * (4.0 / total)


# ------------------------------------------------------------------------------------------ exact boundaries
def exact_boundary_coefficients(
    space: THBSpace, curves, normalise: LocalCoordinates | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Coefficients of the boundary functions reproducing the four side curves exactly, or None.

    Side k of the square maps to curve k: s(u, 0) = C_0(u), s(1, v) = C_1(v), s(u, 1) = C_2(1 - u),
    s(0, v) = C_3(1 - v). The boundary coefficients are fitted by least squares at (p + 2) points per leaf edge
    (at least one more than the degree, so an exact fit is unique) and accepted only if the residual there and
    at the curves' own knots is below :data:`EXACT_TOLERANCE` times the diagonal: then the space contains the
    curves (the paper's Remark 1). Returns (indices of the boundary functions, (n_b, 2) coefficients in the
    normalised coordinates when ``normalise`` is given).
    """
    if side_knot_data(curves, space.degree) is None:
        return None
    p, q = space.degree
    per = max(p, q) + 2
    uv_all, xy_all = [], []
    for side in range(4):
        uv = space.edge_points(side, per_cell=per)
        t = (uv[:, 0], uv[:, 1], 1.0 - uv[:, 0], 1.0 - uv[:, 1])[side]
        knots = np.unique(np.clip(np.asarray(curves[side].knots), 0.0, 1.0))
        mids = (knots[:-1] + knots[1:]) / 2.0  # a point inside every span of the curve too
        t_extra = np.concatenate([knots, mids])
        extra = np.column_stack(
            [(t_extra, np.ones_like(t_extra), 1.0 - t_extra, np.zeros_like(t_extra))[side],
             (np.zeros_like(t_extra), t_extra, np.ones_like(t_extra), 1.0 - t_extra)[side]]
        )
        t_all = np.concatenate([t, t_extra])
        uv_all.append(np.vstack([uv, extra]))
        xy_all.append(np.asarray(curves[side].evaluate(t_all))[:, :2])
    uv = np.vstack(uv_all)
    xy = np.vstack(xy_all)
    if normalise is not None:
        xy = normalise.to_local(xy)
    idx = space.boundary_functions()
    a = space.evaluate(uv).tocsc()[:, idx]
    try:
        coef = solve_spd((a.T @ a).tocsc(), a.T @ xy)
    except ParameterizationError:
        return None
    size = float(np.linalg.norm(xy.max(axis=0) - xy.min(axis=0)))
    if np.abs(a @ coef - xy).max() > EXACT_TOLERANCE * max(size, 1e-300):
        return None
    return idx, coef


# ------------------------------------------------------------------------------------------ the problem
@dataclass
class LinearProblem:
    """The linear direct method on given boundary data, solvable on any THB space (paper section 3).

    Args:
        parameters: (n, 2) parameters t_i on the boundary of [0,1]^2.
        points: (n, 2) boundary samples b_i (any units).
        lam: lambda, dimensionless (see the module docstring).
        functional: "uniformity" (Q_u) or "length" (Q_l).
        curves: optional four exact side curves (Remark 1), used when the space contains them.
        scaled_energy: weigh the functional on every leaf cell by :func:`~thbcad.methods.functionals.level_weights`
            (4^-level for Q_u): the fit keeps converging at kinks where the fixed weight stalls it, at the
            price of more folded maps (see the module docstring).

    ``solve(space)`` returns the THBSpline in the input's units; ``timings`` accumulates seconds spent in
    "assembly" (basis evaluation, functional matrix, normal equations) and "solve".
    """

    parameters: np.ndarray
    points: np.ndarray
    lam: float = DEFAULT_LAMBDA
    functional: str = "uniformity"
    curves: list | None = None
    scaled_energy: bool = False
    timings: dict = field(default_factory=lambda: {"assembly": 0.0, "solve": 0.0, "exact_boundary": 0.0})
    exact_used: bool = False

    def __post_init__(self) -> None:
        self.parameters = np.asarray(self.parameters, dtype=float)
        self.points = np.asarray(self.points, dtype=float)[:, :2]
        if not (np.isfinite(self.lam) and self.lam > 0):
            raise ParameterizationError(f"lambda must be a positive finite number, got {self.lam!r}")
        self.normalise = LocalCoordinates.of(self.points, exact_scale=False)
        self.local_points = self.normalise.to_local(self.points)
        self.weights = boundary_weights(self.parameters)

    def solve(self, space: THBSpace) -> THBSpline:
        """Minimise E(c) on ``space`` and return the map (in the input's units)."""
        t0 = time.perf_counter()
        fixed = None
        if self.curves is not None:
            fixed = exact_boundary_coefficients(space, self.curves, self.normalise)
        self.exact_used = fixed is not None
        t1 = time.perf_counter()
        self.timings["exact_boundary"] += t1 - t0
        n = space.num_functions
        if fixed is None:
            weights = level_weights(space, self.functional) if self.scaled_energy else None
            k = functional_matrix(space, self.functional, cell_weights=weights)
            a = space.evaluate(self.parameters)
            aw = (a.T @ sp.diags(self.weights)).tocsr()
            m = (aw @ a + self.lam * k).tocsc()
            rhs = aw @ self.local_points
            t2 = time.perf_counter()
            coef = solve_spd(m, rhs)
        else:
            k = functional_matrix(space, self.functional)
            idx, cb = fixed
            free = np.setdiff1d(np.arange(n), idx)
            coef = np.zeros((n, 2))
            coef[idx] = cb
            t2 = time.perf_counter()
            if free.size:
                kc = k.tocsr()
                kff = kc[free][:, free].tocsc()
                rhs = -(kc[free][:, idx] @ cb)
                t2 = time.perf_counter()
                coef[free] = solve_spd(kff, rhs)
        t3 = time.perf_counter()
        self.timings["assembly"] += t2 - t1
        self.timings["solve"] += t3 - t2
        return THBSpline(space, self.normalise.to_user(coef))


def initial_space(boundary: Any, degree: tuple[int, int], elements: tuple[int, int], exact: bool,
                  kinks: bool = True) -> tuple[THBSpace, bool, dict]:
    """(level-0 THBSpace, exact curves usable, kink report): the uniform grid of ``elements``, with the knots of
    exact side curves (Remark 1) and, with ``kinks``, C0 knot lines through the kinks inside sides
    (:mod:`thbcad.splines.knots`)."""
    found = boundary.kinks() if kinks else []
    u_lines, v_lines, dropped = kink_lines(found)
    report = {"enabled": bool(kinks), "found": [k.to_dict() for k in found], "u": u_lines.tolist(),
              "v": v_lines.tolist(), "dropped": int(dropped), "max_lines": MAX_KINK_LINES}
    if exact and boundary.curves is not None:
        knots = curve_base_knots(boundary.curves, degree, elements, lines=(u_lines, v_lines))
        if knots is not None:
            return THBSpace(degree=degree, knots=knots), True, report
    if u_lines.size or v_lines.size:
        knots = [level0_knots(d, ne, ln) for d, ne, ln in zip(degree, elements, (u_lines, v_lines))]
        if all(k is not None for k in knots):
            return THBSpace(degree=degree, knots=tuple(knots)), False, report
        report.update(u=[], v=[], dropped=int(u_lines.size + v_lines.size + dropped))
    return THBSpace(degree=degree, elements=elements), False, report
