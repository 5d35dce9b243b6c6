"""Quality measures of a planar THB-spline map s: [0,1]^2 -> R^2.

What a user needs to know before using a parameterization for analysis (Falini, Speh, Juttler, "Planar
domain parameterization with THB-splines", CAGD 2015):

* the boundary error max_i |s(t_i) - b_i| over the input samples, absolute and relative to the diagonal of the
  bounding box of the input points (the paper's measure, section 3.3), which the adaptive loop drives below the
  tolerance; and the geometric boundary error, the two-sided Hausdorff distance between the image of the
  square's boundary and the input boundary (polyline or exact curves), a rigorous upper bound
  (:mod:`thbcad.quality_boundary`), which also sees how far the map strays between the samples;
* det J and the scaled Jacobian det J / (|s_u| |s_v|) on a dense sample of every leaf cell, and the fraction
  of the parameter area where det J <= 0;
* the values of the paper's functionals of section 4.1: orthogonality Q_o, skewness Q_s, eccentricity Q_e;
* a certificate of regularity.  On a leaf cell the map is one tensor polynomial of bidegree (p, q) (THB
  functions are polynomials on every leaf cell), so det J = x_u y_v - x_v y_u is a polynomial of bidegree
  (2p-1, 2q-1).  Its Bernstein coefficients on the cell bound it from below (convex hull property): all of
  them positive proves det J > 0 on the closed cell.  Cells whose minimum coefficient is not positive are
  split by de Casteljau subdivision of the coefficients a few times; a corner coefficient of a (sub)cell is
  the value of det J at that corner, so a non-positive one proves that the map is not regular;
* on a certified map, a proved lower bound of the scaled Jacobian, per leaf cell and for the map
  (``certified_min_scaled_jacobian``, :mod:`thbcad.quality_scaled`: Bernstein coefficients of det J,
  |s_u|^2 and |s_v|^2 compared coefficient by coefficient, with subdivision and bounds of the round-off).

How it is computed: :class:`CellPolynomials` evaluates s_u and s_v once, at (p+1) x (q+1) Chebyshev nodes
inside every leaf cell (one evaluation of the basis derivatives), and writes them as tensor polynomials per
cell; every later sample (the dense grid, Gauss nodes, the Bernstein nodes of det J) and s_uu, s_vv are small dense
tensor products from there.  Everything is vectorised over cells and points; the only Python loop is over
subdivision rounds.

``regular`` in the report means that no sample of det J seen anywhere (dense grid, Gauss nodes,
certificate nodes and subcell corners) is <= 0; ``certified_regular`` that det J > 0 is proved on every
leaf cell.  A fold the certificate finds therefore also makes ``regular`` False.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb
from typing import Any

import numpy as np
import scipy.sparse as sp

from .errors import BoundaryError, SpaceError
from .frozen import replaced
from .geometry.local import LocalCoordinates
from .geometry.polygon import box_diagonal
from .quality_boundary import BoundaryDistance, boundary_distance, square_order
from .quality_scaled import (
    ScaledJacobianBound,
    certified_scaled_jacobian,
    subdivision_matrices,
    tensor_apply,
)
from .splines.quadrature import gauss_legendre
from .tolerances import CERTIFICATE_RTOL

__all__ = [
    "QualityReport",
    "SampleStatistics",
    "CellPolynomials",
    "Certificate",
    "boundary_error",
    "boundary_distance",
    "meets_tolerance",
    "tolerance_error",
    "meets_boundary_tolerance",
    "boundary_tolerance_error",
    "beyond_samples",
    "BoundaryDistance",
    "bernstein_nodes",
    "bernstein_coefficients",
    "bernstein_collocation",
    "certify_regularity",
    "sample_jacobian",
    "functionals",
    "gauss_nodes",
    "negative_jacobian_area_fraction",
    "scaled_jacobian_bound",
    "ScaledJacobianBound",
    "ANALYSIS_SCALED_JACOBIAN",
    "analysis_warning",
    "assess",
]



# --------------------------------------------------------------------------------------------------------
# helpers: points on leaf cells, derivatives
# --------------------------------------------------------------------------------------------------------


def _leaf_cells(space: Any) -> tuple[np.ndarray, np.ndarray]:
    cells = np.asarray(space.leaf_cells(), dtype=np.int64).reshape(-1, 3)
    bounds = np.asarray(space.cell_bounds(cells), dtype=float).reshape(-1, 4)
    return cells, bounds


def _cell_points(bounds: np.ndarray, xu: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """Tensor points of reference nodes xu x xv (in [0,1]) mapped to every cell.

    Returns (n_cells * len(xu) * len(xv), 2), ordered cell-major, then u-node, then v-node.
    """
    u0, u1, v0, v1 = bounds.T
    uu = u0[:, None] + (u1 - u0)[:, None] * xu[None, :]
    vv = v0[:, None] + (v1 - v0)[:, None] * xv[None, :]
    uv = np.empty((bounds.shape[0], xu.size, xv.size, 2))
    uv[..., 0] = uu[:, :, None]
    uv[..., 1] = vv[:, None, :]
    return np.clip(uv.reshape(-1, 2), 0.0, 1.0)


def _node_derivatives(spline: Any, uv: np.ndarray) -> tuple[np.ndarray, ...]:
    """s_u, s_v (each (n, 2)) at the points, as ``spline.jacobian`` computes them (basis matrices times the
    coefficients), with bounds sum_i |dB_i(x)| max_d |c_id| of the sums of absolute terms of each ((n,) each)
    and the most nonzero terms in a row; raises SpaceError for a non-planar map."""
    c = np.asarray(spline.coefficients, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2:
        raise SpaceError(
            f"quality measures need a planar map with 2 coordinates; the spline's coefficients have shape "
            f"{c.shape[1:]} per function. Project the geometry to its plane first."
        )
    mu, mv = spline.space.basis(uv, ((1, 0), (0, 1)))
    c_abs = np.abs(c).max(axis=1)
    scale_u, scale_v = (sp.csr_matrix((np.abs(m.data), m.indices, m.indptr), shape=m.shape) @ c_abs
                        for m in (mu, mv))
    terms = max(int(np.diff(m.indptr).max(initial=0)) for m in (mu, mv))
    return mu @ c, mv @ c, scale_u, scale_v, terms


def _det(su: np.ndarray, sv: np.ndarray) -> np.ndarray:
    return su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]


def _scaled_jacobian(det: np.ndarray, su: np.ndarray, sv: np.ndarray) -> np.ndarray:
    """det J / (|s_u| |s_v|), defined as 0 where |s_u| |s_v| = 0 (a degenerate point is not regular)."""
    norm = np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1)
    out = np.zeros_like(det)
    np.divide(det, norm, out=out, where=norm > 0)
    return out


def _default_order(degree: tuple[int, int]) -> tuple[int, int]:
    # 2p nodes integrate (s_u . s_v)^2 (degree 4p-2 in u) exactly; 2 more for the rational integrands.
    return (2 * degree[0] + 2, 2 * degree[1] + 2)


# --------------------------------------------------------------------------------------------------------
# boundary error
# --------------------------------------------------------------------------------------------------------


def _samples(parameters: Any, points: Any) -> tuple[np.ndarray, np.ndarray]:
    """The boundary samples (t_i, b_i) as arrays (n, 2), (n, d); BoundaryError when their shapes do not match."""
    t = np.asarray(parameters, dtype=float)
    b = np.asarray(points, dtype=float)
    if t.ndim != 2 or t.shape[1] != 2 or b.ndim != 2 or t.shape[0] != b.shape[0] or t.shape[0] == 0:
        raise BoundaryError(
            f"boundary_error needs parameters (n, 2) and points (n, d) with the same n >= 1; got "
            f"{t.shape} and {b.shape}."
        )
    return t, b


def boundary_error(
    spline: Any, parameters: np.ndarray, points: np.ndarray, box: str = "axis"
) -> dict[str, Any]:
    """Fit residual max_i |s(t_i) - b_i| over the input samples (paper, section 3.3).

    This is not the geometric boundary error: between the samples the curve may stray much further (see
    :func:`thbcad.quality_boundary.boundary_distance`, which :func:`assess` reports as
    ``geometric_boundary_error``).

    Args:
        spline: the map (``evaluate(uv) -> (n, 2)``).
        parameters: (n, 2) parameter points t_i on the boundary of [0,1]^2.
        points: (n, 2) input boundary points b_i.
        box: ``"axis"`` (default, the paper's measure): divide by the diagonal of the axis-aligned bounding
            box of the points.  That diagonal changes (by up to a factor sqrt 2) when the input is rotated;
            ``"oriented"`` divides by the diagonal of the minimum-area rotated rectangle instead, which is
            invariant under rotation (planar inputs only).

    Returns:
        ``dict(relative=..., absolute=..., argmax=...)``: the absolute maximum, the same divided by the
        box diagonal, and the index of the worst sample.

    Raises:
        BoundaryError: shapes do not match, or the points have a zero bounding box.
    """
    t, b = _samples(parameters, points)
    if box not in ("axis", "oriented"):
        raise BoundaryError(f"boundary_error: box must be 'axis' or 'oriented', not {box!r}.")
    diag = box_diagonal(b, box)
    if not np.isfinite(diag) or diag == 0.0:
        raise BoundaryError("boundary_error: the input points have a zero (or non-finite) bounding box.")
    s = np.asarray(spline.evaluate(t), dtype=float)
    err = np.linalg.norm(s - b, axis=1)
    k = int(np.argmax(err))
    return {"relative": float(err[k] / diag), "absolute": float(err[k]), "argmax": k}


# --------------------------------------------------------------------------------------------------------
# Bernstein form of det J and the certificate
# --------------------------------------------------------------------------------------------------------


def bernstein_nodes(n: int) -> np.ndarray:
    """n+1 Chebyshev nodes of the first kind on (0, 1), strictly inside the cell.

    Interior nodes keep every sample on the cell's own polynomial piece even where the derivatives of the map
    jump across cell edges (degree 1, repeated knots).
    """
    k = np.arange(n + 1)
    return (1.0 - np.cos((2 * k + 1) * np.pi / (2 * n + 2))) / 2.0


def bernstein_collocation(x: np.ndarray, n: int) -> np.ndarray:
    """Matrix A[k, m] = binom(n, m) x_k^m (1 - x_k)^(n - m) of the degree-n Bernstein basis at x."""
    x = np.asarray(x, dtype=float)[:, None]
    m = np.arange(n + 1)[None, :]
    binom = np.array([comb(n, j) for j in range(n + 1)], dtype=float)[None, :]
    return binom * x**m * (1.0 - x) ** (n - m)


def _det_degree(space: Any) -> tuple[int, int]:
    p, q = (int(d) for d in space.degree)
    if p < 1 or q < 1:
        raise SpaceError(f"det J needs degree >= 1 in both directions; the space has degree {(p, q)}.")
    return 2 * p - 1, 2 * q - 1


def _bernstein_derivative(x: np.ndarray, n: int) -> np.ndarray:
    """d/dx of the degree-n Bernstein basis at x: n (B_{m-1}^{n-1} - B_m^{n-1})."""
    x = np.asarray(x, dtype=float)
    out = np.zeros((x.size, n + 1))
    if n > 0:
        low = bernstein_collocation(x, n - 1)
        out[:, 1:] += n * low
        out[:, :-1] -= n * low
    return out


class CellPolynomials:
    """s_u and s_v of the map on every leaf cell, each as one tensor polynomial of bidegree (p, q).

    On a leaf cell the map is one polynomial of bidegree (p, q), so s_u (bidegree (p-1, q)) and s_v
    (bidegree (p, q-1)) are determined by their values at (p+1) x (q+1) Chebyshev nodes inside the cell.
    Those values come from one evaluation of the basis derivatives for all cells (as ``spline.jacobian``
    computes them), with the sums of absolute terms that bound their round-off (:attr:`roundoff_scales`);
    every later sample (dense grid, Gauss nodes, Bernstein nodes of det J) and the second derivatives
    s_uu = d s_u / du, s_vv = d s_v / dv are then dense tensor products with small matrices, vectorised over
    all cells.  Working with derivatives only
    keeps a translation of the geometry out of the arithmetic.  ``collocation`` holds the two Bernstein
    collocation matrices at the nodes (degrees p and q), :attr:`inverse_collocation` their computed inverses.
    """

    def __init__(self, spline: Any, cells: np.ndarray | None = None):
        space = spline.space
        if cells is None:
            cells, bounds = _leaf_cells(space)
        else:
            cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
            bounds = np.asarray(space.cell_bounds(cells), dtype=float).reshape(-1, 4)
        self.degree = tuple(int(d) for d in space.degree)
        _det_degree(space)
        self.cells, self.bounds = cells, bounds
        p, q = self.degree
        self._nodes = (bernstein_nodes(p), bernstein_nodes(q))
        self.collocation = (bernstein_collocation(self._nodes[0], p), bernstein_collocation(self._nodes[1], q))
        self._ainv = tuple(np.linalg.inv(a) for a in self.collocation)
        su, sv, scale_u, scale_v, self._terms = _node_derivatives(spline, _cell_points(bounds, *self._nodes))
        shape = (bounds.shape[0], p + 1, q + 1, 2)
        self._su, self._sv = su.reshape(shape), sv.reshape(shape)
        self._scales = (scale_u.reshape(shape[:3]), scale_v.reshape(shape[:3]))
        self._h = (bounds[:, 1] - bounds[:, 0], bounds[:, 3] - bounds[:, 2])

    @property
    def nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """The reference nodes (in (0, 1)) of the samples of s_u and s_v: p + 1 and q + 1 Chebyshev nodes."""
        return self._nodes

    @property
    def inverse_collocation(self) -> tuple[np.ndarray, np.ndarray]:
        """The computed inverses of :attr:`collocation` (node values -> Bernstein coefficients)."""
        return self._ainv

    @property
    def node_values(self) -> tuple[np.ndarray, np.ndarray]:
        """s_u and s_v at the nodes :attr:`nodes` of every cell: two arrays (cells, p + 1, q + 1, 2)."""
        return self._su, self._sv

    @property
    def roundoff_scales(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Bounds sum_i |dB_i/du(x)| max_d |c_id| and sum_i |dB_i/dv(x)| max_d |c_id| of the sums of absolute
        terms of the node values of s_u and s_v (arrays (cells, p + 1, q + 1)), and the most nonzero terms in
        one sum."""
        return self._scales[0], self._scales[1], self._terms

    @property
    def num_cells(self) -> int:
        return int(self.bounds.shape[0])

    def points(self, au: np.ndarray, av: np.ndarray) -> np.ndarray:
        """Parameter points (cells, len(au), len(av), 2) of the reference nodes au x av in every cell."""
        return _cell_points(self.bounds, au, av).reshape(self.num_cells, au.size, av.size, 2)

    def derivatives(self, au: np.ndarray, av: np.ndarray, second: bool = False) -> dict[str, np.ndarray]:
        """s_u, s_v (and s_uu, s_vv) at reference nodes au x av of every cell: arrays (cells, a, b, 2)."""
        (p, q), (iu, iv) = self.degree, self._ainv
        eu, ev = bernstein_collocation(au, p) @ iu, bernstein_collocation(av, q) @ iv
        out = {"su": tensor_apply(eu, self._su, ev), "sv": tensor_apply(eu, self._sv, ev)}
        if second:
            du, dv = _bernstein_derivative(au, p) @ iu, _bernstein_derivative(av, q) @ iv
            out["suu"] = tensor_apply(du, self._su, ev) / self._h[0][:, None, None, None]
            out["svv"] = tensor_apply(eu, self._sv, dv) / self._h[1][:, None, None, None]
        return out

    def det_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """det J and |s_u||s_v| at the (2p) x (2q) Bernstein nodes of every cell, and the nodes' points."""
        nu, nv = 2 * self.degree[0] - 1, 2 * self.degree[1] - 1
        xu, xv = bernstein_nodes(nu), bernstein_nodes(nv)
        d = self.derivatives(xu, xv)
        su, sv = d["su"], d["sv"]
        det = su[..., 0] * sv[..., 1] - su[..., 1] * sv[..., 0]
        scale = np.linalg.norm(su, axis=-1) * np.linalg.norm(sv, axis=-1)
        return det, scale, self.points(xu, xv)


def _to_bernstein(values: np.ndarray, nu: int, nv: int) -> np.ndarray:
    """Tensor interpolation: C = Ainv_u @ V @ Ainv_v^T for every cell (values (cells, nu+1, nv+1))."""
    ainv_u = np.linalg.inv(bernstein_collocation(bernstein_nodes(nu), nu))
    ainv_v = np.linalg.inv(bernstein_collocation(bernstein_nodes(nv), nv))
    return np.einsum("ki,cij,lj->ckl", ainv_u, values, ainv_v, optimize=True)


def bernstein_coefficients(spline: Any, cells: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bernstein coefficients of det J on leaf cells.

    On a leaf cell [u0,u1] x [v0,v1], det J(u0 + a (u1-u0), v0 + b (v1-v0)) =
    sum_{k<=2p-1, l<=2q-1} C[k, l] B_k^{2p-1}(a) B_l^{2q-1}(b).  The coefficients come from samples at
    (2p) x (2q) Chebyshev nodes and the inverse of the Bernstein collocation matrices in each direction
    (exact up to round-off, since det J is a polynomial of that bidegree on the cell); the samples come from
    :class:`CellPolynomials`.

    Args:
        spline: the map.
        cells: (n, 3) leaf cells (level, i, j); all leaf cells when None.

    Returns:
        (coefficients (n, 2p, 2q), bounds (n, 4)).
    """
    poly = CellPolynomials(spline, cells)
    nu, nv = _det_degree(spline.space)
    det, _, _ = poly.det_samples()
    return _to_bernstein(det, nu, nv), poly.bounds


@dataclass
class Certificate:
    """Outcome of :func:`certify_regularity`.

    Attributes:
        certified_regular: every leaf cell was proved to have det J > 0 (all Bernstein coefficients of some
            subdivision above the round-off threshold).
        cells: (m, 3) leaf cells (level, i, j) that were not certified.
        bounds: (m, 4) their parameter boxes [u0, u1, v0, v1].
        proven_singular: (m,) bool, True where a value det J <= 0 was found in the cell (the map is then
            provably not regular there); False where subdivision gave up (undecided).
        witnesses: (k, 2) parameter points where det J <= 0 was found (one per such cell).
        witness_values: (k,) det J there.
        min_sample: the smallest det J value seen (node samples and subcell corners).
        rounds: subdivision rounds used.
        threshold: (n_leaf,) per-cell absolute thresholds a coefficient had to exceed.
    """

    certified_regular: bool
    cells: np.ndarray
    bounds: np.ndarray
    proven_singular: np.ndarray
    witnesses: np.ndarray
    witness_values: np.ndarray
    min_sample: float
    rounds: int
    threshold: np.ndarray = field(repr=False)

    @property
    def num_uncertified(self) -> int:
        return int(self.cells.shape[0])

    def scaled(self, scale: float) -> "Certificate":
        """The certificate of the map scaled by ``scale`` (det J and its thresholds times scale^2)."""
        s2 = float(scale) ** 2
        return replaced(self, witness_values=self.witness_values * s2, min_sample=self.min_sample * s2,
                       threshold=self.threshold * s2)

    def to_dict(self) -> dict[str, Any]:
        return {
            "certified_regular": bool(self.certified_regular),
            "uncertified_cells": self.num_uncertified,
            "proven_singular_cells": int(np.count_nonzero(self.proven_singular)),
            "undecided_cells": int(np.count_nonzero(~self.proven_singular)),
            "uncertified_cell_list": self.cells.tolist(),
            "uncertified_cell_bounds": self.bounds.tolist(),
            "witnesses": self.witnesses.tolist(),
            "subdivision_rounds": int(self.rounds),
        }


def certify_regularity(
    spline: Any,
    max_subdivisions: int = 4,
    rtol: float = CERTIFICATE_RTOL,
    max_subcells: int = 2_000_000,
    poly: CellPolynomials | None = None,
) -> Certificate:
    """Certify det J > 0 on [0,1]^2 through the Bernstein form of det J on every leaf cell.

    det J of a bidegree-(p, q) polynomial map is a polynomial of bidegree (2p-1, 2q-1) on each leaf cell;
    its Bernstein coefficients C bound it: min C <= det J <= max C on the cell, and the corner coefficients
    equal the corner values.  A cell is certified when min C > tau; a cell with a node sample or a (sub)cell
    corner value <= 0 is proved singular; the others are split in four by de Casteljau subdivision at the
    midpoints (up to ``max_subdivisions`` rounds) and tested again.

    Round-off threshold: tau = rtol * max over the cell's nodes of |s_u| |s_v|.  |s_u| |s_v| bounds |det J|
    and scales like det J, so the test is invariant under rotation, translation and scaling of the
    geometry.  The default rtol = 1e-9 (:data:`thbcad.tolerances.CERTIFICATE_RTOL`) covers the round-off of
    evaluating derivatives of a spline whose coefficients are up to ~1e4 times larger than the cell's extent (a
    translated geometry) and of the conversion; a cell where det J is positive but below 1e-9 |s_u| |s_v|
    (angles below ~1e-9 rad) is reported undecided rather than certified.

    Args:
        spline: a planar THB map (``space.degree``, ``space.leaf_cells()``, ``space.cell_bounds()``,
            ``space.basis(uv, orders)``, ``coefficients``).
        max_subdivisions: subdivision rounds before a cell is given up as undecided.
        rtol: relative round-off threshold (see above).
        max_subcells: stop subdividing early when more than this many subcells would be active.
        poly: the map's :class:`CellPolynomials` on all leaf cells, when already computed.

    Returns:
        A :class:`Certificate`.
    """
    poly = CellPolynomials(spline) if poly is None else poly
    cells, bounds = poly.cells, poly.bounds
    nu, nv = _det_degree(spline.space)
    det, scale, uv_nodes = poly.det_samples()
    coef = _to_bernstein(det, nu, nv)
    n_cells = cells.shape[0]
    tau = rtol * scale.reshape(n_cells, -1).max(axis=1)

    status = np.zeros(n_cells, dtype=np.int8)  # 0 undecided, 1 certified, -1 proven singular
    witness = np.full((n_cells, 2), np.nan)
    witness_val = np.full(n_cells, np.nan)
    # node samples and corner values (the corner coefficients) <= 0 prove singularity
    corner_vals = np.stack([coef[:, 0, 0], coef[:, -1, 0], coef[:, 0, -1], coef[:, -1, -1]], axis=1)
    u0, u1, v0, v1 = bounds.T
    corner_uv = np.stack([np.stack([u0, v0], 1), np.stack([u1, v0], 1), np.stack([u0, v1], 1),
                          np.stack([u1, v1], 1)], axis=1)
    flat = np.concatenate([det.reshape(n_cells, -1), corner_vals], axis=1)
    flat_uv = np.concatenate([uv_nodes.reshape(n_cells, -1, 2), corner_uv], axis=1)
    min_sample = float(flat.min()) if flat.size else np.inf
    neg = flat.min(axis=1) <= 0
    if np.any(neg):
        idx = np.nonzero(neg)[0]
        arg = flat[idx].argmin(axis=1)
        status[idx] = -1
        witness[idx] = flat_uv[idx, arg]
        witness_val[idx] = flat[idx, arg]

    ok = (status == 0) & (coef.reshape(n_cells, -1).min(axis=1) > tau)
    status[ok] = 1

    # subdivision of the remaining cells
    active = np.nonzero(status == 0)[0]
    c = coef[active]
    box = np.tile(np.array([0.0, 1.0, 0.0, 1.0]), (active.size, 1))  # reference sub-box in the cell
    owner = active.copy()
    Lu, Ru = subdivision_matrices(nu)
    Lv, Rv = subdivision_matrices(nv)
    rounds = 0
    while owner.size and rounds < max_subdivisions and 4 * owner.size <= max_subcells:
        rounds += 1
        parts = []
        boxes = []
        a0, a1, b0, b1 = box.T
        am, bm = (a0 + a1) / 2, (b0 + b1) / 2
        for Su, (x0, x1) in ((Lu, (a0, am)), (Ru, (am, a1))):
            for Sv, (y0, y1) in ((Lv, (b0, bm)), (Rv, (bm, b1))):
                parts.append(np.einsum("ki,cij,lj->ckl", Su, c, Sv, optimize=True))
                boxes.append(np.stack([x0, x1, y0, y1], axis=1))
        c = np.concatenate(parts)
        box = np.concatenate(boxes)
        owner = np.tile(owner, 4)

        # corner coefficients are corner values of det J
        corners = np.stack([c[:, 0, 0], c[:, -1, 0], c[:, 0, -1], c[:, -1, -1]], axis=1)
        cmin = corners.min(axis=1)
        if corners.size:
            min_sample = min(min_sample, float(cmin.min()))
        bad = cmin <= 0
        if np.any(bad):
            # one witness per owner cell
            bi = np.nonzero(bad)[0]
            own, first = np.unique(owner[bi], return_index=True)
            sel = bi[first]
            fresh = status[own] == 0
            own, sel = own[fresh], sel[fresh]
            k = corners[sel].argmin(axis=1)
            ca = np.where((k == 1) | (k == 3), box[sel, 1], box[sel, 0])
            cb = np.where(k >= 2, box[sel, 3], box[sel, 2])
            cb_ = bounds[own]
            witness[own, 0] = cb_[:, 0] + (cb_[:, 1] - cb_[:, 0]) * ca
            witness[own, 1] = cb_[:, 2] + (cb_[:, 3] - cb_[:, 2]) * cb
            witness_val[own] = corners[sel, k]
            status[own] = -1
        sub_ok = c.reshape(c.shape[0], -1).min(axis=1) > tau[owner]
        keep = (~sub_ok) & (status[owner] == 0)
        # a cell is certified when none of its subcells is still open
        still_open = np.zeros(n_cells, dtype=bool)
        still_open[owner[keep]] = True
        done = np.unique(owner)
        done = done[(status[done] == 0) & ~still_open[done]]
        status[done] = 1
        c, box, owner = c[keep], box[keep], owner[keep]

    unc = np.nonzero(status != 1)[0]
    proven = status[unc] == -1
    return Certificate(
        certified_regular=bool(unc.size == 0),
        cells=cells[unc],
        bounds=bounds[unc],
        proven_singular=proven,
        witnesses=witness[unc[proven]],
        witness_values=witness_val[unc[proven]],
        min_sample=min_sample,
        rounds=rounds,
        threshold=tau,
    )


# --------------------------------------------------------------------------------------------------------
# dense sampling and quadrature
# --------------------------------------------------------------------------------------------------------


@dataclass
class SampleStatistics:
    """det J and scaled Jacobian on a dense uniform k x k sample (cell corners included) of every leaf cell."""

    min_det_j: float
    max_det_j: float
    min_scaled_jacobian: float
    argmin: np.ndarray  # parameter point of the smallest det J
    num_samples: int
    num_nonpositive: int

    @property
    def regular(self) -> bool:
        return self.num_nonpositive == 0

    def scaled(self, scale: float) -> "SampleStatistics":
        """The statistics of the map scaled by ``scale`` (det J times scale^2)."""
        s2 = float(scale) ** 2
        return replaced(self, min_det_j=self.min_det_j * s2, max_det_j=self.max_det_j * s2)


def sample_jacobian(
    spline: Any, samples: int | None = None, poly: CellPolynomials | None = None
) -> SampleStatistics:
    """det J and scaled Jacobian det J / (|s_u| |s_v|) on a uniform samples x samples grid per leaf cell.

    The grid includes the cell corners; the default is 2 (p + 1) points per direction (p the larger degree).
    The scaled Jacobian is defined as 0 where |s_u| |s_v| = 0.  ``poly``: the map's
    :class:`CellPolynomials`, when already computed.
    """
    poly = CellPolynomials(spline) if poly is None else poly
    k = int(samples) if samples is not None else 2 * (max(poly.degree) + 1)
    if k < 2:
        raise SpaceError(f"sample_jacobian needs at least 2 samples per direction; got {k}.")
    x = np.linspace(0.0, 1.0, k)
    d = poly.derivatives(x, x)
    su, sv = d["su"].reshape(-1, 2), d["sv"].reshape(-1, 2)
    det = _det(su, sv)
    sj = _scaled_jacobian(det, su, sv)
    i = int(np.argmin(det))
    return SampleStatistics(
        min_det_j=float(det[i]),
        max_det_j=float(det.max()),
        min_scaled_jacobian=float(sj.min()),
        argmin=poly.points(x, x).reshape(-1, 2)[i].copy(),
        num_samples=int(det.size),
        num_nonpositive=int(np.count_nonzero(det <= 0)),
    )


def _quadrature_values(
    spline: Any, order: tuple[int, int] | None, second: bool, poly: CellPolynomials | None = None
) -> dict[str, np.ndarray]:
    poly = CellPolynomials(spline) if poly is None else poly
    xu, xv, w = gauss_nodes(poly.bounds, _default_order(poly.degree) if order is None else order)
    d = poly.derivatives(xu, xv, second=second)
    out = {k: a.reshape(-1, 2) for k, a in d.items()}
    out["w"] = w
    out["det"] = _det(out["su"], out["sv"])
    return out


def gauss_nodes(bounds: np.ndarray, order: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tensor Gauss-Legendre rule of ``order`` nodes per direction on every cell of ``bounds`` (m, 4): the
    reference nodes xu, xv in (0, 1) and the weights (m * len(xu) * len(xv),) of the points
    ``_cell_points(bounds, xu, xv)``, cell after cell."""
    xu, wu = gauss_legendre(int(order[0]))
    xv, wv = gauss_legendre(int(order[1]))
    xu, wu, xv, wv = (xu + 1) / 2, wu / 2, (xv + 1) / 2, wv / 2
    area = (bounds[:, 1] - bounds[:, 0]) * (bounds[:, 3] - bounds[:, 2])
    return xu, xv, (area[:, None, None] * wu[None, :, None] * wv[None, None, :]).reshape(-1)


def _functionals_from(v: dict[str, np.ndarray]) -> dict[str, float]:
    su, sv, w = v["su"], v["sv"], v["w"]
    uv_dot = np.einsum("ij,ij->i", su, sv)
    uu = np.einsum("ij,ij->i", su, su)
    vv = np.einsum("ij,ij->i", sv, sv)
    den = uu * vv
    cos2 = np.zeros_like(den)
    np.divide(uv_dot**2, den, out=cos2, where=den > 0)
    eu = np.zeros_like(uu)
    ev = np.zeros_like(vv)
    np.divide(np.einsum("ij,ij->i", su, v["suu"]), uu, out=eu, where=uu > 0)
    np.divide(np.einsum("ij,ij->i", sv, v["svv"]), vv, out=ev, where=vv > 0)
    return {
        "orthogonality": float(w @ uv_dot**2),
        "skewness": float(w @ cos2**2),
        "eccentricity": float(w @ (eu**2 + ev**2)),
    }


def functionals(spline: Any, order: tuple[int, int] | None = None) -> dict[str, float]:
    """The paper's functionals (section 4.1) by tensor Gauss quadrature on the leaf cells.

    Q_o = int (s_u . s_v)^2, Q_s = int ((s_u . s_v)^2 / (|s_u|^2 |s_v|^2))^2,
    Q_e = int ((s_u . s_uu) / (s_u . s_u))^2 + ((s_v . s_vv) / (s_v . s_v))^2 over [0,1]^2; a quotient
    whose denominator vanishes counts as 0.  ``order`` is the number of Gauss nodes per direction per cell
    (default 2p+2, 2q+2, exact for Q_o).  Returns dict(orthogonality, skewness, eccentricity).
    """
    return _functionals_from(_quadrature_values(spline, order, second=True))


def negative_jacobian_area_fraction(spline: Any, order: tuple[int, int] | None = None) -> float:
    """Fraction of the parameter area where det J <= 0: sum of Gauss weights at nodes with det J <= 0.

    The indicator is discontinuous, so the error is of the size of the Gauss weights of the cells the zero
    line of det J crosses (decreasing with ``order``, default 2p+2 nodes per direction per cell).
    """
    v = _quadrature_values(spline, order, second=False)
    return float(v["w"][v["det"] <= 0].sum() / v["w"].sum())


# --------------------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------------------


@dataclass
class QualityReport:
    """All quality figures of a map; :meth:`to_dict` gives the JSON-ready form.

    ``regular`` is True when no sample of det J seen anywhere (dense grid, Gauss nodes, certificate nodes and
    subcell corners) is <= 0; ``certified_regular`` is True when det J > 0 is proved on every leaf cell.
    (regular, not certified) therefore means: no fold found, none excluded either.

    ``certified_min_scaled_jacobian`` is a proved lower bound of min det J / (|s_u| |s_v|) beside the sampled
    ``min_scaled_jacobian`` (None when the map is not certified regular; ``scaled_jacobian_bound`` holds the
    per-cell bounds and the reason).

    ``boundary_error`` is max_i |s(t_i) - b_i| / diagonal at the input samples (``boundary_error_argmax`` the
    worst sample); ``geometric_boundary_error`` (relative) and ``geometric_boundary_error_absolute`` are the
    rigorous upper bound of the Hausdorff distance between the map's boundary and the input boundary
    (:func:`boundary_distance`, details in ``boundary_distance``).
    """

    boundary_error: float | None
    boundary_error_absolute: float | None
    boundary_error_argmax: int | None
    geometric_boundary_error: float | None
    geometric_boundary_error_absolute: float | None
    regular: bool
    certified_regular: bool
    min_det_j: float
    min_scaled_jacobian: float
    mean_scaled_jacobian: float
    negative_jacobian_area_fraction: float
    orthogonality: float
    skewness: float
    eccentricity: float
    uncertified_cells: int
    certificate: Certificate = field(repr=False)
    samples: SampleStatistics = field(repr=False)
    boundary_distance: BoundaryDistance | None = field(default=None, repr=False)
    scaled_jacobian_bound: ScaledJacobianBound | None = field(default=None, repr=False)

    @property
    def certified_min_scaled_jacobian(self) -> float | None:
        """Proved lower bound of min det J / (|s_u| |s_v|) (:mod:`thbcad.quality_scaled`); None when the map
        is not certified regular (``scaled_jacobian_bound.reason``)."""
        return None if self.scaled_jacobian_bound is None else self.scaled_jacobian_bound.value

    def boundary_figures(self) -> str:
        """The boundary error as the reports give it: the geometric figure, with the fit residual beside it
        (the residual alone where no geometric figure was measured)."""
        if self.geometric_boundary_error is None:
            return f"{self.boundary_error:.3g} (fit residual)"
        return f"{self.geometric_boundary_error:.3g} (fit residual {self.boundary_error:.3g})"

    def scaled(self, scale: float) -> "QualityReport":
        """The report of the map scaled by ``scale`` (x -> centre + scale x): absolute boundary errors times
        scale, det J times scale^2, Q_o = int (s_u . s_v)^2 times scale^4; relative errors, scaled Jacobians,
        Q_s, Q_e and the certificate's verdict unchanged."""
        s = float(scale)

        def times(value: float | None, power: int) -> float | None:
            return None if value is None else value * s**power

        return replaced(
            self, boundary_error_absolute=times(self.boundary_error_absolute, 1),
            geometric_boundary_error_absolute=times(self.geometric_boundary_error_absolute, 1),
            min_det_j=self.min_det_j * s**2, orthogonality=self.orthogonality * s**4,
            certificate=self.certificate.scaled(s), samples=self.samples.scaled(s),
            boundary_distance=None if self.boundary_distance is None else self.boundary_distance.scaled(s))

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "boundary_error": self.boundary_error,
            "boundary_error_absolute": self.boundary_error_absolute,
            "geometric_boundary_error": self.geometric_boundary_error,
            "geometric_boundary_error_absolute": self.geometric_boundary_error_absolute,
            "geometric_boundary_error_lower": None if self.boundary_distance is None else self.boundary_distance.lower,
            "regular": bool(self.regular),
            "certified_regular": bool(self.certified_regular),
            "min_det_j": float(self.min_det_j),
            "min_scaled_jacobian": float(self.min_scaled_jacobian),
            "certified_min_scaled_jacobian": self.certified_min_scaled_jacobian,
            "scaled_jacobian_bound": None if self.scaled_jacobian_bound is None
            else self.scaled_jacobian_bound.to_dict(),
            "mean_scaled_jacobian": float(self.mean_scaled_jacobian),
            "negative_jacobian_area_fraction": float(self.negative_jacobian_area_fraction),
            "orthogonality": float(self.orthogonality),
            "skewness": float(self.skewness),
            "eccentricity": float(self.eccentricity),
            "uncertified_cells": int(self.uncertified_cells),
        }
        cert = self.certificate.to_dict()
        d["proven_singular_cells"] = cert["proven_singular_cells"]
        d["undecided_cells"] = cert["undecided_cells"]
        d["uncertified_cell_list"] = cert["uncertified_cell_list"]
        return d


