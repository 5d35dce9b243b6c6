"""The indirect method (Falini, Speh, Juttler 2015, section 5.4): a THB fit of the inverse of a harmonic map.

1. The harmonic map h: Omega -> [0,1]^2 of the boundary correspondence is computed by the boundary element
   method (:func:`thbcad.methods.bem.harmonic_map`). By Rado-Kneser-Choquet it is univalent.
2. Points x_j of Omega are sampled and mapped by h, giving pairs (h(x_j), x_j); on the boundary the pairs are
   known exactly (the boundary's parameters, and dense samples of its exact side curves when it has them).
3. s is fitted by least squares with a tiny multiple of the thin plate functional Q_u (section 3.1), in two
   steps: the boundary coefficients as the linear method finds them (the exact boundary pairs plus
   lambda Q_u), then the inner coefficients to the interior pairs with the boundary coefficients held,

       (1/N) sum_j |s(h(x_j)) - x_j|^2 + lambda Q_u(s)  ->  min over the inner coefficients.

   h carries the BEM's discretisation error, largest near the boundary; fitted together with the boundary
   pairs it would hold the boundary error at that level (about 1e-4 of the diagonal on Austria with 400
   panels); held apart, the boundary converges like the linear method's and the interior follows h.
4. Where the boundary error exceeds the tolerance, or the interior fit error exceeds the interior tolerance
   max(10 tol, 2 e_BEM |J_s|) (e_BEM: how far h just inside the boundary is from its boundary values,
   :func:`bem_boundary_error`; J_s: the map's Jacobian at the sample, which amplifies an error of h), the
   leaf cells holding those samples are refined, and once both are met, the cells the regularity certificate
   cannot certify (the harmonic map is univalent: a fold is a fit not fine enough there), with the neighbours a THB
   function of the next level needs, and the fit is repeated: the shared loop
   :func:`~thbcad.methods.adaptive.refine_loop`.
5. Beyond the paper, tangential smoothing where the certificate fails: the first time a fit meets both
   tolerances but is not certified, the uncertified cells with SMOOTHING_RINGS rings of cells around them join
   a smoothing region, and from then on the inner fit adds

       mu int_region |d^2 s / dt^2|^2,   t = u near the sides v = 0, 1 and t = v near u = 0, 1,

   (mu = TANGENTIAL_WEIGHT; the fit is repeated on the same space, and the region grows with every later
   failure). Why: on the puzzle pieces h squeezes a knob bulb, whose boundary lies on one side, into a layer
   about 1e-3 thin; the inverse is steep across the layer, its fit error there (allowed by the interior
   tolerance) changes along the side faster than the tangential speed |s_t|, and s_t turns past the normal
   derivative: the map folds (planarDomainPuzzle1: 335 cells at 17.8k DOFs, min scaled Jacobian -0.87).
   Smoothing along the side only leaves the steep profile across the layer alone. It is never active on a fit
   that is certified when it meets the tolerance, and ``history`` reports ``smoothed_cells`` (leaf cells under
   the term) and ``smoothing_refits`` per iteration.

Sampling: every leaf cell of the current space gets at least (p + 1)(q + 1) + ``extra`` samples (so A has full
rank and lambda can be tiny) and at most twice that many (so the system grows like the space). Candidates for
a cell short of samples are found through the current fit: x = s(u, v) for a jittered grid of (u, v) in the
cell, kept if inside Omega, then mapped exactly, (u, v) = h(x) (the pair is exact whatever the fit's error;
it lands in or near the cell). The first space is served by a uniform grid of Omega mapped by h.

Everything runs in coordinates normalised by the bounding box (centre, diagonal), so the method is
invariant under translation, rotation and scaling up to the box's dependence on rotation; the coefficients
are mapped back at the end (partition of unity). The only parameters are degree, tolerance, starting grid
and the BEM's number of elements; lambda is a regulariser (default 1e-12: a larger one rounds the kinks of a
boundary, 1e-10 held Austria's reflex kink at 9e-5; 1e-14 left the map folded there).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..boundary import Boundary
from ..errors import ParameterizationError, ReflexCornerError
from ..geometry.local import LocalCoordinates
from ..geometry.square import CORNERS, side_points
from ..splines.thb import THBSpace, THBSpline
from .adaptive import mark_boundary_cells, refine_loop
from .bem import HarmonicMap, harmonic_map, harmonic_map_from_curves
from .functionals import functional_matrix
from .linalg import solve_spd
from .options import DEFAULT_MAX_ITERATIONS, DEFAULT_MAX_LEVELS

__all__ = ["IndirectProblem", "IndirectResult", "indirect", "expand_neighbourhood", "cells_within",
           "tangential_matrix"]

#: Interior fit tolerance as a multiple of the (boundary) tolerance (see IndirectProblem).
INTERIOR_FACTOR = 10.0
#: Default weight of Q_u relative to the mean squared fit residual (normalised coordinates).
DEFAULT_LAMBDA = 1e-12
#: Interior samples closer than this to the boundary (normalised units: the diagonal is 1) are not used: there
#: the BEM's h is least accurate (its error times the map's Jacobian grows without bound towards corners), and
#: the boundary pairs fix the map anyway. 1e-6 let the interior fit of puzzle4 degrade and stall at 2e-4;
#: 1e-3 left Austria's map folded; 1e-4 solves both, jigsaw01 too (measured).
BOUNDARY_CLEARANCE = 1e-4
#: Tangential smoothing (step 5 of the module docstring): its weight relative to the mean squared fit residual
#: (planarDomainPuzzle1: 1e-8 certified, 3e-9 stalled with 25 cells left), the rings of cells around an
#: uncertified cell it covers, and the refits per solve on the same space.
TANGENTIAL_WEIGHT = 1e-8
SMOOTHING_RINGS = 6
SMOOTHING_PASSES = 2
#: Longest gap between the boundary pairs of a polyline, relative to the diagonal.
PAIR_GAP = 2.0 ** -8
#: Boundary samples per BEM panel at least, on polylines (their long segments are sampled along their length).
SAMPLES_PER_PANEL = 4
#: Patience of the adaptive loop (refine_loop's; 3 stopped planarDomainPuzzle1 two iterations before the
#: certificate held, measured).
PATIENCE = 8


def boundary_pairs(boundary: Boundary, per_side: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Exact boundary pairs (parameters, points): the boundary's own (a polyline's long segments sampled along
    their length, at most :data:`PAIR_GAP` diagonals apart), plus ``per_side`` samples of each exact side curve
    (curve parameter = side parameter, ``parameterization == "curve"``) when it has curves."""
    uv, xy = ([np.asarray(a, float)] for a in boundary.dense_samples(PAIR_GAP * boundary.diagonal))
    if per_side > 0 and boundary.curves is not None and boundary.parameterization == "curve":
        t = np.linspace(0.0, 1.0, per_side, endpoint=False)
        for k, c in enumerate(boundary.curves):
            uv.append(side_points(k, t))
            xy.append(np.asarray(c.evaluate(t), float)[:, :2])
    return np.vstack(uv), np.vstack(xy)


