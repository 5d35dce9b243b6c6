"""The geometric boundary error of a map: a rigorous upper bound of the Hausdorff distance between the image of
the square's boundary and the input boundary, with a lower estimate.

S = s(d[0,1]^2) is the image of the four sides of the square (the curves t -> s(side_points(k, t)),
:mod:`thbcad.geometry.square`); B is the input boundary: the closed polyline ``boundary.points``, or the four
exact side curves ``boundary.curves`` (:class:`thbcad.geometry.curves.BSplineCurve`, rational ones included)
when there are any.  The figure is the two-sided Hausdorff distance

    H(S, B) = max( sup_{x in S} d(x, B), sup_{y in B} d(y, S) ),

the honest boundary error: the fit residual max_i |s(t_i) - b_i| at the input samples only says how
well the samples are hit, not how far the curve strays between them (a 522-point star: residual 3.7e-4,
distance 5.4e-3).

How it is bounded (:func:`boundary_distance`).  Both S and B are cut into Bezier pieces: on a leaf cell the THB
map is one tensor polynomial (Giannelli, Juttler, Speleers 2012), so on the edge of a leaf cell that lies on a
side of the square it is one polynomial curve of degree n = max(p, q), whose Bernstein (Bezier) control points
come exactly (up to round-off) from n + 1 values at Chebyshev nodes; a polyline segment is a degree-1 piece; a
B-spline curve is one (rational) Bezier piece per knot span.  Bisection of a piece is de Casteljau subdivision
of its homogeneous control points, with no further evaluation of the map.  Three facts give the bounds:

1. convex hull: a Bezier piece with positive weights lies in the convex hull of its control points P_i; so its
   Hausdorff distance to its chord [P_0, P_n] is at most eps = max_i d(P_i, [P_0, P_n]) (the curve side by
   convexity of the distance to a segment; the chord side because the piece runs from P_0 to P_n, so it meets
   every line orthogonal to the chord, within eps of the chord's line); and its length is at most the length
   of its control polygon (de Casteljau subdivision cuts corners, and converges to the curve);
2. for a convex set C (a chord), x -> d(x, C) is convex, so its sup over a piece is at most max_i d(P_i, C);
   with the other set Y replaced by its chords c_k and their eps_k, d(x, Y) <= d(x, c_k) + eps_k for every k,
   hence  sup_{x in piece} d(x, Y) <= min_k max_i d(P_i, c_k) + eps_k  (a second-order bound: the P_i approach
   the curve like h^2); k runs over the chords nearest to the piece's two ends;
3. x -> d(x, Y) is 1-Lipschitz: with u_a, u_b upper bounds of d at the piece's ends and L its control polygon
   length, sup_{piece} d(x, Y) <= min((u_a + u_b + L) / 2, u_a + L, u_b + L).

A piece's bound is the smaller of 2 and 3.  The lower estimate is max over the pieces' ends x (points of S or
B) of d(x, Y_chords) - max_k eps_k <= d(x, Y) (exact for a polyline Y, where every eps_k = 0): a distance
attained by a point of one set from the whole other set, so a true lower bound of H.  Pieces whose bound
exceeds max((1 + rel_gap) lower, floor) by more than the height eps_k of the chord they were bounded with
(splitting cannot remove that) are bisected until none is left; the chords of the other set are refined
first until every eps_k <= eta = (rel_gap lower + floor) / 4, so the second-order bound is tight.  The result
``error_absolute`` = max of all pieces' bounds >= H, and <= (1 + rel_gap) lower + floor + eta when
``converged``.  The floor is 1e-3 of the caller's tolerance (``tol``), else 1e-9 of the diagonal (a floor of
tol / 10 halved the bisection's time on split outlines, but on G+Smo's jigsaw01 with exact curves the input's
pieces then stopped converging and the nearest-chord queries grew past 20 GB).  The work is bounded (MAX_FLAT
pieces per flattened set, MAX_PIECES new pieces per direction, the worst pieces split first); when the
budget is spent ``converged`` is False and the figure is still a bound, only looser.

For exact curves there is a second, parametric bound: every point s_k(t) = s(side_points(k, t)) of S is
within |s_k(t) - c_k(t)| of the point c_k(t) of B and vice versa, so H <= max_k sup_t |s_k(t) - c_k(t)|; on
the common refinement of the breakpoints the difference is one polynomial per span, bounded by its largest
Bezier coefficient.  It is round-off where the map reproduces the curves (a CAD face with exact sides), which
the chords could only resolve to their heights; the smaller of the two bounds is reported.

Distances from points to a set of chords are exact: a KD-tree over points spaced at most h along every chord
gives candidates; k nearest samples suffice when the k-th is farther than d* + h/2 (d* the best exact
candidate distance), else k grows.  Everything is vectorised numpy / scipy; the only loops are the bisection
rounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb
from typing import Any

import numpy as np
from scipy.interpolate import BSpline
from scipy.spatial import cKDTree

from .errors import BoundaryError, SpaceError
from .frozen import replaced
from .geometry.polygon import box_diagonal, segment_distance
from .geometry.square import side_of, side_parameter, side_points

__all__ = ["BoundaryDistance", "boundary_distance", "square_order"]

#: Relative floor (to the box diagonal) below which the bisection stops refining when no tolerance is given.
DEFAULT_FLOOR = 1e-9
#: Fraction of the tolerance that is the floor when a tolerance is given.
TOL_FLOOR = 1e-3
#: Work budget: flattening a set's chords may make up to MAX_FLAT pieces, each one-sided bisection up to
#: MAX_PIECES more; beyond, the bound stays looser (still a bound) and ``converged`` is False.  (Where the two
#: sets coincide, e.g. a map reproducing exact curves, the bound then ends near the chord heights, ~1e-8.)
MAX_PIECES = 60_000
MAX_FLAT = 20_000
MAX_ROUNDS = 60


# ------------------------------------------------------------------------------------------------------------
# Bezier pieces
# ------------------------------------------------------------------------------------------------------------


def _chebyshev(n: int) -> np.ndarray:
    k = np.arange(n + 1)
    return (1.0 - np.cos((2 * k + 1) * np.pi / (2 * n + 2))) / 2.0


def _bernstein_inverse(n: int) -> np.ndarray:
    """Inverse of the degree-n Bernstein matrix at n + 1 Chebyshev nodes: values -> Bezier coefficients."""
    x = _chebyshev(n)[:, None]
    m = np.arange(n + 1)[None, :]
    binom = np.array([comb(n, j) for j in range(n + 1)], dtype=float)[None, :]
    return np.linalg.inv(binom * x**m * (1.0 - x) ** (n - m))


def _to_bezier(values: np.ndarray) -> np.ndarray:
    """Bezier coefficients (m, n+1, d) from values (m, n+1, d) at the Chebyshev nodes; a constant offset (the
    mean) is taken out first, since the rows of the inverse sum to one (partition of unity)."""
    n = values.shape[1] - 1
    ref = values.mean(axis=1, keepdims=True)
    return np.einsum("ij,mjd->mid", _bernstein_inverse(n), values - ref) + ref


def _elevate(hom: np.ndarray, n: int) -> np.ndarray:
    """Degree elevation of Bezier coefficients (m, k+1, d) to degree n (exact)."""
    while hom.shape[1] - 1 < n:
        k = hom.shape[1] - 1
        i = (np.arange(1, k + 1) / (k + 1))[None, :, None]
        mid = i * hom[:, :-1] + (1 - i) * hom[:, 1:]
        hom = np.concatenate([hom[:, :1], mid, hom[:, -1:]], axis=1)
    return hom


def _halves(hom: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau at 1/2 of homogeneous Bezier coefficients (m, n+1, 3): the two halves' coefficients."""
    n = hom.shape[1] - 1
    left, right = [hom[:, 0]], [hom[:, -1]]
    cur = hom
    for _ in range(n):
        cur = 0.5 * (cur[:, :-1] + cur[:, 1:])
        left.append(cur[:, 0])
        right.append(cur[:, -1])
    return np.stack(left, axis=1), np.stack(right[::-1], axis=1)