def _uncertified_reason(cert: Certificate) -> str | None:
    if cert.certified_regular:
        return None
    proven = int(np.count_nonzero(cert.proven_singular))
    return (f"not certified regular: {proven} leaf cells with det J <= 0 found, "
            f"{cert.num_uncertified - proven} undecided")


def scaled_jacobian_bound(spline: Any, **settings: Any) -> ScaledJacobianBound:
    """The certified lower bound of the scaled Jacobian of a map, after :func:`certify_regularity`
    (:func:`thbcad.quality_scaled.certified_scaled_jacobian`, whose keyword settings are passed on)."""
    poly = CellPolynomials(spline)
    cert = certify_regularity(spline, poly=poly)
    return certified_scaled_jacobian(poly, cert.certified_regular, _uncertified_reason(cert), **settings)


#: A certified map whose certified minimum scaled Jacobian is below this is poor for analysis
#: (:func:`analysis_warning`): its elements there are nearly flat, and finite-element or IGA solutions lose
#: accuracy. At a corner of the face the scaled Jacobian cannot exceed the sine of the corner's angle, so a
#: corner flatter than 177.1 degrees (or sharper than 2.9) always gives the warning.
ANALYSIS_SCALED_JACOBIAN = 0.05

#: the parameter corners the four boundary corners go to, in the order of ``Boundary.corners``
_PARAMETER_CORNERS = ((0, 0), (1, 0), (1, 1), (0, 1))


