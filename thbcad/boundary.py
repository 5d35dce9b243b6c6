"""The boundary of a planar domain with four corners and parameters on the boundary of [0,1]^2.

This is the input b: d[0,1]^2 -> dOmega of the paper (Falini, Speh, Juttler 2015, section 1.3): a closed
counter-clockwise planar curve, given by points (with chord-length or centripetal parameters estimated per side,
section 3.2) or by B-spline curves (which can then be kept exactly, the paper's Remark 1), whose four corners go
to (0,0), (1,0), (1,1), (0,1). A regular map cannot have a reflex angle at a parameter corner (section 1.3,
after Gravesen et al. 2014), so corners are checked for convexity, and chosen among convex points when chosen
automatically.

Parameters of the point on side k at side parameter t in [0, 1]:
side 0: (t, 0); side 1: (1, t); side 2: (1 - t, 1); side 3: (0, 1 - t).
"""

from __future__ import annotations

import itertools
import os
import warnings
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .errors import BoundaryError, FormatError
from .geometry.square import side_parameter, side_points
from .geometry.polygon import angle_between, box_diagonal, signed_area, turning_angles

__all__ = ["Boundary", "Kink", "turning_angles", "is_kink", "KINK_ANGLE_DEG"]

#: Points closer than this fraction of the bounding-box diagonal count as repeated.
REPEAT_TOLERANCE = 1e-12
#: Interior angles above 180 degrees plus this many degrees count as reflex.
REFLEX_TOLERANCE_DEG = 1e-6
#: A sample inside a side counts as a kink (see :meth:`Boundary.kinks`) when the boundary turns there by more than
#: this many degrees (interior angle below 135 or above 225 degrees). It lies above the largest per-sample
#: turning of the smoothly curved test domains of :mod:`thbcad.domains` at their default sampling (42 degrees,
#: distorted_puzzle_piece) and of CAD edges (sampled with at most 10 degrees a segment), and below the
#: turning at the vertices of polygons with up to eight sides.
KINK_ANGLE_DEG = 45.0
#: Weight of the side-length imbalance against the summed turning (radians) in the automatic corner choice.
BALANCE_WEIGHT = 4.0

_PARAMETERIZATIONS = ("chord", "centripetal", "curve")


def is_kink(turning: float | np.ndarray, min_turn_deg: float = KINK_ANGLE_DEG) -> bool | np.ndarray:
    """Whether a turning angle (radians, scalar or array) is a kink: |turning| >= ``min_turn_deg`` degrees. The
    one rule of :meth:`Boundary.kinks`, :func:`choose_corners` and the CAD corner choice."""
    return np.abs(turning) >= np.radians(float(min_turn_deg))


def _curve_turning(chained, curve_of: np.ndarray, param_of: np.ndarray, raw: np.ndarray) -> np.ndarray:
    """Exact turning angle at every sample of a chain of curves: the angle between the left and the right
    tangent (zero inside a smooth piece; the kink angle at joints and C0 knots). Where a tangent vanishes
    (coincident control points) the polygon's turning angle is used."""
    m = len(chained)
    d_in = np.empty_like(raw)
    d_out = np.empty_like(raw)
    for i, c in enumerate(chained):
        sel = np.flatnonzero(curve_of == i)
        t = param_of[sel]
        lo, hi = c.domain
        d_out[sel] = c.evaluate(t, nu=1)[:, :2]
        left = c.evaluate(np.nextafter(t, -np.inf), nu=1)[:, :2]
        prev = chained[(i - 1) % m]
        at_start = t <= lo
        if at_start.any():
            left[at_start] = prev.evaluate([prev.domain[1]], nu=1)[0, :2]
        d_in[sel] = left
    turn = angle_between(d_in, d_out)
    scale = np.abs(raw).max() or 1.0
    tiny = (np.linalg.norm(d_in, axis=1) <= 1e-12 * scale) | (np.linalg.norm(d_out, axis=1) <= 1e-12 * scale)
    if tiny.any():
        turn[tiny] = turning_angles(raw, 1)[tiny]
    return turn


@dataclass(frozen=True)
class Kink:
    """A kink inside side ``side`` of a :class:`Boundary`: at sample ``index``, side parameter ``t`` in (0, 1)
    (running from corner ``side`` to corner ``side + 1``, see the module docstring), turning ``turning_deg``
    degrees (positive: convex, a left turn of the CCW boundary; negative: reflex)."""

    side: int
    index: int
    t: float
    turning_deg: float

    def to_dict(self) -> dict:
        return {"side": self.side, "index": self.index, "t": self.t, "turning_deg": self.turning_deg}


