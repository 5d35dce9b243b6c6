"""The refine-and-solve loop shared by all parameterization methods (Falini, Speh, Juttler 2015, section 3.2).

A method supplies two things (the :class:`AdaptiveMethod` protocol):

* ``solve(space) -> THBSpline``: the map on a given THB space;
* ``mark(spline, tol) -> (error, cells)``: the error that decides stopping (relative, e.g. the boundary error
  divided by the diagonal of the input's bounding box) and the leaf cells (level, i, j) to refine.

:func:`refine_loop` then iterates: solve, measure, stop at the tolerance or refine the marked cells and
solve again. It stops at the tolerance ("tolerance"), when the marked cells are all at the finest level allowed
("max_levels"), after ``max_iterations`` solves ("max_iterations"), when refinement adds no function
("no_new_functions"), or when the error has not improved for ``patience`` iterations ("stalled", e.g. when
lambda sets a floor on the boundary error). Every solve leaves an :class:`Iteration` in the history.

:func:`mark_boundary_cells` is the paper's marking for boundary fitting: the leaf cells touching the boundary
that hold a sample whose error exceeds the tolerance, together with ``neighbours`` cells on either side along
the boundary (refining a single cell of level l adds no level-(l+1) function of degree p >= 2 along the
boundary: their supports span p + 1 child intervals). Refinement thus stays in the vicinity of the boundary.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, Protocol

import numpy as np

from ..splines.thb import THBSpace, THBSpline
from .options import DEFAULT_MAX_ITERATIONS, DEFAULT_MAX_LEVELS

__all__ = ["AdaptiveMethod", "Iteration", "LoopResult", "refine_loop", "mark_boundary_cells", "tensor_product_dofs"]

STOP_REASONS = ("tolerance", "max_levels", "max_iterations", "no_new_functions", "stalled")


class AdaptiveMethod(Protocol):
    def solve(self, space: THBSpace) -> THBSpline: ...

    def mark(self, spline: THBSpline, tol: float) -> tuple[float, np.ndarray]: ...


def tensor_product_dofs(space: THBSpace) -> int:
    """Number of functions of the tensor-product space of the finest level (uniform refinement to that level)."""
    nu, nv = space.tensor_shape(space.num_levels - 1)
    return int(nu * nv)


@dataclass(frozen=True)
class Iteration:
    """One solve of the loop: the space's size, the error reached and how many cells were then marked."""

    iteration: int
    dofs: int
    levels: int
    leaf_cells: int
    tensor_product_dofs: int
    fit_error: float
    marked_cells: int
    seconds: float

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class LoopResult:
    spline: THBSpline
    history: list[Iteration]
    stopped_by: str
    tolerance_met: bool
    error: float


def refine_loop(
    method: AdaptiveMethod,
    space: THBSpace,
    tol: float,
    max_levels: int = DEFAULT_MAX_LEVELS,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    patience: int = 3,
    callback: Callable[[Iteration], None] | None = None,
) -> LoopResult:
    """Solve, mark, refine until the method's error is at most ``tol`` (section 3.2 of the paper).

    Args:
        method: supplies ``solve`` and ``mark`` (:class:`AdaptiveMethod`).
        space: the initial space.
        tol: tolerance of the method's (relative) error.
        max_levels: cells of level ``max_levels - 1`` are not refined further.
        max_iterations: at most this many solves.
        patience: stop ("stalled") when the best error has not decreased by 1 % for this many iterations.
        callback: called with every :class:`Iteration` (progress display).

    Returns:
        :class:`LoopResult` with the last map, the history, and the reason the loop stopped.
    """
    history: list[Iteration] = []
    best, since_best = math.inf, 0
    stopped = "max_iterations"
    spline = None
    err = math.inf
    for it in range(max(1, int(max_iterations))):
        t0 = time.perf_counter()
        spline = method.solve(space)
        err, cells = method.mark(spline, tol)
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        done = err <= tol
        refinable = cells[cells[:, 0] < max_levels - 1] if not done else cells[:0]
        entry = Iteration(it, space.num_functions, space.num_levels, space.num_leaf_cells,
                          tensor_product_dofs(space), float(err), int(refinable.shape[0]),
                          time.perf_counter() - t0)
        history.append(entry)
        if callback is not None:
            callback(entry)
        if done:
            stopped = "tolerance"
            break
        if err < 0.99 * best:
            best, since_best = err, 0
        else:
            since_best += 1
            if since_best >= patience:
                stopped = "stalled"
                break
        if it == max_iterations - 1:
            stopped = "max_iterations"
            break
        if refinable.shape[0] == 0:
            stopped = "max_levels" if cells.shape[0] else "no_new_functions"
            break
        new = space.refine(refinable)
        if new.num_functions == space.num_functions:
            stopped = "no_new_functions"
            break
        space = new
    return LoopResult(spline, history, stopped, stopped == "tolerance", float(err))


def mark_boundary_cells(
    space: THBSpace, parameters: np.ndarray, errors: np.ndarray, threshold: float, neighbours: int | None = None
) -> np.ndarray:
    """Leaf cells (level, i, j) holding a boundary sample with error above ``threshold``, plus neighbours.

    Args:
        space: the current space.
        parameters: (n, 2) sample parameters on the boundary of [0,1]^2.
        errors: (n,) errors of the samples (same units as ``threshold``).
        threshold: the samples with ``errors > threshold`` mark their cells.
        neighbours: on every side of [0,1]^2 that a marked cell touches, this many cells on either side along
            the boundary are marked too when they are leaves of the same or a coarser level (default
            ceil((p + 1) / 2), p the larger degree, so that refining adds functions along the boundary).

    Returns:
        (m, 3) int array of distinct leaf cells, sorted.
    """
    bad = np.flatnonzero(np.asarray(errors) > threshold)
    leaves = space.leaf_cells()
    if bad.size == 0:
        return leaves[:0]
    k = int(math.ceil((max(space.degree) + 1) / 2)) if neighbours is None else int(neighbours)
    hit = np.unique(space.locate(np.asarray(parameters, dtype=float)[bad]))
    marked = [hit]
    if k > 0:
        b = space.cell_bounds(leaves[hit])
        level = leaves[hit, 0]
        probes, owner_level = [], []
        offsets = np.concatenate([-np.arange(1, k + 1), np.arange(1, k + 1)]).astype(float)
        for side in range(4):
            if side in (0, 2):
                on = b[:, 2] == 0.0 if side == 0 else b[:, 3] == 1.0
                centre, width = (b[on, 0] + b[on, 1]) / 2, b[on, 1] - b[on, 0]
                fixed = 0.0 if side == 0 else 1.0
            else:
                on = b[:, 1] == 1.0 if side == 1 else b[:, 0] == 0.0
                centre, width = (b[on, 2] + b[on, 3]) / 2, b[on, 3] - b[on, 2]
                fixed = 1.0 if side == 1 else 0.0
            along = (centre[:, None] + width[:, None] * offsets[None, :]).ravel()
            lev = np.repeat(level[on], offsets.size)
            keep = (along > 0.0) & (along < 1.0)
            along, lev = along[keep], lev[keep]
            pts = np.column_stack([along, np.full(along.size, fixed)]) if side in (0, 2) else \
                np.column_stack([np.full(along.size, fixed), along])
            probes.append(pts)
            owner_level.append(lev)
        pts = np.vstack(probes)
        if pts.shape[0]:
            found = space.locate(pts)
            ok = leaves[found, 0] <= np.concatenate(owner_level)
            marked.append(found[ok])
    idx = np.unique(np.concatenate(marked))
    return leaves[idx]