@dataclass
class _Pieces:
    """Bezier pieces: homogeneous control points (m, n+1, 3), owner (side or curve index), parameter [a, b]."""

    hom: np.ndarray
    owner: np.ndarray
    a: np.ndarray
    b: np.ndarray

    def __len__(self) -> int:
        return int(self.hom.shape[0])

    def take(self, mask: np.ndarray) -> "_Pieces":
        return _Pieces(self.hom[mask], self.owner[mask], self.a[mask], self.b[mask])

    def split(self) -> "_Pieces":
        left, right = _halves(self.hom)
        mid = 0.5 * (self.a + self.b)
        return _Pieces(np.concatenate([left, right]), np.concatenate([self.owner, self.owner]),
                       np.concatenate([self.a, mid]), np.concatenate([mid, self.b]))

    @staticmethod
    def join(parts: list["_Pieces"]) -> "_Pieces":
        return _Pieces(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("hom", "owner", "a", "b")))

    def cartesian(self) -> np.ndarray:
        return self.hom[..., :2] / self.hom[..., 2:]

    def heights(self, cart: np.ndarray | None = None) -> np.ndarray:
        """eps per piece: max_i d(P_i, [P_0, P_n]), the Hausdorff bound between piece and chord."""
        c = self.cartesian() if cart is None else cart
        d, _ = segment_distance(c, c[:, :1], c[:, -1:])
        return d.max(axis=1)


