"""Nearly singular evaluation of the representation formula by complex polynomial interpolation.

The product-integration rule of Helsing and Ojala (J. Comput. Phys. 227, 2008): on each panel, in
the scaled complex variable ``w = (z - c) / hl`` (the panel's ends at -1 and 1), the data f and the flux
density ``g ds/dz`` are interpolated by polynomials of degree N - 1 at N Gauss nodes; their integrals against
``1 / (w - w0)`` and ``log(w - w0)`` follow exactly from a recurrence.  Pairs that are near (within
``near_factor`` panel lengths) but not very near use the plain N-point Gauss rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...tolerances import TINY
from .kernels import TWO_PI
from .panels import BoundaryPanels
from .periodic_spline import eval_poly
from .quadrature import gauss_rule01

__all__ = ["NearInterpolants", "near_values", "HO_NODES", "HO_RADIUS"]

#: Interpolation nodes per panel of the product rule.
HO_NODES = 16
#: |w0| (panel scaled to [-1, 1]) below which the product rule is used, else the N-point Gauss rule.
HO_RADIUS = 2.0
#: Half-height of the box around the chord searched for points between panel and chord, relative to the
#: largest |Im w| of the nodes, plus an absolute floor.
BULGE_FACTOR = 1.5
BULGE_FLOOR = 1e-12
#: Newton steps for the panel parameter under a point that may lie between the panel and its chord.
CHORD_NEWTON_STEPS = 8


@dataclass(frozen=True, eq=False)
class NearInterpolants:
    """Per panel (E panels, N = :data:`HO_NODES`): the scaled complex variable and the interpolants.

    ``a`` (E, N, d) monomial coefficients in w of f, ``b`` (E, N, d) of g conj(tau); ``c``, ``hl`` (E,)
    the centre and half chord (w = (z - c) / hl), ``loghl`` = log hl; ``pw`` (E, p+1) the power form of w(t);
    ``bulge`` (E,) the half-height of the box around the chord that may hold points between panel and chord;
    ``x``, ``n`` (E, N) the nodes and unit outward normals as complex numbers and ``gds``, ``fds`` (E, N, d)
    g ds and f ds at the nodes (the plain N-point Gauss rule).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    hl: np.ndarray
    loghl: np.ndarray
    pw: np.ndarray
    bulge: np.ndarray
    x: np.ndarray
    n: np.ndarray
    gds: np.ndarray
    fds: np.ndarray

    @classmethod
    def build(cls, panels: BoundaryPanels, f_coefficients: np.ndarray, g_coefficients: np.ndarray
              ) -> "NearInterpolants":
        """Interpolate the data f (coefficients in ``panels.space_f``) and the flux g (in ``space_g``)."""
        N = HO_NODES
        sg, sf, P = panels.space_g, panels.space_f, panels.rho.poly
        E = sf.num_panels
        tn, wn = gauss_rule01(N)
        e = np.broadcast_to(np.arange(E)[:, None], (E, N))
        t = np.broadcast_to(tn, (E, N))
        x = eval_poly(P[e], t)
        d = eval_poly(P[e], t, sf.h[e], 1)
        z = x[..., 0] + 1j * x[..., 1]
        dz = d[..., 0] + 1j * d[..., 1]
        speed = np.abs(dz)
        zs = eval_poly(P, np.zeros(E))
        ze = eval_poly(P, np.ones(E))
        zs, ze = zs[:, 0] + 1j * zs[:, 1], ze[:, 0] + 1j * ze[:, 1]
        c, hl = 0.5 * (zs + ze), 0.5 * (ze - zs)
        w = (z - c[:, None]) / hl[:, None]
        V = w[..., None] ** np.arange(N)  # (E, N, N)
        Vinv = np.linalg.inv(V)
        fv = np.einsum("eqa,ead->eqd", sf.local_basis(e, t), f_coefficients[sf.idx])
        gv = np.einsum("eqa,ead->eqd", sg.local_basis(e, t), g_coefficients[sg.idx])
        tau_conj = np.conj(dz) / speed
        # power form of w(t) on each panel (for the test whether a point lies between the panel and its chord)
        Pc = (P[..., 0] + 1j * P[..., 1])  # (E, p+1) in t
        Pw = Pc / hl[:, None]
        Pw[:, 0] -= c / hl
        ds = speed * sf.h[:, None] * wn[None, :]
        return cls(a=np.einsum("ejq,eqd->ejd", Vinv, fv.astype(complex)),  # f ~ sum_j a_j w^j
                   b=np.einsum("ejq,eqd->ejd", Vinv, gv * tau_conj[..., None]),  # g ds/dz ~ sum_j b_j w^j
                   c=c, hl=hl, loghl=np.log(hl), pw=Pw,
                   bulge=np.max(np.abs(w.imag), axis=1) * BULGE_FACTOR + BULGE_FLOOR,
                   x=z, n=-1j * dz / speed, gds=gv * ds[..., None], fds=fv * ds[..., None])


