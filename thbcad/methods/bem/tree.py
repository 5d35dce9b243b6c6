"""Tree code for the far field of the representation formula: O(m log n) instead of O(m n).

Contiguous panel ranges form a binary tree; each node carries the Laurent coefficients (about its centre) of
the complex kernels ``log(y - z)`` and ``1 / (z - y)`` weighted by its charges g ds and dipoles f ds tau
(Greengard and Rokhlin, J. Comput. Phys. 73, 1987).  A point accepts a node when it is farther
than its radius divided by :data:`TREE_THETA`; the panels of the leaves it does not accept are summed
directly by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import TWO_PI

__all__ = ["PanelTree", "TREE_TERMS", "TREE_THETA", "TREE_LEAF"]

#: Laurent terms per node (the truncation error is about TREE_THETA ** TREE_TERMS).
TREE_TERMS = 24
#: Opening parameter: a point accepts a node when |y - centre| * TREE_THETA > node radius.
TREE_THETA = 0.45
#: Panels per leaf (about): the depth is floor(log2(E / TREE_LEAF)).
TREE_LEAF = 4


@dataclass(frozen=True, eq=False)
class PanelTree:
    """Per level: the panel ranges [lo, hi) of the nodes, their centres zc, radii R and coefficients C
    (nodes, TREE_TERMS + 1, d): C_0 the total charge, C_k the k-th Laurent coefficient."""

    levels: tuple

    @classmethod
    def build(cls, z: np.ndarray, tau: np.ndarray, q: np.ndarray, fds: np.ndarray) -> "PanelTree":
        """Tree of the Gauss points z (E, Q) (complex), unit tangents tau, charges q = g ds and f ds (E, Q, d)."""
        E, Q = z.shape
        P = TREE_TERMS
        mu = fds * tau[..., None]  # f ds tau
        depth = max(0, int(np.floor(np.log2(E / TREE_LEAF))))
        levels = []
        for lev in range(depth + 1):
            b = np.round(np.linspace(0, E, 2 ** lev + 1)).astype(int)
            lo, hi = b[:-1], b[1:]
            # per-node sums via cumulative sums over panels
            zc = np.add.reduceat(z.sum(axis=1), lo) / ((hi - lo) * Q)
            owner = np.repeat(np.arange(lo.size), hi - lo)  # node of each panel
            dz = z - zc[owner][:, None]  # (E, Q)
            R = np.zeros(lo.size)
            np.maximum.at(R, owner, np.abs(dz).max(axis=1))
            C = np.zeros((lo.size, P + 1, q.shape[-1]), complex)
            pw = np.ones_like(dz)
            for k in range(1, P + 1):
                # b_k uses (z - c)^(k-1), a_k uses (z - c)^k / k
                bk = np.einsum("eq,eqd->ed", pw, mu)
                pw = pw * dz
                ak = np.einsum("eq,eqd->ed", pw, q) / k
                C[:, k] = np.add.reduceat(ak + 1j * bk, lo, axis=0)
            C[:, 0] = np.add.reduceat(q.sum(axis=1), lo, axis=0)
            levels.append((lo, hi, zc, R, C))  # C: (nodes, P + 1, d)
        return cls(tuple(levels))

    def far_field(self, Y: np.ndarray, ncomp: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The accepted nodes' contributions (m, ncomp) at points Y (m, 2), and the (point, panel) pairs that
        no node took (the leaves' panels, for a direct sum)."""
        m = Y.shape[0]
        out = np.zeros((m, ncomp))
        y = Y[:, 0] + 1j * Y[:, 1]
        pi = np.arange(m)
        node = np.zeros(m, int)
        for lev, (lo, hi, zc, R, C) in enumerate(self.levels):
            if pi.size == 0:
                break
            diff = y[pi] - zc[node]
            ok = np.abs(diff) * TREE_THETA > R[node]
            if np.any(ok):
                _add_node_sums(out, pi[ok], node[ok], diff[ok], C)
            pi, node = pi[~ok], node[~ok]
            if lev + 1 < len(self.levels):
                pi = np.repeat(pi, 2)
                node = 2 * np.repeat(node, 2) + np.tile([0, 1], node.size)
        if pi.size == 0:
            return out, pi, pi
        lo, hi = self.levels[-1][0], self.levels[-1][1]
        cnt = hi[node] - lo[node]
        pp = np.repeat(pi, cnt)
        ee = np.repeat(lo[node] - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())
        return out, pp, ee


def _add_node_sums(out: np.ndarray, pts: np.ndarray, nodes: np.ndarray, diff: np.ndarray, C: np.ndarray) -> None:
    """Add the Laurent series of the nodes at the accepted (point, node) pairs to out, grouped by node:
    Horner with the node's constant coefficients."""
    m, ncomp = out.shape
    P = TREE_TERMS
    order = np.argsort(nodes, kind="stable")
    pa, na, da = pts[order], nodes[order], diff[order]
    w = 1.0 / da
    val = np.empty((pa.size, ncomp))
    starts = np.flatnonzero(np.r_[True, na[1:] != na[:-1]])
    ends = np.r_[starts[1:], na.size]
    for a, b in zip(starts, ends):
        Cn = C[na[a]]  # (P + 1, d)
        wb = w[a:b, None]
        S = Cn[P] * wb
        for k in range(P - 1, 0, -1):
            S += Cn[k]
            S *= wb
        val[a:b] = (-np.log(np.abs(da[a:b]))[:, None] * Cn[0].real + S.real) / TWO_PI
    for d in range(ncomp):
        out[:, d] += np.bincount(pa, weights=val[:, d], minlength=m)