@dataclass(frozen=True, eq=False)
class Boundary:
    """A closed CCW planar boundary with four corners and parameters on d[0,1]^2 (an immutable value).

    Attributes:
        points: (n, 2) counter-clockwise ring, no repeated points, the first point not repeated at the end;
            ``points[0]`` is the corner that goes to (0,0).
        corners: (4,) indices into ``points`` of the points going to (0,0), (1,0), (1,1), (0,1); increasing,
            ``corners[0] == 0``.
        parameters: (n, 2) image of every point on the boundary of [0,1]^2 (see the module docstring).
        corner_angles: (4,) interior angles at the corners in degrees (below 180 means convex).
        corners_automatic: True when the corners were chosen by :meth:`choose_corners`, not given.
        diagonal: diagonal of the bounding box of ``points`` (the paper's reference length).
        curves: four exact side curves (:class:`~thbcad.geometry.curves.BSplineCurve`, CCW, domain [0, 1])
            when the boundary was built from B-spline curves, else ``None``.
        source_indices: (n,) index of every stored point in the caller's original sequence (the points given
            to :meth:`from_points`, or the samples of the chained curves for :meth:`from_curves`).
        parameterization: "chord", "centripetal" or "curve" (the exact curves' own parameter).
        notes: what was done to the input (reversed, repeated points dropped, how corners were chosen...).
    """

    points: np.ndarray
    corners: np.ndarray
    parameters: np.ndarray
    corner_angles: np.ndarray
    corners_automatic: bool
    diagonal: float
    source_indices: np.ndarray
    parameterization: str = "chord"
    curves: list | None = None
    notes: tuple = field(default_factory=tuple)

    def __post_init__(self) -> None:
        for name in ("points", "corners", "parameters", "corner_angles", "source_indices"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "notes", tuple(self.notes))
        if self.curves is not None:
            object.__setattr__(self, "curves", list(self.curves))

    # ------------------------------------------------------------------------------------------ views
    def __len__(self) -> int:
        return self.points.shape[0]

    def __repr__(self) -> str:
        return (
            f"Boundary({len(self)} points, corners={self.corners.tolist()} "
            f"({'automatic' if self.corners_automatic else 'given'}), "
            f"angles={np.round(self.corner_angles, 1).tolist()}, {self.parameterization}, "
            f"curves={'exact' if self.curves is not None else 'none'})"
        )

    @property
    def corner_points(self) -> np.ndarray:
        """(4, 2) coordinates of the corners."""
        return self.points[self.corners]

    @property
    def side_ids(self) -> np.ndarray:
        """(n,) side (0..3) of every point; a corner belongs to the side it starts."""
        ids = np.zeros(len(self), dtype=int)
        for k in range(1, 4):
            ids[self.corners[k] :] = k
        return ids

    @property
    def perimeter(self) -> float:
        return float(np.linalg.norm(np.roll(self.points, -1, axis=0) - self.points, axis=1).sum())

    def side_indices(self, k: int) -> np.ndarray:
        """Indices into ``points`` of side k, from corner k to corner k+1, both included."""
        n = len(self)
        start = int(self.corners[k])
        stop = int(self.corners[k + 1]) if k < 3 else n
        idx = np.arange(start, stop + 1)
        return idx % n

    def sides(self) -> list[np.ndarray]:
        """The four sides as (k, 2) point arrays, each including both end corners, in CCW order."""
        return [self.points[self.side_indices(k)] for k in range(4)]

    def kinks(self, min_turn_deg: float = KINK_ANGLE_DEG) -> list["Kink"]:
        """The kinks inside the four sides (not at the parameter corners), in boundary order.

        With exact side curves: the interior knots of side curve k of multiplicity at least its degree (its C0
        knots, which include the joints of the given curves) where the left and right tangents differ by at
        least ``min_turn_deg`` (smooth joints and parametric-only C0 knots are no kinks); the kink's sample is the
        one nearest to the curve point there (curves are sampled at every breakpoint), its parameter the knot
        itself with the curve parameterization, else that sample's parameter. Without curves: every sample that
        is not a corner where the polygon's turning angle (:func:`turning_angles`, scale 1) is at least
        ``min_turn_deg`` in absolute value (the corner choosers' rule for a kink, :func:`kink_penalties`).
        """
        ids = self.side_ids
        side_t = side_parameter(self.parameters, ids)
        corner = np.zeros(len(self), dtype=bool)
        corner[self.corners] = True
        out: list[Kink] = []
        if self.curves is None:
            turn = turning_angles(self.points, 1)
            for i in np.flatnonzero(is_kink(turn, min_turn_deg) & ~corner):
                out.append(Kink(int(ids[i]), int(i), float(side_t[i]), float(np.degrees(turn[i]))))
            return out
        for k, c in enumerate(self.curves):
            lo, hi = c.domain
            vals, counts = np.unique(np.asarray(c.knots, dtype=float), return_counts=True)
            sel = (vals > lo) & (vals < hi) & (counts >= c.degree)
            if not sel.any():
                continue
            knots = vals[sel]
            d_out = c.evaluate(knots, nu=1)[:, :2]
            d_in = c.evaluate(np.nextafter(knots, -np.inf), nu=1)[:, :2]
            turn = angle_between(d_in, d_out)
            at = c.evaluate(knots)[:, :2]
            idx = self.side_indices(k)[1:-1]
            for x, a, point in zip(knots, turn, at):
                if not is_kink(a, min_turn_deg) or idx.size == 0:
                    continue
                i = int(idx[np.argmin(np.linalg.norm(self.points[idx] - point, axis=1))])
                t = float(x - lo) / float(hi - lo) if self.parameterization == "curve" else float(side_t[i])
                out.append(Kink(k, i, t, float(np.degrees(a))))
        return sorted(out, key=lambda kk: kk.index)

    # ------------------------------------------------------------------------------------------ constructors
    @classmethod
    def from_points(
        cls,
        points: np.ndarray | Sequence[Sequence[float]],
        corners: Sequence[int] | None = None,
        parameterization: str = "chord",
        force: bool = False,
    ) -> "Boundary":
        """A boundary from a closed ring of points (first point not repeated; a repeated one is dropped).

        Args:
            points: (n, 2) points along the boundary, either orientation (clockwise input is reversed).
            corners: four indices into ``points`` of the points going to (0,0), (1,0), (1,1), (0,1), in the
                cyclic order of ``points``; ``None`` or "auto" chooses them automatically (:func:`choose_corners`).
                For clockwise input the first corner keeps (0,0) and the order of the others is reversed, so
                that the map keeps a positive Jacobian.
            parameterization: "chord" (chord length, the paper's section 3.2) or "centripetal" (square roots
                of the chord lengths), normalised to [0, 1] per side.
            force: turn a reflex angle at a given corner from an error into a warning.

        Raises:
            BoundaryError: fewer than four distinct points, NaN/infinite coordinates, zero area, a
                self-intersection (with its location), bad corner indices, a reflex corner.

        Example:
            >>> b = Boundary.from_points([[0, 0], [2, 0], [2, 1], [0, 1]])
            >>> b.parameters.tolist()
            [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
        """
        if parameterization not in ("chord", "centripetal"):
            raise BoundaryError(
                f"unknown parameterization {parameterization!r}; use 'chord' or 'centripetal'"
            )
        if isinstance(corners, str) and corners == "auto":
            corners = None
        pts, src, reversed_, notes, to_stored = _prepare(points)
        n_raw = to_stored.size
        if corners is not None:
            user = _check_user_corners(corners, n_raw)
            stored = to_stored[user]
            corner_idx = _order_corners(stored, len(pts), reversed_)
            automatic = False
        else:
            corner_idx = choose_corners(pts)
            automatic = True
            notes.append("corners chosen automatically")
        return _assemble(pts, corner_idx, src, automatic, parameterization, force, None, None, notes)

    @classmethod
    def from_callable(
        cls,
        f: Callable[[np.ndarray], np.ndarray],
        n: int = 512,
        corners: Sequence[int] | None = None,
        parameterization: str = "chord",
        force: bool = False,
    ) -> "Boundary":
        """A boundary from a closed curve f: [0, 1) -> R^2, sampled at t = i / n, i = 0..n-1.

        ``f`` may take the array of all parameters (returning (n, 2)) or one parameter at a time. ``corners``
        index the samples.
        """
        if n < 4:
            raise BoundaryError(f"n = {n} samples: a boundary needs at least four points")
        t = np.arange(n) / n
        try:
            pts = np.asarray(f(t), dtype=float)
            if pts.shape != (n, 2):
                raise ValueError
        except Exception:  # a scalar-only callable
            pts = np.array([np.asarray(f(ti), dtype=float).ravel() for ti in t])
        if pts.shape != (n, 2):
            raise BoundaryError(f"the callable returned shape {pts.shape}; it must give (x, y) points")
        return cls.from_points(pts, corners=corners, parameterization=parameterization, force=force)

    @classmethod
    def from_curves(
        cls,
        curves: Sequence,
        samples_per_curve: int = 256,
        corners: Sequence[int] | str | None = None,
        parameterization: str = "curve",
        force: bool = False,
    ) -> "Boundary":
        """A boundary from B-spline/NURBS curves forming one closed loop (any order or direction).

        The curves are chained (:func:`~thbcad.geometry.curves.chain_loop`) and sampled with every knot span
        covered and every breakpoint a sample. Corners:

        - ``None``: four curves -> their joints; one closed curve -> automatic; two or three curves -> the
          joints plus automatic ones; more than four -> chosen automatically among the joints.
        - ``"joints"``: the joints (exactly four curves needed); ``"auto"``: automatic among all samples.
        - four indices into the samples (the index space of ``source_indices``).

        ``parameterization="curve"`` (the default) gives each point the exact side curve's own parameter, so
        that ``curves[k].evaluate(t)`` reproduces the points (the paper's Remark 1); "chord" and
        "centripetal" estimate them from the samples.

        Raises:
            BoundaryError: as :meth:`from_points`; with joint corners a reflex joint names its angle.
        """
        from .geometry.curves import BSplineCurve, chain_loop

        if parameterization not in _PARAMETERIZATIONS:
            raise BoundaryError(
                f"unknown parameterization {parameterization!r}; use 'curve', 'chord' or 'centripetal'"
            )
        curves = list(curves)
        if not curves or not all(isinstance(c, BSplineCurve) for c in curves):
            raise BoundaryError("from_curves needs a non-empty list of BSplineCurve objects")
        try:
            chained, notes = chain_loop(curves)
        except FormatError as exc:
            raise BoundaryError(str(exc)) from None
        from .geometry.curves import sample_parameters

        pieces_t = [sample_parameters(c, samples_per_curve) for c in chained]
        raw = np.vstack([c.evaluate(t)[:, :2] for c, t in zip(chained, pieces_t)])
        curve_of = np.concatenate([np.full(len(t), i) for i, t in enumerate(pieces_t)])
        param_of = np.concatenate(pieces_t)
        joints = np.concatenate([[0], np.cumsum([len(t) for t in pieces_t])[:-1]])
        notes = list(notes)

        pts, src, reversed_, more, to_stored = _prepare(raw)
        notes += more
        n_raw = raw.shape[0]
        raw_turn = _curve_turning(chained, curve_of, param_of, raw)
        exact = -raw_turn[src] if reversed_ else raw_turn[src]
        m = len(chained)
        automatic = True
        if isinstance(corners, str):
            mode = corners
            if mode not in ("joints", "auto"):
                raise BoundaryError(f"corners={corners!r}: use 'joints', 'auto', None or four indices")
        elif corners is None:
            mode = "joints" if m == 4 else ("auto" if m == 1 else "among_joints")
        else:
            mode = "given"
        if mode == "joints":
            if m != 4:
                raise BoundaryError(f"corners='joints' needs exactly four curves, the loop has {m}")
            corner_idx = _order_corners(to_stored[joints], len(pts), reversed_)
            automatic = False
            notes.append("corners at the four curve joints")
        elif mode == "given":
            user = _check_user_corners(corners, n_raw)
            corner_idx = _order_corners(to_stored[user], len(pts), reversed_)
            automatic = False
        elif mode == "among_joints" and m > 4:
            corner_idx = choose_corners(pts, candidates=np.unique(to_stored[joints]), exact=exact)
            notes.append(f"corners chosen automatically among the {m} curve joints")
        elif mode == "among_joints":
            corner_idx = choose_corners(pts, required=np.unique(to_stored[joints]), exact=exact)
            notes.append(f"corners: the {m} curve joints plus automatic ones")
        else:
            corner_idx = choose_corners(pts, exact=exact)
            notes.append("corners chosen automatically")

        # Exact side curves: orient the chain CCW, then cut/join it at the corners.
        ab = np.array([c.domain for c in chained])
        if reversed_:
            oriented = [c.reversed() for c in chained[::-1]]
            curve_st = (m - 1) - curve_of[src]
            param_st = ab[curve_of[src], 0] + ab[curve_of[src], 1] - param_of[src]
            # a curve's end point is the next curve's start: keep every parameter in [lo, hi)
            at_end = param_st >= ab[::-1][curve_st, 1]
            curve_st = np.where(at_end, (curve_st + 1) % m, curve_st)
            param_st = np.where(at_end, ab[::-1][curve_st, 0], param_st)
        else:
            oriented = chained
            curve_st = curve_of[src]
            param_st = param_of[src]
        shift = int(corner_idx[0])
        side_curves, side_t = _side_curves(
            oriented, np.roll(curve_st, -shift), np.roll(param_st, -shift),
            (np.asarray(corner_idx) - shift) % len(pts),
        )
        if side_curves is None:
            notes.append("exact side curves unavailable (" + side_t + "); using chord-length parameters")
            if parameterization == "curve":
                parameterization = "chord"
            side_t = None
        else:
            side_t = np.roll(side_t, shift)
        return _assemble(pts, corner_idx, src, automatic, parameterization, force, side_curves,
                         side_t if parameterization == "curve" else None, notes)

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike,
        corners: Sequence[int] | str | None = None,
        parameterization: str | None = None,
        force: bool = False,
        samples_per_curve: int = 256,
    ) -> "Boundary":
        """A boundary from a file: ``.csv``/``.txt`` (one ``x,y`` or ``x y`` point a line, ``#`` comments) or
        ``.xml`` (G+Smo, via :func:`~thbcad.io.gismo_curves.read_curves`; a domain with holes is refused).
        """
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext in (".csv", ".txt"):
            pts = read_points(path)
            return cls.from_points(pts, corners=corners, parameterization=parameterization or "chord", force=force)
        if ext == ".xml":
            from .io.gismo_curves import read_curves

            cs = read_curves(path)
            if cs.num_loops > 1:
                raise BoundaryError(
                    f"{os.path.basename(path)}: the domain has {cs.num_loops - 1} hole(s) ({cs.num_loops} curve "
                    "loops); a single-patch parameterization needs a domain without holes: split it into "
                    "patches or give the outer loop alone"
                )
            return cls.from_curves(cs.curves, samples_per_curve=samples_per_curve, corners=corners,
                                   parameterization=parameterization or "curve", force=force)
        raise FormatError(f"{path}: unknown boundary file type {ext!r}; use .csv, .txt or .xml")

    # ------------------------------------------------------------------------------------------ transforms
    def transformed(self, matrix: np.ndarray, offset: Sequence[float] | None = None) -> "Boundary":
        """The image under x -> M x + offset with the same corners; parameters are recomputed (they are
        invariant under similarity transforms). A reflection (det M < 0) is reversed back to CCW, keeping
        corner 0 at (0,0) (the parameters are then transposed)."""
        m = np.asarray(matrix, dtype=float).reshape(2, 2)
        det = float(np.linalg.det(m))
        if not np.isfinite(det) or abs(det) <= 1e-300:
            raise BoundaryError("transformed(): the matrix is singular")
        off = np.zeros(2) if offset is None else np.asarray(offset, dtype=float)
        pts = self.points @ m.T + off
        curves = None if self.curves is None else [c.transformed(m, off) for c in self.curves]
        corners = self.corners.copy()
        src = self.source_indices.copy()
        side_t = side_parameter(self.parameters, self.side_ids) if self.parameterization == "curve" else None
        if det < 0:
            n = len(pts)
            pts = pts[::-1]
            src = src[::-1]
            rev = (n - 1) - corners
            corners = np.array([rev[0], rev[3], rev[2], rev[1]])
            if curves is not None:
                curves = [c.reversed() for c in curves[::-1]]
            if side_t is not None:
                side_t = 1.0 - side_t[::-1]
        return _assemble(pts, corners, src, self.corners_automatic, self.parameterization, True, curves,
                         side_t, list(self.notes), check_reflex=False)

    @staticmethod
    def choose_corners(points: np.ndarray, **kwargs) -> np.ndarray:
        """Automatic corners of a CCW ring; see the module function :func:`choose_corners`."""
        return choose_corners(points, **kwargs)