def near_values(ip: NearInterpolants, y: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Contributions to h(y) (scaled problem) of panels e at near points y: (k, components).

    Very near pairs (|w0| < :data:`HO_RADIUS` in the panel's scaled variable) use exact integrals of the
    interpolating polynomials (:func:`_product_rule`); the others the N-point Gauss rule.
    """
    yc = y[:, 0] + 1j * y[:, 1]
    w0 = (yc - ip.c[e]) / ip.hl[e]
    out = np.zeros((e.size, ip.gds.shape[-1]))
    very = np.abs(w0) < HO_RADIUS
    o = np.flatnonzero(~very)
    if o.size:
        dzy = ip.x[e[o]] - yc[o][:, None]
        r2 = np.abs(dzy) ** 2
        G = -np.log(r2) / (2 * TWO_PI)
        Dn = -np.real(ip.n[e[o]] * np.conj(dzy)) / r2 / TWO_PI
        out[o] = np.einsum("kq,kqd->kd", G, ip.gds[e[o]]) - np.einsum("kq,kqd->kd", Dn, ip.fds[e[o]])
    v = np.flatnonzero(very)
    if v.size:
        out[v] = _product_rule(ip, w0[v], e[v])
    return out


def _product_rule(ip: NearInterpolants, w0: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """The product rule at scaled points w0 of panels ev.

    With p_k = int w^k / (w - w0) dw along the panel (p_0 = the log of the end ratio, corrected by 2 pi i
    when w0 lies between the panel and its chord; p_k = w0 p_(k-1) + int w^(k-1)),
    int f dG/dn ds = -(1/2pi) Im sum a_k p_k and int g G ds = -(1/2pi) Re hl sum b_k (q_k + log(hl) m_k)
    where q_k = int w^k log(w - w0) dw follows from p_(k+1) by parts.
    """
    N = HO_NODES
    Ls = np.log(-1.0 - w0)
    p0 = np.log((1.0 - w0) / (-1.0 - w0))
    # between the panel and its chord? then the angle differs from the chord's by 2 pi
    cand = (np.abs(w0.real) < 1.0) & (np.abs(w0.imag) < ip.bulge[ev])
    if np.any(cand):
        ci = np.flatnonzero(cand)
        p0[ci] += _chord_branch(ip.pw[ev[ci]], w0[ci])
    pk = np.empty((w0.size, N + 1), complex)
    pk[:, 0] = p0
    for k in range(1, N + 1):
        pk[:, k] = w0 * pk[:, k - 1] + (1.0 - (-1.0) ** k) / k
    kk = np.arange(N)
    Le = Ls + p0
    mk = (1.0 - (-1.0) ** (kk + 1)) / (kk + 1)
    qk = (Le[:, None] - ((-1.0) ** (kk + 1))[None, :] * Ls[:, None]) / (kk + 1) - pk[:, 1:] / (kk + 1)
    qk = qk + ip.loghl[ev][:, None] * mk[None, :]
    dbl = np.einsum("kj,kjd->kd", pk[:, :N], ip.a[ev])
    sgl = np.einsum("kj,kjd->kd", qk, ip.b[ev]) * ip.hl[ev][:, None]
    return (-sgl.real + dbl.imag) / TWO_PI


def _chord_branch(Pw: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """The 2 pi i correction of p_0 for points w0 between the panel (power form Pw in t) and its chord.

    Finds t with Re w(t) = Re w0 by Newton's method; w0 is between panel and chord when Im w0 lies between 0
    and Im w(t).
    """
    p = Pw.shape[1] - 1
    t = 0.5 * (w0.real + 1.0)
    for _ in range(CHORD_NEWTON_STEPS):
        val = np.zeros(w0.size, complex)
        der = np.zeros(w0.size, complex)
        for k in range(p, -1, -1):
            der = der * t + val
            val = val * t + Pw[:, k]
        dre = np.where(np.abs(der.real) > TINY, der.real, TINY)
        t = np.clip(t - (val.real - w0.real) / dre, 0.0, 1.0)
    val = np.zeros(w0.size, complex)
    for k in range(p, -1, -1):
        val = val * t + Pw[:, k]
    yi, wi = w0.imag, val.imag
    up = (wi > 0) & (yi >= 0) & (yi < wi)
    down = (wi < 0) & (yi < 0) & (yi > wi)
    return np.where(up, -2j * np.pi, np.where(down, 2j * np.pi, 0.0))
