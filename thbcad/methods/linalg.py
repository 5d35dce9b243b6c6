"""Linear algebra of the methods: sparse SPD solves."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ParameterizationError

__all__ = ["solve_spd"]


def solve_spd(matrix: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
    """Solve a sparse symmetric positive definite system (several right-hand sides) by Jacobi-scaled SuperLU.

    Raises:
        ParameterizationError: the matrix is singular (e.g. too few boundary samples for the space).
    """
    m = sp.csc_matrix(matrix)
    d = m.diagonal()
    if np.any(~(d > 0)):
        raise ParameterizationError(
            "the linear system is singular: some functions are seen neither by the boundary samples nor by the "
            "functional; use more boundary samples or a larger lambda"
        )
    s = 1.0 / np.sqrt(d)
    scaled = sp.diags(s) @ m @ sp.diags(s)
    try:
        lu = spla.splu(scaled.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        y = lu.solve(np.asarray(rhs * s[:, None], dtype=float))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise ParameterizationError(
            f"the linear system could not be factorised ({exc}); use more boundary samples or a larger lambda"
        ) from None
    out = y * s[:, None]
    if not np.all(np.isfinite(out)):
        raise ParameterizationError("the linear system is numerically singular; increase lambda")
    return out
