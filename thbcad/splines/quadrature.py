"""Gauss-Legendre quadrature on the leaf cells of a THB space."""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

__all__ = ["gauss_rule", "gauss_legendre"]


@lru_cache(maxsize=64)
def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n-point Gauss-Legendre nodes and weights on [-1, 1] (numpy's ``leggauss``, computed once per n; the
    arrays are read-only)."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def gauss_rule(space, order: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss-Legendre points and weights on every leaf cell of ``space``.

    ``order`` = (nu, nv) points per direction and cell (default (p+1, q+1)); a rule with n points integrates
    polynomials of degree 2n - 1 exactly. Returns uv (m, 2) and weights (m,), cell after cell.
    """
    p, q = space.degree
    nu, nv = order if order is not None else (p + 1, q + 1)
    xu, wu = gauss_legendre(int(nu))
    xv, wv = gauss_legendre(int(nv))
    b = space.cell_bounds(space.leaf_cells())
    hu, hv = b[:, 1] - b[:, 0], b[:, 3] - b[:, 2]
    u = b[:, [0]] + hu[:, None] * (xu[None, :] + 1.0) / 2.0
    v = b[:, [2]] + hv[:, None] * (xv[None, :] + 1.0) / 2.0
    uu = np.repeat(u, nv, axis=1)
    vv = np.tile(v, (1, nu))
    w = (hu * hv / 4.0)[:, None] * np.outer(wu, wv).ravel()[None, :]
    return np.column_stack([uu.ravel(), vv.ravel()]), w.ravel()
