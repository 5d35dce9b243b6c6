"""The boundary of a planar domain with four corners and parameters on the boundary of [0,1]^2.

This is the input b: d[0,1]^2 -> dOmega of the paper (Falini, Speh, Juttler 2015, section 1.3): a closed
counter-clockwise planar curve, given by points (with chord-length or centripetal parameters estimated per side,
section 3.2) or by B-spline curves (which can then be kept exactly, the paper's Remark 1), whose four corners go
to (0,0), (1,0), (1,1), (0,1). A regular map cannot have a reflex angle at a parameter corner (section 1.3,
after Gravesen et al. 2014), so corners are checked for convexity, and chosen among convex points when chosen
automatically.

The point on side k at side parameter t in [0, 1] gets the parameter ``thbcad.geometry.square.side_points(k, t)``:
(t, 0), (1, t), (1 - t, 1), (0, 1 - t).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from ..errors import BoundaryError, FormatError, ReflexCornerError
from ..geometry.polygon import (angle_between, box_diagonal, pieces_for_max_length, segment_distance,
                                subdivide_segments, turning_angles)
from ..geometry.square import side_parameter, side_points
from ..io.points import read_points
from .checks import REPEAT_TOLERANCE, prepare_ring
from .corners import REFLEX_TOLERANCE_DEG, check_user_corners, choose_corners, order_corners
from .kinks import KINK_ANGLE_DEG, Kink, curve_turning, is_kink

__all__ = ["Boundary", "samples_deviation"]


_PARAMETERIZATIONS = ("chord", "centripetal", "curve")


#: :func:`samples_deviation` adds this share to the largest distance it probes.
SAMPLES_MARGIN = 1.25


def samples_deviation(points: np.ndarray, corners: Sequence[int]) -> float:
    """An estimate of how far a smooth curve through the samples ``points`` (a closed CCW ring, with four
    ``corners`` where the curve may turn) strays from their polyline: the largest distance, at the
    :data:`~thbcad.geometry.curves.CHORD_PROBES` of every segment, of each side's piecewise cubic Hermite
    interpolant (scipy's ``PchipInterpolator`` of each coordinate against the chord length: it follows a smooth
    curve between its samples to third order and does not overshoot beside a kink) from the chord, times
    :data:`SAMPLES_MARGIN`. For 200 samples of a circle it gives 1.43 times the true sagitta h^2 / (8 R) (1.14
    before the margin). An estimate, not a bound: the curve between the samples is not known."""
    from scipy.interpolate import PchipInterpolator

    from ..geometry.curves import CHORD_PROBES

    pts = np.asarray(points, dtype=float)
    n, worst = pts.shape[0], 0.0
    ends = [*[int(c) for c in corners], int(corners[0]) + n]
    for k in range(4):
        side = pts[np.arange(ends[k], ends[k + 1] + 1) % n]
        if side.shape[0] < 3:
            continue
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(side, axis=0).T))])
        probes = s[:-1, None] + np.diff(s)[:, None] * CHORD_PROBES[None, :]
        curve = PchipInterpolator(s, side, axis=0)(probes.ravel()).reshape(*probes.shape, 2)
        worst = max(worst, float(segment_distance(curve, side[:-1, None, :], side[1:, None, :])[0].max()))
    return SAMPLES_MARGIN * worst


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
        sampled_curves: the points are samples of curves (exact side curves, a CAD face's edges), not the
            boundary itself (a polyline): a split of the face then treats them so
            (:attr:`thbcad.layout.Region.polyline`).
        sampling_deviation: for samples of curves, how far the polyline of the samples may stray from the
            curves (a CAD sampler's absolute chord tolerance); 0 where it is not known. A split of the face
            allows its patches that much more geometric error against the samples' polyline
            (:attr:`thbcad.layout.Region.sampling_deviation`).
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
    sampled_curves: bool = False
    sampling_deviation: float = 0.0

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

    @property
    def is_polyline(self) -> bool:
        """The points are the boundary itself (a polyline), not samples of curves (:attr:`curves`,
        :attr:`sampled_curves`): its tolerance is then judged by the geometric error against the polyline
        (:func:`thbcad.quality.tolerance_error`)."""
        return self.curves is None and not self.sampled_curves

    def densified(self, max_gap: float) -> "Boundary":
        """The same boundary sampled along its length: every stored point, and on every segment longer than
        ``max_gap`` (absolute units) equally spaced points at most ``max_gap`` apart (the corners, angles and
        notes kept; an added point's ``source_indices`` entry is its segment's start).

        A polyline is a curve: a method that fits or checks the boundary only at the vertices leaves long
        straight stretches between them free. The parameters of the added points are interpolated linearly
        between the segment's end parameters, on the segment's side of the square (the chord-length
        parameterization is linear along a segment). Boundaries of exact curves are sampled densely already and
        come back unchanged.
        """
        if self.curves is not None:
            return self
        if not (np.isfinite(max_gap) and max_gap > 0):
            raise BoundaryError(f"max_gap must be a positive length, got {max_gap!r}")
        pieces = pieces_for_max_length(self.points, max_gap)
        if np.all(pieces == 1):
            return self
        points, start = subdivide_segments(self.points, pieces)
        seg = np.repeat(np.arange(len(self)), pieces)
        frac = (np.arange(seg.size) - start[seg]) / pieces[seg]
        side = self.side_ids[seg]
        t0 = side_parameter(self.parameters[seg], side)
        t1 = np.where(np.roll(self.side_ids, -1)[seg] == side, side_parameter(np.roll(self.parameters, -1, axis=0)[seg],
                                                                              side), 1.0)
        return replace(self, points=points, parameters=side_points(side, t0 + frac * (t1 - t0)),
                       corners=start[self.corners], source_indices=self.source_indices[seg])

    def dense_samples(self, max_gap: float) -> tuple[np.ndarray, np.ndarray]:
        """(parameters, points) of :meth:`densified`."""
        dense = self.densified(max_gap)
        return dense.parameters, dense.points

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
        samples_of_curves: bool = False,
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
            samples_of_curves: the points are samples of smooth curves (a scanned or digitised contour), not
                the polyline through them (the default: a polyline is a curve, and a map meets the tolerance
                when its geometric error against the polyline does, :func:`thbcad.quality.tolerance_error`).
                Samples of curves are judged by the fit residual at them, or by how far the map certainly
                strays from their polyline beyond the curves' own estimated deviation from it
                (:attr:`sampled_curves`, :attr:`sampling_deviation` from :func:`samples_deviation`) where
                that is larger.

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
        pts, src, reversed_, notes, to_stored = prepare_ring(points)
        n_raw = to_stored.size
        if corners is not None:
            user = check_user_corners(corners, n_raw)
            stored = to_stored[user]
            corner_idx = order_corners(stored, len(pts), reversed_)
            automatic = False
        else:
            corner_idx = choose_corners(pts)
            automatic = True
            notes.append("corners chosen automatically")
        made = _assemble(pts, corner_idx, src, automatic, parameterization, force, None, None, notes)
        return made.as_samples_of_curves() if samples_of_curves else made

    def as_samples_of_curves(self) -> "Boundary":
        """This polyline's points taken as samples of smooth curves (:attr:`sampled_curves`), with their
        estimated deviation from the curves (:func:`samples_deviation`) as :attr:`sampling_deviation`; a
        boundary of curves or of samples of curves as it is."""
        if not self.is_polyline:
            return self
        return replace(self, sampled_curves=True, sampling_deviation=samples_deviation(self.points, self.corners))

    @classmethod
    def of_patch_ring(cls, points: np.ndarray, corners: Sequence[int]) -> "Boundary":
        """``from_points(points, corners)`` for a ring that is simple by construction (:meth:`of_patch_rings`)."""
        return cls.of_patch_rings([(points, corners)])[0]

    @classmethod
    def of_patch_rings(cls, rings: Sequence[tuple[np.ndarray, Sequence[int]]]) -> list["Boundary"]:
        """``from_points(points, corners)`` of every (points, corners) of ``rings`` that is simple by
        construction: a patch of a :class:`thbcad.layout.PatchLayout`, whose rings the layout checks (simple,
        positive area, convex corners) before it returns them. The simplicity test and the other validation of
        user input (:func:`~thbcad.boundary.checks.prepare_ring`) cost more than the rest for a ring of a few
        points and are skipped; where the cheap conditions of the shortcut fail (a repeated point, a clockwise
        ring, corners not in order from the first point, a reflex corner), the ring takes the full route of
        :meth:`from_points`. The chord-length parameters and corner angles of all rings are computed together
        (a split face has thousands), the same figures as :meth:`from_points` gives, bit for bit."""
        from .batch import (box_diagonals, corner_turns, ring_areas, ring_neighbours, segment_cumsum,
                            side_of_points, stack_rings)

        pts = [np.asarray(p, dtype=float).reshape(-1, 2) for p, _ in rings]
        corner_idx = [np.asarray(c, dtype=int) for _, c in rings]
        counts = np.array([p.shape[0] for p in pts])
        shaped = np.array([c.shape == (4,) and c[0] == 0 and bool(np.all(np.diff(c) > 0)) and c[-1] < n
                           for c, n in zip(corner_idx, counts)], dtype=bool) & (counts >= 4)
        out: list[Boundary | None] = [None] * len(rings)
        fast = np.flatnonzero(shaped)
        if fast.size:
            points, starts, owner = stack_rings([pts[i] for i in fast])
            n = counts[fast]
            corners = starts[:, None] + np.stack([corner_idx[i] for i in fast])
            previous, following = ring_neighbours(starts, points.shape[0])
            diagonal = box_diagonals(points, starts)
            step = points - points[previous]
            repeated = np.bincount(owner[np.hypot(step[:, 0], step[:, 1]) <= REPEAT_TOLERANCE * diagonal[owner]],
                                   minlength=fast.size) > 0
            area = ring_areas(points, starts, owner, following)
            # chord-length parameters per side (side k from corner k to corner k + 1), as _side_parameters
            groups = np.sort(corners.ravel())
            seg = np.sqrt(((points[following] - points) ** 2).sum(axis=1))
            total = segment_cumsum(seg, groups)
            side = side_of_points(starts, corners, points.shape[0])
            first = np.zeros(points.shape[0], dtype=bool)
            first[groups] = True
            last = np.append(groups[1:], points.shape[0]) - 1
            group_of = np.cumsum(first) - 1
            t = np.where(first, 0.0, np.roll(total, 1)) / total[last][group_of]
            params = side_points(side, t)
            params[corners.ravel()] = np.tile(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
                                              (fast.size, 1))
            angles = (180.0 - np.degrees(corner_turns(points, corners.ravel(), previous, following))).reshape(-1, 4)
            good = (area > 0.0) & ~repeated & np.all(angles <= 180.0 + REFLEX_TOLERANCE_DEG, axis=1)
            for j, i in enumerate(fast):
                if good[j]:
                    s, e = starts[j], starts[j] + n[j]
                    out[i] = Boundary(points=points[s:e], corners=corner_idx[i], parameters=params[s:e],
                                      corner_angles=angles[j], corners_automatic=False, diagonal=float(diagonal[j]),
                                      source_indices=np.arange(n[j]), parameterization="chord")
        return [b if b is not None else cls.from_points(p, corners=c) for b, p, c in zip(out, pts, corner_idx)]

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
        from ..geometry.curves import BSplineCurve, chain_loop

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
        from ..geometry.curves import sample_parameters

        pieces_t = [sample_parameters(c, samples_per_curve) for c in chained]
        raw = np.vstack([c.evaluate(t)[:, :2] for c, t in zip(chained, pieces_t)])
        curve_of = np.concatenate([np.full(len(t), i) for i, t in enumerate(pieces_t)])
        param_of = np.concatenate(pieces_t)
        joints = np.concatenate([[0], np.cumsum([len(t) for t in pieces_t])[:-1]])
        notes = list(notes)

        pts, src, reversed_, more, to_stored = prepare_ring(raw)
        notes += more
        n_raw = raw.shape[0]
        raw_turn = curve_turning(chained, curve_of, param_of, raw)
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
            corner_idx = order_corners(to_stored[joints], len(pts), reversed_)
            automatic = False
            notes.append("corners at the four curve joints")
        elif mode == "given":
            user = check_user_corners(corners, n_raw)
            corner_idx = order_corners(to_stored[user], len(pts), reversed_)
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
        from ..geometry.curves import chord_deviation

        boundary = _assemble(pts, corner_idx, src, automatic, parameterization, force, side_curves,
                             side_t if parameterization == "curve" else None, notes)
        return replace(boundary, sampling_deviation=chord_deviation(chained, samples_per_curve))

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike,
        corners: Sequence[int] | str | None = None,
        parameterization: str | None = None,
        force: bool = False,
        samples_per_curve: int = 256,
        samples_of_curves: bool = False,
    ) -> "Boundary":
        """A boundary from a file: ``.csv``/``.txt`` (one ``x,y`` or ``x y`` point a line, ``#`` comments; the
        polyline itself, or with ``samples_of_curves`` samples of curves: see :meth:`from_points`) or ``.xml``
        (G+Smo, via :func:`~thbcad.io.gismo_curves.read_curves`; a domain with holes is refused).
        """
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext in (".csv", ".txt"):
            pts = read_points(path)
            return cls.from_points(pts, corners=corners, parameterization=parameterization or "chord", force=force,
                                   samples_of_curves=samples_of_curves)
        if ext == ".xml":
            from ..io.gismo_curves import read_curves

            cs = read_curves(path)
            if cs.num_loops > 1:
                raise BoundaryError(
                    f"{os.path.basename(path)}: the domain has {cs.num_loops - 1} hole(s) ({cs.num_loops} curve "
                    "loops); a single-patch parameterization needs a domain without holes: split it into "
                    "patches or give the outer loop alone"
                )
            return cls.from_curves(cs.curves, samples_per_curve=samples_per_curve, corners=corners,
                                   parameterization=parameterization or "curve", force=force)
        raise FormatError(f"{path}: unknown boundary file type {ext!r}; use .csv or .txt (points), .xml (G+Smo "
                          "curves) or a CAD model .step, .stp, .brep, .brp")

    # ------------------------------------------------------------------------------------------ transforms
    def transformed(self, matrix: np.ndarray, offset: Sequence[float] | None = None) -> "Boundary":
        """The image under x -> M x + offset with the same corners; parameters are recomputed (they are
        invariant under similarity transforms), the sampling deviation scaled by M's largest singular value. A
        reflection (det M < 0) is reversed back to CCW, keeping corner 0 at (0,0) (the parameters are then
        transposed)."""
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
        image = _assemble(pts, corners, src, self.corners_automatic, self.parameterization, True, curves,
                          side_t, list(self.notes), check_reflex=False)
        # samples of curves stay samples; their chord deviation grows by at most M's largest stretch
        return replace(image, sampled_curves=self.sampled_curves,
                       sampling_deviation=self.sampling_deviation * float(np.linalg.norm(m, 2)))

    @staticmethod
    def choose_corners(points: np.ndarray, **kwargs) -> np.ndarray:
        """Automatic corners of a CCW ring; see the module function :func:`choose_corners`."""
        return choose_corners(points, **kwargs)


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
                raise ReflexCornerError(msg + " or accept it with --force (force=True in Python)")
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
        sampled_curves=curves is not None,
    )


def _side_curves(oriented, curve_of: np.ndarray, param_of: np.ndarray, corners: np.ndarray):
    """Cut and join the CCW chain of curves at the corners into four side curves on [0, 1].

    ``curve_of`` / ``param_of`` give the curve and its parameter of every stored point (rotated so that the
    first corner is point 0). Returns (four curves, side parameter of every point) or (None, reason).
    """
    from ..geometry.curves import join_curves, piece_breaks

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