# ============================================================================================== helpers
def read_points(path: str | os.PathLike) -> np.ndarray:
    """Points of a ``.csv``/``.txt`` file: ``x,y`` or ``x y`` a line; ``#`` starts a comment."""
    rows = []
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.readlines()
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    for lineno, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].replace(",", " ").replace(";", " ").split()
        if not text:
            continue
        if len(text) != 2:
            raise FormatError(f"{path}, line {lineno}: expected two coordinates 'x,y' or 'x y', got {len(text)} fields")
        try:
            rows.append([float(text[0]), float(text[1])])
        except ValueError:
            raise FormatError(f"{path}, line {lineno}: non-numeric coordinate in {line.strip()!r}") from None
    if not rows:
        raise BoundaryError(f"{path}: no points in the file")
    return np.array(rows)


def _prepare(points) -> tuple[np.ndarray, np.ndarray, bool, list[str], np.ndarray]:
    """Validate a ring and bring it to CCW without repeats.

    Returns (stored points (n, 2) CCW, source index of each stored point, whether the input was reversed,
    notes, stored index of every raw point (a dropped repeat maps to the point it repeats)).
    """
    try:
        raw = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise BoundaryError("the points are not numbers: give an (n, 2) array of x, y coordinates") from None
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise BoundaryError(f"points of shape {raw.shape}: give an (n, 2) array of x, y coordinates")
    bad = ~np.all(np.isfinite(raw), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise BoundaryError(
            f"{int(bad.sum())} point(s) have NaN or infinite coordinates (first at index {i}: {raw[i].tolist()}); "
            "remove or fix them"
        )
    notes: list[str] = []
    n0 = raw.shape[0]
    if n0 == 0:
        raise BoundaryError("no points: a boundary needs at least four distinct points")
    diag = box_diagonal(raw)
    tol = REPEAT_TOLERANCE * diag
    step = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    keep = np.concatenate([[True], step > tol])
    idx = np.flatnonzero(keep)
    run = np.cumsum(keep) - 1  # raw index -> position in idx
    # repeated closing point(s)
    while idx.size > 1 and np.linalg.norm(raw[idx[-1]] - raw[idx[0]]) <= tol:
        idx = idx[:-1]
    run = np.where(run >= idx.size, 0, run)
    if idx.size < n0:
        notes.append(f"dropped {n0 - idx.size} repeated point(s)")
    pts = raw[idx]
    if np.unique(pts, axis=0).shape[0] < 4 or pts.shape[0] < 4:
        raise BoundaryError(
            f"fewer than four distinct points ({np.unique(pts, axis=0).shape[0]} distinct of {n0}); a boundary "
            "with four corners needs at least four"
        )
    centred = pts - pts.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] <= 1e-13 * diag * np.sqrt(len(pts)):
        raise BoundaryError("the boundary has zero area: all points lie on one line")
    _check_simple(pts)
    area = signed_area(pts)
    if abs(area) <= 1e-14 * diag * diag:
        raise BoundaryError("the boundary has zero area (a back-and-forth path)")
    reversed_ = area < 0
    if reversed_:
        pts = pts[::-1]
        idx = idx[::-1]
        run = (idx.size - 1) - run
        notes.append("clockwise input reversed to counter-clockwise")
    return pts, idx, reversed_, notes, run


