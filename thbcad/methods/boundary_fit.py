"""The adaptive loop's view of a boundary-fitting method: its error over the input samples and the cells to
refine (paper section 3.2), with a guard at the parameter corners."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..geometry.polygon import box_diagonal
from ..geometry.square import CORNERS
from ..splines.thb import THBSpace, THBSpline
from .adaptive import mark_boundary_cells

__all__ = ["BoundaryFit"]


class BoundaryFit:
    """Adapter of a boundary-fitting problem (``problem.solve(space) -> THBSpline``) to
    :func:`~thbcad.methods.adaptive.refine_loop`.

    The error is the largest distance |s(t_i) - b_i| over the input samples, relative to the diagonal of the
    ``box`` of the input; the cells marked are the boundary cells holding samples above the tolerance.
    """

    def __init__(self, problem: Any, boundary: Any, box: str, neighbours: int | None):
        self.problem = problem
        self.parameters = np.asarray(boundary.parameters, dtype=float)
        self.points = np.asarray(boundary.points, dtype=float)
        self.reference = box_diagonal(self.points, box)
        self.corner_angles = np.asarray(boundary.corner_angles, dtype=float)
        self.neighbours = neighbours
        self.timings = {"marking": 0.0}

    def solve(self, space: THBSpace) -> THBSpline:
        return self.problem.solve(space)

    def mark(self, spline: THBSpline, tol: float) -> tuple[float, np.ndarray]:
        """Fit error over the samples and the boundary cells to refine.

        det J at a parameter corner is fixed by the three boundary coefficients there, so only a finer boundary
        fit recovers the corner's angle (rounded corners, circles split at four points). A corner where the map
        folds (scaled Jacobian <= 0) marks its cells and keeps the error reported to the loop at 2 ``tol`` at
        least, so the loop goes on (or stalls) rather than stop there; a corner that is only much flatter than
        the input (below half the sine of its interior angle) joins the refinement whenever the samples ask
        for one.
        """
        t0 = time.perf_counter()
        err = np.linalg.norm(spline.evaluate(self.parameters) - self.points, axis=1) / self.reference
        worst = float(err.max())
        cells = mark_boundary_cells(spline.space, self.parameters, err, tol, self.neighbours) if worst > tol \
            else np.empty((0, 3), dtype=np.int64)
        scaled, expected = self._corner_scaled_jacobians(spline)
        folded = scaled <= 0.0
        flat = folded | ((scaled < 0.5 * expected) & (worst > tol))
        if flat.any():
            corner_cells = mark_boundary_cells(spline.space, CORNERS, flat.astype(float), 0.5, self.neighbours)
            cells = np.unique(np.vstack([cells, corner_cells]), axis=0)
        if folded.any():
            worst = max(worst, 2.0 * tol)
        self.timings["marking"] += time.perf_counter() - t0
        return worst, cells

    def _corner_scaled_jacobians(self, spline: THBSpline) -> tuple[np.ndarray, np.ndarray]:
        """Scaled Jacobians of the map at the four parameter corners, and the sines of the input's angles."""
        jac = spline.jacobian(CORNERS)
        su, sv = jac[:, :, 0], jac[:, :, 1]
        det = su[:, 0] * sv[:, 1] - su[:, 1] * sv[:, 0]
        norms = np.linalg.norm(su, axis=1) * np.linalg.norm(sv, axis=1)
        scaled = np.divide(det, norms, out=np.zeros(4), where=norms > 0)
        return scaled, np.sin(np.radians(np.clip(self.corner_angles, 0.0, 180.0)))
