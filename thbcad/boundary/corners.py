"""The four parameter corners of a boundary: the user's, checked, or chosen automatically."""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import BoundaryError
from ..geometry.polygon import turning_angles
from .kinks import is_kink, kink_penalties

__all__ = ["REFLEX_TOLERANCE_DEG", "BALANCE_WEIGHT", "choose_corners", "check_user_corners", "order_corners"]

#: Interior angles above 180 degrees plus this many degrees count as reflex.
REFLEX_TOLERANCE_DEG = 1e-6
#: Weight of the side-length imbalance against the summed turning (radians) in the automatic corner choice.
BALANCE_WEIGHT = 4.0


def check_user_corners(corners, n_raw: int) -> np.ndarray:
    try:
        c = np.asarray(corners)
        if c.dtype.kind == "f" and np.all(np.isfinite(c)) and np.all(c == np.round(c)):
            c = c.astype(int)
    except Exception:
        c = None
    if c is None or c.shape != (4,) or c.dtype.kind not in "iu":
        raise BoundaryError(f"corners must be four integer indices, got {corners!r}")
    c = c.astype(int)
    if np.any(c < 0) or np.any(c >= n_raw):
        bad = c[(c < 0) | (c >= n_raw)].tolist()
        raise BoundaryError(f"corner indices {bad} out of range: there are {n_raw} points (indices 0..{n_raw - 1})")
    if np.unique(c).size < 4:
        raise BoundaryError(f"corner indices {c.tolist()} are repeated: give four different points")
    return c


def order_corners(stored: np.ndarray, n: int, reversed_: bool) -> np.ndarray:
    """Check cyclic order of corners (in the caller's direction) and return them CCW, corner 0 first."""
    stored = np.asarray(stored, dtype=int)
    if np.unique(stored).size < 4:
        raise BoundaryError(
            f"corner indices fall on repeated points (stored indices {stored.tolist()}): give four different points"
        )
    # caller's traversal direction: for reversed input the stored order is the reverse of the caller's.
    caller = (n - 1 - stored) if reversed_ else stored
    rel = (caller - caller[0]) % n
    if not np.all(np.diff(rel) > 0):
        raise BoundaryError(
            f"corner indices out of order: they must follow the boundary in cyclic order "
            f"(going to (0,0), (1,0), (1,1), (0,1)); got positions {caller.tolist()}"
        )
    if reversed_:
        stored = stored[[0, 3, 2, 1]]
    return stored


