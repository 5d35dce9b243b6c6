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
weights). :class:`MultiPatchProblem` solves the Poisson problem and the heat equation (the theta scheme of
:func:`thbcad.iga.march_theta`, the same as on one patch).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import SpaceError
from .geometry.square import interface_mismatch, side_parameter, side_points
from .iga import Datum, Errors, IGAProblem, _values, march_theta
from .splines import THBSpace, THBSpline

__all__ = ["MultiPatchProblem", "MultiPatchSolution", "multipatch_poisson", "analysis_space"]


def analysis_space(geometry: THBSpline, level: int) -> THBSpace:
    """The uniform tensor-product space of level ``level`` of the map's level-0 grid (same degree and level-0
    knots); ``level`` must be at least the map's deepest level, so that it refines every leaf cell. Maps of the
    same level-0 grid get the same space object (spaces are immutable): what depends on the space alone, e.g.
    its side functions, is then found once for all the patches of a split face."""
    space = geometry.space
    if level < space.num_levels - 1:
        raise SpaceError(f"level {level} is coarser than the map's deepest level {space.num_levels - 1}")
    return _uniform_space(tuple(space.degree), tuple(k.tobytes() for k in space.level_knots(0)), int(level))


@lru_cache(maxsize=16)
def _uniform_space(degree: tuple[int, int], knots: tuple[bytes, bytes], level: int) -> THBSpace:
    """:func:`analysis_space` of the level-0 knot vectors given by their bytes."""
    uniform = THBSpace(degree=degree, knots=tuple(np.frombuffer(k, dtype=float).copy() for k in knots))
    for _ in range(level):
        uniform = uniform.refine(uniform.leaf_cells())
    return uniform


def _side_functions(space: THBSpace, side: int) -> np.ndarray:
    """Indices of the functions that do not vanish on ``side``, ordered by the side parameter t."""
    idx = space.edge_functions(side)
    t = np.linspace(0.0, 1.0, 64 * (len(idx) + 1))
    values = space.evaluate(side_points(side, t)).tocsc()[:, idx].toarray()
    return idx[np.argsort(t[np.argmax(values, axis=0)], kind="stable")]


