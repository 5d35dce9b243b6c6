"""Integrals of the Laplace kernels against the panels' B-splines (paper section 5.3, eqs. (5)-(8)).

``G(x, y) = -log|x - y| / (2 pi)`` and its normal derivative ``dG/dn_x``, for a point y away from a panel
(the panel Gauss rule, :func:`far_kernels`), on it (singular: :func:`self_integrals`) or near it (nearly
singular: :func:`near_integrals`).  All geometry is the scaled boundary of :class:`BoundaryPanels`.

* **Singular** (y on the panel): the panel is split at y, ``log|x - y| = log(|x - y| / |u - v|) +
  log|u - v|``; the first term is smooth and integrated by Gauss-Legendre, the second by the Gauss rule of
  the weight ``-log t`` (:func:`log_gauss_rule`).  The double-layer kernel is bounded on the own panel and
  integrated by Gauss-Legendre on both halves, with ``x - y`` formed from the panel polynomial in factored
  form (no cancellation).
* **Nearly singular** (y closer than ``near_factor`` panel lengths): the panel is split at the parameter of
  the nearest point and each half subdivided geometrically (ratio 1/2) towards it until the last piece is
  shorter than half the distance; every piece gets the panel's Gauss rule.
"""

from __future__ import annotations

import numpy as np

from ...tolerances import TINY
from .panels import BoundaryPanels
from .periodic_spline import eval_poly
from .quadrature import gauss_rule01, graded_pieces, log_gauss_rule

__all__ = ["far_kernels", "self_integrals", "near_integrals", "nearest_parameter", "factored_difference",
           "CHUNK_ENTRIES", "TWO_PI"]

TWO_PI = 2.0 * np.pi
#: Kernel entries per chunk of points: a few arrays of this size (~16 MB each) exist at once.
CHUNK_ENTRIES = 2_000_000
#: Most grading levels of the nearly singular rule (pieces down to 2^-60 panel lengths).
MAX_GRADING_LEVELS = 60
#: Samples per panel for the start of the nearest-point search, and Newton steps after it.
NEAREST_SAMPLES = 17
NEAREST_NEWTON_STEPS = 6


def far_kernels(panels: BoundaryPanels, Y: np.ndarray, near_factor: float, skip: np.ndarray | None = None):
    """Kernels at all quadrature points for the points Y: G, dG/dn (m, E, Q), zeroed on near/skipped panels.

    A panel is near a point when the point lies within ``near_factor`` panel lengths of the panel's enclosing
    disk (conservative, and cheaper than a minimum over the quadrature points).  Returns G, dG/dn and the
    (m, E) mask of near pairs.
    """
    xq, nq = panels.points, panels.normals
    dx = xq[None, :, :, 0] - Y[:, None, None, 0]
    dy = xq[None, :, :, 1] - Y[:, None, None, 1]
    r2 = dx * dx + dy * dy
    pc = panels.centres
    cd = np.hypot(pc[None, :, 0] - Y[:, None, 0], pc[None, :, 1] - Y[:, None, 1])
    near = cd < panels.radii[None, :] + near_factor * panels.lengths[None, :]
    if skip is not None:
        near &= ~skip
        drop = near | skip
    else:
        drop = near
    r2[drop] = 1.0
    G = np.log(r2)
    G *= -1.0 / (2 * TWO_PI)
    Dn = (dx * nq[None, ..., 0] + dy * nq[None, ..., 1])
    Dn /= r2
    Dn *= -1.0 / TWO_PI
    G[drop] = 0.0
    Dn[drop] = 0.0
    return G, Dn, near