def analysis_warning(report: QualityReport, space: Any, corner_angles: Any,
                     threshold: float = ANALYSIS_SCALED_JACOBIAN) -> str | None:
    """Why a certified map is poor for analysis, or None (not certified, or good enough).

    The map is poor when its certified minimum scaled Jacobian (or, without the bound, the sampled one) is below
    ``threshold`` (:data:`ANALYSIS_SCALED_JACOBIAN`). The message gives the value and where the minimum lies
    (the leaf cell with the smallest bound): at a corner, with the corner's angle (the scaled Jacobian at a
    corner cannot exceed the sine of its angle: a nearly flat corner, as on a fillet or a tangent joint, or a
    very sharp one); near a side; or inside (a distorted interior). ``corner_angles`` are the interior angles
    in degrees at the corners going to (0,0), (1,0), (1,1), (0,1).
    """
    if not report.certified_regular:
        return None
    value = report.certified_min_scaled_jacobian
    value = float(report.min_scaled_jacobian if value is None else value)
    if value >= threshold:
        return None
    head = f"poor for analysis: min scaled Jacobian {value:.3f} < {threshold:g}"
    bound = report.scaled_jacobian_bound
    if bound is None or bound.worst_cell is None:
        return head
    u0, u1, v0, v1 = (float(x) for x in np.asarray(space.cell_bounds(np.array([bound.worst_cell]))).reshape(4))
    at_u = 0 if u0 <= 0.0 else (1 if u1 >= 1.0 else None)
    at_v = 0 if v0 <= 0.0 else (1 if v1 >= 1.0 else None)
    if at_u is not None and at_v is not None:
        angle = float(np.asarray(corner_angles, dtype=float)[_PARAMETER_CORNERS.index((at_u, at_v))])
        return (f"{head}, at the corner going to ({at_u}, {at_v}), of {angle:.1f} degrees (the scaled Jacobian at "
                f"a corner cannot exceed the sine of its angle, {np.sin(np.radians(angle)):.3f}: a nearly flat "
                "or very sharp corner)")
    if at_u is not None or at_v is not None:
        side = f"u = {at_u}" if at_u is not None else f"v = {at_v}"
        return f"{head}, near the side {side} (distorted elements along the boundary)"
    return f"{head}, inside near (u, v) = ({(u0 + u1) / 2:.2f}, {(v0 + v1) / 2:.2f}) (a distorted interior)"


