"""Gauss-Legendre and Gauss-Lobatto quadrature on the leaf cells of a THB space."""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

__all__ = ["gauss_rule", "gauss_legendre", "gauss_lobatto", "lobatto_rule", "LOBATTO_INSET"]

#: The end nodes of :func:`lobatto_rule` lie this fraction of the cell's width inside the cell, so that each node
#: is located in its own cell: derivatives there are the one-sided limits at the cell's edges (to this relative
#: distance), also across a C0 kink line of the hierarchy.
LOBATTO_INSET = 1e-9


@lru_cache(maxsize=64)
def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n-point Gauss-Legendre nodes and weights on [-1, 1] (numpy's ``leggauss``, computed once per n; the
    arrays are read-only)."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


@lru_cache(maxsize=64)
def gauss_lobatto(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n-point Gauss-Lobatto nodes and weights on [-1, 1], n >= 2: the end points and the roots of
    P'_(n-1), weights 2 / (n (n - 1) P_(n-1)(x)^2) (Abramowitz & Stegun 25.4.32); exact for degree 2n - 3.
    Read-only arrays, computed once per n."""
    n = int(n)
    if n < 2:
        raise ValueError(f"a Gauss-Lobatto rule needs at least 2 nodes; got {n}")
    last = np.zeros(n)
    last[-1] = 1.0  # P_(n-1) in the Legendre basis
    x = np.concatenate([[-1.0], np.polynomial.legendre.legroots(np.polynomial.legendre.legder(last)), [1.0]])
    w = 2.0 / (n * (n - 1) * np.polynomial.legendre.legval(x, last) ** 2)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def _tensor_rule(space, xu: np.ndarray, wu: np.ndarray, xv: np.ndarray, wv: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The tensor rule of the 1-D rules (xu, wu), (xv, wv) on [-1, 1] mapped to every leaf cell, cell after cell."""
    nv = xv.size
    b = space.cell_bounds(space.leaf_cells())
    hu, hv = b[:, 1] - b[:, 0], b[:, 3] - b[:, 2]
    u = b[:, [0]] + hu[:, None] * (xu[None, :] + 1.0) / 2.0
    v = b[:, [2]] + hv[:, None] * (xv[None, :] + 1.0) / 2.0
    uu = np.repeat(u, nv, axis=1)
    vv = np.tile(v, (1, xu.size))
    w = (hu * hv / 4.0)[:, None] * np.outer(wu, wv).ravel()[None, :]
    return np.column_stack([uu.ravel(), vv.ravel()]), w.ravel()


def gauss_rule(space, order: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss-Legendre points and weights on every leaf cell of ``space``.

    ``order`` = (nu, nv) points per direction and cell (default (p+1, q+1)); a rule with n points integrates
    polynomials of degree 2n - 1 exactly. Returns uv (m, 2) and weights (m,), cell after cell.
    """
    p, q = space.degree
    nu, nv = order if order is not None else (p + 1, q + 1)
    return _tensor_rule(space, *gauss_legendre(int(nu)), *gauss_legendre(int(nv)))


def lobatto_rule(space, order: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss-Lobatto points and weights on every leaf cell of ``space``: the rule of :func:`gauss_rule`
    whose nodes include each cell's edges and corners (where a map's scaled Jacobian often has its minimum, which
    Gauss nodes never see).

    ``order`` = (nu, nv) >= 2 points per direction and cell (default (p+1, q+1)); n points integrate degree
    2n - 3 exactly (p + 1 nodes: degree 2p - 1, that of det J) up to the end nodes' inset: they lie
    :data:`LOBATTO_INSET` of the cell's width inside it (see there), which moves an integral by a few times that
    fraction at most. Returns uv (m, 2) and weights (m,), cell after cell.
    """
    p, q = space.degree
    nu, nv = order if order is not None else (p + 1, q + 1)
    (xu, wu), (xv, wv) = gauss_lobatto(int(nu)), gauss_lobatto(int(nv))
    shrink = 1.0 - 2.0 * LOBATTO_INSET
    return _tensor_rule(space, xu * shrink, wu, xv * shrink, wv)