def expand_neighbourhood(space: THBSpace, cells: np.ndarray, rings: int | None = None) -> np.ndarray:
    """The leaf cells ``cells`` plus, in u and v, ``rings`` cells around each that are leaves of the same or a
    coarser level (default ceil((p + 1) / 2)): refining a single cell adds no function of the next level,
    whose support spans p + 1 child intervals, so its neighbours are refined with it."""
    leaves = space.leaf_cells()
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    if cells.shape[0] == 0:
        return cells
    k = int(math.ceil((max(space.degree) + 1) / 2)) if rings is None else int(rings)
    b = space.cell_bounds(cells)
    cu, cv = (b[:, 0] + b[:, 1]) / 2, (b[:, 2] + b[:, 3]) / 2
    wu, wv = b[:, 1] - b[:, 0], b[:, 3] - b[:, 2]
    off = np.arange(-k, k + 1, dtype=float)
    ou, ov = np.meshgrid(off, off, indexing="ij")
    pu = (cu[:, None] + wu[:, None] * ou.ravel()[None, :]).ravel()
    pv = (cv[:, None] + wv[:, None] * ov.ravel()[None, :]).ravel()
    lev = np.repeat(cells[:, 0], ou.size)
    ok = (pu > 0) & (pu < 1) & (pv > 0) & (pv < 1)
    found = space.locate(np.column_stack([pu[ok], pv[ok]]))
    keep = leaves[found, 0] <= lev[ok]
    allc = np.vstack([cells, leaves[found[keep]]])
    return np.unique(allc, axis=0)


