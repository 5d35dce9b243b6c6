"""Nested domains Omega^0 ⊇ Omega^1 ⊇ ... of a THB space, stored sparsely as sorted cell keys per level.

A cell (l, i, j) is the product of level-l knot span i (along u) and j (along v); its key is
``j * nu_l + i`` with ``nu_l`` the number of level-l spans along u. Span i of level l splits into spans 2i and
2i + 1 of level l + 1, so the children of (l, i, j) are (l + 1, 2i + a, 2j + b), a, b in {0, 1}.

For every level the hierarchy stores ``F_l``: the level-l cells that lie entirely in Omega^l. It is closed from
the finest level up (a cell whose four children lie in Omega^{l+1} lies in Omega^l), so that Omega^l is exactly the
union of the cells of F_l, F_{l+1}, ... . Domains given by G+Smo boxes need not be unions of level-(l-1) cells;
the representation covers that case too. Memory and time are proportional to the number of cells stored.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import SpaceError
from .bspline import KnotLevels

__all__ = ["Hierarchy", "member", "DENSE_TABLE_LIMIT", "CHILD_OFFSETS"]

DENSE_TABLE_LIMIT = 1 << 22  # level grids up to this many cells get a boolean membership table (4 MB)
CHILD_OFFSETS = np.array([(0, 0), (1, 0), (0, 1), (1, 1)], dtype=np.int64)


def member(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Boolean mask: which ``keys`` occur in the sorted array ``sorted_keys``."""
    if sorted_keys.size == 0:
        return np.zeros(np.shape(keys), dtype=bool)
    pos = np.searchsorted(sorted_keys, keys)
    pos = np.minimum(pos, sorted_keys.size - 1)
    return sorted_keys[pos] == keys


