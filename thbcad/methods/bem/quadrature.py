"""Quadrature rules of the BEM on the unit interval (paper section 5.3).

Gauss-Legendre for smooth integrands, the Gauss rule of the weight ``-log t`` for the logarithmic singularity
of the single layer on its own panel, and the geometric grading towards a nearby point used by the nearly
singular rule (:func:`thbcad.methods.bem.kernels.near_integrals`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["gauss_rule01", "log_gauss_rule", "graded_pieces"]

#: Gauss-Legendre points per dyadic interval in the discretisation of the weight -log t.
STIELTJES_POINTS = 40
#: Dyadic intervals [2^-(k+1), 2^-k], k = 1 .. this - 1, that discretise the weight -log t on (0, 1/2].
STIELTJES_LEVELS = 80


@lru_cache(maxsize=None)
def gauss_rule01(q: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1] with q points."""
    x, w = np.polynomial.legendre.leggauss(q)
    return 0.5 * (x + 1.0), 0.5 * w


@lru_cache(maxsize=None)
def log_gauss_rule(q: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss rule for the weight ``-log t`` on [0, 1]: ``int_0^1 phi(t) (-log t) dt ~ sum w_i phi(t_i)``.

    Exact for polynomials of degree < 2 q.  Built by the discretised Stieltjes procedure (Gautschi,
    *Orthogonal Polynomials: Computation and Approximation*, 2004, chapter 2): the weight is discretised by
    Gauss-Legendre rules on dyadic intervals [2^-(k+1), 2^-k] (on each of which -log t is smooth), the
    three-term recurrence of the orthogonal polynomials is computed from that discrete measure, and the nodes
    and weights follow from the Jacobi matrix (Golub and Welsch 1969).
    """
    xs, ws = np.polynomial.legendre.leggauss(STIELTJES_POINTS)
    lo = 2.0 ** -np.arange(1, STIELTJES_LEVELS)
    hi = 2.0 * lo
    t = (lo[:, None] + 0.5 * (xs[None, :] + 1.0) * (hi - lo)[:, None]).ravel()
    mw = (0.5 * ws[None, :] * (hi - lo)[:, None]).ravel() * -np.log(t)
    a = np.zeros(q)
    b = np.zeros(q)
    p_prev = np.zeros_like(t)
    p_cur = np.ones_like(t)
    norm_prev = 1.0
    for k in range(q):
        norm = np.sum(mw * p_cur * p_cur)
        a[k] = np.sum(mw * t * p_cur * p_cur) / norm
        b[k] = norm / norm_prev if k > 0 else norm
        p_next = (t - a[k]) * p_cur - (b[k] if k > 0 else 0.0) * p_prev
        p_prev, p_cur, norm_prev = p_cur, p_next, norm
    J = np.diag(a) + np.diag(np.sqrt(b[1:]), 1) + np.diag(np.sqrt(b[1:]), -1)
    nodes, vecs = np.linalg.eigh(J)
    return nodes, b[0] * vecs[0] ** 2


def graded_pieces(tstar: np.ndarray, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """Sub-intervals of [0, 1] graded geometrically (ratio 1/2) towards tstar on both sides.

    Returns lower and upper ends, each (P, 2 (levels + 1)); zero-length pieces occur when tstar is an end.
    """
    frac = np.append(0.5 ** np.arange(levels + 1), 0.0)  # 1, 1/2, ..., 2^-levels, 0
    right = tstar[:, None] + (1.0 - tstar)[:, None] * frac[None, :]  # decreasing towards tstar
    left = tstar[:, None] - tstar[:, None] * frac[None, :]  # increasing towards tstar
    lo = np.concatenate([right[:, 1:], left[:, :-1]], axis=1)
    hi = np.concatenate([right[:, :-1], left[:, 1:]], axis=1)
    return lo, hi
