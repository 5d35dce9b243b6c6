"""Boundary curves from G+Smo XML files: B-spline and NURBS curves, planar domains, multipatches, patch sides.

The paper (Falini, Speh, Juttler 2015, section 1.3) takes as input a parameterization b of the boundary of the
domain; G+Smo stores such boundaries as ``<Geometry type="BSpline">`` / ``"Nurbs"`` curves, as the curve loops
of a ``<PlanarDomain>``, as a ``<MultiPatch parDim="1">`` of curves, or implicitly as the four sides of a
tensor-product patch (``TensorBSpline2`` / ``TensorNurbs2``) or the boundary sides of a ``<MultiPatch
parDim="2">``. :func:`read_curves` turns every one of these into loops of :class:`BSplineCurve` objects, each
loop chained end to start.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from ..errors import FormatError
from .gismo_xml import parse_coefs, parse_file, parse_knot_vector, parse_numbers

__all__ = ["BSplineCurve", "CurveSet", "read_curves", "chain_loop", "join_curves", "piece_breaks"]

#: Relative gap (to the diagonal of the control points) below which two curve ends count as one joint.
JOINT_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class BSplineCurve:
    """A (rational) B-spline curve C(t) = sum_i w_i P_i N_i(t) / sum_i w_i N_i(t), t in ``domain``.

    Args:
        degree: polynomial degree p.
        knots: non-decreasing knot vector of length n + p + 1.
        control_points: (n, d) control points P_i.
        weights: optional (n,) positive weights w_i (NURBS); ``None`` for a polynomial B-spline.

    Example:
        >>> c = BSplineCurve(1, [0, 0, 1, 1], [[0, 0], [1, 1]])
        >>> c.evaluate([0.5]).tolist()
        [[0.5, 0.5]]
    """

    degree: int
    knots: np.ndarray
    control_points: np.ndarray
    weights: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = int(self.degree)
        knots = np.asarray(self.knots, dtype=float).ravel().copy()
        ctrl = np.asarray(self.control_points, dtype=float)
        if ctrl.ndim == 1:
            ctrl = ctrl[:, None]
        ctrl = ctrl.copy()
        if p < 0:
            raise FormatError(f"B-spline curve: negative degree {p}")
        n = ctrl.shape[0]
        if knots.size != n + p + 1:
            raise FormatError(
                f"B-spline curve: {knots.size} knots for {n} control points of degree {p}; "
                f"a curve needs n + p + 1 = {n + p + 1} knots"
            )
        if n < p + 1:
            raise FormatError(f"B-spline curve: {n} control points are too few for degree {p}")
        if np.any(np.diff(knots) < 0) or not np.all(np.isfinite(knots)):
            raise FormatError("B-spline curve: the knot vector must be finite and non-decreasing")
        if knots[p] >= knots[n]:
            raise FormatError("B-spline curve: empty parameter domain (knots[p] >= knots[n])")
        if not np.all(np.isfinite(ctrl)):
            raise FormatError("B-spline curve: control points contain NaN or infinite values")
        w = None
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=float).ravel().copy()
            if w.size != n:
                raise FormatError(f"NURBS curve: {w.size} weights for {n} control points")
            if not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise FormatError("NURBS curve: weights must be finite and positive")
            w.setflags(write=False)
        knots.setflags(write=False)
        ctrl.setflags(write=False)
        object.__setattr__(self, "degree", p)
        object.__setattr__(self, "knots", knots)
        object.__setattr__(self, "control_points", ctrl)
        object.__setattr__(self, "weights", w)

    # ----------------------------------------------------------------- basic properties
    @property
    def num_control_points(self) -> int:
        return self.control_points.shape[0]

    @property
    def dim(self) -> int:
        return self.control_points.shape[1]

    @property
    def is_rational(self) -> bool:
        return self.weights is not None

    @property
    def domain(self) -> tuple[float, float]:
        """Parameter interval [knots[p], knots[n]]."""
        return float(self.knots[self.degree]), float(self.knots[self.num_control_points])

    @property
    def breakpoints(self) -> np.ndarray:
        """Distinct knots inside the domain, both ends included."""
        a, b = self.domain
        k = np.unique(self.knots)
        return k[(k >= a) & (k <= b)]

    @property
    def start(self) -> np.ndarray:
        return self.evaluate([self.domain[0]])[0]

    @property
    def end(self) -> np.ndarray:
        return self.evaluate([self.domain[1]])[0]

    def homogeneous(self) -> np.ndarray:
        """(n, d+1) homogeneous control points (w P, w); w = 1 for a polynomial curve."""
        w = np.ones(self.num_control_points) if self.weights is None else self.weights
        return np.column_stack([self.control_points * w[:, None], w])

    @classmethod
    def from_homogeneous(cls, degree: int, knots: np.ndarray, hom: np.ndarray, rational: bool) -> "BSplineCurve":
        """Inverse of :meth:`homogeneous`."""
        hom = np.asarray(hom, dtype=float)
        if not rational:
            return cls(degree, knots, hom[:, :-1] / hom[:, -1:])
        w = hom[:, -1]
        return cls(degree, knots, hom[:, :-1] / w[:, None], w)

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, t: Sequence[float] | np.ndarray, nu: int = 0) -> np.ndarray:
        """Points (nu=0) or first derivatives (nu=1) at parameters ``t`` (clipped to the domain), shape (m, d).

        Rational curves use C = A / w and C' = (A' - w' C) / w with A = sum w_i P_i N_i, w = sum w_i N_i.
        """
        a, b = self.domain
        t = np.clip(np.asarray(t, dtype=float).ravel(), a, b)
        if nu not in (0, 1):
            raise ValueError("nu must be 0 or 1")
        spline = BSpline(self.knots, self.homogeneous(), self.degree, extrapolate=True)
        h = spline(t)
        num, w = h[:, :-1], h[:, -1:]
        c = num / w
        if nu == 0:
            return c
        dh = spline(t, nu=1)
        return (dh[:, :-1] - dh[:, -1:] * c) / w

    # ----------------------------------------------------------------- exact transformations
    def reversed(self) -> "BSplineCurve":
        """The same curve traversed backwards on the same domain: t -> a + b - t."""
        a, b = self.domain
        k = (a + b) - self.knots[::-1]
        w = None if self.weights is None else self.weights[::-1]
        return BSplineCurve(self.degree, k, self.control_points[::-1], w)

    def reparameterized(self, a: float, b: float) -> "BSplineCurve":
        """The same curve on the domain [a, b] by the affine change of parameter."""
        a0, b0 = self.domain
        k = a + (self.knots - a0) * ((b - a) / (b0 - a0))
        k[self.degree] = a
        k[self.num_control_points] = b
        k = np.maximum.accumulate(k)
        return BSplineCurve(self.degree, k, self.control_points, self.weights)

    def transformed(self, matrix: np.ndarray, offset: np.ndarray | None = None) -> "BSplineCurve":
        """Image under x -> M x + offset (exact for NURBS too: affine maps commute with the rational form)."""
        m = np.asarray(matrix, dtype=float)
        ctrl = self.control_points @ m.T
        if offset is not None:
            ctrl = ctrl + np.asarray(offset, dtype=float)
        return BSplineCurve(self.degree, self.knots, ctrl, self.weights)

    def _refit(self, degree: int, knots: np.ndarray, source: "BSplineCurve | None" = None) -> "BSplineCurve":
        """Represent the homogeneous curve of ``source`` (default self) exactly in the space (degree, knots).

        The curve lies in the target space, so interpolation at the Greville abscissae (which satisfy the
        Schoenberg-Whitney condition) reproduces it up to round-off.
        """
        src = self if source is None else source
        knots = np.asarray(knots, dtype=float)
        n = knots.size - degree - 1
        if degree == 0:
            x = 0.5 * (knots[:-1] + knots[1:])
        else:
            idx = np.arange(n)[:, None] + np.arange(1, degree + 1)[None, :]
            x = np.clip(knots[idx].mean(axis=1), knots[degree], knots[n])
        a0, b0 = src.domain
        spline = BSpline(src.knots, src.homogeneous(), src.degree, extrapolate=True)
        y = spline(np.clip(x, a0, b0))
        fit = make_interp_spline(x, y, k=degree, t=knots)
        return BSplineCurve.from_homogeneous(degree, knots, fit.c[:n], self.is_rational)

    def restricted(self, a: float, b: float) -> "BSplineCurve":
        """The piece of the curve over [a, b] as a clamped curve with domain [a, b] (exact)."""
        a0, b0 = self.domain
        if not (a0 <= a < b <= b0):
            raise ValueError(f"restriction [{a}, {b}] is not inside the domain [{a0}, {b0}]")
        p = self.degree
        inner = self.knots[(self.knots > a) & (self.knots < b)]
        knots = np.concatenate([np.full(p + 1, a), inner, np.full(p + 1, b)])
        return self._refit(p, knots)

    def elevated(self, degree: int) -> "BSplineCurve":
        """Degree elevation to ``degree`` >= p (exact): each distinct knot gains degree - p in multiplicity."""
        p = self.degree
        if degree < p:
            raise ValueError("cannot lower the degree exactly")
        if degree == p:
            return self
        clamped = self.clamped()
        values, counts = np.unique(clamped.knots, return_counts=True)
        knots = np.repeat(values, counts + (degree - p))
        return self._refit(degree, knots, clamped)

    def clamped(self) -> "BSplineCurve":
        """The same curve with end knots of multiplicity p + 1 (open knot vector) on its domain."""
        p, k, n = self.degree, self.knots, self.num_control_points
        if np.all(k[: p + 1] == k[p]) and np.all(k[n:] == k[n]):
            return self
        return self.restricted(*self.domain)


def join_curves(curves: Sequence[BSplineCurve], breaks: Sequence[float] | None = None) -> BSplineCurve:
    """Join curves end to start into one C0 B-spline on [0, 1] (exact up to the joint gaps).

    Piece i is reparameterized to [breaks[i], breaks[i+1]]; by default the breaks are proportional to the
    lengths of the pieces (measured on a fine sampling), so the joined parameter is close to arc length
    across pieces. Pieces of lower degree are elevated to the highest degree. At a joint the knot has multiplicity p and the shared
    control point is the mean of the two ends; rational pieces have their weights scaled so that the
    homogeneous coordinates agree at the joint.
    """
    curves = list(curves)
    if not curves:
        raise ValueError("no curves to join")
    p = max(c.degree for c in curves)
    curves = [c.elevated(p).clamped() for c in curves]
    breaks = piece_breaks(curves) if breaks is None else np.asarray(breaks, dtype=float)
    rational = any(c.is_rational for c in curves)
    knots: list[np.ndarray] = []
    homs: list[np.ndarray] = []
    scale = 1.0
    for i, c in enumerate(curves):
        c = c.reparameterized(breaks[i], breaks[i + 1])
        h = c.homogeneous()
        if i == 0:
            knots.append(c.knots[:-1])
            homs.append(h)
            continue
        prev = homs[-1]
        scale = prev[-1, -1] / h[0, -1]
        h = h * scale
        prev[-1] = 0.5 * (prev[-1] + h[0])
        knots.append(c.knots[p + 1 : -1])
        homs.append(h[1:])
    knots.append(np.array([breaks[-1]]))
    kv = np.concatenate(knots)
    kv[-(p + 1) :] = breaks[-1]
    return BSplineCurve.from_homogeneous(p, kv, np.vstack(homs), rational)


def piece_breaks(curves: Sequence[BSplineCurve]) -> np.ndarray:
    """Breaks 0 = s_0 < ... < s_m = 1 proportional to the (sampled) lengths of the curves."""
    lengths = np.array([_sampled_length(c) for c in curves])
    lengths = np.where(lengths > 0, lengths, 1e-300)
    breaks = np.concatenate([[0.0], np.cumsum(lengths) / lengths.sum()])
    breaks[-1] = 1.0
    return breaks


def _sampled_length(curve: BSplineCurve, per_span: int = 8) -> float:
    t = _sample_parameters(curve, per_span * max(1, len(curve.breakpoints) - 1), include_end=True)
    pts = curve.evaluate(t)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _sample_parameters(curve: BSplineCurve, samples: int, include_end: bool = False) -> np.ndarray:
    """Parameters covering every knot span uniformly, all breakpoints included (so that kinks are samples)."""
    bp = curve.breakpoints
    spans = len(bp) - 1
    m = max(2, int(np.ceil(samples / spans)))
    frac = np.arange(m) / m
    t = (bp[:-1, None] + np.diff(bp)[:, None] * frac[None, :]).ravel()
    if include_end:
        t = np.append(t, bp[-1])
    return t


@dataclass(frozen=True, eq=False)
class CurveSet:
    """Loops of curves read from a file: ``loops[0]`` is the outer loop; further loops are holes.

    Attributes:
        loops: list of loops, each a list of :class:`BSplineCurve` chained end to start.
        notes: what was found and done while reading (element types, reversed curves...).
        kind: the element the curves came from ("BSpline", "PlanarDomain", "MultiPatch", "TensorBSpline2"...).
    """

    loops: list[list[BSplineCurve]]
    notes: list[str] = field(default_factory=list)
    kind: str = ""

    @property
    def num_loops(self) -> int:
        return len(self.loops)

    @property
    def has_holes(self) -> bool:
        return len(self.loops) > 1

    @property
    def curves(self) -> list[BSplineCurve]:
        """The curves of the outer loop."""
        return self.loops[0]


def chain_loop(curves: Sequence[BSplineCurve], tol: float = JOINT_TOLERANCE) -> tuple[list[BSplineCurve], list[str]]:
    """Order and orient curves so that each ends where the next starts and the last ends at the first's start.

    Curve 0 keeps its direction; every further curve is the unused curve with an end nearest to the current
    end point (reversed when its end, not its start, is the nearer). Gaps up to ``tol`` times the diagonal
    of all control points are accepted silently, larger ones up to 1e-3 with a note; beyond that the curves
    do not form a loop and :class:`FormatError` says where the gap is.

    Returns:
        (chained curves, notes)
    """
    curves = list(curves)
    if not curves:
        raise FormatError("no curves given")
    allpts = np.vstack([c.control_points[:, :2] for c in curves])
    diag = float(np.linalg.norm(allpts.max(axis=0) - allpts.min(axis=0))) or 1.0
    notes: list[str] = []
    starts = np.array([c.start for c in curves])
    ends = np.array([c.end for c in curves])
    order = [0]
    flipped = [False]
    used = np.zeros(len(curves), dtype=bool)
    used[0] = True
    current = ends[0]
    worst = 0.0
    for _ in range(len(curves) - 1):
        ds = np.where(used, np.inf, np.linalg.norm(starts - current, axis=1))
        de = np.where(used, np.inf, np.linalg.norm(ends - current, axis=1))
        i_s, i_e = int(np.argmin(ds)), int(np.argmin(de))
        if ds[i_s] <= de[i_e]:
            j, flip, gap = i_s, False, ds[i_s]
        else:
            j, flip, gap = i_e, True, de[i_e]
        if gap > 1e-3 * diag:
            raise FormatError(
                f"the curves do not form a closed loop: no curve starts or ends near the end "
                f"({current[0]:.6g}, {current[1]:.6g}) of curve {order[-1]}; nearest end is {gap:.3g} away "
                f"({gap / diag:.2e} of the diagonal)"
            )
        worst = max(worst, gap)
        used[j] = True
        order.append(j)
        flipped.append(flip)
        current = starts[j] if flip else ends[j]
    gap = float(np.linalg.norm(current - starts[0]))
    if gap > 1e-3 * diag:
        raise FormatError(
            f"the curves do not close: the loop ends at ({current[0]:.6g}, {current[1]:.6g}), "
            f"{gap:.3g} away from its start ({starts[0][0]:.6g}, {starts[0][1]:.6g})"
        )
    worst = max(worst, gap)
    if worst > tol * diag:
        notes.append(f"largest gap between curve ends: {worst:.3g} ({worst / diag:.2e} of the diagonal)")
    out = [curves[j].reversed() if f else curves[j] for j, f in zip(order, flipped)]
    if order != list(range(len(curves))) or any(flipped):
        notes.append(
            "curves chained as "
            + ", ".join(f"{j}{' (reversed)' if f else ''}" for j, f in zip(order, flipped))
        )
    return out, notes


# --------------------------------------------------------------------------------------------- XML reading
_CURVE_TYPES = {"BSpline", "Nurbs"}
_SURFACE_TYPES = {"TensorBSpline2", "TensorNurbs2"}


def _planar(ctrl: np.ndarray, what: str) -> np.ndarray:
    if ctrl.shape[1] == 2:
        return ctrl
    if ctrl.shape[1] == 3:
        z = ctrl[:, 2]
        scale = max(1.0, float(np.abs(ctrl[:, :2]).max()))
        if np.abs(z - z[0]).max() <= 1e-12 * scale:
            return ctrl[:, :2]
        raise FormatError(f"{what}: the control points are not planar (z varies); project them to a plane first")
    raise FormatError(f"{what}: geoDim={ctrl.shape[1]}; planar boundaries need geoDim 2")


def _find_weights(basis: ET.Element, what: str) -> np.ndarray | None:
    w = basis.find(".//weights") if basis is not None else None
    return None if w is None else parse_numbers(w, what)


def _parse_curve(geom: ET.Element, what: str) -> BSplineCurve:
    gtype = geom.get("type")
    basis = geom.find("Basis")
    if basis is None:
        raise FormatError(f"{what}: <Geometry type=\"{gtype}\"> without <Basis>")
    degree, knots = parse_knot_vector(basis.find(".//KnotVector"), what)
    ctrl = _planar(parse_coefs(geom.find("coefs"), what), what)
    weights = _find_weights(basis, what) if gtype == "Nurbs" else None
    return BSplineCurve(degree, knots, ctrl, weights)


def _parse_surface(geom: ET.Element, what: str) -> tuple[tuple[int, np.ndarray], tuple[int, np.ndarray], np.ndarray, np.ndarray | None]:
    basis = geom.find("Basis")
    if basis is None:
        raise FormatError(f"{what}: <Geometry> without <Basis>")
    kvs = basis.findall(".//KnotVector")
    if len(kvs) != 2:
        raise FormatError(f"{what}: expected two <KnotVector> elements (u and v), found {len(kvs)}")
    ku, kv = parse_knot_vector(kvs[0], what), parse_knot_vector(kvs[1], what)
    ctrl = _planar(parse_coefs(geom.find("coefs"), what), what)
    nu, nv = len(ku[1]) - ku[0] - 1, len(kv[1]) - kv[0] - 1
    if ctrl.shape[0] != nu * nv:
        raise FormatError(f"{what}: {ctrl.shape[0]} control points, but the bases have {nu} x {nv} functions")
    weights = _find_weights(basis, what) if geom.get("type") == "TensorNurbs2" else None
    if weights is not None and weights.size != nu * nv:
        raise FormatError(f"{what}: {weights.size} weights for {nu * nv} control points")
    return ku, kv, ctrl.reshape(nv, nu, 2), None if weights is None else weights.reshape(nv, nu)


def patch_side_curve(geom: ET.Element, side: int, what: str) -> BSplineCurve:
    """Side ``side`` of a tensor patch in G+Smo numbering (1 west u=0, 2 east u=1, 3 south v=0, 4 north v=1),
    in the direction of the increasing free parameter."""
    (pu, ku), (pv, kv), ctrl, w = _parse_surface(geom, what)
    if side == 1:
        deg, k, c, ww = pv, kv, ctrl[:, 0], None if w is None else w[:, 0]
    elif side == 2:
        deg, k, c, ww = pv, kv, ctrl[:, -1], None if w is None else w[:, -1]
    elif side == 3:
        deg, k, c, ww = pu, ku, ctrl[0], None if w is None else w[0]
    elif side == 4:
        deg, k, c, ww = pu, ku, ctrl[-1], None if w is None else w[-1]
    else:
        raise FormatError(f"{what}: side {side} is not a G+Smo side index (1..4)")
    return BSplineCurve(deg, k, c, ww)


def patch_boundary(geom: ET.Element, what: str) -> list[BSplineCurve]:
    """The four sides of a tensor patch arranged counter-clockwise in the parameter square:
    v=0 (u increasing), u=1 (v increasing), v=1 (u decreasing), u=0 (v decreasing)."""
    south = patch_side_curve(geom, 3, what)
    east = patch_side_curve(geom, 2, what)
    north = patch_side_curve(geom, 4, what)
    west = patch_side_curve(geom, 1, what)
    return [south, east, north.reversed(), west.reversed()]


def _ids(patches: ET.Element, what: str) -> list[int]:
    nums = parse_numbers(patches, what).astype(int).tolist()
    if patches.get("type", "id_range") == "id_range":
        if len(nums) != 2:
            raise FormatError(f"{what}: <patches type=\"id_range\"> needs two numbers, found {len(nums)}")
        return list(range(nums[0], nums[1] + 1))
    return nums


def read_curves(path: str | os.PathLike) -> CurveSet:
    """Read the boundary curves of a G+Smo XML file.

    Supported: ``<PlanarDomain>`` (one loop per ``<CurveLoop>``; loops after the first are holes),
    ``<MultiPatch parDim="1">`` of curves, ``<MultiPatch parDim="2">`` of tensor patches (its ``<boundary>``
    sides, or all sides not in ``<interfaces>``), top-level ``BSpline`` / ``Nurbs`` curves (one loop), and one
    ``TensorBSpline2`` / ``TensorNurbs2`` patch (its four sides, see :func:`patch_boundary`).

    Raises:
        FormatError: unreadable file, or no boundary curves in it (names the geometry types found).
    """
    root = parse_file(path)
    name = os.path.basename(os.fspath(path))
    geoms = root.findall("Geometry")
    by_id = {g.get("id"): g for g in geoms if g.get("id") is not None}

    domain = root.find("PlanarDomain")
    if domain is not None:
        loops = []
        for li, loop in enumerate(domain.findall("CurveLoop")):
            raw = [
                _parse_curve(g, f"{name}, loop {li}, curve {ci}")
                for ci, g in enumerate(loop.findall("Geometry"))
                if g.get("type") in _CURVE_TYPES
            ]
            if not raw:
                raise FormatError(f"{name}: <CurveLoop index=\"{li}\"> holds no BSpline/Nurbs curve")
            chained, _ = chain_loop(raw)
            loops.append(chained)
        if not loops:
            raise FormatError(f"{name}: <PlanarDomain> without <CurveLoop>")
        notes = [f"PlanarDomain with {len(loops)} curve loop(s) of " + ", ".join(str(len(l)) for l in loops) + " curves"]
        if len(loops) > 1:
            notes.append(f"{len(loops) - 1} inner loop(s): the domain has holes")
        return CurveSet(loops, notes, "PlanarDomain")

    mp = root.find("MultiPatch")
    if mp is not None:
        what = f"{name}, MultiPatch"
        patches = mp.find("patches")
        if patches is None:
            raise FormatError(f"{what}: missing <patches>")
        ids = _ids(patches, what)
        missing = [i for i in ids if str(i) not in by_id]
        if missing:
            raise FormatError(f"{what}: patches {missing} are not <Geometry id=...> elements of the file")
        par_dim = int(mp.get("parDim", "1"))
        if par_dim == 1:
            raw = [_parse_curve(by_id[str(i)], f"{name}, curve id {i}") for i in ids]
            chained, notes = chain_loop(raw)
            return CurveSet([chained], [f"MultiPatch of {len(raw)} curves", *notes], "MultiPatch")
        if par_dim == 2:
            bnd = mp.find("boundary")
            if bnd is not None:
                nums = parse_numbers(bnd, what).astype(int)
                if nums.size % 2:
                    raise FormatError(f"{what}: <boundary> must list (patch, side) pairs")
                sides = [(ids[a] if a < len(ids) else a, s) for a, s in nums.reshape(-1, 2)]
            else:
                inner = set()
                itf = mp.find("interfaces")
                if itf is not None:
                    v = parse_numbers(itf, what).astype(int)
                    for row in v.reshape(-1, 5) if v.size % 5 == 0 else []:
                        inner.update({(ids[row[0]], row[1]), (ids[row[2]], row[3])})
                sides = [(i, s) for i in ids for s in (1, 2, 3, 4) if (i, s) not in inner]
            raw = [patch_side_curve(by_id[str(i)], s, f"{name}, patch {i} side {s}") for i, s in sides]
            chained, notes = chain_loop(raw)
            return CurveSet(
                [chained], [f"MultiPatch of {len(ids)} surface patches: {len(raw)} boundary sides", *notes],
                "MultiPatch",
            )
        raise FormatError(f"{what}: parDim={par_dim}; only curves (1) and planar patches (2) have boundaries")

    curves = [g for g in geoms if g.get("type") in _CURVE_TYPES]
    surfaces = [g for g in geoms if g.get("type") in _SURFACE_TYPES]
    if curves:
        raw = [_parse_curve(g, f"{name}, curve {i}") for i, g in enumerate(curves)]
        chained, notes = chain_loop(raw)
        kind = curves[0].get("type")
        return CurveSet([chained], [f"{len(raw)} {kind} curve(s)", *notes], kind)
    if len(surfaces) == 1:
        g = surfaces[0]
        return CurveSet(
            [patch_boundary(g, f"{name}, {g.get('type')}")],
            [f"the four sides of a {g.get('type')} patch (v=0, u=1, v=1 reversed, u=0 reversed)"],
            g.get("type"),
        )
    if len(surfaces) > 1:
        raise FormatError(
            f"{name}: {len(surfaces)} tensor patches without a <MultiPatch> saying how they connect; "
            "add a <MultiPatch parDim=\"2\"> with <boundary>, or give one patch"
        )
    found = sorted({f"{e.tag} type=\"{e.get('type')}\"" if e.get("type") else e.tag for e in root})
    raise FormatError(
        f"{name}: no boundary curves found (found: {', '.join(found) or 'nothing'}); expected BSpline/Nurbs "
        "curves, a PlanarDomain, a MultiPatch or a TensorBSpline2/TensorNurbs2 patch"
    )
