"""Figure 5 of Falini, Speh & Juttler (2015): THB-splines of degree (2, 2) over a three-level mesh.

The mesh is made by dyadic refinement (cross insertion) of a 4 x 4 grid: the lower-left 2 x 2 level-0 cells
are refined, and then the level-1 cells of the lower-left corner. The left panel shows the mesh; the right one
the surfaces of interior THB functions of every level: level 0 next to the refined quarter and level 1 around
the refined corner (both truncated), level 2 inside the corner. The sample prints the functions per level and checks
the partition of unity.

    python samples/fig5_thb_basis.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from thbcad import THBSpace, plot
from thbcad.demo import quick


def three_level_space(elements: int = 4) -> THBSpace:
    """Degree (2, 2) on ``elements`` x ``elements`` cells; the lower-left quarter refined, then its corner."""
    space = THBSpace(degree=(2, 2), elements=(elements, elements))
    half = elements // 2
    space = space.refine([(0, i, j) for i in range(half) for j in range(half)])
    return space.refine([(1, i, j) for i in range(half) for j in range(half)])


def main(outdir: str | os.PathLike = "out/fig5_thb_basis", elements: int = 4, per_level: int = 2,
         grid: int | None = None) -> THBSpace:
    """Save fig5_thb_basis.png (mesh and ``per_level`` functions of each level); returns the space."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    space = three_level_space(elements)
    grid = grid or (41 if quick() else 101)
    g = np.linspace(0, 1, 57)
    uv = np.column_stack([np.repeat(g, g.size), np.tile(g, g.size)])
    B = space.evaluate(uv)
    print(f"functions per level {space.functions_per_level}, total {space.num_functions}; "
          f"partition of unity: max |sum - 1| = {np.abs(np.asarray(B.sum(axis=1)).ravel() - 1).max():.1e}")
    # interior functions of each level nearest a point of its region: level 0 next to the refined
    # quarter (truncated), level 1 around the refined corner (truncated), level 2 inside the corner
    lev = space.function_levels()
    centre = (B.T @ uv) / np.maximum(np.asarray(B.sum(axis=0)).ravel(), 1e-300)[:, None]
    interior = np.setdiff1d(np.arange(space.num_functions), space.boundary_functions())
    targets = [(0.6, 0.6), (0.35, 0.35), (0.15, 0.15)]
    chosen = []
    for level in range(space.num_levels):
        ids = interior[lev[interior] == level]
        d = np.linalg.norm(centre[ids] - np.array(targets[min(level, 2)]), axis=1)
        chosen.extend(ids[np.argsort(d)[:per_level]].tolist())

    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5.2))
    ax0 = fig.add_subplot(1, 2, 1)
    ax1 = fig.add_subplot(1, 2, 2, projection="3d")
    plot.hierarchical_mesh(space, ax0, f"three-level mesh (cross insertion), {space.num_leaf_cells} leaf cells")
    plot.basis_functions(space, chosen, ax1, f"{len(chosen)} THB-splines, degree (2, 2): "
                         f"{per_level} per level", grid=grid)
    ax1.view_init(elev=35, azim=-65)
    fig.suptitle(plot.title("Fig. 5: THB basis", None, dofs=space.num_functions, levels=space.num_levels,
                            per_level=str(space.functions_per_level)), fontsize=10)
    fig.tight_layout()
    plot.save(fig, out / "fig5_thb_basis.png")
    return space


if __name__ == "__main__":
    main()
