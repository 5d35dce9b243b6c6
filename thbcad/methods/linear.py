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

Kinks inside sides (C0 knot lines): a C2 map cannot follow a corner of the boundary inside a side without
det J -> 0 there. When the boundary has a kink inside a side (:meth:`thbcad.Boundary.kinks`: a turning above
:data:`thbcad.boundary.KINK_ANGLE_DEG` at a sample, or a C0 knot / joint of the exact side curves where the
tangent turns), the level-0 knot vector of the matching direction gets a knot of multiplicity equal to the
degree at the kink's parameter (sides 0 and 2: u = t and u = 1 - t; sides 1 and 3: v = t and v = 1 - t), so
that the map is only C0 along the whole line through it, as a Coons patch is along its curves' C0 knots.
Dyadic refinement keeps these knots. Near-coincident values (:func:`kink_lines`, :func:`level0_knots`):

- kinks whose square coordinates differ by at most :data:`KINK_MERGE_TOL` (the same line seen from opposite
  sides, up to round-off) give one line; kinks farther apart give separate lines, however close, because a
  kink off its knot line is not followed (the boundary parameters are never moved);
- a knot of the uniform grid closer than :data:`KINK_SNAP` of a level-0 element to a line is dropped (the
  line takes its place), so the grid adds no element narrower than that fraction next to a line;
- a direction with more than :data:`MAX_KINK_LINES` lines gets none: a jagged polyline is left to the
  refinement (measured on the coastline domain, 121 kinks, tol 1e-4: the plain grid meets the tolerance with
  1930 DOFs, lines through its 2 x 16 sharpest kinks stalled at 1.4e-4 with 5235); the count left out is
  reported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ParameterizationError
from ..splines.thb import THBSpace, THBSpline
from .functionals import functional_matrix

__all__ = [
    "Normalisation",
    "LinearProblem",
    "boundary_weights",
    "curve_base_knots",
    "kink_lines",
    "level0_knots",
    "exact_boundary_coefficients",
    "solve_spd",
]

#: Default regularisation weight lambda (dimensionless, see the module docstring).
DEFAULT_LAMBDA = 1e-10
#: An exact boundary fit is accepted when its residual is below this fraction of the diagonal.
EXACT_TOLERANCE = 1e-11
#: Kink lines whose square coordinates differ by at most this much are one line (see the module docstring).
KINK_MERGE_TOL = 1e-9
#: A uniform grid knot within this fraction of a level-0 element of a kink line is replaced by the line.
KINK_SNAP = 0.25
#: A direction with more kink lines than this gets none (a jagged boundary; see the module docstring).
MAX_KINK_LINES = 8


