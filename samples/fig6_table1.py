"""Figure 6 and Table 1 of Falini, Speh & Juttler (2015): uniform against adaptive refinement.

The square with a wiggly top side is fitted by the linear direct method (section 3) in four nested spaces of
bidegree (3, 3) on 4 x 4 level-0 elements:

- tensor-product B-splines, refined uniformly (every cell split in four): 49, 121, 361, 1225 functions;
- THB-splines, refining only the finest cells along the boundary of the parameter square: 49, 97, 193, 385.

It prints the DOF table (Table 1) with the boundary error of each fit and writes fig6_table1.png (meshes top,
maps bottom) into ``outdir`` (default ./out/fig6_table1).

    python samples/fig6_table1.py
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from thbcad import THBSpace, domains, plot
from thbcad.methods.linear import LinearProblem
from thbcad.quality import assess


def boundary_ring(space: THBSpace) -> np.ndarray:
    """The finest-level leaf cells touching the boundary of [0, 1]^2."""
    return space.finest_boundary_cells()


def main(outdir: str | os.PathLike = "out/fig6_table1", levels: int = 4, lam: float = 1e-10) -> list[dict]:
    """Fit the wiggly rectangle in ``levels`` uniform and adaptive spaces; print Table 1; save the figure.

    Returns one dict per level: levels, bspline_dofs, thb_dofs, ratio, and both boundary errors.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    boundary = domains.wiggly_rectangle()
    problem = LinearProblem(boundary.parameters, boundary.points, lam=lam)
    uniform = adaptive = THBSpace(degree=(3, 3), elements=(4, 4))
    rows, fits = [], []
    for level in range(1, levels + 1):
        if level > 1:
            uniform = uniform.refine(uniform.leaf_cells())
            adaptive = adaptive.refine(boundary_ring(adaptive))
        su, sa = problem.solve(uniform), problem.solve(adaptive)
        qu, qa = assess(su, boundary), assess(sa, boundary)
        rows.append({"levels": level, "bspline_dofs": uniform.num_functions, "thb_dofs": adaptive.num_functions,
                     "ratio": adaptive.num_functions / uniform.num_functions,
                     "bspline_error": qu.boundary_error, "thb_error": qa.boundary_error})
        fits.append(((su, qu), (sa, qa)))
    print("Table 1: degrees of freedom for the wiggly square (bidegree 3, 4 x 4 initial elements)")
    print(f"{'levels':>6} {'B-splines':>10} {'THB-splines':>12} {'ratio':>6} {'err B-spl':>10} {'err THB':>10}")
    for r in rows:
        print(f"{r['levels']:>6} {r['bspline_dofs']:>10} {r['thb_dofs']:>12} {r['ratio']:>6.0%} "
              f"{r['bspline_error']:>10.2e} {r['thb_error']:>10.2e}")

    fig, axes = plot.new_axes(levels, 4, size=3.2)
    for k, ((su, qu), (sa, qa)) in enumerate(fits):
        for row, (s, q, kind) in enumerate([(su, qu, "B-splines, uniform"), (sa, qa, "THB-splines, adaptive")]):
            t = plot.title(f"{kind}, {k + 1} level(s)", None, width=36, **plot.key_figures(spline=s, quality=q))
            plot.hierarchical_mesh(s.space, axes[2 * row * levels + k], t)
            plot.parameter_lines(s, axes[(2 * row + 1) * levels + k], "map", points=boundary.points)
    fig.suptitle("Fig. 6: wiggly square, linear method - uniform (rows 1-2) vs adaptive (rows 3-4) refinement",
                 fontsize=11)
    fig.tight_layout()
    plot.save(fig, out / "fig6_table1.png")
    return rows


if __name__ == "__main__":
    main()
