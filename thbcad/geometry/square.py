"""The parameter domain [0, 1]^2: its corners and its four sides, in the one orientation every module uses.

Corner k is ``CORNERS[k]``: (0,0), (1,0), (1,1), (0,1). Side k runs counter-clockwise from corner k to corner
k + 1, with side parameter t in [0, 1]:

====  ===========  ==========  ==========================
side  points       fixed       along (increasing t)
====  ===========  ==========  ==========================
0     (t, 0)       v = 0       u increases
1     (1, t)       u = 1       v increases
2     (1 - t, 1)   v = 1       u decreases
3     (0, 1 - t)   u = 0       v decreases
====  ===========  ==========  ==========================

:func:`side_points` and :func:`side_parameter` use that counter-clockwise parameter (a boundary's samples
follow it); :func:`edge_points` runs every side in the direction of increasing u or v (the direction of a
tensor-product patch's boundary curve).
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ["CORNERS", "SIDES", "side_points", "side_parameter", "side_of", "edge_points", "along_axis", "fixed_value", "grid",
           "interface_mismatch", "bilinear_weights", "bilinear_points"]

#: The corners (0,0), (1,0), (1,1), (0,1) of the unit square, in a Boundary's corner order.
CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
#: The side indices, counter-clockwise from the side v = 0.
SIDES = (0, 1, 2, 3)


def bilinear_weights(uv: np.ndarray) -> np.ndarray:
    """(n, 4) weights (1-u)(1-v), u(1-v), uv, (1-u)v of the corners :data:`CORNERS` in the bilinear map at the
    points ``uv`` (n, 2)."""
    uv = np.asarray(uv, dtype=float)
    u, v = uv[:, 0], uv[:, 1]
    return np.column_stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v])


def bilinear_points(corners: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The bilinear map of the square onto the quadrilateral of ``corners`` (4, d) (corner k the image of
    :data:`CORNERS` [k]) at the points ``uv`` (n, 2): x = (1-u)(1-v) c0 + u(1-v) c1 + uv c2 + (1-u)v c3; for a
    stack of quadrilaterals ``corners`` (b, 4, d), (b, n, d).

    >>> bilinear_points(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]), np.array([[0.5, 0.5]])).tolist()
    [[1.0, 0.5]]
    """
    return bilinear_weights(uv) @ np.asarray(corners, dtype=float)


def along_axis(side: int) -> int:
    """The coordinate that varies along side ``side``: 0 (u) for sides 0 and 2, 1 (v) for sides 1 and 3."""
    return 0 if side in (0, 2) else 1


def fixed_value(side: int) -> float:
    """The value of the coordinate that is constant on side ``side``: 0 for sides 0 and 3, 1 for sides 1, 2."""
    return 0.0 if side in (0, 3) else 1.0