def meets_tolerance(report: Any, tol: float) -> bool:
    """A quality report's fit residual at the samples (``boundary_error``) is known and at most ``tol``
    (relative): the methods' own criterion inside their loops, at the samples they fitted. Whether a map meets
    the user's tolerance is :func:`tolerance_error`'s figure."""
    return report.boundary_error is not None and report.boundary_error <= tol


def tolerance_error(report: Any, polyline: bool, allowance: float = 0.0) -> float | None:
    """The figure a map's tolerance is judged by (relative to the box diagonal, like ``boundary_error``), None
    where the report has no boundary figures.

    On a polyline (points given as the boundary itself) the geometric (Hausdorff) error's upper bound
    ``geometric_boundary_error``: a fit that meets the vertices but strays between them misses. On curves
    (exact side curves, or samples of curves such as a CAD face's edges) the larger of the fit residual at the
    samples and :func:`beyond_samples` (``allowance``: how far the samples' polyline may stray from the curves,
    relative to the same diagonal; 0 for exact curves): the map may lie off the samples' chords by the chords'
    own sagitta, which the curves do not have, but a map that meets the samples and swings out farther misses.
    """
    if report.boundary_error is None or report.geometric_boundary_error is None:
        return None if report.boundary_error is None else float(report.boundary_error)
    if polyline:
        return float(report.geometric_boundary_error)
    return max(float(report.boundary_error), beyond_samples(report, allowance))


