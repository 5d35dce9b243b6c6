"""Level-0 knot vectors: the uniform grid, the knots of exact side curves, and C0 lines through kinks.

Exact boundaries (Falini, Speh, Juttler 2015, Remark 1): when the four side curves are polynomial B-splines of
the space's degree, the level-0 knot vectors take their interior knots (sides 0 and 2 give u, sides 1 and 3 give
v; sides 2 and 3 run backwards, :mod:`thbcad.geometry.square`), so that the space contains every side curve.

Kinks inside sides (C0 knot lines). A C2 map cannot follow a corner of the boundary inside a side without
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
  refinement, because C0 lines through many kinks cross the whole square and multiply the functions without
  following the boundary better (on a digitised coastline the plain grid meets the tolerance, while lines
  through its sharpest kinks stall above it with more DOFs); the count left out is reported.
"""

from __future__ import annotations

import numpy as np

from ..tolerances import ROUNDOFF_RTOL, ULP_RTOL

__all__ = ["kink_lines", "level0_knots", "curve_base_knots", "side_knot_data", "MAX_BASE_KNOTS", "MAX_KINK_LINES",
           "KINK_MERGE_TOL", "KINK_SNAP"]

#: Kink lines whose square coordinates differ by at most this much are one line (see the module docstring).
KINK_MERGE_TOL = ROUNDOFF_RTOL
#: A uniform grid knot within this fraction of a level-0 element of a kink line is replaced by the line.
KINK_SNAP = 0.25
#: A direction with more kink lines than this gets none (a jagged boundary; see the module docstring).
MAX_KINK_LINES = 8
#: Interior knots a level-0 knot vector may have at most (more makes the first space too large to solve).
MAX_BASE_KNOTS = 256


def side_knot_data(curves, degree: tuple[int, int]):
    """Interior knots of the four side curves in (u, v) of the square, or None if they cannot be exact."""
    if curves is None or len(curves) != 4:
        return None
    p, q = degree
    for k, c in enumerate(curves):
        if c.is_rational or c.degree != (p if k in (0, 2) else q):
            return None
        if abs(c.domain[0]) > ULP_RTOL or abs(c.domain[1] - 1.0) > ULP_RTOL:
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


def level0_knots(deg: int, elements: int, lines=(), extra=(), max_knots: int = MAX_BASE_KNOTS) -> np.ndarray | None:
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
                     max_knots: int = MAX_BASE_KNOTS, lines=((), ())) -> tuple[np.ndarray, np.ndarray] | None:
    """Level-0 knot vectors that contain the knots of exact side curves (Remark 1), or None.

    The uniform grid of ``elements`` is merged with the interior knots of sides 0 and 2 (u) and 1 and 3 (v;
    sides 2 and 3 run backwards), so that the tensor-product space at level 0 contains every side curve, and
    with the C0 kink lines ``lines`` (u values, v values; see :func:`level0_knots`).
    None when the curves are rational, of another degree, or would need more than ``max_knots`` knots.
    """
    data = side_knot_data(curves, degree)
    if data is None:
        return None
    out = []
    for (ka, kb, deg), ne, ln in zip(data, elements, lines):
        knots = level0_knots(deg, ne, ln, (ka, kb), max_knots)
        if knots is None:
            return None
        out.append(knots)
    return out[0], out[1]
