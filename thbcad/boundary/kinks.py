"""Kinks: points where a boundary turns sharply, and how they constrain the choice of corners.

A kink inside a side is followed by a C0 knot line of the linear method (:mod:`thbcad.splines.knots`); a
choice of corners that puts two kinks, one of them reflex, on one side leaves a reflex corner inside the
strip between their lines, where no regular map exists (section 1.3 of Falini, Speh, Juttler 2015).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.polygon import angle_between, turning_angles

__all__ = ["KINK_ANGLE_DEG", "Kink", "is_kink", "curve_turning", "kink_penalties"]

#: A sample inside a side counts as a kink (see :meth:`Boundary.kinks`) when the boundary turns there by more than
#: this many degrees (interior angle below 135 or above 225 degrees). It lies above the largest per-sample
#: turning of the smoothly curved test domains of :mod:`thbcad.domains` at their default sampling (42 degrees,
#: distorted_puzzle_piece) and of CAD edges (sampled with at most 10 degrees a segment), and below the
#: turning at the vertices of polygons with up to eight sides.
KINK_ANGLE_DEG = 45.0


def is_kink(turning: float | np.ndarray, min_turn_deg: float = KINK_ANGLE_DEG) -> bool | np.ndarray:
    """Whether a turning angle (radians, scalar or array) is a kink: |turning| >= ``min_turn_deg`` degrees. The
    one rule of :meth:`Boundary.kinks`, :func:`choose_corners` and the CAD corner choice."""
    return np.abs(turning) >= np.radians(float(min_turn_deg))


def curve_turning(chained, curve_of: np.ndarray, param_of: np.ndarray, raw: np.ndarray) -> np.ndarray:
    """Exact turning angle at every sample of a chain of curves: the angle between the left and the right
    tangent (zero inside a smooth piece; the kink angle at joints and C0 knots). Where a tangent vanishes
    (coincident control points) the polygon's turning angle is used."""
    m = len(chained)
    d_in = np.empty_like(raw)
    d_out = np.empty_like(raw)
    for i, c in enumerate(chained):
        sel = np.flatnonzero(curve_of == i)
        t = param_of[sel]
        lo, hi = c.domain
        d_out[sel] = c.evaluate(t, nu=1)[:, :2]
        left = c.evaluate(np.nextafter(t, -np.inf), nu=1)[:, :2]
        prev = chained[(i - 1) % m]
        at_start = t <= lo
        if at_start.any():
            left[at_start] = prev.evaluate([prev.domain[1]], nu=1)[0, :2]
        d_in[sel] = left
    turn = angle_between(d_in, d_out)
    scale = np.abs(raw).max() or 1.0
    tiny = (np.linalg.norm(d_in, axis=1) <= 1e-12 * scale) | (np.linalg.norm(d_out, axis=1) <= 1e-12 * scale)
    if tiny.any():
        turn[tiny] = turning_angles(raw, 1)[tiny]
    return turn


@dataclass(frozen=True)
class Kink:
    """A kink inside side ``side`` of a :class:`Boundary`: at sample ``index``, side parameter ``t`` in (0, 1)
    (running from corner ``side`` to corner ``side + 1``, see the module docstring), turning ``turning_deg``
    degrees (positive: convex, a left turn of the CCW boundary; negative: reflex)."""

    side: int
    index: int
    t: float
    turning_deg: float

    def to_dict(self) -> dict:
        return {"side": self.side, "index": self.index, "t": self.t, "turning_deg": self.turning_deg}


def kink_penalties(corners: np.ndarray, kinks: np.ndarray, reflex: np.ndarray, max_kinks: int = 16) -> np.ndarray:
    """(crowded sides, crossings) of every choice of four corners (rows of ``corners``, increasing indices).

    ``kinks`` are the indices of sharp turns (convex or reflex, ``reflex`` says which), each of which the linear
    method follows with a C0 knot line when it is not a corner (:meth:`Boundary.kinks`). A side is crowded when it
    holds two or more of them, one reflex: the strip between their lines then has a reflex corner, where no
    regular map exists. A crossing is a reflex kink on a side of one direction (sides 0 and 2 give u lines, 1
    and 3 v lines) with a kink on a side of the other: their lines cross inside the square, which folded the
    linear map on L-shaped faces where parallel lines did not. Points before the first corner belong to the last
    side. All zeros with fewer than 2 kinks, and with more than ``max_kinks``: a jagged boundary, where the
    linear method leaves a direction with more than its MAX_KINK_LINES lines without any.
    """
    corners = np.atleast_2d(corners)
    out = np.zeros((corners.shape[0], 2), dtype=np.int64)
    if not 2 <= len(kinks) <= max_kinks:
        return out
    kinks = np.asarray(kinks)
    inner = ~np.any(corners[:, :, None] == kinks[None, None, :], axis=1)  # (choices, kinks): not a corner
    side = (np.sum(corners[:, :, None] <= kinks[None, None, :], axis=1) - 1) % 4
    onehot = (side[:, :, None] == np.arange(4)) & inner[:, :, None]  # (choices, kinks, sides)
    counts = onehot.sum(axis=1)
    has_reflex = (onehot & reflex[None, :, None]).any(axis=1)
    out[:, 0] = np.sum((counts >= 2) & has_reflex, axis=1)
    u_side = (side % 2 == 0) & inner
    v_side = (side % 2 == 1) & inner
    out[:, 1] = (np.sum(u_side & reflex, axis=1) * v_side.sum(axis=1)
                 + np.sum(v_side & reflex, axis=1) * np.sum(u_side & ~reflex, axis=1))
    return out