def cells_within(space: THBSpace, region: np.ndarray) -> np.ndarray:
    """Indices (into ``space.leaf_cells()``) of the leaf cells lying in a cell of ``region`` ((m, 3) cells
    (level, i, j) of this space or of a coarser one it was refined from: a leaf (l, i, j) lies in (k, a, b) when
    k <= l and (i >> (l - k), j >> (l - k)) = (a, b))."""
    leaves = space.leaf_cells()
    region = np.asarray(region, dtype=np.int64).reshape(-1, 3)
    hit = np.zeros(leaves.shape[0], dtype=bool)
    for k in np.unique(region[:, 0]):
        codes = region[region[:, 0] == k, 1] * (1 << 31) + region[region[:, 0] == k, 2]
        deep = leaves[:, 0] >= k
        sh = leaves[deep, 0] - k
        anc = (leaves[deep, 1] >> sh) * (1 << 31) + (leaves[deep, 2] >> sh)
        hit[np.flatnonzero(deep)[np.isin(anc, codes)]] = True
    return np.flatnonzero(hit)


def tangential_matrix(space: THBSpace, cells: np.ndarray) -> sp.csr_matrix:
    """K_t with c^T K_t c = int over the leaf cells ``cells`` (indices) of |d^2 s / dt^2|^2, t the parameter
    along the side of [0,1]^2 nearest to the point (u on the sides v = 0, 1; v on u = 0, 1), chosen per node of
    a tensor Gauss rule with (p + 1) x (q + 1) nodes per cell (exact on a cell with one nearest side)."""
    p, q = space.degree
    b = space.cell_bounds(space.leaf_cells()[np.asarray(cells, dtype=np.int64)])
    if b.shape[0] == 0:
        return sp.csr_matrix((space.num_functions, space.num_functions))
    xu, wu = np.polynomial.legendre.leggauss(p + 1)
    xv, wv = np.polynomial.legendre.leggauss(q + 1)
    XU, XV = np.meshgrid((xu + 1) / 2, (xv + 1) / 2, indexing="ij")
    W = np.outer(wu / 2, wv / 2).ravel()
    du, dv = b[:, 1] - b[:, 0], b[:, 3] - b[:, 2]
    u = (b[:, :1] + du[:, None] * XU.ravel()[None, :]).ravel()
    v = (b[:, 2:3] + dv[:, None] * XV.ravel()[None, :]).ravel()
    w = ((du * dv)[:, None] * W[None, :]).ravel()
    along_u = np.minimum(v, 1.0 - v) <= np.minimum(u, 1.0 - u)
    buu, bvv = space.basis(np.column_stack([u, v]), ((2, 0), (0, 2)))
    bt = sp.diags(np.where(along_u, 1.0, 0.0)) @ buu + sp.diags(np.where(along_u, 0.0, 1.0)) @ bvv
    return (bt.T @ sp.diags(w) @ bt).tocsr()


def _rank_within(groups: np.ndarray) -> np.ndarray:
    """For every entry, how many earlier entries share its group (0, 1, 2, ... in the original order)."""
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    start = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    counts = np.diff(np.r_[start, g.size])
    ranks = np.arange(g.size) - np.repeat(start, counts)
    out = np.empty_like(ranks)
    out[order] = ranks
    return out