class MultiPatchProblem:
    """The C0 multi-patch discretisation of the module docstring: global stiffness, mass, load, Dirichlet
    projection, and the Poisson and heat solvers.

    Args:
        geometries: the patch maps (regular; each is certified by :class:`thbcad.iga.IGAProblem`).
        interfaces: (patch_a, side_a, patch_b, side_b), side_a of a being side_b of b run the other way.
        boundary: (patch, side) of every side on the region's boundary (Dirichlet data there).
        level: the uniform level of the analysis spaces (default: the deepest level of any patch map).

    Raises:
        SpaceError: patches whose matched sides have different numbers of functions (different level-0 grids).
    """

    def __init__(self, geometries: Sequence[THBSpline], interfaces: Sequence[tuple[int, int, int, int]],
                 boundary: Sequence[tuple[int, int]], level: int | None = None):
        if level is None:
            level = max(gm.space.num_levels for gm in geometries) - 1
        self.problems = tuple(IGAProblem(gm, analysis_space(gm, level)) for gm in geometries)
        self.interfaces = [tuple(int(x) for x in f) for f in interfaces]
        self.sides = [(int(p), int(k)) for p, k in boundary]
        self.to_global = _glue(self.problems, self.interfaces)
        self.num_functions = int(self.to_global[0].shape[1])
        self.stiffness = _summed([p.stiffness for p in self.problems], self.to_global)
        self.mass = _summed([p.mass for p in self.problems], self.to_global)
        self._boundary_mass, self._boundary_rules = _boundary_rules(self.problems, self.to_global, self.sides)
        self.boundary = self._boundary_mass[0]
        self.interior = np.setdiff1d(np.arange(self.num_functions), self.boundary)

    @property
    def num_dofs(self) -> int:
        """Unknowns: global coefficients off the Dirichlet boundary (shared ones counted once)."""
        return int(self.interior.size)

    @cached_property
    def _blocks(self):
        I, Bd = self.interior, self.boundary
        K, M = self.stiffness, self.mass
        return K[I][:, I].tocsc(), K[I][:, Bd].tocsr(), M[I][:, I].tocsc(), M[I][:, Bd].tocsr()

    def load_vector(self, f: Datum | None, t: float | None = None) -> np.ndarray:
        """F = sum over patches of the patch load vectors, in the global numbering."""
        return sum(P.T @ p.load_vector(f, t) for P, p in zip(self.to_global, self.problems))

    def dirichlet_coefficients(self, g: Datum | None, t: float | None = None) -> np.ndarray:
        """Coefficients of ``boundary``: the L2 projection of g onto the traces on the boundary sides."""
        if g is None:
            return np.zeros(self.boundary.size)
        fixed, lu = self._boundary_mass
        rhs = sum(E.T @ (w * _values(g, x, t)) for E, w, x in self._boundary_rules)
        return lu.solve(rhs[fixed])

    def project(self, u0: Datum, boundary: np.ndarray | None = None) -> np.ndarray:
        """L2 projection of u0 onto the space, the ``boundary`` coefficients fixed when given."""
        rhs = self.load_vector(u0, 0.0)
        c = np.zeros(self.num_functions)
        if boundary is None:
            return spla.spsolve(self.mass.tocsc(), rhs)
        c[self.boundary] = boundary
        I = self.interior
        c[I] = spla.spsolve(self.mass[I][:, I].tocsc(), rhs[I] - self.mass[I][:, self.boundary] @ boundary)
        return c

    def fields(self, coefficients: np.ndarray) -> tuple[THBSpline, ...]:
        """The scalar field of every patch for global ``coefficients``."""
        return tuple(p.field(P @ coefficients) for P, p in zip(self.to_global, self.problems))

    def solve_poisson(self, f: Datum | None = 0.0, g: Datum | None = 0.0) -> "MultiPatchSolution":
        """-Delta u = f, u = g on the boundary sides: K_II c_I = F_I - K_IB c_B."""
        Kii, Kib, _, _ = self._blocks
        c = np.zeros(self.num_functions)
        c[self.boundary] = cb = self.dirichlet_coefficients(g)
        if self.interior.size:
            c[self.interior] = spla.spsolve(Kii, self.load_vector(f)[self.interior] - Kib @ cb)
        return MultiPatchSolution(self, self.fields(c))

    def solve_heat(self, dt: float, steps: int, f: Datum | None = 0.0, g: Datum | None = 0.0, initial: Datum = 0.0,
                   method: str = "implicit_euler") -> "MultiPatchSolution":
        """u_t = Delta u + f, u = g on the boundary sides, u(0) = initial: the theta scheme of
        :meth:`thbcad.iga.IGAProblem.solve_heat` (:func:`thbcad.iga.march_theta`); the state after ``steps``."""
        states, _, _, _ = march_theta(self, dt, steps, f, g, initial, method, None)
        return MultiPatchSolution(self, self.fields(states[-1]))


@dataclass(frozen=True)
class MultiPatchSolution:
    """A discrete solution on a multi-patch map: ``fields[i]`` the scalar THBSpline of patch i."""

    problem: MultiPatchProblem
    fields: tuple[THBSpline, ...]

    @property
    def num_dofs(self) -> int:
        return self.problem.num_dofs

    def errors(self, exact: Callable, gradient: Callable | None = None) -> Errors:
        """||u_h - u||_L2 and |u_h - u|_H1 over the whole region (:meth:`thbcad.iga.IGAProblem.errors` summed)."""
        parts = [p.errors(f, exact, gradient) for p, f in zip(self.problem.problems, self.fields)]
        l2 = float(np.sqrt(sum(e.l2 ** 2 for e in parts)))
        h1 = float(np.sqrt(sum(e.h1_seminorm ** 2 for e in parts)))
        return Errors(l2, h1, float(np.hypot(l2, h1)))

    def interface_jump(self, samples: int = 33) -> float:
        """Largest |u_a - u_b| at ``samples`` points of every interface (zero up to round-off: C0)."""
        return interface_mismatch(self.fields, self.problem.interfaces, samples)


