"""A certified lower bound of the scaled Jacobian SJ = det J / (|s_u| |s_v|) of a planar THB-spline map.

On a leaf cell the map s is one tensor polynomial of bidegree (p, q), so s_u and s_v are polynomials (of
bidegree (p-1, q) and (p, q-1), written here in bidegree (p, q)); in the cell's reference coordinates
(a, b) in [0,1]^2,

    s_u = sum_kl U_kl B_k^p(a) B_l^q(b),   s_v = sum_kl V_kl B_k^p(a) B_l^q(b)       (U_kl, V_kl in R^2).

Products are polynomials of bidegree (2p, 2q) whose Bernstein coefficients come from the product formula

    (f g)_kl = sum_{i+j=k, r+s=l} w^p_kij w^q_lrs f_ir g_js,
    w^n_kij = binom(n, i) binom(n, j) / binom(2n, k)       (w >= 0, sum_{i+j=k} w^n_kij = 1),

which gives the coefficients D of det J = x_u y_v - y_u x_v, P of |s_u|^2 and Q of |s_v|^2.  The Bernstein
basis is a nonnegative partition of unity (convex hull property): a polynomial whose coefficients are all
>= 0 is >= 0 on the cell.  By the arithmetic-geometric mean inequality, for any lambda > 0

    |s_u| |s_v| <= G := (lambda |s_u|^2 + |s_v|^2 / lambda) / 2,   G_kl = (lambda P_kl + Q_kl / lambda) / 2,

so det J - t G >= 0 on the cell, hence SJ >= t, as soon as D_kl - t G_kl >= 0 for every kl.  With all D_kl > 0
the largest such t is

    SJ >= t_cell = min over kl with G_kl > 0 of D_kl / G_kl,      lambda = sqrt(mean Q / mean P).        (1)

The comparison is coefficient by coefficient (each D_kl, P_kl, Q_kl is within O(h^2) of the value at the
Greville point (k/2p, l/2q)), and the mean inequality is tight where lambda = |s_v| / |s_u|, so (1) is
within O(h^2) of the minimum as the (sub)cell shrinks; the plain quotient min D / (max |U| max |V|) is only
within O(h), since its three extremes need not lie at one point, and on the maps tried (1) was 3 to 200
times closer to the sampled minimum at the same subdivision budget.  The cell's sampled value, the minimum
of SJ at its (sub)cell corners (corner coefficients are values: U_00 = s_u(0, 0), ...), is an upper bound of
the minimum; (sub)cells whose bound is below (1 - rel_gap) times the smallest value seen (corners, and the
caller's samples) are split by de Casteljau subdivision at the midpoints, for at most ``max_rounds`` rounds
and ``budget`` times the number of leaf cells (plus :data:`MIN_SUBCELLS`) of new subcells (the worst bounds
first), so the cost stays a fraction of :func:`thbcad.quality.assess`.

This is the Bezier bounding of the Jacobian determinant of Johnen, Remacle & Geuzaine, "Geometrical validity
of curvilinear finite elements", J. Comput. Phys. 233 (2013) 359-372, extended to the scaled Jacobian by
the mean inequality; for the Bernstein facts (convex hull, product, subdivision) see Farouki, "The Bernstein
polynomial basis: a centennial retrospective", CAGD 29 (2012) 379-419.

Round-off (unit round-off u = 2^-53, gamma_n = n u / (1 - n u), Higham, "Accuracy and Stability of Numerical
Algorithms", 2nd ed. 2002, section 3.1: a sum of n products computed in any order is within
gamma_(n+1) sum |terms| of the exact one).  Every coefficient is computed with a bound e of its error (one
number per (sub)cell, valid for all its coefficients), and (1) is evaluated with D - e_D and
P + e_P, Q + e_Q, so the result is a proved lower bound under one stated model of the spline evaluator:

(E) the node values s_u(x) = sum_i c_i dB_i/du(x) returned by the basis evaluation are within
    (kappa u + gamma_m) S(x) of the exact ones, S(x) = sum_i |dB_i/du(x)| max_d |c_id| (m the nonzero terms,
    kappa = 4 (p+1) (q+1) 2^(p+q) for the cell's Taylor form of the B-splines, whose monomial coefficients
    are at most 2^p 2^q times the basis' values, and the nonnegative extraction); the same for s_v.

Everything after (E) is bounded, not modelled:

* node positions: the nodes are u0 + h x_k computed in floating point, at most 4u / h from the intended
  reference node in the reference coordinate (and inside the cell: the nearest node is h x_0 >> u from its
  edge), and s_u moves by at most 2 p^2 Lambda max|values| per unit of reference coordinate (Markov's
  inequality for the polynomial; Lambda below), 2 q^2 in b;
* interpolation: U = A_p^-1 F A_q^-T from the node values F with the Bernstein collocation matrices A (whose
  computed entries are within gamma_(n+4) relative of the exact ones, libm's pow being within an ulp); the
  computed inverse M is checked a posteriori: r >= ||I - M A||_inf (the computed residual plus its own
  round-off) < 1 gives
  ||A^-1 - M||_inf <= d = ||M|| r / (1 - r) (Neumann series), so, with E_F the node values' error bound,
  e_U <= ||M_p|| ||M_q|| E_F + (F_max + E_F)(d_p (||M_q|| + d_q) + ||M_p|| d_q)
  + (gamma_(p+1) + gamma_(q+1) + gamma_(p+1) gamma_(q+1)) ||M_p|| ||M_q|| F_max,
  and Lambda = (||M_p|| + d_p)(||M_q|| + d_q) >= max |U| / max |F|;
* subdivision (the matrices are exact binary fractions, rows nonnegative summing to 1): the error bound
  carries over and grows by (gamma_(p+1) + gamma_(q+1) + gamma_(p+1) gamma_(q+1)) max |U| per round;
* the products (the weights of each output sum to 1): e_D = 2 (max|U| e_V + e_U max|V| + e_U e_V)
  + 2 gamma_T max|U| max|V|, e_P = 2 (2 max|U| e_U + e_U^2) + 2 gamma_T max|U|^2 (e_Q alike), with
  T = (p+1)^2 (q+1)^2 + 6 (every term passes through at most that many roundings: weights, the products,
  the sums, the final sum or difference of the two coordinates' terms);
* the bounds themselves are sums and products of nonnegative numbers: they are enlarged by (1 + gamma_16);
  G's coefficients (which may be negative) get gamma_16 (lambda (|P| + e_P) + (|Q| + e_Q) / lambda) added,
  and the final quotient is reduced by (1 - gamma_8).

``roundoff`` reports how much of the bound the round-off terms take, 1 - t_cell / t_cell(e = 0), on the
(sub)cells that decide it: 1e-9 on well-scaled maps, up to 4e-4 on an indirect map of Austria (min SJ
1.5e-4, coordinates 1e4 times its smallest cells).  The bound is given only for a map that
:func:`thbcad.quality.certify_regularity` certified regular; there det J > 0 everywhere, so a (sub)cell where
some D_kl - e_D <= 0 (det J too small beside its round-off to bound the quotient) contributes the bound 0,
still a valid one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from math import comb
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import SpaceError

if TYPE_CHECKING:  # pragma: no cover
    from .quality import CellPolynomials

__all__ = ["MIN_SUBCELLS", "UNIT_ROUNDOFF", "ScaledJacobianBound", "certified_scaled_jacobian", "subdivision_matrices",
           "tensor_apply"]

#: Unit round-off of IEEE double precision.
UNIT_ROUNDOFF = 2.0**-53

#: New subcells the subdivision may always make, beside ``budget`` per leaf cell: a map of a few cells gets a
#: few rounds on its worst cells (256 subcells cost about a millisecond).
MIN_SUBCELLS = 256

#: (Sub)cells whose bounds are computed at once (keeps the temporaries near 100 MB at bidegree (3, 3)).
BLOCK_CELLS = 16384


def _gamma(n: float) -> float:
    """gamma_n = n u / (1 - n u): the relative error bound of n roundings (Higham 2002, Lemma 3.1)."""
    return n * UNIT_ROUNDOFF / (1.0 - n * UNIT_ROUNDOFF)


def subdivision_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau at t = 1/2: degree-n Bernstein coefficients on [0, 1/2] are L @ c, on [1/2, 1] R @ c.

    L[i, j] = binom(i, j) / 2^i (exact binary fractions), R = L reversed in both indices.
    """
    L = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for j in range(i + 1):
            L[i, j] = comb(i, j) / 2.0**i
    R = L[::-1, ::-1].copy()
    return L, R


