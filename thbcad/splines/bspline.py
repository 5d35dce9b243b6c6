"""One-dimensional B-splines on an open knot vector and its dyadic refinements.

Level 0 is the knot vector the user gives; level l splits every non-empty knot span of level 0 into 2**l equal
spans (new knots simple, the original interior knots keep their multiplicity). ``KnotLevels`` computes, for any
level, the knots, the span of a parameter, the non-zero basis functions and their derivatives
(the de Boor-Cox recurrence and the derivative formula) and the two-scale relation between
consecutive levels (the Oslo algorithm: Lyche & Morken, *Spline Methods*, section 4.2).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from ..errors import SpaceError

__all__ = ["MAX_DEGREE", "KnotLevels", "validate_open_knots", "basis_derivatives", "knot_insertion_matrix",
           "uniform_open_knots"]

MAX_DEGREE = 5


def validate_open_knots(knots: np.ndarray, degree: int) -> np.ndarray:
    """Check an open (clamped) knot vector on [0, 1] and return it as a float array.

    Raises :class:`SpaceError` when the degree is outside 1..5, the knots are not finite and non-decreasing,
    the end knots are not repeated ``degree + 1`` times, an interior knot is repeated more than ``degree``
    times, or the knots do not span [0, 1].
    """
    if not isinstance(degree, (int, np.integer)) or not 1 <= degree <= MAX_DEGREE:
        raise SpaceError(f"degree {degree!r} is out of range: use an integer from 1 to {MAX_DEGREE}")
    t = np.asarray(knots, dtype=float).ravel()
    if t.size < 2 * (degree + 1) or not np.all(np.isfinite(t)):
        raise SpaceError(f"knot vector needs at least {2 * (degree + 1)} finite knots for degree {degree}")
    if np.any(np.diff(t) < 0):
        raise SpaceError("knot vector is not non-decreasing; sort the knots")
    p = degree
    if not (np.all(t[: p + 1] == t[0]) and np.all(t[-(p + 1):] == t[-1])):
        raise SpaceError(f"knot vector is not open: repeat the first and last knot {p + 1} times (degree {p})")
    if t[0] != 0.0 or t[-1] != 1.0:
        raise SpaceError(f"knot vector spans [{t[0]}, {t[-1]}]; THB spaces live on [0, 1]: rescale the knots")
    interior = t[p + 1 : -(p + 1)]
    if interior.size:
        _, counts = np.unique(interior, return_counts=True)
        if counts.max() > p:
            raise SpaceError(f"an interior knot is repeated {counts.max()} times; at most {p} keeps the basis continuous")
    return t


def basis_derivatives(knots: np.ndarray, degree: int, span_knot: np.ndarray, u: np.ndarray, nder: int) -> np.ndarray:
    """Values and derivatives of the ``degree + 1`` B-splines that do not vanish on a knot span.

    ``span_knot[n]`` is the knot index k with t_k <= u[n] < t_{k+1} (a non-empty span); the result ``D`` has
    shape (nder + 1, len(u), degree + 1) and ``D[d, n, r]`` is the d-th derivative of B_{k-p+r} at u[n].
    Values by the de Boor-Cox recurrence B_{i,d} = w_{i,d} B_{i,d-1} + (1 - w_{i+1,d}) B_{i+1,d-1} with
    w_{i,d} = (u - t_i) / (t_{i+d} - t_i); derivatives by B'_{i,d} = d (B_{i,d-1} / (t_{i+d} - t_i) -
    B_{i+1,d-1} / (t_{i+d+1} - t_{i+1})) applied repeatedly to lower-degree values (de Boor, *A Practical
    Guide to Splines*, chapter X). Vectorised over points; 0/0 terms (repeated knots) are 0.
    """
    p = degree
    n = u.shape[0]
    k = span_knot[:, None]
    values = [np.ones((n, 1))]
    for d in range(1, p + 1):
        i = k - d + np.arange(d + 1)[None, :]  # the functions B_{i,d} on the span
        prev = np.zeros((n, d + 2))
        prev[:, 1:-1] = values[-1]
        t_i, t_id = knots[i], knots[i + d]
        t_i1, t_id1 = knots[i + 1], knots[i + d + 1]
        left = _safe_ratio(u[:, None] - t_i, t_id - t_i)
        right = _safe_ratio(t_id1 - u[:, None], t_id1 - t_i1)
        values.append(left * prev[:, :-1] + right * prev[:, 1:])
    out = np.zeros((nder + 1, n, p + 1))
    out[0] = values[p]
    for order in range(1, min(nder, p) + 1):
        cur = values[p - order]
        for d in range(p - order + 1, p + 1):
            i = k - d + np.arange(d + 1)[None, :]
            prev = np.zeros((n, d + 2))
            prev[:, 1:-1] = cur
            a = _safe_ratio(np.ones_like(prev[:, :-1]), knots[i + d] - knots[i])
            b = _safe_ratio(np.ones_like(prev[:, 1:]), knots[i + d + 1] - knots[i + 1])
            cur = d * (a * prev[:, :-1] - b * prev[:, 1:])
        out[order] = cur
    return out


def _falling(m: int, d: int) -> float:
    """Falling factorial m (m-1) ... (m-d+1)."""
    return float(np.prod(np.arange(m - d + 1, m + 1))) if d else 1.0


def _safe_ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den with 0 where den == 0 (the B-spline convention for repeated knots)."""
    return np.divide(num, den, out=np.zeros(np.broadcast_shapes(num.shape, den.shape)), where=den != 0)