@dataclass(frozen=True, eq=False)
class Hierarchy:
    """Sparse nested domains: ``domains[l]`` are the sorted keys of F_l (see the module docstring)."""

    u: KnotLevels
    v: KnotLevels
    domains: tuple[np.ndarray, ...]

    # ---- construction ---------------------------------------------------------------------------
    @classmethod
    def full(cls, u: KnotLevels, v: KnotLevels) -> "Hierarchy":
        """The tensor-product space: Omega^0 = [0, 1]^2 and nothing finer."""
        return cls(u, v, (np.arange(u.num_spans(0) * v.num_spans(0), dtype=np.int64),))

    @classmethod
    def from_domains(cls, u: KnotLevels, v: KnotLevels, domains: list[np.ndarray]) -> "Hierarchy":
        """Normalise: sort, deduplicate, close from the finest level up, drop empty finest levels."""
        doms = [np.unique(np.asarray(d, dtype=np.int64)) for d in domains]
        doms[0] = np.arange(u.num_spans(0) * v.num_spans(0), dtype=np.int64)
        while len(doms) > 1 and doms[-1].size == 0:
            doms.pop()
        probe = cls(u, v, tuple(doms))
        for level in range(len(doms) - 2, 0, -1):
            full_parents = probe._parents_with_all_children(level, doms[level + 1])
            doms[level] = np.union1d(doms[level], full_parents)
            probe = cls(u, v, tuple(doms))
        return probe

    # ---- keys --------------------------------------------------------------------------------------
    def shape(self, level: int) -> tuple[int, int]:
        return self.u.num_spans(level), self.v.num_spans(level)

    def key(self, level: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return np.asarray(j, dtype=np.int64) * self.u.num_spans(level) + np.asarray(i, dtype=np.int64)

    def unkey(self, level: int, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nu = self.u.num_spans(level)
        return keys % nu, keys // nu

    @property
    def num_levels(self) -> int:
        return len(self.domains)

    def domain(self, level: int) -> np.ndarray:
        return self.domains[level] if level < len(self.domains) else np.empty(0, dtype=np.int64)

    def children_keys(self, level: int, keys: np.ndarray) -> np.ndarray:
        """(n, 4) keys at level + 1 of the children of level-``level`` cells."""
        i, j = self.unkey(level, keys)
        ci = 2 * i[:, None] + CHILD_OFFSETS[None, :, 0]
        cj = 2 * j[:, None] + CHILD_OFFSETS[None, :, 1]
        return self.key(level + 1, ci, cj)

    def parent_keys(self, level: int, keys: np.ndarray) -> np.ndarray:
        """Keys at level - 1 of the parents of level-``level`` cells."""
        i, j = self.unkey(level, keys)
        return self.key(level - 1, i // 2, j // 2)

    def _parents_with_all_children(self, level: int, child_domain: np.ndarray) -> np.ndarray:
        if child_domain.size == 0:
            return np.empty(0, dtype=np.int64)
        parents, counts = np.unique(self.parent_keys(level + 1, child_domain), return_counts=True)
        return parents[counts == 4]

    # ---- derived sets ------------------------------------------------------------------------------
    def refined(self, level: int) -> np.ndarray:
        """R_l: cells of level l that lie entirely in Omega^{l+1} (all four children in F_{l+1})."""
        return self._parents_with_all_children(level, self.domain(level + 1))

    @cached_property
    def touched(self) -> tuple[np.ndarray, ...]:
        """T_l: level-l cells that are in F_l or contain a cell of some finer F_m."""
        out = [self.domain(self.num_levels - 1)]
        for level in range(self.num_levels - 2, -1, -1):
            up = np.unique(self.parent_keys(level + 1, out[0]))
            out.insert(0, np.union1d(self.domains[level], up))
        return tuple(out)

    @cached_property
    def leaves(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The leaf cells as a partition of [0, 1]^2: (geometric level, i, j, representation level).

        The representation level of a leaf is the finest level l with the leaf inside Omega^l; all THB
        functions are polynomials on a leaf. Leaves are found top-down: a cell is split while a child touches a
        finer domain.
        """
        out_g, out_k, out_r = [], [], []
        keys = self.domains[0]
        rep = np.zeros(keys.size, dtype=np.int64)
        for level in range(self.num_levels):
            if level + 1 < self.num_levels:
                kids = self.children_keys(level, keys)
                split = member(self.touched[level + 1], kids).any(axis=1)
            else:
                split = np.zeros(keys.size, dtype=bool)
            out_g.append(np.full(int((~split).sum()), level, dtype=np.int64))
            out_k.append(keys[~split])
            out_r.append(rep[~split])
            if not split.any():
                break
            kids = kids[split].ravel()
            kid_rep = np.repeat(rep[split], 4)
            in_next = member(self.domains[level + 1], kids)
            kid_rep[in_next] = level + 1
            order = np.argsort(kids)
            keys, rep = kids[order], kid_rep[order]
        g = np.concatenate(out_g)
        k = np.concatenate(out_k)
        r = np.concatenate(out_r)
        i = np.empty_like(k)
        j = np.empty_like(k)
        for level in np.unique(g):
            sel = g == level
            i[sel], j[sel] = self.unkey(int(level), k[sel])
        return g, i, j, r

    # ---- queries -------------------------------------------------------------------------------------
    def point_levels(self, uv: np.ndarray) -> np.ndarray:
        """Representation level of each point: the finest l with the point's level-l cell in F_l."""
        return self.point_cells(uv)[0]

    def point_cells(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(representation level, span along u, span along v) of each point, the spans at that level.

        One binary search per direction at the finest level; span i of level L lies in span i >> (L - l) of
        level l, since every level-l span splits into two equal level-(l+1) spans.
        """
        top = self.num_levels - 1
        fine_u = self.u.locate(top, uv[:, 0])
        fine_v = self.v.locate(top, uv[:, 1])
        levels = np.zeros(uv.shape[0], dtype=np.int64)
        for level in range(1, self.num_levels):
            shift = top - level
            levels[self.contains(level, self.key(level, fine_u >> shift, fine_v >> shift))] = level
        shift = top - levels
        return levels, fine_u >> shift, fine_v >> shift

    def contains(self, level: int, keys: np.ndarray) -> np.ndarray:
        """Boolean mask: which level-l cell keys are in F_l (a dense table for grids up to DENSE_TABLE_LIMIT)."""
        table = self._domain_tables[level]
        return member(self.domains[level], keys) if table is None else table[keys]

    @cached_property
    def _domain_tables(self) -> tuple[np.ndarray | None, ...]:
        out = []
        for level, dom in enumerate(self.domains):
            nu, nv = self.shape(level)
            table = None
            if nu * nv <= DENSE_TABLE_LIMIT:
                table = np.zeros(nu * nv, dtype=bool)
                table[dom] = True
            out.append(table)
        return tuple(out)

    # ---- refinement ------------------------------------------------------------------------------------
    def with_cells(self, additions: dict[int, np.ndarray]) -> "Hierarchy":
        """A new hierarchy with the given level -> cell keys added to F_level (and nothing removed)."""
        top = max([self.num_levels - 1, *additions])
        doms = [self.domain(level) for level in range(top + 1)]
        for level, keys in additions.items():
            doms[level] = np.union1d(doms[level], np.asarray(keys, dtype=np.int64))
        return Hierarchy.from_domains(self.u, self.v, doms)

    def check_cells(self, level: np.ndarray, i: np.ndarray, j: np.ndarray) -> None:
        """Raise :class:`SpaceError` for cells outside their level's grid."""
        if np.any(level < 0):
            raise SpaceError("cell level must be non-negative")
        for lev in np.unique(level):
            nu, nv = self.shape(int(lev))
            sel = level == lev
            bad = (i[sel] < 0) | (i[sel] >= nu) | (j[sel] < 0) | (j[sel] >= nv)
            if bad.any():
                k = np.flatnonzero(sel)[np.argmax(bad)]
                raise SpaceError(
                    f"cell ({lev}, {i[k]}, {j[k]}) is outside level {lev}, which has {nu} x {nv} cells "
                    f"(i in 0..{nu - 1}, j in 0..{nv - 1})"
                )