def _check_simple(pts: np.ndarray) -> None:
    """Raise BoundaryError with the location if the ring crosses or touches itself (shapely, O(n log n))."""
    import shapely

    ring = shapely.LinearRing(pts)
    if shapely.is_simple(ring):
        return
    reason = shapely.is_valid_reason(shapely.Polygon(pts))
    where = ""
    if "[" in reason:
        where = " at (" + reason[reason.index("[") + 1 : reason.rindex("]")].replace(" ", ", ") + ")"
    raise BoundaryError(
        f"the boundary is self-intersecting{where} ({reason}); a domain boundary must be a simple closed curve"
    )


def _check_user_corners(corners, n_raw: int) -> np.ndarray:
    try:
        c = np.asarray(corners)
        if c.dtype.kind == "f" and np.all(np.isfinite(c)) and np.all(c == np.round(c)):
            c = c.astype(int)
    except Exception:
        c = None
    if c is None or c.shape != (4,) or c.dtype.kind not in "iu":
        raise BoundaryError(f"corners must be four integer indices, got {corners!r}")
    c = c.astype(int)
    if np.any(c < 0) or np.any(c >= n_raw):
        bad = c[(c < 0) | (c >= n_raw)].tolist()
        raise BoundaryError(f"corner indices {bad} out of range: there are {n_raw} points (indices 0..{n_raw - 1})")
    if np.unique(c).size < 4:
        raise BoundaryError(f"corner indices {c.tolist()} are repeated: give four different points")
    return c