def knot_insertion_matrix(coarse: np.ndarray, fine: np.ndarray, degree: int) -> sp.csc_matrix:
    """Matrix A with B_j[coarse] = sum_i A[i, j] B_i[fine] for knot vectors ``coarse`` contained in ``fine``.

    Row i holds the discrete B-splines alpha_j(i) = R_1(tau_{i+1}) ... R_p(tau_{i+p}) (the Oslo algorithm,
    Lyche & Morken, *Spline Methods*, Theorem 4.6), vectorised over all fine indices i.
    """
    p = degree
    t, tau = coarse, fine
    n_fine = tau.size - p - 1
    i = np.arange(n_fine)
    mu = np.searchsorted(t, tau[i], side="right") - 1
    vec = np.ones((n_fine, 1))
    for k in range(1, p + 1):
        x = tau[i + k]
        new = np.zeros((n_fine, k + 1))
        for r in range(k):
            j = mu - k + 1 + r
            w = (x - t[j]) / (t[j + k] - t[j])
            new[:, r] += vec[:, r] * (1.0 - w)
            new[:, r + 1] += vec[:, r] * w
        vec = new
    cols = mu[:, None] - p + np.arange(p + 1)[None, :]
    keep = vec != 0.0
    rows = np.broadcast_to(i[:, None], cols.shape)
    n_coarse = t.size - p - 1
    return sp.csc_matrix((vec[keep], (rows[keep], cols[keep])), shape=(n_fine, n_coarse))