def self_integrals(panels: BoundaryPanels, e: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrals over panel e of G N_a^g ds and dG/dn N_a^f ds for y = rho(ts) on the panel (singular)."""
    sf, p = panels.space_f, panels.space_f.degree
    P = panels.rho.poly[e]  # (K, p+1, 2)
    h = sf.h[e]
    tq, wq = gauss_rule01(panels.quad_order)
    tl, wl = log_gauss_rule(panels.quad_order)
    SG = np.zeros((e.size, p + 1))
    SD = np.zeros((e.size, p + 1))
    for sign in (1.0, -1.0):
        s = 1.0 - ts if sign > 0 else ts  # side length in t
        for nodes, kind in ((tq, "reg"), (tl, "log")):
            t = ts[:, None] + sign * s[:, None] * nodes[None, :]
            W = factored_difference(P, t, ts)  # (K, M, 2): (rho(t) - rho(ts)) / (t - ts)
            d = eval_poly(P[:, None], t, h[:, None], 1)
            speed = np.hypot(d[..., 0], d[..., 1])
            Ng = panels.space_g.local_basis(np.broadcast_to(e[:, None], t.shape), t)
            if kind == "reg":
                Nf = sf.local_basis(np.broadcast_to(e[:, None], t.shape), t)
                wgt = (s * h)[:, None] * wq[None, :] * speed  # ds
                absW = np.hypot(W[..., 0], W[..., 1])
                with np.errstate(divide="ignore"):
                    logs = np.where(s[:, None] > 0, np.log(np.maximum(s, TINY))[:, None], 0.0)
                # G = -(1/2pi)[log(|W|/h) + log h + log(s tau)] ; log(s tau) part: log s here, log tau below
                g_reg = -(np.log(absW) + logs) / TWO_PI
                SG += np.einsum("km,kma->ka", g_reg * wgt, Ng)
                n = np.stack([d[..., 1], -d[..., 0]], axis=-1) / speed[..., None]
                s_safe = np.where(s > 0, s, 1.0)
                dgdn = -np.sum(W * n, axis=-1) / (sign * s_safe[:, None] * nodes[None, :] * absW ** 2) / TWO_PI
                SD += np.einsum("km,kma->ka", dgdn * wgt, Nf)
            else:
                wgt = (s * h)[:, None] * wl[None, :] * speed
                SG += np.einsum("km,kma->ka", (wgt / TWO_PI), Ng)  # -(1/2pi) log tau, weight -log tau
    return SG, SD


def factored_difference(P: np.ndarray, t: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """(rho(t) - rho(ts)) / (t - ts) from the power form: sum_m P_m sum_{j<m} t^j ts^(m-1-j)."""
    p = P.shape[-2] - 1
    out = np.zeros(t.shape + (P.shape[-1],))
    tsb = ts[:, None]
    for m in range(1, p + 1):
        q = sum(t ** j * tsb ** (m - 1 - j) for j in range(m))
        out += q[..., None] * P[:, None, m, :]
    return out


def near_integrals(panels: BoundaryPanels, y: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrals over panel e of G N^g ds and dG/dn N^f ds for points y near (not on) the panel.

    Graded subdivision towards the nearest point: pieces of ratio 1/2 down to half the distance.
    """
    sf, p = panels.space_f, panels.space_f.degree
    P = panels.rho.poly[e]
    h = sf.h[e]
    ts = nearest_parameter(P, y)
    foot = eval_poly(P, ts)
    dist = np.maximum(np.hypot(*(y - foot).T), TINY)
    L = panels.lengths[e]
    levels = np.clip(np.ceil(np.log2(2.0 * L / dist)), 0, MAX_GRADING_LEVELS).astype(int)
    SG = np.zeros((e.size, p + 1))
    SD = np.zeros((e.size, p + 1))
    tq, wq = gauss_rule01(panels.quad_order)
    for K in np.unique(levels):
        sel = np.nonzero(levels == K)[0]
        lo, hi = graded_pieces(ts[sel], int(K))  # (S, R)
        t = (lo[..., None] + (hi - lo)[..., None] * tq).reshape(sel.size, -1)
        w = ((hi - lo)[..., None] * wq).reshape(sel.size, -1)
        Pe = P[sel][:, None]
        x = eval_poly(Pe, t)
        d = eval_poly(Pe, t, h[sel][:, None], 1)
        speed = np.hypot(d[..., 0], d[..., 1])
        diff = x - y[sel][:, None, :]
        r2 = np.maximum(np.sum(diff * diff, axis=-1), TINY)
        ds = w * h[sel][:, None] * speed
        es = np.broadcast_to(e[sel][:, None], t.shape)
        G = -np.log(r2) / (2 * TWO_PI)
        dn = -(diff[..., 0] * d[..., 1] - diff[..., 1] * d[..., 0]) / speed / r2 / TWO_PI
        SG[sel] = np.einsum("km,kma->ka", G * ds, panels.space_g.local_basis(es, t))
        SD[sel] = np.einsum("km,kma->ka", dn * ds, sf.local_basis(es, t))
    return SG, SD


def nearest_parameter(P: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Local parameter of the point of each panel polynomial P (K, p+1, 2) nearest to y (K, 2): sampling,
    then clamped Newton steps on (rho - y) . rho' = 0."""
    cand = np.linspace(0.0, 1.0, NEAREST_SAMPLES)
    x = eval_poly(P[:, None], np.broadcast_to(cand, (P.shape[0], cand.size)))
    t = cand[np.argmin(np.sum((x - y[:, None]) ** 2, axis=-1), axis=1)]
    for _ in range(NEAREST_NEWTON_STEPS):
        r = eval_poly(P, t) - y
        d1 = eval_poly(P, t, 1.0, 1)
        d2 = eval_poly(P, t, 1.0, 2)
        f1 = np.sum(r * d1, axis=-1)
        f2 = np.sum(d1 * d1, axis=-1) + np.sum(r * d2, axis=-1)
        t = np.clip(t - f1 / np.where(f2 > 0, f2, np.inf), 0.0, 1.0)
    return t