def _order_corners(stored: np.ndarray, n: int, reversed_: bool) -> np.ndarray:
    """Check cyclic order of corners (in the caller's direction) and return them CCW, corner 0 first."""
    stored = np.asarray(stored, dtype=int)
    if np.unique(stored).size < 4:
        raise BoundaryError(
            f"corner indices fall on repeated points (stored indices {stored.tolist()}): give four different points"
        )
    # caller's traversal direction: for reversed input the stored order is the reverse of the caller's.
    caller = (n - 1 - stored) if reversed_ else stored
    rel = (caller - caller[0]) % n
    if not np.all(np.diff(rel) > 0):
        raise BoundaryError(
            f"corner indices out of order: they must follow the boundary in cyclic order "
            f"(going to (0,0), (1,0), (1,1), (0,1)); got positions {caller.tolist()}"
        )
    if reversed_:
        stored = stored[[0, 3, 2, 1]]
    return stored


def _scale(n: int) -> int:
    """Points per turning-angle chord: about 1/256 of the ring (so that the turning of a smooth curve does
    not depend on how densely it is sampled), one for small polygons."""
    return int(max(1, min(n // 40, round(n / 256))))


def choose_corners(
    points: np.ndarray,
    candidates: np.ndarray | None = None,
    required: np.ndarray | None = None,
    max_candidates: int = 16,
    exact: np.ndarray | None = None,
) -> np.ndarray:
    """Four corner indices of a CCW ring: sharp convex turns first, balanced sides for smooth boundaries.

    Every choice of four points is scored by  sum of turning angles (radians, on a scale of a few points)
    - BALANCE_WEIGHT * sum_k (L_k / L - 1/4)^2  (L_k side arc lengths, L the perimeter). Candidates are the
    strongest local maxima of the turning among convex points plus, for balance, the most convex point near
    each sixteenth of the perimeter; reflex points are used only when fewer than four convex ones exist.
    ``candidates`` restricts the choice (e.g. curve joints); ``required`` points are always corners; ``exact``
    gives the exact turning angle at every point (from curve tangents) for the convexity test, instead of the
    polygon's. Only the choices with the fewest crowded sides, then crossings, of the sharp turns
    (|turning| >= KINK_ANGLE_DEG) compete (:func:`kink_penalties`).
    The result starts at the corner that starts the longest side (so it is invariant under similarity
    transforms and under reversing the input).
    """
    p = np.asarray(points, dtype=float)
    n = p.shape[0]
    k = _scale(n)
    # Every comparison uses values rounded to 1e-9 (radians, fractions of the perimeter), so that ties (regular
    # polygons) are broken by index and round-off of a rotated or scaled copy cannot change the choice.
    turn = np.round(turning_angles(p, k), 9)
    exact = turning_angles(p, 1) if exact is None else np.asarray(exact, dtype=float)
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s = s[:-1] / s[-1]  # arc-length position as a fraction of the perimeter
    required = np.array([], dtype=int) if required is None else np.unique(np.asarray(required, dtype=int))
    if required.size > 4:
        raise BoundaryError(f"{required.size} required corners; at most four")
    convex = exact >= -np.radians(REFLEX_TOLERANCE_DEG)
    if candidates is not None:
        cand = np.unique(np.asarray(candidates, dtype=int))
        pool = cand[convex[cand]] if np.count_nonzero(convex[cand]) >= 4 else cand
        if pool.size > 2 * max_candidates:
            pool = pool[np.argsort(-turn[pool], kind="stable")[: 2 * max_candidates]]
    else:
        allowed = convex if np.count_nonzero(convex) >= 4 else np.ones(n, dtype=bool)
        # local maxima of the turning on the scale's window
        from scipy.ndimage import maximum_filter1d

        peak = allowed & (turn >= maximum_filter1d(turn, 2 * k + 1, mode="wrap")) & (turn > 0)
        peaks = np.flatnonzero(peak)
        peaks = peaks[np.argsort(-turn[peaks], kind="stable")[:max_candidates]]
        # balance candidates: the most convex allowed point near each sixteenth of the perimeter
        anchor = s[peaks[0]] if peaks.size else 0.0
        targets = (anchor + np.arange(16) / 16) % 1.0
        dist = np.round(np.abs(((s[None, :] - targets[:, None]) + 0.5) % 1.0 - 0.5), 9)
        score = np.where((dist <= 1 / 32 - 1e-9) & allowed[None, :], turn[None, :], -np.inf)
        best = np.argmax(score, axis=1)
        has = np.isfinite(score[np.arange(16), best])
        near = np.argmin(np.where(allowed[None, :], dist, np.inf), axis=1)
        balance = np.where(has, best, near)
        pool = np.unique(np.concatenate([peaks, balance]))
    pool = np.unique(np.concatenate([pool, required]))
    if pool.size < 4:
        extra = np.setdiff1d(np.arange(n), pool)
        pool = np.unique(np.concatenate([pool, extra[np.argsort(-turn[extra], kind="stable")][: 4 - pool.size]]))
    combos = np.array(list(itertools.combinations(pool.tolist(), 4)), dtype=int)
    if required.size:
        combos = combos[np.all(np.any(combos[:, :, None] == required[None, None, :], axis=1), axis=1)]
    # combos are sorted increasingly (pool sorted) -> cyclic CCW order
    frac = np.diff(np.concatenate([s[combos], s[combos[:, :1]] + 1.0], axis=1), axis=1)
    imbalance = np.sum((frac - 0.25) ** 2, axis=1)
    total = np.round(turn[combos].sum(axis=1) - BALANCE_WEIGHT * imbalance, 9)
    # the choices with the fewest crowded sides, then crossings (see kink_penalties) compete on the score
    kinks = np.flatnonzero(is_kink(exact))
    penalty = kink_penalties(combos, kinks, exact[kinks] < 0) @ np.array([1 << 20, 1])  # lexicographic
    total[penalty > penalty.min()] = -np.inf
    best = combos[int(np.argmax(total))]
    # start at the corner that starts the longest side (ties -> lowest index)
    lengths = np.round(np.diff(np.concatenate([s[best], [s[best[0]] + 1.0]])), 9)
    first = int(np.argmax(lengths))
    return np.roll(best, -first)


def kink_penalties(corners: np.ndarray, kinks: np.ndarray, reflex: np.ndarray, max_kinks: int = 16) -> np.ndarray:
    """(crowded sides, crossings) of every choice of four corners (rows of ``corners``, increasing indices).

    ``kinks`` are the indices of sharp turns (convex or reflex, ``reflex`` says which), each of which the linear
    method follows with a C0 knot line when it is not a corner (:meth:`Boundary.kinks`). A side is crowded when it
    holds two or more of them, one reflex: the strip between their lines then has a reflex corner, where no
    regular map exists. A crossing is a reflex kink on a side of one direction (sides 0 and 2 give u lines, 1
    and 3 v lines) with a kink on a side of the other: their lines cross inside the square, which folded the
    linear map on L-shaped faces where parallel lines did not. Points before the first corner belong to the last
    side. All zeros with fewer than 2 kinks, and with more than ``max_kinks``: a jagged boundary, where the
    linear method leaves a direction with more than its MAX_KINK_LINES lines without any.
    """
    corners = np.atleast_2d(corners)
    out = np.zeros((corners.shape[0], 2), dtype=np.int64)
    if not 2 <= len(kinks) <= max_kinks:
        return out
    kinks = np.asarray(kinks)
    inner = ~np.any(corners[:, :, None] == kinks[None, None, :], axis=1)  # (choices, kinks): not a corner
    side = (np.sum(corners[:, :, None] <= kinks[None, None, :], axis=1) - 1) % 4
    onehot = (side[:, :, None] == np.arange(4)) & inner[:, :, None]  # (choices, kinks, sides)
    counts = onehot.sum(axis=1)
    has_reflex = (onehot & reflex[None, :, None]).any(axis=1)
    out[:, 0] = np.sum((counts >= 2) & has_reflex, axis=1)
    u_side = (side % 2 == 0) & inner
    v_side = (side % 2 == 1) & inner
    out[:, 1] = (np.sum(u_side & reflex, axis=1) * v_side.sum(axis=1)
                 + np.sum(v_side & reflex, axis=1) * np.sum(u_side & ~reflex, axis=1))
    return out


def _side_parameters(pts: np.ndarray, corners: np.ndarray, kind: str) -> np.ndarray:
    """t in [0, 1] of every point along its side (corner k has t = 0 on side k), from chord lengths (or their
    square roots for the centripetal parameterization), normalised per side."""
    n = len(pts)
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)  # seg[i]: from i to i+1
    if kind == "centripetal":
        seg = np.sqrt(seg)
    t = np.zeros(n)
    bounds = list(corners) + [n]
    for k in range(4):
        a, b = bounds[k], bounds[k + 1]
        c = np.concatenate([[0.0], np.cumsum(seg[a:b])])  # length b - a + 1, last = to the next corner
        t[a:b] = c[:-1] / c[-1]
    return t


def _assemble(
    pts: np.ndarray,
    corners: np.ndarray,
    src: np.ndarray,
    automatic: bool,
    parameterization: str,
    force: bool,
    curves,
    side_t: np.ndarray | None,
    notes: list[str],
    check_reflex: bool = True,
) -> Boundary:
    """Rotate so that corner 0 is point 0, compute parameters and angles, check convexity of the corners."""
    corners = np.asarray(corners, dtype=int)
    shift = int(corners[0])
    pts = np.roll(pts, -shift, axis=0)
    src = np.roll(src, -shift)
    if side_t is not None:
        side_t = np.roll(np.asarray(side_t, dtype=float), -shift)
    n = len(pts)
    corners = (corners - shift) % n
    side = np.zeros(n, dtype=int)
    for k in range(1, 4):
        side[corners[k] :] = k
    if side_t is None:
        if parameterization == "curve":
            raise BoundaryError("parameterization 'curve' needs exact curves; use 'chord' or 'centripetal'")
        side_t = _side_parameters(pts, corners, parameterization)
    params = side_points(side, np.asarray(side_t, dtype=float))
    params[corners] = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    if curves is not None:
        t_in = np.array([curves[k - 1].evaluate([curves[k - 1].domain[1]], nu=1)[0] for k in range(4)])
        t_out = np.array([curves[k].evaluate([curves[k].domain[0]], nu=1)[0] for k in range(4)])
        angles = 180.0 - np.degrees(angle_between(t_in, t_out))
    else:
        angles = 180.0 - np.degrees(turning_angles(pts, 1)[corners])
    if check_reflex:
        reflex = np.flatnonzero(angles > 180.0 + REFLEX_TOLERANCE_DEG)
        if reflex.size:
            which = ", ".join(
                f"corner {int(k)} (point {int(src[corners[k]])}, going to {['(0,0)', '(1,0)', '(1,1)', '(0,1)'][k]}) "
                f"has an interior angle of {angles[k]:.2f} degrees"
                for k in reflex
            )
            msg = (
                f"reflex corner: {which}; a regular parameterization needs convex corners (angle <= 180): "
                "choose other corners"
            )
            if not force:
                raise BoundaryError(msg + " or pass force=True")
            warnings.warn(msg, stacklevel=3)
            notes = [*notes, "reflex corner accepted (force)"]
    return Boundary(
        points=pts,
        corners=corners,
        parameters=params,
        corner_angles=angles,
        corners_automatic=bool(automatic),
        diagonal=box_diagonal(pts),
        source_indices=src,
        parameterization=parameterization,
        curves=curves,
        notes=tuple(notes),
    )


def _side_curves(oriented, curve_of: np.ndarray, param_of: np.ndarray, corners: np.ndarray):
    """Cut and join the CCW chain of curves at the corners into four side curves on [0, 1].

    ``curve_of`` / ``param_of`` give the curve and its parameter of every stored point (rotated so that the
    first corner is point 0). Returns (four curves, side parameter of every point) or (None, reason).
    """
    from .geometry.curves import join_curves, piece_breaks

    m = len(oriented)
    n = len(curve_of)
    t_out = np.zeros(n)
    sides = []
    bounds = list(corners) + [n]
    try:
        for k in range(4):
            a, b = bounds[k], bounds[k + 1]
            ca, ta = int(curve_of[a]), float(param_of[a])
            cb, tb = (int(curve_of[b % n]), float(param_of[b % n]))
            # walk the chain from (ca, ta) to (cb, tb); every parameter lies in [lo, hi) of its curve
            if ca == cb and tb > ta:
                pieces = [(ca, ta, tb)]
            else:
                pieces = [(ca, ta, oriented[ca].domain[1])]
                c = (ca + 1) % m
                while c != cb:
                    pieces.append((c, *oriented[c].domain))
                    c = (c + 1) % m
                if tb > oriented[cb].domain[0]:
                    pieces.append((cb, oriented[cb].domain[0], tb))
            parts = [oriented[c].restricted(x, y) if (x, y) != oriented[c].domain else oriented[c]
                     for c, x, y in pieces]
            br = piece_breaks(parts)
            sides.append(join_curves(parts, br))
            # side parameter of the points of this side: map (curve, param) through the pieces' breaks
            idx = np.arange(a, b)
            ci, pi = curve_of[idx], param_of[idx]
            tt = np.full(idx.size, np.nan)
            for j, (c, x, y) in enumerate(pieces):
                sel = (ci == c) & (pi >= x) & (pi <= y) & np.isnan(tt)
                tt[sel] = br[j] + (br[j + 1] - br[j]) * (pi[sel] - x) / (y - x)
            if np.isnan(tt).any():
                return None, f"points of side {k} not on its curves"
            tt[0] = 0.0
            t_out[idx] = tt
    except (ValueError, np.linalg.LinAlgError) as exc:
        return None, str(exc)
    return sides, t_out