def _scale(n: int) -> int:
    """Points per turning-angle chord: about 1/256 of the ring (so that the turning of a smooth curve does
    not depend on how densely it is sampled), one for small polygons."""
    return int(max(1, min(n // 40, round(n / 256))))


def choose_corners(
    points: np.ndarray,
    candidates: np.ndarray | None = None,
    required: np.ndarray | None = None,
    max_candidates: int = 16,
    exact: np.ndarray | None = None,
) -> np.ndarray:
    """Four corner indices of a CCW ring: sharp convex turns first, balanced sides for smooth boundaries.

    Every choice of four points is scored by  sum of turning angles (radians, on a scale of a few points)
    - BALANCE_WEIGHT * sum_k (L_k / L - 1/4)^2  (L_k side arc lengths, L the perimeter). Candidates are the
    strongest local maxima of the turning among convex points plus, for balance, the most convex point near
    each sixteenth of the perimeter; reflex points are used only when fewer than four convex ones exist.
    ``candidates`` restricts the choice (e.g. curve joints); ``required`` points are always corners; ``exact``
    gives the exact turning angle at every point (from curve tangents) for the convexity test, instead of the
    polygon's. Only the choices with the fewest crowded sides, then crossings, of the sharp turns
    (|turning| >= KINK_ANGLE_DEG) compete (:func:`kink_penalties`).
    The result starts at the corner that starts the longest side (so it is invariant under similarity
    transforms and under reversing the input).
    """
    p = np.asarray(points, dtype=float)
    n = p.shape[0]
    k = _scale(n)
    # Every comparison uses values rounded to 1e-9 (radians, fractions of the perimeter), so that ties (regular
    # polygons) are broken by index and round-off of a rotated or scaled copy cannot change the choice.
    turn = np.round(turning_angles(p, k), 9)
    exact = turning_angles(p, 1) if exact is None else np.asarray(exact, dtype=float)
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s = s[:-1] / s[-1]  # arc-length position as a fraction of the perimeter
    required = np.array([], dtype=int) if required is None else np.unique(np.asarray(required, dtype=int))
    if required.size > 4:
        raise BoundaryError(f"{required.size} required corners; at most four")
    convex = exact >= -np.radians(REFLEX_TOLERANCE_DEG)
    if candidates is not None:
        cand = np.unique(np.asarray(candidates, dtype=int))
        pool = cand[convex[cand]] if np.count_nonzero(convex[cand]) >= 4 else cand
        if pool.size > 2 * max_candidates:
            pool = pool[np.argsort(-turn[pool], kind="stable")[: 2 * max_candidates]]
    else:
        allowed = convex if np.count_nonzero(convex) >= 4 else np.ones(n, dtype=bool)
        # local maxima of the turning on the scale's window
        from scipy.ndimage import maximum_filter1d

        peak = allowed & (turn >= maximum_filter1d(turn, 2 * k + 1, mode="wrap")) & (turn > 0)
        peaks = np.flatnonzero(peak)
        peaks = peaks[np.argsort(-turn[peaks], kind="stable")[:max_candidates]]
        # balance candidates: the most convex allowed point near each sixteenth of the perimeter
        anchor = s[peaks[0]] if peaks.size else 0.0
        targets = (anchor + np.arange(16) / 16) % 1.0
        dist = np.round(np.abs(((s[None, :] - targets[:, None]) + 0.5) % 1.0 - 0.5), 9)
        score = np.where((dist <= 1 / 32 - 1e-9) & allowed[None, :], turn[None, :], -np.inf)
        best = np.argmax(score, axis=1)
        has = np.isfinite(score[np.arange(16), best])
        near = np.argmin(np.where(allowed[None, :], dist, np.inf), axis=1)
        balance = np.where(has, best, near)
        pool = np.unique(np.concatenate([peaks, balance]))
    pool = np.unique(np.concatenate([pool, required]))
    if pool.size < 4:
        extra = np.setdiff1d(np.arange(n), pool)
        pool = np.unique(np.concatenate([pool, extra[np.argsort(-turn[extra], kind="stable")][: 4 - pool.size]]))
    combos = np.array(list(itertools.combinations(pool.tolist(), 4)), dtype=int)
    if required.size:
        combos = combos[np.all(np.any(combos[:, :, None] == required[None, None, :], axis=1), axis=1)]
    # combos are sorted increasingly (pool sorted) -> cyclic CCW order
    frac = np.diff(np.concatenate([s[combos], s[combos[:, :1]] + 1.0], axis=1), axis=1)
    imbalance = np.sum((frac - 0.25) ** 2, axis=1)
    total = np.round(turn[combos].sum(axis=1) - BALANCE_WEIGHT * imbalance, 9)
    # the choices with the fewest crowded sides, then crossings (see kink_penalties) compete on the score
    kinks = np.flatnonzero(is_kink(exact))
    penalty = kink_penalties(combos, kinks, exact[kinks] < 0) @ np.array([1 << 20, 1])  # lexicographic
    total[penalty > penalty.min()] = -np.inf
    best = combos[int(np.argmax(total))]
    # start at the corner that starts the longest side (ties -> lowest index)
    lengths = np.round(np.diff(np.concatenate([s[best], [s[best[0]] + 1.0]])), 9)
    first = int(np.argmax(lengths))
    return np.roll(best, -first)