@dataclass(frozen=True)
class Normalisation:
    """x_normalised = (x - centre) / scale: centre of the axis-aligned bounding box, scale its diagonal."""

    centre: np.ndarray
    scale: float

    @classmethod
    def of(cls, points: np.ndarray) -> "Normalisation":
        lo, hi = points.min(axis=0), points.max(axis=0)
        scale = float(np.linalg.norm(hi - lo))
        if not np.isfinite(scale) or scale <= 0.0:
            raise ParameterizationError("the boundary points have a zero or non-finite bounding box")
        return cls((lo + hi) / 2.0, scale)

    def forward(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=float) - self.centre) / self.scale

    def backward(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(y, dtype=float) * self.scale + self.centre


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


def solve_spd(matrix: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
    """Solve a sparse symmetric positive definite system (several right-hand sides) by Jacobi-scaled SuperLU.

    Raises:
        ParameterizationError: the matrix is singular (e.g. too few boundary samples for the space).
    """
    m = sp.csc_matrix(matrix)
    d = m.diagonal()
    if np.any(~(d > 0)):
        raise ParameterizationError(
            "the linear system is singular: some functions are seen neither by the boundary samples nor by the "
            "functional; use more boundary samples or a larger lambda"
        )
    s = 1.0 / np.sqrt(d)
    scaled = sp.diags(s) @ m @ sp.diags(s)
    try:
        lu = spla.splu(scaled.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        y = lu.solve(np.asarray(rhs * s[:, None], dtype=float))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise ParameterizationError(
            f"the linear system could not be factorised ({exc}); use more boundary samples or a larger lambda"
        ) from None
    out = y * s[:, None]
    if not np.all(np.isfinite(out)):
        raise ParameterizationError("the linear system is numerically singular; increase lambda")
    return out


# ------------------------------------------------------------------------------------------ exact boundaries
def _side_knot_data(curves, degree: tuple[int, int]):
    """Interior knots of the four side curves in (u, v) of the square, or None if they cannot be exact."""
    if curves is None or len(curves) != 4:
        return None
    p, q = degree
    for k, c in enumerate(curves):
        if c.is_rational or c.degree != (p if k in (0, 2) else q):
            return None
        if abs(c.domain[0]) > 1e-14 or abs(c.domain[1] - 1.0) > 1e-14:
            return None
    out = []
    for a, b, deg in ((0, 2, p), (1, 3, q)):
        ka = np.asarray(curves[a].knots)[deg + 1 : -(deg + 1)]
        kb = 1.0 - np.asarray(curves[b].knots)[deg + 1 : -(deg + 1)][::-1]
        out.append((ka, kb, deg))
    return out


def _merge_interior(*knot_sets: np.ndarray, cap: int) -> np.ndarray:
    """Union of interior knot multisets (the largest multiplicity of each value, at most ``cap``)."""
    values: dict[float, int] = {}
    for ks in knot_sets:
        vals, counts = np.unique(np.round(np.asarray(ks, dtype=float), 14), return_counts=True)
        for x, c in zip(vals.tolist(), counts.tolist()):
            if 0.0 < x < 1.0:
                values[x] = min(cap, max(values.get(x, 0), c))
    return np.array([x for x in sorted(values) for _ in range(values[x])], dtype=float)


def kink_lines(kinks, max_lines: int = MAX_KINK_LINES) -> tuple[np.ndarray, np.ndarray, int]:
    """The C0 knot lines of kinks inside sides: (u values, v values, number of lines left out).

    A kink on side 0 at side parameter t lies at u = t, on side 2 at u = 1 - t, on side 1 at v = t, on side 3
    at v = 1 - t (sides 2 and 3 run backwards, :mod:`thbcad.boundary`). Values within :data:`KINK_MERGE_TOL`
    are one line (at the smallest of them); a direction with more than ``max_lines`` lines gets none (they
    count as left out).
    """
    per_dir: list[list[float]] = [[], []]
    for k in kinks:
        t = float(k.t)
        if not 0.0 < t < 1.0:
            continue
        x = t if k.side in (0, 1) else 1.0 - t
        per_dir[k.side % 2].append(x)
    out, dropped = [], 0
    for items in per_dir:
        items.sort()
        lines: list[float] = []
        for x in items:
            if not lines or x - lines[-1] > KINK_MERGE_TOL:
                lines.append(x)
        if len(lines) > max_lines:
            dropped += len(lines)
            lines = []
        out.append(np.array(lines, dtype=float))
    return out[0], out[1], dropped


def level0_knots(deg: int, elements: int, lines=(), extra=(), max_knots: int = 256) -> np.ndarray | None:
    """One level-0 open knot vector: the uniform grid of ``elements`` elements, C0 lines (knots of
    multiplicity ``deg``) at ``lines``, merged with the interior knot multisets ``extra`` (exact curves).

    Uniform knots within :data:`KINK_SNAP` of an element from a line are dropped. None if the interior would
    have more than ``max_knots`` knots.
    """
    lines = np.asarray(lines, dtype=float).ravel()
    uniform = np.arange(1, elements) / elements
    if lines.size and uniform.size:
        near = np.abs(uniform[:, None] - lines[None, :]).min(axis=1) < KINK_SNAP / elements
        uniform = uniform[~near]
    interior = _merge_interior(*extra, uniform, np.repeat(lines, deg), cap=deg)
    if interior.size > max_knots:
        return None
    return np.concatenate([np.zeros(deg + 1), interior, np.ones(deg + 1)])


def curve_base_knots(curves, degree: tuple[int, int], elements: tuple[int, int],
                     max_knots: int = 256, lines=((), ())) -> tuple[np.ndarray, np.ndarray] | None:
    """Level-0 knot vectors that contain the knots of exact side curves (Remark 1), or None.

    The uniform grid of ``elements`` is merged with the interior knots of sides 0 and 2 (u) and 1 and 3 (v;
    sides 2 and 3 run backwards), so that the tensor-product space at level 0 contains every side curve, and
    with the C0 kink lines ``lines`` (u values, v values; see :func:`level0_knots`).
    None when the curves are rational, of another degree, or would need more than ``max_knots`` knots.
    """
    data = _side_knot_data(curves, degree)
    if data is None:
        return None
    out = []
    for (ka, kb, deg), ne, ln in zip(data, elements, lines):
        knots = level0_knots(deg, ne, ln, (ka, kb), max_knots)
        if knots is None:
            return None
        out.append(knots)
    return out[0], out[1]


def exact_boundary_coefficients(
    space: THBSpace, curves, normalise: Normalisation | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Coefficients of the boundary functions reproducing the four side curves exactly, or None.

    Side k of the square maps to curve k: s(u, 0) = C_0(u), s(1, v) = C_1(v), s(u, 1) = C_2(1 - u),
    s(0, v) = C_3(1 - v). The boundary coefficients are fitted by least squares at (p + 2) points per leaf edge
    (at least one more than the degree, so an exact fit is unique) and accepted only if the residual there and
    at the curves' own knots is below :data:`EXACT_TOLERANCE` times the diagonal: then the space contains the
    curves (the paper's Remark 1). Returns (indices of the boundary functions, (n_b, 2) coefficients in the
    normalised coordinates when ``normalise`` is given).
    """
    if _side_knot_data(curves, space.degree) is None:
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
        xy = normalise.forward(xy)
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

    ``solve(space)`` returns the THBSpline in the input's units; ``timings`` accumulates seconds spent in
    "assembly" (basis evaluation, functional matrix, normal equations) and "solve".
    """

    parameters: np.ndarray
    points: np.ndarray
    lam: float = DEFAULT_LAMBDA
    functional: str = "uniformity"
    curves: list | None = None
    timings: dict = field(default_factory=lambda: {"assembly": 0.0, "solve": 0.0, "exact_boundary": 0.0})
    exact_used: bool = False

    def __post_init__(self) -> None:
        self.parameters = np.asarray(self.parameters, dtype=float)
        self.points = np.asarray(self.points, dtype=float)[:, :2]
        if not (np.isfinite(self.lam) and self.lam > 0):
            raise ParameterizationError(f"lambda must be a positive finite number, got {self.lam!r}")
        self.normalise = Normalisation.of(self.points)
        self.local_points = self.normalise.forward(self.points)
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
        k = functional_matrix(space, self.functional)
        n = space.num_functions
        if fixed is None:
            a = space.evaluate(self.parameters)
            aw = (a.T @ sp.diags(self.weights)).tocsr()
            m = (aw @ a + self.lam * k).tocsc()
            rhs = aw @ self.local_points
            t2 = time.perf_counter()
            coef = solve_spd(m, rhs)
        else:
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
        return THBSpline(space, self.normalise.backward(coef))