def tensor_apply(eu: np.ndarray, values: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """out[c, a, b, :] = sum_ij eu[a, i] values[c, i, j, :] ev[b, j]  (two batched matrix products)."""
    c, i, j, d = values.shape
    x = np.matmul(eu, values.reshape(c, i, j * d)).reshape(c, eu.shape[0], j, d)
    return np.matmul(ev, x)


@cache
def _product_weights(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The weights W[k, i, j] = binom(n, i) binom(n, j) / binom(2n, k) for i + j = k (else 0), with which the
    degree-2n Bernstein coefficients of a product of two degree-n polynomials are sum_ij W[k, i, j] a_i b_j;
    as the matrices W[(k, j), i] ((2n+1)(n+1), n+1) and W[k, (i, j)] (2n+1, (n+1)^2)."""
    w = np.zeros((2 * n + 1, n + 1, n + 1))
    for i in range(n + 1):
        for j in range(n + 1):
            w[i + j, i, j] = comb(n, i) * comb(n, j) / comb(2 * n, i + j)
    by_kj = w.transpose(0, 2, 1).reshape(-1, n + 1).copy()
    by_k = w.reshape(2 * n + 1, -1).copy()
    for m in (by_kj, by_k):
        m.setflags(write=False)
    return by_kj, by_k


def _products(pairs: list[tuple[np.ndarray, np.ndarray]], sign: float = 1.0) -> np.ndarray:
    """Bernstein coefficients (c, 2p+1, 2q+1) of f_0 g_0 + sign f_1 g_1 for bidegree-(p, q) coefficient
    arrays (c, p+1, q+1), by the product formula of the module docstring: in u first (each output term is one
    product, then a sum over j), then in v (a sum over r, s)."""
    c, p1, q1 = pairs[0][0].shape
    w_u, _ = _product_weights(p1 - 1)
    _, w_v = _product_weights(q1 - 1)
    h = None
    for f, g in pairs:
        f_op = np.matmul(w_u, f).reshape(c, 2 * p1 - 1, p1, q1).transpose(0, 1, 3, 2)  # (c, k, r, j)
        term = np.matmul(f_op, g[:, None, :, :])  # (c, k, r, s) = sum_ij W[k, i, j] f_ir g_js
        h = term if h is None else h + sign * term
    return np.matmul(h.reshape(c, 2 * p1 - 1, q1 * q1), w_v.T)


def _inverse_error(a: np.ndarray, m: np.ndarray) -> tuple[float, float]:
    """(||M||_inf, d) with ||A^-1 - M||_inf <= d, A the exact collocation matrix near the computed ``a``.

    |A - a| <= gamma_(n+4) |a| entrywise (binomial, two powers and two products per entry); r bounds
    ||I - M A||_inf: the computed residual, its round-off gamma_(n+1) || |M| |a| || and the perturbation
    gamma_(n+4) || |M| |a| ||.  A^-1 = (I - R)^-1 M gives ||A^-1 - M|| <= ||M|| r / (1 - r).
    """
    n = a.shape[0]
    grow = 1.0 + _gamma(2 * n + 4)
    absprod = np.abs(np.abs(m) @ np.abs(a)).sum(axis=1).max()
    residual = np.abs(np.eye(n) - m @ a).sum(axis=1).max()
    r = (residual + (_gamma(n + 1) + _gamma(n + 4)) * absprod) * grow
    if not r < 1.0:
        raise SpaceError(f"the degree-{n - 1} Bernstein collocation matrix is too ill-conditioned to bound its "
                         f"inverse's round-off (residual {r:.3g}).")
    norm = float(np.abs(m).sum(axis=1).max()) * grow
    return norm, norm * r / (1.0 - r) * grow


@dataclass(frozen=True)
class _Pieces:
    """Bernstein coefficients of s_u, s_v on (sub)cells with bounds of their error, and the cells' figures."""

    su: np.ndarray  # (n, p+1, q+1, 2)
    sv: np.ndarray
    eu: np.ndarray  # (n,) bound of |U_exact - U| entrywise
    ev: np.ndarray
    owner: np.ndarray  # (n,) leaf cell index
    lower: np.ndarray = field(init=False)  # (n,) lower bound of SJ on the (sub)cell
    sampled: np.ndarray = field(init=False)  # (n,) smallest SJ at the (sub)cell's corners
    roundoff: np.ndarray = field(init=False)  # (n,) the round-off terms' share of the quotient

    def __post_init__(self) -> None:
        lower, sampled, roundoff = _bound(self.su, self.sv, self.eu, self.ev)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "sampled", sampled)
        object.__setattr__(self, "roundoff", roundoff)


def _bound(su: np.ndarray, sv: np.ndarray, eu: np.ndarray, ev: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower bound (1) with round-off per (sub)cell, the smallest corner value of SJ, the round-off share;
    BLOCK_CELLS (sub)cells at a time (the products' temporaries are ~100 numbers per coefficient)."""
    parts = [_bound_block(su[k:k + BLOCK_CELLS], sv[k:k + BLOCK_CELLS], eu[k:k + BLOCK_CELLS],
                          ev[k:k + BLOCK_CELLS]) for k in range(0, max(su.shape[0], 1), BLOCK_CELLS)]
    return tuple(np.concatenate(a) for a in zip(*parts))


def _bound_block(su: np.ndarray, sv: np.ndarray, eu: np.ndarray, ev: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p, q = su.shape[1] - 1, su.shape[2] - 1
    ux, uy, vx, vy = su[..., 0], su[..., 1], sv[..., 0], sv[..., 1]
    det = _products([(ux, vy), (uy, vx)], sign=-1.0)
    norm2_u = _products([(ux, ux), (uy, uy)])
    norm2_v = _products([(vx, vx), (vy, vy)])
    amax = np.abs(su).max(axis=(1, 2, 3))
    bmax = np.abs(sv).max(axis=(1, 2, 3))
    grow, g_t = 1.0 + _gamma(16), 2.0 * _gamma((p + 1) ** 2 * (q + 1) ** 2 + 6)
    e_det = (2.0 * (amax * ev + eu * bmax + eu * ev) + g_t * amax * bmax) * grow
    e_u = (2.0 * (2.0 * amax * eu + eu * eu) + g_t * amax * amax) * grow
    e_v = (2.0 * (2.0 * bmax * ev + ev * ev) + g_t * bmax * bmax) * grow
    det_low = det - e_det[:, None, None]
    # (1): lambda ~ |s_v| / |s_u| on the (sub)cell, G = (lambda |s_u|^2 + |s_v|^2 / lambda) / 2 from above
    mean_u, mean_v = norm2_u.mean(axis=(1, 2)), norm2_v.mean(axis=(1, 2))
    positive = (det_low.min(axis=(1, 2)) > 0) & (mean_u > 0) & (mean_v > 0)
    lam = np.sqrt(np.where(positive, mean_v, 1.0) / np.where(positive, mean_u, 1.0))[:, None, None]
    # rounding: the coefficients may be negative, so its bound is relative to their magnitudes
    p_up, q_up = norm2_u + e_u[:, None, None], norm2_v + e_v[:, None, None]
    slack = _gamma(16) * (lam * (np.abs(norm2_u) + e_u[:, None, None]) + (np.abs(norm2_v) + e_v[:, None, None]) / lam)
    g_up = (lam * p_up + q_up / lam + slack) * (0.5 * (1.0 + _gamma(2)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(g_up > 0, det_low / g_up, np.inf).min(axis=(1, 2))
        plain = np.where(g_up > 0, det / g_up, np.inf).min(axis=(1, 2))
    lower = np.where(positive, np.minimum(ratio, 1.0) * (1.0 - _gamma(8)), 0.0)
    # corners: (sub)cell corner coefficients are the values of s_u, s_v there
    cu, cv = su[:, [0, -1]][:, :, [0, -1]], sv[:, [0, -1]][:, :, [0, -1]]
    cdet = cu[..., 0] * cv[..., 1] - cu[..., 1] * cv[..., 0]
    cnorm = np.hypot(cu[..., 0], cu[..., 1]) * np.hypot(cv[..., 0], cv[..., 1])
    sampled = np.where(cnorm > 0, cdet / np.where(cnorm > 0, cnorm, 1.0), 0.0).min(axis=(1, 2))
    share = np.where(positive & (lower > 0), 1.0 - lower / np.where(plain > 0, plain, 1.0), 0.0)
    return lower, sampled, share


def _split(pieces: _Pieces, pick: np.ndarray, mats: tuple[tuple[np.ndarray, np.ndarray], ...]) -> _Pieces:
    """The four quarters of the picked (sub)cells (de Casteljau; error bounds grown by the round-off)."""
    (Lu, Ru), (Lv, Rv) = mats
    p, q = Lu.shape[0] - 1, Lv.shape[0] - 1
    g = _gamma(p + 1) + _gamma(q + 1) + _gamma(p + 1) * _gamma(q + 1)
    su, sv = pieces.su[pick], pieces.sv[pick]
    grow = 1.0 + _gamma(4)
    eu = (pieces.eu[pick] + g * np.abs(su).max(axis=(1, 2, 3))) * grow
    ev = (pieces.ev[pick] + g * np.abs(sv).max(axis=(1, 2, 3))) * grow
    parts_u, parts_v = [], []
    for Su in (Lu, Ru):
        for Sv in (Lv, Rv):
            parts_u.append(tensor_apply(Su, su, Sv))
            parts_v.append(tensor_apply(Su, sv, Sv))
    return _Pieces(np.concatenate(parts_u), np.concatenate(parts_v), np.tile(eu, 4), np.tile(ev, 4),
                   np.tile(pieces.owner[pick], 4))


def _initial_pieces(poly: CellPolynomials) -> _Pieces:
    """Bernstein coefficients of s_u, s_v on every leaf cell from the node values, with error bounds."""
    p, q = poly.degree
    (au, av), (mu, mv) = poly.collocation, poly.inverse_collocation
    nu, du = _inverse_error(au, mu)
    nv, dv = _inverse_error(av, mv)
    lam = (nu + du) * (nv + dv)
    g_mm = _gamma(p + 1) + _gamma(q + 1) + _gamma(p + 1) * _gamma(q + 1)
    scale_u, scale_v, terms = poly.roundoff_scales
    kappa = 4.0 * (p + 1) * (q + 1) * 2.0 ** (p + q)
    h_u, h_v = poly.bounds[:, 1] - poly.bounds[:, 0], poly.bounds[:, 3] - poly.bounds[:, 2]
    rho = lam * (2 * p * p * 4 * UNIT_ROUNDOFF / h_u + 2 * q * q * 4 * UNIT_ROUNDOFF / h_v)
    margin = min(poly.nodes[0][0], poly.nodes[1][0]) * np.minimum(h_u, h_v)
    if np.any(rho >= 0.5) or np.any(margin <= 4 * UNIT_ROUNDOFF):
        raise SpaceError("a leaf cell is too small for the node positions' round-off to be bounded.")
    grow = 1.0 + _gamma(16)
    coefficients, errors = [], []
    for values, scale in zip(poly.node_values, (scale_u, scale_v)):
        f_max = np.abs(values).max(axis=(1, 2, 3))
        e_in = (kappa * UNIT_ROUNDOFF + _gamma(terms)) * scale.max(axis=(1, 2))
        e_f = (e_in + rho * (f_max + e_in) / (1.0 - rho)) * grow
        err = (nu * nv * e_f + (f_max + e_f) * (du * (nv + dv) + nu * dv) + g_mm * nu * nv * f_max) * grow
        coefficients.append(tensor_apply(mu, values, mv))
        errors.append(err)
    return _Pieces(coefficients[0], coefficients[1], errors[0], errors[1], np.arange(poly.num_cells))


@dataclass(frozen=True)
class ScaledJacobianBound:
    """Outcome of :func:`certified_scaled_jacobian`.

    Attributes:
        value: proved lower bound of min SJ over [0,1]^2, or None (``reason`` says why).
        reason: None when ``value`` is given, else why not (the map is not certified regular).
        cell_bounds: (n_leaf,) lower bound of SJ per leaf cell (NaN without ``value``).
        sampled: smallest SJ seen, at the leaf cells' and subcells' corners and the caller's ``sampled``
            (an upper bound of the minimum; NaN without ``value``).
        worst_cell: (level, i, j) of the leaf cell with the smallest bound, or None.
        rounds: subdivision rounds made.
        subcells: subcells made by subdivision.
        roundoff: the largest share of the round-off terms in a bound that decides the map's minimum
            (relative; 0 without ``value``).
    """

    value: float | None
    reason: str | None
    cell_bounds: np.ndarray = field(repr=False)
    sampled: float = float("nan")
    worst_cell: tuple[int, int, int] | None = None
    rounds: int = 0
    subcells: int = 0
    roundoff: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "reason": self.reason, "sampled": None if self.value is None
                else float(self.sampled), "worst_cell": None if self.worst_cell is None else list(self.worst_cell),
                "subdivision_rounds": int(self.rounds), "subcells": int(self.subcells),
                "roundoff": float(self.roundoff)}


def certified_scaled_jacobian(
    poly: CellPolynomials,
    certified_regular: bool,
    reason: str | None = None,
    *,
    rel_gap: float = 0.05,
    max_rounds: int = 4,
    budget: float = 1.0,
    sampled: float = float("inf"),
) -> ScaledJacobianBound:
    """Proved lower bound of the scaled Jacobian det J / (|s_u| |s_v|) of a map, per leaf cell and overall.

    Formula (1) of the module docstring on every leaf cell, with the round-off bounds stated there, then
    subdivision: while some (sub)cell's bound is below (1 - rel_gap) times the smallest value of SJ seen (at
    the (sub)cell corners and ``sampled``: an upper bound of the true minimum), the lowest such (sub)cells are
    split in four, at most ``max_rounds`` rounds and ``budget`` x (leaf cells) + :data:`MIN_SUBCELLS` new
    subcells in all.

    Args:
        poly: the map's :class:`thbcad.quality.CellPolynomials` on all its leaf cells.
        certified_regular: det J > 0 is proved on [0,1]^2 (:func:`thbcad.quality.certify_regularity`); the
            bound is computed only then.
        reason: why the map is not certified (for the report), when it is not.
        rel_gap, max_rounds, budget: the subdivision's target and limits (see above).
        sampled: a sampled value of SJ from elsewhere (:func:`thbcad.quality.assess` passes its dense
            samples' minimum), taken into the map's sampled minimum that sets the target.

    Returns:
        A :class:`ScaledJacobianBound`; ``value`` <= the minimum of SJ over [0,1]^2.

    Raises:
        SpaceError: bad settings; a cell too small or a degree too high for the round-off to be bounded.
    """
    if not (0.0 <= rel_gap < 1.0 and max_rounds >= 0 and budget >= 0.0):
        raise SpaceError(f"certified_scaled_jacobian: need 0 <= rel_gap < 1, max_rounds >= 0, budget >= 0; got "
                         f"{rel_gap}, {max_rounds}, {budget}.")
    n_cells = poly.num_cells
    if not certified_regular or n_cells == 0:
        why = reason or ("the map is not certified regular" if n_cells else "the map has no leaf cells")
        return ScaledJacobianBound(None, why, np.full(n_cells, np.nan))
    pieces = _initial_pieces(poly)
    p, q = poly.degree
    mats = (subdivision_matrices(p), subdivision_matrices(q))
    done: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (lower, owner, roundoff) of pieces not split
    sampled = min(float(sampled), float(pieces.sampled.min()))
    left = int(budget * n_cells) + MIN_SUBCELLS
    rounds = subcells = 0
    while rounds < max_rounds:
        target = (1.0 - rel_gap) * sampled
        low = np.nonzero(pieces.lower < target)[0]
        count = min(low.size, left // 4)
        if count == 0:
            break
        pick = low[np.argsort(pieces.lower[low], kind="stable")[:count]]
        keep = np.ones(pieces.owner.size, dtype=bool)
        keep[pick] = False
        done.append((pieces.lower[keep], pieces.owner[keep], pieces.roundoff[keep]))
        pieces = _split(pieces, pick, mats)
        sampled = min(sampled, float(pieces.sampled.min()))
        rounds, subcells, left = rounds + 1, subcells + 4 * count, left - 4 * count
    lower, owner, share = (np.concatenate(parts) for parts in zip(*done, (pieces.lower, pieces.owner,
                                                                            pieces.roundoff)))
    cell_bounds = np.full(n_cells, np.inf)
    np.minimum.at(cell_bounds, owner, lower)
    worst = int(np.argmin(cell_bounds))
    deciding = share[lower <= cell_bounds[worst]]
    roundoff = float(deciding[np.isfinite(deciding)].max(initial=0.0))
    return ScaledJacobianBound(
        value=float(cell_bounds[worst]),
        reason=None,
        cell_bounds=cell_bounds,
        sampled=sampled,
        worst_cell=tuple(int(x) for x in poly.cells[worst]),
        rounds=rounds,
        subcells=subcells,
        roundoff=roundoff,
    )