def boundary_tolerance_error(report: Any, boundary: Any, box: str = "axis") -> tuple[float | None, str]:
    """(figure, its name) that the tolerance of the map of ``boundary`` (a :class:`thbcad.Boundary`) with this
    report is judged by: :func:`tolerance_error` with the boundary's kind (:attr:`~thbcad.Boundary.is_polyline`)
    and its samples' deviation from their curves (``sampling_deviation``, relative to the ``box`` diagonal);
    the name says which figure it is ("boundary error", "fit residual", or "swing beyond the samples")."""
    if boundary.is_polyline:  # no allowance on a polyline: its own box is not needed
        return tolerance_error(report, True), "boundary error"
    error = tolerance_error(report, False, boundary.sampling_deviation / box_diagonal(boundary.points, box))
    return error, "fit residual" if error == report.boundary_error else "swing beyond the samples"


def meets_boundary_tolerance(report: Any, boundary: Any, tol: float, box: str = "axis") -> bool:
    """The map of ``boundary`` with this report meets the relative tolerance ``tol``: the figure of
    :func:`boundary_tolerance_error` is known and at most ``tol``."""
    error = boundary_tolerance_error(report, boundary, box)[0]
    return error is not None and error <= tol


def beyond_samples(report: Any, allowance: float) -> float:
    """How much farther than ``allowance`` (relative to the box diagonal) the map's boundary certainly is from
    the input's polyline somewhere: the geometric error's lower estimate (a distance attained; the upper bound's
    slack, 6 % on a border patch of AustriaSmooth that follows its curve, would otherwise count) less the
    allowance."""
    distance = report.boundary_distance
    return float(report.geometric_boundary_error if distance is None else distance.lower) - allowance


