"""Isogeometric analysis on a multi-patch map with C0 coupling across the interfaces.

Each patch i has its THB map s_i; the discrete space on it is the tensor-product B-spline space of the map's
degree on the uniform grid of level L of the patch's level-0 grid (a refinement of every leaf cell of the map,
so :class:`thbcad.iga.IGAProblem` assembles its stiffness, mass and load exactly as on one patch). On a common
side the two patches' maps agree point for point at side parameters t and 1 - t (straight interfaces reproduced
exactly, :func:`thbcad.layout.snap_straight_sides`), and the uniform knot vectors are symmetric, so the k-th
B-spline of one side is the (n-1-k)-th of the other: identifying these coefficients (a union of DOFs, corners
shared by several patches included) makes the discrete space exactly the C0 multi-patch space of Cottrell,
Hughes, Bazilevs, "Isogeometric Analysis" (2009), section 3.6. Dirichlet data on the region's boundary are
imposed strongly, by the L2 projection of g onto the traces there (Gauss rules on the boundary sides, arc-length
weights).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import SpaceError
from .geometry.square import side_parameter, side_points
from .iga import Datum, Errors, IGAProblem, _values
from .splines import THBSpace, THBSpline

__all__ = ["MultiPatchPoisson", "multipatch_poisson", "analysis_space"]


def analysis_space(geometry: THBSpline, level: int) -> THBSpace:
    """The uniform tensor-product space of level ``level`` of the map's level-0 grid (same degree and level-0
    knots); ``level`` must be at least the map's deepest level, so that it refines every leaf cell."""
    space = geometry.space
    if level < space.num_levels - 1:
        raise SpaceError(f"level {level} is coarser than the map's deepest level {space.num_levels - 1}")
    uniform = THBSpace(degree=space.degree, knots=space.level_knots(0))
    for _ in range(level):
        uniform = uniform.refine(uniform.leaf_cells())
    return uniform


def _side_functions(space: THBSpace, side: int) -> np.ndarray:
    """Indices of the functions that do not vanish on ``side``, ordered by the side parameter t."""
    idx = space.edge_functions(side)
    t = np.linspace(0.0, 1.0, 64 * (len(idx) + 1))
    values = space.evaluate(side_points(side, t)).tocsc()[:, idx].toarray()
    return idx[np.argsort(t[np.argmax(values, axis=0)], kind="stable")]


@dataclass(frozen=True)
class MultiPatchPoisson:
    """The solution of -Delta u = f, u = g on the boundary, on a multi-patch map: ``fields[i]`` the scalar
    THBSpline of patch i, ``num_dofs`` the unknowns (global, shared DOFs counted once)."""

    problems: tuple[IGAProblem, ...]
    fields: tuple[THBSpline, ...]
    num_dofs: int
    num_global: int

    def errors(self, exact: Callable, gradient: Callable | None = None) -> Errors:
        """||u_h - u||_L2 and |u_h - u|_H1 over the whole region (:meth:`thbcad.iga.IGAProblem.errors` summed)."""
        parts = [p.errors(f, exact, gradient) for p, f in zip(self.problems, self.fields)]
        l2 = float(np.sqrt(sum(e.l2 ** 2 for e in parts)))
        h1 = float(np.sqrt(sum(e.h1_seminorm ** 2 for e in parts)))
        return Errors(l2, h1, float(np.hypot(l2, h1)))

    def interface_jump(self, interfaces: Sequence[tuple[int, int, int, int]], samples: int = 33) -> float:
        """Largest |u_a - u_b| at ``samples`` points of every interface (zero up to round-off: C0)."""
        t = np.linspace(0.0, 1.0, samples)
        worst = 0.0
        for a, sa, b, sb in interfaces:
            ua = self.fields[a].evaluate(side_points(sa, t))
            ub = self.fields[b].evaluate(side_points(sb, 1.0 - t))
            worst = max(worst, float(np.abs(ua - ub).max()))
        return worst