class _Chords:
    """The chords [a_k, b_k] of a piece set with their heights eps_k; exact nearest-chord queries."""

    def __init__(self, pieces: _Pieces):
        cart = pieces.cartesian()
        self.pieces = pieces
        self.a, self.b = cart[:, 0], cart[:, -1]
        self.eps = pieces.heights(cart)
        self.eps_max = float(self.eps.max()) if self.eps.size else 0.0
        length = np.linalg.norm(self.b - self.a, axis=1)
        total = float(length.sum())
        self.h = max(float(np.median(length)), total / (4 * length.size), 1e-300)
        count = np.maximum(np.ceil(length / self.h).astype(np.int64), 1)
        owner = np.repeat(np.arange(length.size), count + 1)
        start = np.repeat(np.cumsum(count + 1) - (count + 1), count + 1)
        frac = (np.arange(owner.size) - start) / count[owner]
        self.owner = owner
        samples = self.a[owner] + frac[:, None] * (self.b - self.a)[owner]
        self.tree = cKDTree(samples)
        self.num_samples = samples.shape[0]

    def nearest(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(chord index, exact distance, segment parameter) of the nearest chord of every point x (m, 2)."""
        m = x.shape[0]
        idx, dist, lam = np.zeros(m, dtype=np.int64), np.zeros(m), np.zeros(m)
        todo = np.arange(m)
        k = min(8, self.num_samples)
        while todo.size:
            rk, ii = self.tree.query(x[todo], k=k)
            rk, ii = rk.reshape(todo.size, k), ii.reshape(todo.size, k)
            cand = self.owner[ii]
            d, la = segment_distance(x[todo, None, :], self.a[cand], self.b[cand])
            j = np.argmin(d, axis=1)
            r = np.arange(todo.size)
            dstar = d[r, j]
            ok = np.full(todo.size, True) if k == self.num_samples else rk[:, -1] >= (dstar + 0.5 * self.h) * (1 + 1e-12)
            sel = todo[ok]
            idx[sel], dist[sel], lam[sel] = cand[r, j][ok], dstar[ok], la[r, j][ok]
            todo = todo[~ok]
            k = min(4 * k, self.num_samples)
        return idx, dist, lam


@dataclass
class _Bounds:
    upper: np.ndarray  # (m,) upper bound of sup over the piece of d(x, Y)
    lower: np.ndarray  # (m,) lower bound of d at the piece's worse end
    end: np.ndarray  # (m,) 0 or 1: the end with the larger upper bound
    chord: np.ndarray  # (m,) nearest chord of that end
    lam: np.ndarray  # (m,) its segment parameter
    slack: np.ndarray  # (m,) chord height of the chord of the convex bound: what splitting cannot remove


_FIELDS = ("upper", "lower", "end", "chord", "lam", "slack")


def _piece_bounds(pieces: _Pieces, other: _Chords) -> _Bounds:
    """Facts 2 and 3 of the module docstring for every piece against the other set's chords."""
    cart = pieces.cartesian()
    m = cart.shape[0]
    ends = cart[:, [0, -1]].reshape(-1, 2)
    ci, d, lam = other.nearest(ends)
    ci, d, lam = ci.reshape(m, 2), d.reshape(m, 2), lam.reshape(m, 2)
    ue = d + other.eps[ci]
    length = np.linalg.norm(np.diff(cart, axis=1), axis=2).sum(axis=1)
    lip = np.minimum((ue[:, 0] + ue[:, 1] + length) / 2, np.minimum(ue[:, 0], ue[:, 1]) + length)
    conv, slack = np.full(m, np.inf), np.zeros(m)
    for e in (0, 1):
        c = ci[:, e]
        dc, _ = segment_distance(cart, other.a[c][:, None, :], other.b[c][:, None, :])
        bound = dc.max(axis=1) + other.eps[c]
        better = bound < conv
        conv, slack = np.where(better, bound, conv), np.where(better, other.eps[c], slack)
    end = np.argmax(ue, axis=1)
    r = np.arange(m)
    low = np.maximum(d - other.eps_max, 0.0).max(axis=1)
    return _Bounds(np.minimum(lip, conv), low, end, ci[r, end], lam[r, end], slack)


def _map_pieces(spline: Any, cuts: np.ndarray | None = None) -> _Pieces:
    """Exact Bezier pieces of the map's four sides, one per edge of a leaf cell on the side of the square, cut
    further at the points ``cuts`` (m, 2) of the square's boundary (the parameters of the input's vertices:
    then every piece runs along one segment of the input polyline, and the convex bound against that segment
    is of second order from the first round; a piece across a vertex gets only the first-order Lipschitz
    bound, which halves per bisection)."""
    space = spline.space
    bounds = np.asarray(space.cell_bounds(space.leaf_cells()), dtype=float).reshape(-1, 4)
    n = max(int(d) for d in space.degree)
    u0, u1, v0, v1 = bounds.T
    cut_side = None if cuts is None else side_of(cuts)
    sides, a, b = [], [], []
    for k, on, lo, hi in ((0, v0 == 0.0, u0, u1), (1, u1 == 1.0, v0, v1), (2, v1 == 1.0, 1 - u1, 1 - u0),
                          (3, u0 == 0.0, 1 - v1, 1 - v0)):
        breaks = np.union1d(lo[on], hi[on])  # the leaf edges tile the side
        if cut_side is not None:
            t = side_parameter(cuts[cut_side == k], k)
            t = t[(t > breaks[0]) & (t < breaks[-1])]
            at = np.searchsorted(breaks, t)  # breaks[at - 1] < t <= breaks[at]
            near = np.minimum(t - breaks[at - 1], breaks[at] - t)
            breaks = np.union1d(breaks, t[near > 1e-9])  # no sliver pieces beside a leaf edge's end
        sides.append(np.full(breaks.size - 1, k))
        a.append(breaks[:-1])
        b.append(breaks[1:])
    side, a, b = np.concatenate(sides), np.concatenate(a), np.concatenate(b)
    x = _chebyshev(n)
    t = a[:, None] + (b - a)[:, None] * x[None, :]
    uv = side_points(np.repeat(side, n + 1), t.ravel())
    val = np.asarray(spline.evaluate(uv), dtype=float)
    if val.ndim != 2 or val.shape[1] != 2:
        raise SpaceError(f"boundary_distance needs a planar map; it evaluates to shape {val.shape[1:]} per point.")
    ctrl = _to_bezier(val.reshape(side.size, n + 1, 2))
    hom = np.concatenate([ctrl, np.ones(ctrl.shape[:2] + (1,))], axis=2)
    return _Pieces(hom, side, a, b)


def _polyline_pieces(points: np.ndarray) -> _Pieces:
    p = np.asarray(points, dtype=float)
    q = np.roll(p, -1, axis=0)
    hom = np.concatenate([np.stack([p, q], axis=1), np.ones((p.shape[0], 2, 1))], axis=2)
    i = np.arange(p.shape[0])
    return _Pieces(hom, i, np.zeros(i.size), np.ones(i.size))


def _curve_pieces(curves: list) -> _Pieces:
    """One (rational) Bezier piece per knot span of every curve, in homogeneous form (w x, w y, w)."""
    parts, n = [], max(int(c.degree) for c in curves)
    for k, c in enumerate(curves):
        p = int(c.degree)
        br = c.breakpoints
        lo, hi = br[:-1], br[1:]
        x = _chebyshev(p)
        t = lo[:, None] + (hi - lo)[:, None] * x[None, :]
        h = BSpline(c.knots, c.homogeneous(), p, extrapolate=True)(t.ravel())
        hom = _elevate(_to_bezier(h.reshape(lo.size, p + 1, 3)), n)
        parts.append(_Pieces(hom, np.full(lo.size, k), lo, hi))
    out = _Pieces.join(parts)
    if np.any(out.hom[..., 2] <= 0):
        raise BoundaryError("boundary_distance: a curve has non-positive Bezier weights; its convex hull property "
                            "does not hold.")
    return out


# ------------------------------------------------------------------------------------------------------------
# the bisection
# ------------------------------------------------------------------------------------------------------------


class _State:
    def __init__(self, rel_gap: float, floor: float):
        self.rel_gap, self.floor, self.lower, self.converged = rel_gap, floor, 0.0, True

    @property
    def goal(self) -> float:
        return max((1.0 + self.rel_gap) * self.lower, self.floor)

    @property
    def eta(self) -> float:
        return (self.rel_gap * self.lower + self.floor) / 4.0


def _flatten(pieces: _Pieces, state: _State, eps_max: float | None = None, budget: int = MAX_FLAT) -> _Pieces:
    """Bisect pieces until every chord height eps <= eta (or there would be more than ``budget`` pieces)."""
    for _ in range(MAX_ROUNDS):
        eps = pieces.heights()
        bad = eps > (state.eta if eps_max is None else eps_max)
        if not bad.any():
            break
        room = budget - len(pieces)
        if int(bad.sum()) > room:  # the budget: split the worst pieces only, then stop
            state.converged = False
            if room <= 0:
                break
            bad = _worst(eps, bad, room)
        pieces = _Pieces.join([pieces.take(~bad), pieces.take(bad).split()])
    return pieces


def _worst(values: np.ndarray, mask: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` entries of ``mask`` with the largest values (a mask)."""
    idx = np.nonzero(mask)[0]
    out = np.zeros_like(mask)
    out[idx[np.argsort(-values[idx], kind="stable")[:count]]] = True
    return out


def _refine(pieces: _Pieces, other: _Chords, state: _State) -> tuple[_Pieces, _Bounds]:
    """Bisect pieces until every piece's bound is within the goal, creating at most MAX_PIECES more pieces;
    returns the final pieces and their bounds."""
    done_p, done_b, active = [], [], pieces
    total, budget = len(pieces), len(pieces) + MAX_PIECES
    for rnd in range(MAX_ROUNDS):
        bd = _piece_bounds(active, other)
        if bd.lower.size:
            state.lower = max(state.lower, float(bd.lower.max()))
        # a bound above the goal by no more than the other set's chord height is not helped by splitting
        need = bd.upper - bd.slack > state.goal
        room = 0 if rnd == MAX_ROUNDS - 1 else budget - total
        if int(need.sum()) > room:  # the budget: the worst pieces first, the rest keep their (looser) bounds
            state.converged = False
            need = _worst(bd.upper, need, max(room, 0))
        keep = ~need
        done_p.append(active.take(keep))
        done_b.append(_Bounds(*(getattr(bd, f)[keep] for f in _FIELDS)))
        if not need.any():
            break
        active = active.take(need).split()
        total += int(need.sum())
    joined = _Bounds(*(np.concatenate([getattr(b, f) for b in done_b]) for f in _FIELDS))
    return _Pieces.join(done_p), joined


def _parametric_bound(spline: Any, curves: list) -> float:
    """max_k sup_t |s(side_points(k, t)) - c_k(t)| (each point of S is that close to a point of B and back, so
    this bounds H(S, B) too): on the common refinement of the breakpoints of side k of the map and of c_k the
    difference is one polynomial per span, bounded by its largest Bezier coefficient (convex hull).  Exact to
    round-off where the map reproduces the curves; inf for rational curves."""
    if any(c.is_rational or c.domain != (0.0, 1.0) for c in curves):
        return float("inf")
    space = spline.space
    bounds = np.asarray(space.cell_bounds(space.leaf_cells()), dtype=float).reshape(-1, 4)
    u0, u1, v0, v1 = bounds.T
    brk = [np.r_[u0[v0 == 0], 1.0], np.r_[v0[u1 == 1], 1.0], np.r_[1 - u1[v1 == 1], 1.0], np.r_[1 - v1[u0 == 0], 1.0]]
    n = max(max(int(d) for d in space.degree), max(int(c.degree) for c in curves))
    x = _chebyshev(n)
    out = 0.0
    for k, c in enumerate(curves):
        br = np.unique(np.r_[brk[k], c.breakpoints, 0.0])
        t = (br[:-1, None] + np.diff(br)[:, None] * x[None, :]).ravel()
        diff = spline.evaluate(side_points(k, t)) - c.evaluate(t)
        coef = _to_bezier(diff.reshape(br.size - 1, n + 1, 2))
        out = max(out, float(np.linalg.norm(coef, axis=2).max()))
    return out


def _map_parameter(pieces: _Pieces, t: np.ndarray) -> np.ndarray:
    """Points of d[0,1]^2 at local parameters t in [0, 1] of the map's pieces."""
    return side_points(pieces.owner, pieces.a + t * (pieces.b - pieces.a))


# ------------------------------------------------------------------------------------------------------------
# the result
# ------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BoundaryDistance:
    """The outcome of :func:`boundary_distance`: the Hausdorff distance between the map's boundary image S and
    the input boundary B, bounded.

    Attributes:
        error: upper bound of H(S, B) divided by ``diagonal``.
        error_absolute: upper bound of H(S, B).
        lower: a lower bound of H(S, B) divided by ``diagonal`` (a distance attained by a sampled point of one
            set from the whole other set).
        lower_absolute: the same, absolute.
        map_to_input, input_to_map: absolute upper bounds of sup_S d(., B) and sup_B d(., S).
        worst_parameter: (2,) point of d[0,1]^2 where the bound is largest.
        diagonal: the reference length (diagonal of the box of ``boundary.points``).
        converged: the bisection reached its goal (error <= (1 + rel_gap) lower, or the floor); when False, the
            work budget ran out and the bound is looser (still a bound).
        exact_curves: B was the exact side curves (else the polyline of the points).
        map_pieces, input_pieces: how many Bezier pieces the bisection ended with on either side.
    """

    error: float
    error_absolute: float
    lower: float
    lower_absolute: float
    map_to_input: float
    input_to_map: float
    worst_parameter: np.ndarray
    diagonal: float
    converged: bool
    exact_curves: bool
    map_pieces: int
    input_pieces: int
    _map_bound: np.ndarray = field(repr=False)
    _map_uv: np.ndarray = field(repr=False)
    _input_bound: np.ndarray = field(repr=False)
    _input_uv: np.ndarray = field(repr=False)

    def parameters_above(self, threshold: float) -> np.ndarray:
        """Points (m, 2) of d[0,1]^2 where the bound exceeds ``threshold`` (relative to ``diagonal``, like
        ``error``): the midpoints of the map's pieces whose bound exceeds it (each inside one leaf cell's edge),
        and for the input's pieces above it the parameter of the nearest point of the map's chords."""
        t = float(threshold) * self.diagonal
        return np.concatenate([self._map_uv[self._map_bound > t], self._input_uv[self._input_bound > t]])

    def scaled(self, scale: float) -> "BoundaryDistance":
        """The distance of the map and the boundary both scaled by ``scale``: lengths times scale."""
        s = float(scale)
        return replaced(self, error_absolute=self.error_absolute * s, lower_absolute=self.lower_absolute * s,
                       map_to_input=self.map_to_input * s, input_to_map=self.input_to_map * s,
                       diagonal=self.diagonal * s, _map_bound=self._map_bound * s, _input_bound=self._input_bound * s)

    def to_dict(self) -> dict[str, Any]:
        return {"error": self.error, "error_absolute": self.error_absolute, "lower": self.lower,
                "worst_parameter": [float(v) for v in self.worst_parameter], "converged": self.converged,
                "exact_curves": self.exact_curves}


def square_order(parameters: np.ndarray) -> np.ndarray:
    """The order of points of d[0,1]^2 counter-clockwise from (0, 0) (side k, then its parameter t)."""
    uv = np.asarray(parameters, dtype=float)
    side = side_of(uv)
    return np.lexsort([side_parameter(uv, side), side])


def boundary_distance(spline: Any, boundary: Any, box: str = "axis", rel_gap: float = 0.05,
                      tol: float | None = None) -> BoundaryDistance:
    """Rigorous upper bound (and a lower estimate) of the Hausdorff distance between the image of the square's
    boundary under ``spline`` and the input boundary (algorithm and proof: the module docstring).

    Args:
        spline: a planar THB map (``space.leaf_cells``, ``space.cell_bounds``, ``space.degree``, ``evaluate``).
        boundary: a :class:`thbcad.Boundary` (its exact ``curves`` when present, else the closed polyline of its
            ``points``), or an (n, 2) array: a closed polyline, the last point joined to the first.
        box: ``"axis"`` or ``"oriented"``: the box whose diagonal the relative figures divide by
            (:func:`thbcad.geometry.polygon.box_diagonal` of the points).
        rel_gap: refine until the bound is within (1 + rel_gap) of the lower estimate.
        tol: the caller's relative tolerance, when there is one: the bisection does not refine below
            1e-3 tol (default floor 1e-9 of the diagonal).

    Returns:
        A :class:`BoundaryDistance`.

    Raises:
        BoundaryError: fewer than 2 points, a zero box, a bad ``box`` or ``rel_gap``.
        SpaceError: the map is not planar.
    """
    curves = getattr(boundary, "curves", None)
    pts = np.asarray(getattr(boundary, "points", boundary), dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
        raise BoundaryError(f"boundary_distance needs at least 2 finite planar points (n, 2); got {pts.shape}.")
    if box not in ("axis", "oriented"):
        raise BoundaryError(f"boundary_distance: box must be 'axis' or 'oriented', not {box!r}.")
    if not (rel_gap > 0 and np.isfinite(rel_gap)):
        raise BoundaryError(f"boundary_distance: rel_gap must be positive, not {rel_gap!r}.")
    diag = box_diagonal(pts, box)
    if not np.isfinite(diag) or diag == 0.0:
        raise BoundaryError("boundary_distance: the input points have a zero (or non-finite) bounding box.")
    floor = (TOL_FLOOR * float(tol) if tol else DEFAULT_FLOOR) * diag
    state = _State(float(rel_gap), floor)

    # without exact curves the input is the polyline of the points: cut the map at their parameters
    vertex_parameters = getattr(boundary, "parameters", None) if curves is None else None
    smap = _map_pieces(spline, None if vertex_parameters is None else np.asarray(vertex_parameters, dtype=float))
    if curves is not None:
        par = _parametric_bound(spline, list(curves))
        if par <= floor:  # the map reproduces the curves: nothing for the bisection to resolve
            empty = np.zeros((0, 2))
            return BoundaryDistance(
                error=par / diag, error_absolute=par, lower=0.0, lower_absolute=0.0, map_to_input=par,
                input_to_map=par, worst_parameter=np.zeros(2), diagonal=float(diag), converged=True,
                exact_curves=True, map_pieces=len(smap), input_pieces=0, _map_bound=np.zeros(0), _map_uv=empty,
                _input_bound=np.zeros(0), _input_uv=empty)
        inp = _curve_pieces(list(curves))
        # a first lower estimate with coarse chords, then chords flat enough for the second-order bound
        inp = _flatten(inp, state, eps_max=1e-3 * diag)
        probe = smap.split().split().split().cartesian()[:, 0]  # 8 points of S per piece for the estimate
        while True:
            ch = _Chords(inp)
            _, d, _ = ch.nearest(probe)
            state.lower = max(state.lower, float(np.max(d - ch.eps_max, initial=0.0)))
            if ch.eps_max <= state.eta:
                break
            before = len(inp)
            inp = _flatten(inp, state, eps_max=max(state.eta, ch.eps_max / 16))
            if len(inp) == before:  # the budget is spent
                break
    else:
        inp = _polyline_pieces(pts)
    # S -> B
    smap, map_b = _refine(smap, _Chords(inp), state)
    # B -> S, against chords of S flat enough; the flattened pieces keep their parents' bounds
    parent = np.arange(len(smap))
    flat = _Pieces(smap.hom, parent, smap.a, smap.b)
    flat = _flatten(flat, state)
    pid = flat.owner
    flat = _Pieces(flat.hom, smap.owner[pid], flat.a, flat.b)
    inp, inp_b = _refine(inp, _Chords(flat), state)

    worse = np.where(map_b.end == 0, 0.0, 1.0)
    map_uv = _map_parameter(smap, np.full(len(smap), 0.5))
    inp_uv = _map_parameter(flat.take(inp_b.chord), inp_b.lam)
    ab = float(map_b.upper.max(initial=0.0))
    ba = float(inp_b.upper.max(initial=0.0))
    err = max(ab, ba)
    if curves is not None and par < err:
        # where the map nearly reproduces the curves the chords resolve it slowly; the parametric bound does not
        err, ab, ba = par, min(ab, par), min(ba, par)
        state.converged = state.converged or par <= state.goal
    if ab >= ba:
        i = int(np.argmax(map_b.upper))
        worst = _map_parameter(smap.take(np.array([i])), worse[i:i + 1])[0]
    else:
        worst = inp_uv[int(np.argmax(inp_b.upper))]
    return BoundaryDistance(
        error=err / diag, error_absolute=err, lower=state.lower / diag, lower_absolute=state.lower,
        map_to_input=ab, input_to_map=ba, worst_parameter=np.asarray(worst, dtype=float), diagonal=float(diag),
        converged=bool(state.converged), exact_curves=curves is not None, map_pieces=len(smap),
        input_pieces=len(inp), _map_bound=map_b.upper, _map_uv=map_uv, _input_bound=inp_b.upper,
        _input_uv=inp_uv,
    )
