"""Planar frames: the 2-D coordinates of a face's plane and the affine placement of 2-D geometry in 3-D.

A planar face lives in a plane of 3-D space; its boundary is parameterized in the plane's own orthonormal
coordinates (:class:`PlaneFrame`), and the result goes back to 3-D by the same frame. Control points of a
spline map exactly under an affine placement, which :func:`make_frame` checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import ThbcadError
from ..tolerances import ROUNDOFF_RTOL

__all__ = ["PlaneFrame", "make_frame"]


@dataclass(frozen=True)
class PlaneFrame:
    """Orthonormal frame of a plane: ``X = origin + x * x_axis + y * y_axis`` (``normal = x_axis x y_axis``)."""

    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    normal: np.ndarray

    def to_3d(self, xy: Any) -> np.ndarray:
        """3-D points of frame coordinates ``xy`` ((n, 2) -> (n, 3), or (2,) -> (3,))."""
        xy = np.asarray(xy, dtype=float)
        return self.origin + xy[..., :1] * self.x_axis + xy[..., 1:2] * self.y_axis

    def to_2d(self, xyz: Any) -> np.ndarray:
        """Frame coordinates of 3-D points (orthogonal projection onto the plane): (n, 3) -> (n, 2)."""
        d = np.asarray(xyz, dtype=float) - self.origin
        return np.stack([d @ self.x_axis, d @ self.y_axis], axis=-1)

    def offset(self, xyz: Any) -> np.ndarray:
        """Signed distance of 3-D points from the plane, along ``normal``."""
        return (np.asarray(xyz, dtype=float) - self.origin) @ self.normal

    def vectors_to_2d(self, vec: Any) -> np.ndarray:
        """Frame components of 3-D vectors (directions: no origin shift)."""
        v = np.asarray(vec, dtype=float)
        return np.stack([v @ self.x_axis, v @ self.y_axis], axis=-1)

    def flipped(self) -> "PlaneFrame":
        """The same plane seen from the other side (y and normal negated): mirrors 2-D coordinates in x."""
        return PlaneFrame(self.origin, self.x_axis, -self.y_axis, -self.normal)

    @property
    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix taking local (x, y, z, 1) to global coordinates."""
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = self.x_axis, self.y_axis, self.normal, self.origin
        return m


def make_frame(frame: Any = None) -> Callable[[np.ndarray], np.ndarray]:
    """An affine map (n, 2) -> (n, 3) from: None (z = 0), an object with ``to_3d`` (e.g.
    :class:`PlaneFrame`), a callable, or (origin, x_dir, y_dir). Non-affine maps are refused
    (mapping control points is exact only for affine maps)."""
    if frame is None:
        def f(xy):
            xy = np.asarray(xy, dtype=float)
            return np.column_stack([xy[:, 0], xy[:, 1], np.zeros(xy.shape[0])])
        return f
    if hasattr(frame, "to_3d"):
        fn = frame.to_3d
    elif callable(frame):
        fn = frame
    else:
        try:
            origin, xd, yd = (np.asarray(a, dtype=float).reshape(3) for a in frame)
        except (TypeError, ValueError) as exc:
            raise ThbcadError("frame must be None, a PlaneFrame, a callable xy -> xyz or (origin, x_dir, y_dir) "
                              "with 3-vectors") from exc

        def fn(xy):
            xy = np.asarray(xy, dtype=float)
            return origin + xy[:, :1] * xd + xy[:, 1:2] * yd

    def wrapped(xy):
        return np.asarray(fn(np.asarray(xy, dtype=float).reshape(-1, 2)), dtype=float).reshape(-1, 3)

    probe = np.random.default_rng(7).normal(size=(6, 2))
    base = wrapped(np.zeros((1, 2)))
    lin = wrapped(np.eye(2)) - base
    expect = base + probe @ lin
    got = wrapped(probe)
    if not np.allclose(got, expect, rtol=ROUNDOFF_RTOL, atol=ROUNDOFF_RTOL * max(1.0, float(np.abs(got).max()))):
        raise ThbcadError("frame.to_3d is not affine: exact export needs an affine placement (origin + x e1 + y e2)")
    return wrapped
