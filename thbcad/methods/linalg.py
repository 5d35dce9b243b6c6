"""Linear algebra of the methods: sparse SPD solves."""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ParameterizationError

__all__ = ["factor_spd", "solve_spd"]


def factor_spd(matrix: sp.spmatrix) -> Callable[[np.ndarray], np.ndarray]:
    """Factorise a sparse symmetric positive definite matrix once (Jacobi-scaled SuperLU); the returned
    function solves it for a right-hand side array (n,) or (n, k).

    Raises:
        ParameterizationError: the matrix is singular (e.g. too few boundary samples for the space), at the
            factorisation or (numerically singular) at a solve.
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
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise ParameterizationError(
            f"the linear system could not be factorised ({exc}); use more boundary samples or a larger lambda"
        ) from None

    def solve(rhs: np.ndarray) -> np.ndarray:
        b = np.asarray(rhs, dtype=float)
        scale = s if b.ndim == 1 else s[:, None]
        out = lu.solve(b * scale) * scale
        if not np.all(np.isfinite(out)):
            raise ParameterizationError("the linear system is numerically singular; increase lambda")
        return out

    return solve


def solve_spd(matrix: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
    """Solve a sparse symmetric positive definite system (several right-hand sides) by Jacobi-scaled SuperLU
    (:func:`factor_spd`).

    Raises:
        ParameterizationError: the matrix is singular (e.g. too few boundary samples for the space).
    """
    return factor_spd(matrix)(rhs)