def side_points(side: int | np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points (n, 2) of side ``side`` (an int, or one side per parameter) at counter-clockwise parameters t.

    >>> side_points(2, np.array([0.0, 0.25])).tolist()
    [[1.0, 1.0], [0.75, 1.0]]
    """
    t = np.asarray(t, dtype=float)
    side = np.broadcast_to(np.asarray(side), t.shape)
    zero, one = np.zeros_like(t), np.ones_like(t)
    u = np.choose(side, [t, one, 1.0 - t, zero])
    v = np.choose(side, [zero, t, one, 1.0 - t])
    return np.column_stack([u, v])


def side_parameter(uv: np.ndarray, side: int | np.ndarray) -> np.ndarray:
    """The counter-clockwise parameter t of points ``uv`` (n, 2) on side(s) ``side``: the inverse of
    :func:`side_points`."""
    uv = np.asarray(uv, dtype=float)
    side = np.broadcast_to(np.asarray(side), uv.shape[:1])
    return np.choose(side, [uv[:, 0], uv[:, 1], 1.0 - uv[:, 0], 1.0 - uv[:, 1]])


def side_of(uv: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """The side (0-3) of every point ``uv`` (n, 2) of the square's boundary (within ``eps``); a corner belongs to
    the side that starts at it.

    >>> side_of(np.array([[0.5, 0.0], [1.0, 0.0], [0.0, 0.5]])).tolist()
    [0, 1, 3]
    """
    uv = np.asarray(uv, dtype=float)
    side = np.where(uv[:, 1] <= eps, 0, np.where(uv[:, 0] >= 1 - eps, 1, np.where(uv[:, 1] >= 1 - eps, 2, 3)))
    return np.where((side == 0) & (uv[:, 0] >= 1 - eps), 1, side)


def edge_points(side: int, s: np.ndarray) -> np.ndarray:
    """Points (n, 2) of side ``side`` at the coordinate s of increasing u (sides 0, 2) or v (sides 1, 3).

    >>> edge_points(2, np.array([0.25])).tolist()
    [[0.25, 1.0]]
    """
    s = np.asarray(s, dtype=float).ravel()
    fixed = np.full(s.size, fixed_value(side))
    return np.column_stack([s, fixed]) if along_axis(side) == 0 else np.column_stack([fixed, s])


def grid(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Tensor grid points (len(u) * len(v), 2) of the coordinates u and v, u index slowest.

    >>> grid(np.array([0.0, 1.0]), np.array([0.5])).tolist()
    [[0.0, 0.5], [1.0, 0.5]]
    """
    uu, vv = np.meshgrid(np.asarray(u, dtype=float), np.asarray(v, dtype=float), indexing="ij")
    return np.column_stack([uu.ravel(), vv.ravel()])


def interface_mismatch(functions: Sequence[Any], interfaces: Iterable[tuple[int, int, int, int]],
                       samples: int = 33) -> float:
    """Largest difference between the two sides' values on every interface ``(a, side_a, b, side_b)`` (side
    side_a of function a is side side_b of function b, run the other way): max over ``samples`` side parameters
    t of |f_a(side_a, t) - f_b(side_b, 1 - t)| (Euclidean norm for vector values). Zero up to round-off
    where the functions are C0 across the interfaces. ``functions``: anything with ``evaluate(uv)``; splines
    with one ``space`` object in common (the bilinear patches of a split face) share one basis evaluation."""
    interfaces = np.asarray(list(interfaces), dtype=np.int64).reshape(-1, 4)
    if interfaces.shape[0] == 0:
        return 0.0
    t = np.linspace(0.0, 1.0, samples)
    uv = np.vstack([side_points(k, t) for k in SIDES])  # every side of the square, at the same parameters
    used = np.unique(interfaces[:, [0, 2]])
    groups: dict[int, list[int]] = {}  # a space object's id -> the functions on it (in used order)
    values: list[Any] = [None] * used.size
    for k, f in enumerate(used.tolist()):
        function = functions[f]
        if getattr(function, "space", None) is None or getattr(function, "coefficients", None) is None:
            values[k] = np.asarray(function.evaluate(uv), dtype=float).reshape(uv.shape[0], -1)
        else:
            groups.setdefault(id(function.space), []).append(k)
    for members in groups.values():
        space = functions[int(used[members[0]])].space
        basis = space.evaluate(uv)
        basis = basis.toarray() if hasattr(basis, "toarray") else np.asarray(basis)
        stacked = np.stack([np.asarray(functions[int(used[k])].coefficients, dtype=float).reshape(
            basis.shape[1], -1) for k in members])
        for k, v in zip(members, basis @ stacked):  # (functions, points, d) at once
            values[k] = v
    values = np.stack(values)
    position = np.searchsorted(used, interfaces[:, [0, 2]])
    steps = np.arange(samples)
    on_a = values[position[:, :1], interfaces[:, 1:2] * samples + steps]
    on_b = values[position[:, 1:], interfaces[:, 3:4] * samples + samples - 1 - steps]
    return float(np.linalg.norm(on_a - on_b, axis=-1).max())