def multipatch_poisson(geometries: Sequence[THBSpline], interfaces: Sequence[tuple[int, int, int, int]],
                       boundary: Sequence[tuple[int, int]], f: Datum | None = 0.0, g: Datum | None = 0.0,
                       level: int | None = None) -> MultiPatchSolution:
    """Solve -Delta u = f, u = g on the boundary sides (:class:`MultiPatchProblem`)."""
    return MultiPatchProblem(geometries, interfaces, boundary, level).solve_poisson(f, g)


def _summed(matrices: Sequence[sp.spmatrix], to_global: Sequence[sp.csr_matrix]) -> sp.csr_matrix:
    """sum_i P_i^T K_i P_i, the patches' matrices K_i in the global numbering: every entry's row and column
    renumbered through P_i (one 1 per row: local function -> global coefficient) and the entries summed in one
    COO -> CSR conversion, not matrix by matrix (640 patches: 2.5 s of additions that grow with the sum)."""
    rows, cols, data = [], [], []
    for K, P in zip(matrices, to_global):
        K, glob = K.tocoo(), P.indices
        rows.append(glob[K.row]), cols.append(glob[K.col]), data.append(K.data)
    n = to_global[0].shape[1]
    return sp.coo_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def _glue(problems, interfaces) -> list[sp.csr_matrix]:
    """Per patch the (local functions x global coefficients) 0/1 matrix: coefficients of matched side
    functions identified (union-find, so corners shared by several patches become one)."""
    offsets = np.cumsum([0] + [p.space.num_functions for p in problems])
    parent = np.arange(offsets[-1])

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    ordered: dict[tuple[int, int], np.ndarray] = {}  # (id of a space, side) -> its side functions

    def side_functions(space: THBSpace, side: int) -> np.ndarray:
        key = (id(space), side)
        if key not in ordered:
            ordered[key] = _side_functions(space, side)
        return ordered[key]

    for a, sa, b, sb in interfaces:
        fa, fb = side_functions(problems[a].space, sa), side_functions(problems[b].space, sb)
        if fa.size != fb.size:
            raise SpaceError(f"patches {a} and {b} have {fa.size} and {fb.size} functions on their common side")
        for i, j in zip(offsets[a] + fa, offsets[b] + fb[::-1]):
            ri, rj = find(int(i)), find(int(j))
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(offsets[-1])])
    _, glob = np.unique(roots, return_inverse=True)
    n = int(glob.max()) + 1
    return [sp.csr_matrix((np.ones(p.space.num_functions), (np.arange(p.space.num_functions),
                                                            glob[offsets[i]:offsets[i + 1]])),
                          shape=(p.space.num_functions, n)) for i, p in enumerate(problems)]


def _boundary_rules(problems, to_global, sides):
    """((global coefficients on the boundary sides, LU of their boundary mass matrix), [(E, weights, points)]
    per boundary side): Gauss rules of max(p, q) + 2 points per leaf edge, arc-length weights."""
    rules, mats, rows = [], [], []
    for patch, side in sides:
        prob = problems[patch]
        space = prob.space
        p, q = space.degree
        x, wx = np.polynomial.legendre.leggauss(max(p, q) + 2)
        edges = np.unique(side_parameter(space.edge_points(side, per_cell=1), side))
        h = 1.0 / edges.size  # uniform space: every leaf edge has the same length
        t = ((edges - 0.5 * h)[:, None] + h * (x[None, :] + 1) / 2).ravel()
        uv = side_points(side, t)
        su, sv = prob.geometry.derivatives(uv, ((1, 0), (0, 1)))
        w = np.tile(h / 2 * wx, edges.size) * np.linalg.norm(su if side in (0, 2) else sv, axis=1)
        on_side = space.edge_functions(side)  # the others vanish there (round-off entries dropped)
        E = (space.evaluate(uv).tocsc()[:, on_side] @ to_global[patch][on_side]).tocsc()
        rules.append((E, w, prob.geometry.evaluate(uv)))
        mats.append(E.T @ sp.diags(w) @ E)
        rows.append(np.unique(to_global[patch][on_side].nonzero()[1]))
    fixed = np.unique(np.concatenate(rows)) if rows else np.empty(0, dtype=int)
    lu = spla.splu(sum(mats).tocsr()[fixed][:, fixed].tocsc()) if fixed.size else None
    return (fixed, lu), rules