class KnotLevels:
    """The dyadic hierarchy of knot vectors of one parameter direction (see the module docstring)."""

    def __init__(self, knots: np.ndarray, degree: int):
        self.degree = int(degree)
        self.base_knots = validate_open_knots(knots, degree)
        breaks, mult = np.unique(self.base_knots, return_counts=True)
        self._base_breaks = breaks
        self._base_mult = mult
        self.base_spans = breaks.size - 1
        # lru_cache on bound methods: one cache per instance
        self.breaks = lru_cache(maxsize=None)(self._breaks)
        self.knots = lru_cache(maxsize=None)(self._knots)
        self.span_knot_index = lru_cache(maxsize=None)(self._span_knot_index)
        self.function_cells = lru_cache(maxsize=None)(self._function_cells)
        self.subdivision = lru_cache(maxsize=None)(self._subdivision)
        self.span_polynomials = lru_cache(maxsize=None)(self._span_polynomials)
        self.stacked_spans = lru_cache(maxsize=None)(self._stacked_spans)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, KnotLevels)
            and self.degree == other.degree
            and np.array_equal(self.base_knots, other.base_knots)
        )

    def __hash__(self) -> int:
        return hash((self.degree, self.base_knots.tobytes()))

    def num_spans(self, level: int) -> int:
        """Number of non-empty knot spans (cells) at ``level``."""
        return self.base_spans << level

    def num_functions(self, level: int) -> int:
        return self.knots(level).size - self.degree - 1

    def _breaks(self, level: int) -> np.ndarray:
        """Distinct knots of ``level``: a + (b - a) * k / 2**l on every level-0 span [a, b] (exact dyadics)."""
        a = self._base_breaks[:-1, None]
        b = self._base_breaks[1:, None]
        frac = np.arange(1 << level, dtype=float)[None, :] / float(1 << level)
        inner = (a + (b - a) * frac).ravel()
        return np.append(inner, self._base_breaks[-1])

    def _multiplicities(self, level: int) -> np.ndarray:
        mult = np.ones(self.num_spans(level) + 1, dtype=np.int64)
        mult[:: 1 << level] = self._base_mult
        return mult

    def _knots(self, level: int) -> np.ndarray:
        return np.repeat(self.breaks(level), self._multiplicities(level))

    def _span_knot_index(self, level: int) -> np.ndarray:
        """For every cell i of ``level``, the knot index k with t_k = breaks[i] < t_{k+1}."""
        return np.cumsum(self._multiplicities(level))[:-1] - 1

    def _function_cells(self, level: int) -> tuple[np.ndarray, np.ndarray]:
        """First and last cell (inclusive) of the support of every B-spline of ``level``."""
        t = self.knots(level)
        br = self.breaks(level)
        p = self.degree
        a = np.arange(self.num_functions(level))
        first = np.searchsorted(br, t[a], side="left")
        last = np.searchsorted(br, t[a + p + 1], side="left") - 1
        return first, last

    def locate(self, level: int, u: np.ndarray) -> np.ndarray:
        """Cell index of every parameter (half-open spans [a, b), the last span closed at 1)."""
        cells = np.searchsorted(self.breaks(level), u, side="right") - 1
        return np.minimum(cells, self.num_spans(level) - 1)

    def _local_coordinates(
        self, levels: np.ndarray, cells: np.ndarray, u: np.ndarray, num_levels: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row g of every point's span in :meth:`stacked_spans`, local coordinate t = (u - a) / h in the span
        [a, a + h], the width h); point n lies in span ``cells[n]`` of level ``levels[n]``."""
        offsets, _, left, width, _ = self.stacked_spans(num_levels)
        g = offsets[levels] + cells
        h = width[g]
        return g, (u - left[g]) / h, h

    def basis_on_spans(
        self, levels: np.ndarray, cells: np.ndarray, u: np.ndarray, nder: int, num_levels: int
    ) -> np.ndarray:
        """Derivatives (nder+1, n, p+1) of the p+1 B-splines that do not vanish at each point, at its own level.

        Point n lies in span ``cells[n]`` of level ``levels[n]`` (all levels below ``num_levels``). Uses the
        Taylor coefficients of every span (:meth:`span_polynomials`, stacked over the levels) and Horner's rule
        in the local coordinate t = (u - a) / h of the span [a, a + h]: the d-th derivative (d <= nder <= p) is
        sum_{m>=d} m!/(m-d)! c_m t^(m-d) / h^d.
        """
        p = self.degree
        polynomials = self.stacked_spans(num_levels)[1]
        g, t, h = self._local_coordinates(levels, cells, u, num_levels)
        coef = [polynomials[m][g] for m in range(p + 1)]  # per power m: (n, p+1 functions), contiguous
        t = t[:, None]
        out = np.empty((nder + 1, u.shape[0], p + 1))
        for d in range(nder + 1):
            acc = out[d]
            np.multiply(coef[p], _falling(p, d), out=acc)
            for m in range(p - 1, d - 1, -1):
                acc *= t
                acc += coef[m] * _falling(m, d) if d else coef[m]
            if d:
                acc /= (h ** d)[:, None]
        return out

    def monomials_on_spans(
        self, levels: np.ndarray, cells: np.ndarray, u: np.ndarray, nder: int, num_levels: int
    ) -> np.ndarray:
        """Derivatives (nder+1, n, p+1) with respect to u of the monomials t^m (m = 0..p) of the local
        coordinate t = (u - a) / h of each point's span: d^d/du^d t^m = m!/(m-d)! t^(m-d) / h^d (0 for m < d).
        With :meth:`taylor_on_spans`, sum_m C[r, m] t^m is the r-th B-spline that does not vanish there."""
        p = self.degree
        _, t, h = self._local_coordinates(levels, cells, u, num_levels)
        powers = np.empty((u.shape[0], p + 1))
        powers[:, 0] = 1.0
        for m in range(1, p + 1):
            np.multiply(powers[:, m - 1], t, out=powers[:, m])
        out = np.zeros((nder + 1, u.shape[0], p + 1))
        out[0] = powers
        for d in range(1, nder + 1):
            falling = np.array([_falling(m, d) for m in range(d, p + 1)])
            np.multiply(powers[:, : p + 1 - d], falling, out=out[d][:, d:])
            out[d][:, d:] /= (h ** d)[:, None]
        return out

    def taylor_on_spans(self, levels: np.ndarray, cells: np.ndarray, num_levels: int) -> np.ndarray:
        """(n, p+1, p+1) Taylor coefficients C[n, r, m] of the p+1 B-splines r that do not vanish on span
        ``cells[n]`` of level ``levels[n]``, in the powers t^m of the span's local coordinate."""
        offsets, polynomials = self.stacked_spans(num_levels)[:2]
        return polynomials[:, offsets[levels] + cells].transpose(1, 2, 0)

    def first_functions(self, levels: np.ndarray, cells: np.ndarray, num_levels: int) -> np.ndarray:
        """Index of the first of the p+1 B-splines that do not vanish on span ``cells[n]`` of ``levels[n]``."""
        offsets, _, _, _, first = self.stacked_spans(num_levels)
        return first[offsets[levels] + cells]

    def _stacked_spans(self, num_levels: int) -> tuple[np.ndarray, ...]:
        """The spans of levels 0 .. num_levels-1 in one table: (level offsets, Taylor coefficients (power,
        span, function), left end, width, first non-zero function) -- span i of level l is offsets[l] + i."""
        levels = range(num_levels)
        offsets = np.cumsum([0] + [self.num_spans(level) for level in levels])
        polynomials = np.concatenate([self.span_polynomials(level) for level in levels]).transpose(2, 0, 1)
        polynomials = np.ascontiguousarray(polynomials)
        left = np.concatenate([self.breaks(level)[:-1] for level in levels])
        width = np.concatenate([np.diff(self.breaks(level)) for level in levels])
        first = np.concatenate([self.span_knot_index(level) - self.degree for level in levels])
        return offsets, polynomials, left, width, first

    def _span_polynomials(self, level: int) -> np.ndarray:
        """(cells, p+1, p+1): B_{k-p+r}(a + t h) = sum_m C[cell, r, m] t^m on every span [a, a + h].

        The coefficients are the Taylor coefficients B^(m)(a) h^m / m! at the left end of the span, exact for
        the polynomial piece of that span.
        """
        p = self.degree
        br = self.breaks(level)
        cells = np.arange(self.num_spans(level))
        a = br[:-1]
        h = br[1:] - a
        ders = basis_derivatives(self.knots(level), p, self.span_knot_index(level)[cells], a, p)
        fact = np.array([np.prod(np.arange(1, m + 1)) for m in range(p + 1)], dtype=float)
        scale = h[None, :] ** np.arange(p + 1)[:, None] / fact[:, None]  # (p+1, cells)
        return np.ascontiguousarray(np.transpose(ders * scale[:, :, None], (1, 2, 0)))

    def _subdivision(self, level: int) -> sp.csc_matrix:
        """Two-scale matrix from ``level`` to ``level + 1`` (columns: coarse functions)."""
        return knot_insertion_matrix(self.knots(level), self.knots(level + 1), self.degree)

    def cells_of_functions(self, level: int, functions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        first, last = self.function_cells(level)
        return first[functions], last[functions]


def uniform_open_knots(elements: int, degree: int) -> np.ndarray:
    """Open knot vector on [0, 1] with ``elements`` equal spans."""
    if not isinstance(elements, (int, np.integer)) or elements < 1:
        raise SpaceError(f"number of elements {elements!r} must be a positive integer")
    inner = np.linspace(0.0, 1.0, int(elements) + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])