@dataclass
class IndirectProblem:
    """Fit of the inverse of a harmonic map on any THB space (paper section 5.4), for :func:`refine_loop`.

    Works in normalised coordinates (``normalise``); ``solve`` returns the normalised map. Holds the pool
    of exact pairs (uv, x) found so far (interior) and the boundary pairs.

    Args:
        hmap: the harmonic map (of the normalised boundary).
        ring: (n, 2) normalised boundary ring of h's domain (for inside tests: the BEM's fitted boundary).
        boundary_uv, boundary_xy: exact boundary pairs (normalised).
        lam: weight of Q_u relative to the mean squared residual.
        extra: samples per leaf cell beyond (p + 1)(q + 1).
        theta: bulk factor of the marking: a sample marks its cell when its error exceeds
            max(tol, theta * largest error), so the worst regions are refined first.
        seed: seed of the jitter (results are deterministic).
        interior_factor, bem_error: the interior fit error of a sample is held to max(interior_factor * tol,
            2 bem_error |J_s|). Interior pairs carry the BEM's discretisation error of h (largest near the
            boundary: :func:`bem_boundary_error` measures it), amplified by the map's Jacobian, which no fit can
            remove; what the interior needs is a regular map, accurate to what h is known.
        smoothing: mu of the tangential smoothing term (step 5 of the module docstring; 0 turns it off).
        tol: the tolerance, which :meth:`solve` needs to know when a fit has met it (None: no smoothing).
    """

    hmap: HarmonicMap
    ring: np.ndarray
    boundary_uv: np.ndarray
    boundary_xy: np.ndarray
    lam: float = DEFAULT_LAMBDA
    extra: int = 4
    theta: float = 0.1
    interior_factor: float = INTERIOR_FACTOR
    bem_error: float = 0.0
    seed: int = 0
    smoothing: float = TANGENTIAL_WEIGHT
    tol: float | None = None
    timings: dict = field(default_factory=lambda: {"sampling": 0.0, "h": 0.0, "fitting": 0.0, "marking": 0.0})
    stats: list = field(default_factory=list)

    def __post_init__(self) -> None:
        import shapely

        self._poly = shapely.Polygon(self.ring)
        self._inner = self._poly.buffer(-BOUNDARY_CLEARANCE, quad_segs=2)
        shapely.prepare(self._inner)
        self._rng = np.random.default_rng(self.seed)
        self.pool_uv = np.zeros((0, 2))
        self.pool_xy = np.zeros((0, 2))
        self.h_evaluations = 0
        self._last: THBSpline | None = None
        self._fit_uv = self._fit_xy = None
        self.region = np.zeros((0, 3), dtype=np.int64)
        self._smoothed = 0
        self._refits = 0
        self._cert: tuple[THBSpline, Any] | None = None
        self._errors_cache: tuple[THBSpline, float, tuple[np.ndarray, np.ndarray]] | None = None
        self._space_cache: tuple | None = None

    # -------------------------------------------------------------------------------------- sampling
    def _inside(self, x: np.ndarray) -> np.ndarray:
        import shapely

        return shapely.contains_xy(self._inner, x[:, 0], x[:, 1])

    def _add(self, x: np.ndarray) -> None:
        """Map candidate points by h (those inside Omega) and add the exact pairs to the pool."""
        t0 = time.perf_counter()
        x = x[self._inside(x)]
        t1 = time.perf_counter()
        if x.shape[0]:
            uv = self.hmap.evaluate(x)
            ok = np.all(np.isfinite(uv), axis=1) & np.all((uv > 0) & (uv < 1), axis=1)
            self.pool_uv = np.vstack([self.pool_uv, uv[ok]])
            self.pool_xy = np.vstack([self.pool_xy, x[ok]])
            self.h_evaluations += x.shape[0]
        t2 = time.perf_counter()
        self.timings["sampling"] += t1 - t0
        self.timings["h"] += t2 - t1

    def seed_grid(self, count: int) -> None:
        """A jittered uniform grid of about ``count`` points of Omega, mapped by h (the first samples)."""
        lo, hi = self.ring.min(axis=0), self.ring.max(axis=0)
        area = abs(float(self._poly.area))
        step = math.sqrt(area / max(count, 1))
        gx = np.arange(lo[0] + step / 2, hi[0], step)
        gy = np.arange(lo[1] + step / 2, hi[1], step)
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        pts = np.column_stack([X.ravel(), Y.ravel()])
        pts += (self._rng.random(pts.shape) - 0.5) * (0.5 * step)
        self._add(pts)

    def _fill(self, space: THBSpace, spline: THBSpline, short: np.ndarray) -> None:
        """Candidates for the leaf cells ``short`` (indices into leaf_cells()): x = s(jittered grid in cell)."""
        p, q = space.degree
        gu, gv = p + 2, q + 2
        b = space.cell_bounds(space.leaf_cells()[short])
        a = (np.arange(gu) + 0.5) / gu
        c = (np.arange(gv) + 0.5) / gv
        A, C = np.meshgrid(a, c, indexing="ij")
        m = A.size
        ja = (self._rng.random((b.shape[0], m)) - 0.5) * (0.6 / gu)
        jc = (self._rng.random((b.shape[0], m)) - 0.5) * (0.6 / gv)
        u = b[:, :1] + (b[:, 1:2] - b[:, :1]) * (A.ravel()[None, :] + ja)
        v = b[:, 2:3] + (b[:, 3:4] - b[:, 2:3]) * (C.ravel()[None, :] + jc)
        t0 = time.perf_counter()
        x = spline.evaluate(np.column_stack([u.ravel(), v.ravel()]))
        self.timings["sampling"] += time.perf_counter() - t0
        self._add(x)

    def _select(self, space: THBSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pool samples to fit with: at most 2 need per leaf cell. Returns (uv, xy, counts per leaf cell)."""
        p, q = space.degree
        need = (p + 1) * (q + 1) + self.extra
        n_cells = space.num_leaf_cells
        if self.pool_uv.shape[0] == 0:
            return self.pool_uv, self.pool_xy, np.zeros(n_cells, dtype=np.int64)
        cell = space.locate(self.pool_uv)
        keep = _rank_within(cell) < 2 * need
        counts = np.bincount(cell[keep], minlength=n_cells)
        return self.pool_uv[keep], self.pool_xy[keep], counts

    # -------------------------------------------------------------------------------------- the method
    def _fit(self, space: THBSpace, uv: np.ndarray, xy: np.ndarray) -> THBSpline:
        """Two least-squares fits: the boundary coefficients as the linear method finds them (the exact boundary
        pairs plus lambda Q_u over the whole space), then the inner coefficients to the interior pairs
        (h(x), x) with the boundary coefficients held.
        The BEM's error in h, largest near the boundary, then never pulls the boundary; both fits add
        lambda Q_u (normalised by the number of their samples)."""
        t0 = time.perf_counter()
        if self._space_cache is None or self._space_cache[0] is not space:
            # Q_u and the boundary coefficients depend on the space alone: computed once per space (solve fits
            # twice when it tops up samples, and the tangential smoothing refits)
            k = functional_matrix(space, "uniformity").tocsr()
            on_boundary = np.zeros(space.num_functions, dtype=bool)
            on_boundary[space.boundary_functions()] = True
            bnd, inner = np.flatnonzero(on_boundary), np.flatnonzero(~on_boundary)
            ab = space.evaluate(self.boundary_uv).tocsc()
            nb = ab.shape[0]
            mb = ((ab.T @ ab) / nb + self.lam * k).tocsc()
            boundary_coef = solve_spd(mb, np.asarray(ab.T @ self.boundary_xy) / nb)[bnd]
            self._space_cache = (space, k, bnd, inner, boundary_coef)
        _, k, bnd, inner, boundary_coef = self._space_cache
        coef = np.zeros((space.num_functions, 2))
        coef[bnd] = boundary_coef
        if inner.size:
            a = space.evaluate(uv).tocsc()
            ni = max(uv.shape[0], 1)
            ai = a[:, inner]
            rhs = xy - a[:, bnd] @ coef[bnd]
            kk = self.lam * k
            self._smoothed = 0
            if self.region.shape[0] and self.smoothing > 0:
                smoothed = cells_within(space, self.region)
                kk = kk + self.smoothing * tangential_matrix(space, smoothed)
                self._smoothed = int(smoothed.size)
            kk = kk.tocsr()
            mi = ((ai.T @ ai) / ni + kk[inner][:, inner]).tocsc()
            coef[inner] = solve_spd(mi, np.asarray(ai.T @ rhs) / ni - kk[inner][:, bnd] @ coef[bnd])
        self._fit_uv = np.vstack([uv, self.boundary_uv])
        self._fit_xy = np.vstack([xy, self.boundary_xy])
        self._n_interior = uv.shape[0]
        self.timings["fitting"] += time.perf_counter() - t0
        return THBSpline(space, coef)

    def solve(self, space: THBSpace, fill_rounds: int = 2) -> THBSpline:
        """Fit s on ``space`` (normalised), first topping up the samples of leaf cells that are short of
        (p + 1)(q + 1) + extra through the previous fit, then once more through this fit if still short."""
        p, q = space.degree
        need = (p + 1) * (q + 1) + self.extra
        spline = self._last
        for r in range(fill_rounds + 1):
            uv, xy, counts = self._select(space)
            short = np.flatnonzero(counts < need)
            if short.size == 0 or spline is None or r == fill_rounds:
                break
            self._fill(space, spline, short)
            if r == 0 and self._last is None:
                break
        spline = self._fit(space, uv, xy)
        if self._last is None or short.size:
            uv, xy, counts = self._select(space)
            short = np.flatnonzero(counts < need)
            if short.size:
                self._fill(space, spline, short)
                uv, xy, counts = self._select(space)
                short = np.flatnonzero(counts < need)
            spline = self._fit(space, uv, xy)
        self._short_cells = int(short.size)
        spline = self._smooth_folds(space, spline, uv, xy)
        self._last = spline
        return spline

    def _smooth_folds(self, space: THBSpace, spline: THBSpline, uv: np.ndarray, xy: np.ndarray) -> THBSpline:
        """Once the fit meets the tolerance (``self.tol``), the cells the certificate cannot certify that lie
        outside the smoothing region join it with SMOOTHING_RINGS rings of cells and the fit is repeated on the
        same space (at most SMOOTHING_PASSES times): step 5 of the module docstring."""
        from ..quality import certify_regularity

        self._refits = 0
        if self.tol is None or self.smoothing <= 0:
            return spline
        for _ in range(SMOOTHING_PASSES):
            if max(float(e.max(initial=0.0)) for e in self._scaled_errors(spline, self.tol)) > self.tol:
                break
            cert = certify_regularity(spline)
            self._cert = (spline, cert)
            if cert.certified_regular:
                break
            outside = np.setdiff1d(cells_within(space, cert.cells), cells_within(space, self.region))
            if outside.size == 0:
                break
            self._grow_region(space, cert.cells)
            spline = self._fit(space, uv, xy)
            self._refits += 1
        return spline

    def _grow_region(self, space: THBSpace, cells: np.ndarray) -> None:
        """The smoothing region takes in these (uncertified) cells with SMOOTHING_RINGS rings around them."""
        self.region = np.unique(np.vstack([self.region, expand_neighbourhood(space, cells, SMOOTHING_RINGS)]),
                                axis=0)

    def _scaled_errors(self, spline: THBSpline, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Fit errors at the interior and the boundary samples of the last fit in units of their tolerance
        (boundary: tol; interior: the interior tolerance, rescaled to tol). Computed once per fit and tol:
        :meth:`solve` (for the smoothing) and :meth:`mark` both ask for the final fit's."""
        cached = self._errors_cache
        if cached is not None and cached[0] is spline and cached[1] == tol:
            return cached[2]
        e = self.errors(spline)
        ni = self._n_interior
        scaled = (e[:ni] * (tol / self.interior_tolerance(tol, spline, self._fit_uv[:ni])), e[ni:])
        self._errors_cache = (spline, tol, scaled)
        return scaled

    def errors(self, spline: THBSpline) -> np.ndarray:
        """|s(h(x_j)) - x_j| at the samples of the last fit (normalised units = relative to the diagonal)."""
        return np.linalg.norm(spline.evaluate(self._fit_uv) - self._fit_xy, axis=1)

    def interior_tolerance(self, tol: float, spline: THBSpline, uv: np.ndarray) -> np.ndarray:
        """Per interior sample: max(interior_factor * tol, 2 e_BEM |J_s(h(x))|_F).

        A pair (h(x), x) is only as exact as h: an error e_BEM in h moves the fitted point by |J_s| e_BEM, which
        is large where h compresses the domain (the knobs of a puzzle piece map into thin layers)."""
        jac = spline.jacobian(uv)
        return np.maximum(self.interior_factor * tol, 2.0 * self.bem_error * np.sqrt((jac ** 2).sum(axis=(1, 2))))

    def mark(self, spline: THBSpline, tol: float) -> tuple[float, np.ndarray]:
        """Fit error (max over interior and boundary samples) and the cells to refine: those holding an
        interior sample above ``tol`` with their neighbourhood, and the boundary cells holding a boundary
        sample above ``tol`` with their neighbours along the boundary; of those, only the samples above
        ``theta`` times the largest error mark (bulk criterion)."""
        t0 = time.perf_counter()
        space = spline.space
        ni = self._n_interior
        # errors in units of their tolerance: boundary against tol, interior against the interior tolerance
        ei, eb = self._scaled_errors(spline, tol)
        scaled = np.concatenate([ei, eb])
        thr = max(tol, self.theta * float(scaled.max()))
        interior = self._fit_uv[:ni][ei > thr]
        cells = space.leaf_cells()[np.unique(space.locate(interior))] if interior.shape[0] else \
            np.zeros((0, 3), np.int64)
        cells = expand_neighbourhood(space, cells)
        bcells = mark_boundary_cells(space, self._fit_uv[ni:], eb, thr)
        allc = np.unique(np.vstack([cells, bcells]), axis=0) if (cells.size or bcells.size) else cells
        self.stats.append({"interior_fit_error": float(ei.max()) if ni else 0.0,
                           "boundary_fit_error": float(eb.max()) if eb.size else 0.0,
                           "interior_samples": int(ni), "boundary_samples": int(eb.size),
                           "short_cells": self._short_cells, "smoothed_cells": self._smoothed,
                           "smoothing_refits": self._refits})
        worst = float(scaled.max())
        if worst <= tol:
            # accurate enough: the harmonic map is univalent, so a fold left here is a fit not yet fine enough
            # where it folds; refine the uncertified cells (with their neighbourhoods) and go on
            from ..quality import certify_regularity

            cached = self._cert is not None and self._cert[0] is spline
            cert = self._cert[1] if cached else certify_regularity(spline)
            if not cert.certified_regular:
                allc = expand_neighbourhood(space, cert.cells)
                self._grow_region(space, cert.cells)
                worst = 2.0 * tol
        self.timings["marking"] += time.perf_counter() - t0
        return worst, allc


@dataclass
class IndirectResult:
    """What :func:`indirect` achieved: the map (input units), its quality and how it was reached.

    ``tolerance_met``: the fit error (interior and boundary samples, relative to the diagonal) is at most tol.
    ``certified``: det J > 0 proved on every leaf cell (quality.certify_regularity). ``history``: one dict per
    adaptive iteration (dofs, levels, leaf cells, fit error, interior/boundary error, samples, seconds).
    """

    spline: THBSpline
    quality: Any
    history: list[dict]
    stopped_by: str
    tolerance_met: bool
    certified: bool
    regular: bool
    fit_error: float
    iterations: int
    timings: dict
    bem_unknowns: int

    @property
    def ok(self) -> bool:
        return self.tolerance_met and self.certified


def _check_corners(boundary: Boundary) -> None:
    ang = np.asarray(boundary.corner_angles, float)
    names = ("(0,0)", "(1,0)", "(1,1)", "(0,1)")
    for k in range(4):
        if ang[k] > 180.0 + 1e-6:
            raise ReflexCornerError(
                f"reflex corner: corner {k} (point {int(boundary.corners[k])}, going to {names[k]}) has an "
                f"interior angle of {ang[k]:.2f} degrees; the harmonic map onto the square then has no regular "
                "inverse: choose other corners (e.g. corners='auto')")


def bem_boundary_error(hmap: HarmonicMap, samples: int = 1024, depth: float = 1e-7) -> float:
    """How far h, just inside the boundary, is from its boundary values: the BEM's own error near the boundary.

    h is evaluated at ``depth`` (normalised units) inside rho(u) along the inward normal, at ``samples`` values
    of u, and compared with f(u); the 99th percentile of |h - f| is returned (the corners, where the flux is
    singular, do not set it).
    """
    u = (np.arange(samples) + 0.5) / samples
    eps = 1e-6 / samples
    rho, f = hmap.boundary(u)
    tangent = hmap.boundary((u + eps) % 1.0)[0] - hmap.boundary((u - eps) % 1.0)[0]
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    inward = np.column_stack([-tangent[:, 1], tangent[:, 0]])  # the ring is counter-clockwise
    err = np.linalg.norm(hmap.evaluate(rho + depth * inward) - f, axis=1)
    return float(np.percentile(err, 99))


def indirect(
    boundary: Boundary | str,
    degree: int | tuple[int, int] = 3,
    tol: float = 1e-5,
    max_levels: int = DEFAULT_MAX_LEVELS,
    elements: int | tuple[int, int] = 4,
    bem_elements: int | None = None,
    bem_degree: int = 2,
    lam: float = DEFAULT_LAMBDA,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    curve_samples: int = 1024,
    patience: int = PATIENCE,
    callback=None,
) -> IndirectResult:
    """Planar parameterization by the indirect method (paper section 5.4): s ~ h^{-1}, h harmonic (BEM).

    Args:
        boundary: a :class:`~thbcad.boundary.Boundary` or a file for :meth:`Boundary.from_file`.
        degree: bidegree of the THB space (>= 2).
        tol: tolerance of the fit error max_j |s(h(x_j)) - x_j| / diagonal (interior and boundary samples).
        max_levels: cells of level max_levels - 1 are not refined.
        elements: starting grid (elements per direction of level 0).
        bem_elements: BEM panels (default min(400, max(32, n_bem // 4)) for n_bem boundary samples).
        bem_degree: degree of the BEM splines.
        lam: weight of Q_u (tiny; the sampling makes the system regular without it).
        max_iterations: at most this many adaptive fits.
        curve_samples: samples per side of exact side curves used for the BEM and as boundary pairs.
        patience: stop ("stalled") after this many iterations without a 1 % lower error (see refine_loop; the
            iterations that refine uncertified cells report 2 tol, so they count as not improving).
        callback: called with every :class:`~thbcad.methods.adaptive.Iteration`.

    Raises:
        BoundaryError: a reflex corner (named, with its angle), a hole (from the file reader), bad input.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if not isinstance(boundary, Boundary):
        boundary = Boundary.from_file(boundary)
    _check_corners(boundary)
    p, q = (degree, degree) if np.isscalar(degree) else tuple(int(d) for d in degree)
    if min(p, q) < 2:
        raise ParameterizationError(f"the indirect method needs degree >= 2 (Q_u), got {(p, q)}")
    ne = (elements, elements) if np.isscalar(elements) else tuple(int(e) for e in elements)
    norm = LocalCoordinates.of(boundary.points, exact_scale=False)
    buv, bxy = boundary_pairs(boundary, curve_samples)
    bxy = norm.to_local(bxy)
    # BEM data: the dense curve samples when there are curves (sorted along the ring), else the points
    curve_data = boundary.curves is not None and boundary.parameterization == "curve"
    if bem_elements is None:  # from the curve samples, or from the polyline's own vertices
        bem_elements = int(min(400, max(32, (4 * curve_samples if curve_data else len(boundary)) // 4)))
    if curve_data:
        bem_uv, bem_xy = buv[-4 * curve_samples:], bxy[-4 * curve_samples:]
        corners = np.arange(4) * curve_samples
    else:
        # a polyline is a curve: every panel gets samples along the segments, not only at the vertices
        bem_uv, dense_xy = boundary.dense_samples(boundary.perimeter / (SAMPLES_PER_PANEL * bem_elements))
        bem_xy = norm.to_local(dense_xy)
        corners = np.array([np.flatnonzero(np.all(bem_uv == c, axis=1))[0] for c in CORNERS])
    exact = (boundary.curves is not None and boundary.parameterization == "curve"
             and not any(c.is_rational for c in boundary.curves))
    if exact:
        # the BEM geometry and data are the exact side curves (no boundary fit error, kinks are breakpoints)
        curves_n = norm.curves_to_local(boundary.curves)
        hmap = harmonic_map_from_curves(curves_n, elements=bem_elements, degree=bem_degree)
    else:
        hmap = harmonic_map(bem_xy, bem_uv, corners, elements=bem_elements, degree=bem_degree)
    t1 = time.perf_counter()
    timings["bem"] = t1 - t0
    # inside tests against the BEM's own boundary rho (h is defined inside it), 16 points per panel
    sb = hmap.bem.space_f
    u = (sb.a[:, None] + sb.h[:, None] * (np.arange(16) / 16)[None, :]).ravel()
    bem_ring = hmap.boundary(u)[0]
    prob = IndirectProblem(hmap, bem_ring, buv, bxy, lam=lam, bem_error=bem_boundary_error(hmap), tol=tol)
    space = THBSpace(degree=(p, q), elements=ne)
    prob.seed_grid(4 * ((p + 1) * (q + 1) + prob.extra) * ne[0] * ne[1])
    loop = refine_loop(prob, space, tol, max_levels=max_levels, max_iterations=max_iterations, patience=patience,
                       callback=callback)
    t2 = time.perf_counter()
    spline = norm.spline_to_user(loop.spline)
    from ..quality import assess

    quality = assess(spline, boundary, tol=tol)
    t3 = time.perf_counter()
    history = []
    for it, st in zip(loop.history, prob.stats):
        d = it.to_dict()
        d.update(st)
        history.append(d)
    timings.update({"sampling": prob.timings["sampling"], "h_evaluation": prob.timings["h"],
                    "fitting": prob.timings["fitting"], "marking": prob.timings["marking"],
                    "adaptive_total": t2 - t1, "quality": t3 - t2, "total": t3 - t0,
                    "h_points": prob.h_evaluations})
    return IndirectResult(spline, quality, history, loop.stopped_by, loop.tolerance_met,
                          bool(quality.certified_regular), bool(quality.regular), loop.error,
                          len(loop.history), timings, hmap.bem.num_unknowns)