def multipatch_poisson(geometries: Sequence[THBSpline], interfaces: Sequence[tuple[int, int, int, int]],
                       boundary: Sequence[tuple[int, int]], f: Datum | None = 0.0, g: Datum | None = 0.0,
                       level: int | None = None) -> MultiPatchPoisson:
    """Solve -Delta u = f, u = g on the boundary sides, with the C0 multi-patch space of the module docstring.

    Args:
        geometries: the patch maps (regular; each is certified by :class:`thbcad.iga.IGAProblem`).
        interfaces: (patch_a, side_a, patch_b, side_b), side_a of a being side_b of b run the other way.
        boundary: (patch, side) of every side on the region's boundary.
        level: the uniform level of the analysis spaces (default: the deepest level of any patch map).

    Raises:
        SpaceError: patches whose matched sides have different numbers of functions (different level-0 grids).
    """
    if level is None:
        level = max(gm.space.num_levels for gm in geometries) - 1
    problems = [IGAProblem(gm, analysis_space(gm, level)) for gm in geometries]
    offsets = np.cumsum([0] + [p.space.num_functions for p in problems])
    parent = np.arange(offsets[-1])

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, sa, b, sb in interfaces:
        fa, fb = _side_functions(problems[a].space, sa), _side_functions(problems[b].space, sb)
        if fa.size != fb.size:
            raise SpaceError(f"patches {a} and {b} have {fa.size} and {fb.size} functions on their common side")
        for i, j in zip(offsets[a] + fa, offsets[b] + fb[::-1]):
            ri, rj = find(int(i)), find(int(j))
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(offsets[-1])])
    _, glob = np.unique(roots, return_inverse=True)
    n = int(glob.max()) + 1
    to_global = [sp.csr_matrix((np.ones(p.space.num_functions), (np.arange(p.space.num_functions),
                                                                  glob[offsets[i]:offsets[i + 1]])),
                               shape=(p.space.num_functions, n)) for i, p in enumerate(problems)]
    K = sum(P.T @ p.stiffness @ P for P, p in zip(to_global, problems))
    F = sum(P.T @ p.load_vector(f) for P, p in zip(to_global, problems))
    fixed, values = _dirichlet(problems, to_global, boundary, g, n)
    free = np.setdiff1d(np.arange(n), fixed)
    c = np.zeros(n)
    c[fixed] = values
    K = K.tocsr()
    if free.size:
        c[free] = spla.spsolve(K[free][:, free].tocsc(), F[free] - K[free][:, fixed] @ values)
    fields = tuple(p.field(P @ c) for P, p in zip(to_global, problems))
    return MultiPatchPoisson(tuple(problems), fields, int(free.size), n)


def _dirichlet(problems, to_global, boundary, g, n) -> tuple[np.ndarray, np.ndarray]:
    """(global DOFs on the boundary sides, their values): the L2 projection of g onto the traces, assembled
    over all boundary sides (arc-length weights, Gauss rules of max(p, q) + 2 points per leaf edge)."""
    rows, mats, rhs = [], [], []
    for patch, side in boundary:
        prob = problems[patch]
        space = prob.space
        p, q = space.degree
        x, wx = np.polynomial.legendre.leggauss(max(p, q) + 2)
        edges = np.unique(side_parameter(space.edge_points(side, per_cell=1), side))
        h = 1.0 / edges.size  # uniform space: every leaf edge has the same length
        lo = edges - 0.5 * h
        t = (lo[:, None] + h * (x[None, :] + 1) / 2).ravel()
        w = np.tile(h / 2 * wx, edges.size)
        uv = side_points(side, t)
        su, sv = prob.geometry.derivatives(uv, ((1, 0), (0, 1)))
        speed = np.linalg.norm(su if side in (0, 2) else sv, axis=1)
        on_side = space.edge_functions(side)  # the others vanish there (round-off entries dropped)
        E = (prob.space.evaluate(uv).tocsc()[:, on_side] @ to_global[patch][on_side]).tocsc()
        W = sp.diags(w * speed)
        mats.append(E.T @ W @ E)
        rhs.append(E.T @ (w * speed * _values(g, prob.geometry.evaluate(uv))))
        rows.append(np.unique(to_global[patch][on_side].nonzero()[1]))
    fixed = np.unique(np.concatenate(rows)) if rows else np.empty(0, dtype=int)
    if fixed.size == 0:
        return fixed, np.zeros(0)
    M = sum(mats).tocsr()[fixed][:, fixed]
    b = sum(rhs)[fixed]
    return fixed, spla.spsolve(M.tocsc(), b)