def assess(
    spline: Any,
    parameters: np.ndarray | None = None,
    points: np.ndarray | None = None,
    samples: int | None = None,
    *,
    order: tuple[int, int] | None = None,
    max_subdivisions: int = 4,
    rtol: float = CERTIFICATE_RTOL,
    box: str = "axis",
    boundary: Any = None,
    tol: float | None = None,
    rel_gap: float = 0.05,
) -> QualityReport:
    """Every quality measure of a planar map in one report.

    The measures are computed in working coordinates x_hat = (x - centre) / scale
    (:class:`~thbcad.geometry.local.LocalCoordinates` of the points, else of the map's coefficients) and
    reported in the caller's units (:meth:`QualityReport.scaled`): far from the origin the certificate and det J
    then keep their digits.

    Args:
        spline: the map.
        parameters, points: boundary samples (t_i, b_i) for the boundary error; both or neither.  A
            :class:`thbcad.Boundary` may be passed as ``parameters`` alone (its ``parameters`` and ``points``,
            and it is the ``boundary`` too).
        boundary: the input boundary for the geometric boundary error (:func:`boundary_distance`): a
            :class:`thbcad.Boundary` (its exact curves when it has them); without it the points, ordered by
            their parameters around the square, are taken as a closed polyline.  Given alone, its own samples
            give the fit residual.
        tol: the caller's relative tolerance, if any: the boundary error is not refined below 1e-3 tol.
        rel_gap: the boundary error's bound is refined to within (1 + rel_gap) of its lower estimate.
        samples: dense sample points per direction per leaf cell (default 2 (p + 1)).
        order: Gauss nodes per direction per leaf cell for the area fraction and the functionals
            (default 2p + 2, 2q + 2).
        max_subdivisions, rtol: certificate settings, see :func:`certify_regularity`.
        box: the box whose diagonal the boundary error is relative to, see :func:`boundary_error`.

    Returns:
        A :class:`QualityReport` (``to_dict()`` for JSON).
    """
    if points is None and hasattr(parameters, "parameters") and hasattr(parameters, "points"):
        boundary = parameters if boundary is None else boundary  # a thbcad.Boundary
        parameters, points = parameters.parameters, parameters.points
    if parameters is None and points is None and boundary is not None:
        parameters, points = boundary.parameters, boundary.points
    if (parameters is None) != (points is None):
        raise BoundaryError("assess: give both parameters and points for the boundary error, or neither.")
    # everything in working coordinates (centred, scaled by a power of two: thbcad.geometry.local), since
    # differences of coefficients far from the origin keep few digits; the report is scaled back at the end
    if points is not None:
        parameters, points = _samples(parameters, points)
    local = LocalCoordinates.of(spline.coefficients if points is None else points)
    spline = local.spline_to_local(spline)
    be = geo = None
    if points is not None:
        points = local.to_local(points)
        be = boundary_error(spline, parameters, points, box)
        ring = points[square_order(parameters)] if boundary is None else local.boundary_to_local(boundary)
        geo = boundary_distance(spline, ring, box=box, rel_gap=rel_gap, tol=tol)
    poly = CellPolynomials(spline)
    dense = sample_jacobian(spline, samples, poly=poly)
    quad = _quadrature_values(spline, order, second=True, poly=poly)
    f = _functionals_from(quad)
    cert = certify_regularity(spline, max_subdivisions=max_subdivisions, rtol=rtol, poly=poly)
    sj = _scaled_jacobian(quad["det"], quad["su"], quad["sv"])
    min_sj = min(dense.min_scaled_jacobian, float(sj.min()))
    scaled = certified_scaled_jacobian(poly, cert.certified_regular, _uncertified_reason(cert), sampled=min_sj)

    det, w = quad["det"], quad["w"]
    min_det = min(dense.min_det_j, float(det.min()), cert.min_sample)
    regular = dense.regular and bool(np.all(det > 0)) and cert.min_sample > 0
    local_report = QualityReport(
        boundary_error=None if be is None else be["relative"],
        boundary_error_absolute=None if be is None else be["absolute"],
        boundary_error_argmax=None if be is None else be["argmax"],
        geometric_boundary_error=None if geo is None else geo.error,
        geometric_boundary_error_absolute=None if geo is None else geo.error_absolute,
        regular=bool(regular),
        certified_regular=cert.certified_regular,
        min_det_j=min_det,
        min_scaled_jacobian=min_sj,
        mean_scaled_jacobian=float(w @ sj / w.sum()),
        negative_jacobian_area_fraction=float(w[det <= 0].sum() / w.sum()),
        orthogonality=f["orthogonality"],
        skewness=f["skewness"],
        eccentricity=f["eccentricity"],
        uncertified_cells=cert.num_uncertified,
        certificate=cert,
        samples=dense,
        boundary_distance=geo,
        scaled_jacobian_bound=scaled,
    )
    return local_report.scaled(local.scale)
