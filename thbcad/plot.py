"""Pictures of THB-spline parameterizations and of fields on them (matplotlib).

The figures of Falini, Speh & Juttler (2015) show four kinds of picture, each available here on a matplotlib
``Axes`` (pass ``ax=`` to compose several panels; without it a new figure is made):

- :func:`hierarchical_mesh`: the leaf cells of the hierarchical mesh in the parameter square, coloured by
  level (Figs. 1, 2, 5, 6, 10, 11 left);
- :func:`parameter_lines`: the image s(cell edges) of the leaf cells (or of uniformly spaced iso-parameter
  lines) on the domain, cells filled by level (Figs. 1, 2, 10, 11 right);
- :func:`jacobian`: det J = det [s_u, s_v] or the scaled Jacobian det J / (|s_u| |s_v|) as colour on the domain;
- :func:`field`: a scalar field (an IGA solution, a THB function) as colour on the domain (Figs. 3, 12).

Colour pictures are drawn with ``tripcolor`` on the conforming triangle mesh of :func:`thbcad.export.mesh.mesh`
(per-leaf sample grids), so finely refined boundary cells are resolved. Every picture has equal axes, a colour
bar labelled with the field's name and a title; :func:`title` builds the title from the case, the method and
the key figures (DOFs, boundary error, min scaled Jacobian). :func:`save` writes a PNG.

The figures are :class:`matplotlib.figure.Figure` objects made without pyplot: drawing and saving them needs
no display and no backend, so plotting works headless and never changes the backend the caller chose (nor
registers figures with pyplot). matplotlib is imported inside the functions, never at ``import thbcad``.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np

__all__ = [
    "title",
    "key_figures",
    "new_axes",
    "hierarchical_mesh",
    "parameter_lines",
    "jacobian",
    "field",
    "basis_functions",
    "overview",
    "compare",
    "save",
]


def _figure(figsize: tuple[float, float]) -> Any:
    """A new :class:`matplotlib.figure.Figure`, not managed by pyplot (no backend, no global figure list)."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def new_axes(ncols: int = 1, nrows: int = 1, size: float = 4.8, projection: str | None = None):
    """A figure with ``nrows x ncols`` axes (flattened list) of about ``size`` inches each."""
    fig = _figure((size * ncols * 1.15, size * nrows))
    kw = {"subplot_kw": {"projection": projection}} if projection else {}
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, list(axes.ravel())


# ------------------------------------------------------------------------------------------------ titles
def key_figures(result: Any = None, *, spline: Any = None, quality: Any = None) -> dict[str, Any]:
    """DOFs, levels, boundary error and min scaled Jacobian from a :class:`thbcad.Result` (or a spline and a
    :class:`thbcad.quality.QualityReport`)."""
    if result is not None:
        spline = result.spline
        quality = result.quality
    out: dict[str, Any] = {}
    if spline is not None:
        out["dofs"] = int(spline.space.num_functions)
        out["levels"] = int(spline.space.num_levels)
    if quality is not None:
        out["boundary_error"] = quality.boundary_error
        out["min_scaled_jacobian"] = float(quality.min_scaled_jacobian)
        out["regular"] = "certified" if quality.certified_regular else ("yes" if quality.regular else "NO")
    return out


def title(case: str, method: str | None = None, result: Any = None, *, extra: str | None = None,
          width: int = 70, **figures: Any) -> str:
    """Title "case - method" and lines (wrapped at ``width`` characters) of key figures: DOFs, levels, boundary
    error (relative to the bounding-box diagonal), min scaled Jacobian, regularity; ``figures`` override or
    add entries."""
    import textwrap

    kf = key_figures(result) if result is not None else {}
    kf.update(figures)
    head = case if not method else f"{case} - {method}"
    parts = []
    names = {"dofs": "DOFs", "levels": "levels", "boundary_error": "bdry err", "min_scaled_jacobian": "min SJ",
             "regular": "regular"}
    for k, v in kf.items():
        if v is None:
            continue
        label = names.get(k, k)
        if isinstance(v, float):
            parts.append(f"{label} {v:.2e}" if k == "boundary_error" else f"{label} {v:.3g}")
        else:
            parts.append(f"{label} {v}")
    lines = [head]
    if parts:
        lines.extend(textwrap.wrap(", ".join(parts), width, break_on_hyphens=False))
    if extra:
        lines.append(extra)
    return "\n".join(lines)


def _finish(ax: Any, mappable: Any, name: str, title_text: str | None, xlabel: str, ylabel: str) -> Any:
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    cb = ax.figure.colorbar(mappable, ax=ax, label=name, shrink=0.85)
    if title_text:
        ax.set_title(title_text, fontsize=9)
    return cb


def _axes(ax: Any) -> Any:
    if ax is None:
        _, (ax,) = new_axes()
    return ax


def _level_colours(levels: int):
    """A discrete colour map with one colour per level and the matching norm (boundaries at half-integers)."""
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap

    base = colormaps["viridis"].resampled(max(levels, 2))
    cmap = ListedColormap([base(i) for i in range(max(levels, 2))][:levels] if levels > 1 else [base(0)])
    norm = BoundaryNorm(np.arange(levels + 1) - 0.5, cmap.N)
    return cmap, norm


def _level_colourbar(ax: Any, levels: int, cmap, norm, title_text: str | None, xlabel: str, ylabel: str) -> None:
    from matplotlib.cm import ScalarMappable

    sm = ScalarMappable(norm=norm, cmap=cmap)
    sm.set_array([])
    _finish(ax, sm, "level", title_text, xlabel, ylabel).set_ticks(range(levels))


# -------------------------------------------------------------------------------------- hierarchical mesh
def hierarchical_mesh(space: Any, ax: Any = None, title_text: str | None = None, edges: bool = True) -> Any:
    """The leaf cells (level, i, j) of a THB space as rectangles of [0, 1]^2 filled by level (paper Fig. 5
    left: dyadic cross insertion); colour bar "level". Returns the Axes."""
    ax = _axes(ax)
    from matplotlib.collections import PolyCollection

    space = getattr(space, "space", space)  # a THBSpline is fine too
    cells = space.leaf_cells()
    b = space.cell_bounds(cells)
    rects = np.stack([b[:, [0, 2]], b[:, [1, 2]], b[:, [1, 3]], b[:, [0, 3]]], axis=1)
    levels = int(space.num_levels)
    cmap, norm = _level_colours(levels)
    lw = 0.6 if len(cells) < 400 else (0.3 if len(cells) < 3000 else 0.15)
    pc = PolyCollection(rects, array=cells[:, 0], cmap=cmap, norm=norm,
                        edgecolors="k" if edges else "face", linewidths=lw)
    ax.add_collection(pc)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    _level_colourbar(ax, levels, cmap, norm, title_text, "u", "v")
    return ax


# ------------------------------------------------------------------------------------------- image of a map
def _edge_uv(bounds: np.ndarray, m: int) -> np.ndarray:
    """(n, 4 m, 2) parameter points around each cell [u0, u1, v0, v1], counter-clockwise."""
    t = np.linspace(0.0, 1.0, m, endpoint=False)
    u0, u1, v0, v1 = (bounds[:, k:k + 1] for k in range(4))
    du, dv = u1 - u0, v1 - v0
    bottom = np.stack([u0 + t * du, np.broadcast_to(v0, (len(bounds), m))], axis=-1)
    right = np.stack([np.broadcast_to(u1, (len(bounds), m)), v0 + t * dv], axis=-1)
    top = np.stack([u1 - t * du, np.broadcast_to(v1, (len(bounds), m))], axis=-1)
    left = np.stack([np.broadcast_to(u0, (len(bounds), m)), v1 - t * dv], axis=-1)
    return np.concatenate([bottom, right, top, left], axis=1)


def parameter_lines(spline: Any, ax: Any = None, title_text: str | None = None, lines: int | str = "cells",
                    points: np.ndarray | None = None, samples: int | None = None, fill: bool = True) -> Any:
    """The parameterization on the domain: images s(edge) of the leaf-cell edges (``lines="cells"``, the
    physical hierarchical mesh, cells filled by level) or of ``lines`` uniformly spaced iso-parameter lines
    u = const and v = const over the level-filled cells; ``points`` (n, 2) input boundary points drawn in red
    on top. Colour bar "level". Returns the Axes."""
    ax = _axes(ax)
    from matplotlib.collections import LineCollection, PolyCollection

    space = spline.space
    cells = space.leaf_cells()
    bounds = space.cell_bounds(cells)
    n = len(cells)
    m = samples or (8 if n < 500 else (4 if n < 4000 else 3))
    xy = spline.evaluate(_edge_uv(bounds, m).reshape(-1, 2)).reshape(n, 4 * m, 2)
    levels = int(space.num_levels)
    cmap, norm = _level_colours(levels)
    if fill:
        pc = PolyCollection(xy, array=cells[:, 0], cmap=cmap, norm=norm, alpha=0.45, edgecolors="none")
        ax.add_collection(pc)
    lw = 0.5 if n < 400 else (0.3 if n < 3000 else 0.15)
    if lines == "cells":
        closed = np.concatenate([xy, xy[:, :1]], axis=1)
        ax.add_collection(LineCollection(closed, colors="k", linewidths=lw))
    else:
        k = int(lines)
        c = np.linspace(0.0, 1.0, k)
        s = np.linspace(0.0, 1.0, 200)
        uu = np.stack([np.repeat(c, s.size), np.tile(s, k)], axis=1)
        vv = uu[:, ::-1]
        pu = spline.evaluate(uu).reshape(k, s.size, 2)
        pv = spline.evaluate(vv).reshape(k, s.size, 2)
        ax.add_collection(LineCollection(np.concatenate([pu, pv]), colors="k", linewidths=0.5))
    if points is not None:
        p = np.asarray(points, dtype=float)
        ax.plot(np.append(p[:, 0], p[0, 0]), np.append(p[:, 1], p[0, 1]), "r-", lw=0.8, label="input boundary")
    allxy = xy.reshape(-1, 2)
    lo, hi = allxy.min(axis=0), allxy.max(axis=0)
    pad = 0.03 * float(np.max(hi - lo))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    _level_colourbar(ax, levels, cmap, norm, title_text, "x", "y")
    return ax


def _triangulation(spline: Any, per_cell: int | None):
    from matplotlib.tri import Triangulation

    from .export.mesh import mesh

    n = spline.space.num_leaf_cells
    k = per_cell or (6 if n < 300 else (4 if n < 1500 else 2))
    msh = mesh(spline, kind="triangle", per_cell=k)
    tri = Triangulation(msh.points[:, 0], msh.points[:, 1], msh.cells)
    return msh, tri


def _outline(ax: Any, spline: Any, m: int = 400) -> None:
    """The image of the boundary of [0, 1]^2 as a thin grey line."""
    uv = _edge_uv(np.array([[0.0, 1.0, 0.0, 1.0]]), m).reshape(-1, 2)
    xy = spline.evaluate(np.concatenate([uv, uv[:1]]))
    ax.plot(xy[:, 0], xy[:, 1], color="0.35", lw=0.6)


def _colour(ax, tri, values, name, title_text, cmap, vmin, vmax, contours):
    pm = ax.tripcolor(tri, values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax)
    if contours is not None and np.size(contours) and np.ptp(values) > 0:
        ax.tricontour(tri, values, levels=contours, colors="k", linewidths=0.4)
    ax.autoscale_view()
    _finish(ax, pm, name, title_text, "x", "y")
    return ax


def jacobian(spline: Any, ax: Any = None, title_text: str | None = None, kind: str = "scaled_jacobian",
             per_cell: int | None = None, cmap: str = "RdYlBu") -> Any:
    """det J (``kind="det_J"``) or the scaled Jacobian det J / (|s_u| |s_v|) (``"scaled_jacobian"``, in
    [-1, 1]) as colour on the domain; the colour scale is centred on 0 so folds (< 0) show red."""
    if kind not in ("det_J", "scaled_jacobian"):
        from .errors import ThbcadError

        raise ThbcadError(f"jacobian kind must be 'det_J' or 'scaled_jacobian', not {kind!r}")
    ax = _axes(ax)
    msh, tri = _triangulation(spline, per_cell)
    values = msh.point_data[kind]
    if kind == "scaled_jacobian":
        vmin, vmax = -1.0, 1.0
    else:
        a = float(np.max(np.abs(values)))
        vmin, vmax = -a, a
    name = "scaled Jacobian det J / (|s_u| |s_v|)" if kind == "scaled_jacobian" else "det J"
    _outline(ax, spline)
    return _colour(ax, tri, values, name, title_text, cmap, vmin, vmax, [0.0] if values.min() < 0 else None)


def field(spline: Any, values: Any, ax: Any = None, title_text: str | None = None, name: str = "u",
          per_cell: int | None = None, cmap: str = "inferno", vmin: float | None = None,
          vmax: float | None = None, contours: Any = 10) -> Any:
    """A scalar field on the domain s([0, 1]^2): ``values`` is a scalar THBSpline on the parameter square (an
    IGA solution u_h(s(u, v))), or a callable f(x, y) of the physical coordinates. Colour bar ``name``."""
    ax = _axes(ax)
    msh, tri = _triangulation(spline, per_cell)
    if callable(values) and not hasattr(values, "evaluate"):
        v = np.asarray(values(msh.points[:, 0], msh.points[:, 1]), dtype=float)
    else:
        v = values.evaluate(msh.uv)[:, 0]
    _outline(ax, spline)
    return _colour(ax, tri, v, name, title_text, cmap, vmin, vmax, contours)


def basis_functions(space: Any, indices: Sequence[int], ax: Any = None, title_text: str | None = None,
                    grid: int = 101) -> Any:
    """Selected THB functions tau_j(u, v) as surfaces over [0, 1]^2 (a 3-D Axes), coloured by their level
    (paper Fig. 5 right). Colour bar "level"."""
    if ax is None:
        ax = _figure((6.4, 5.2)).add_subplot(projection="3d")
    g = np.linspace(0.0, 1.0, grid)
    U, V = np.meshgrid(g, g)
    uv = np.column_stack([U.ravel(), V.ravel()])
    B = space.evaluate(uv).tocsc()
    lev = space.function_levels()
    levels = int(space.num_levels)
    cmap, norm = _level_colours(levels)
    for j in indices:
        z = B[:, int(j)].toarray().reshape(U.shape)
        z = np.where(z > 2e-3, z, np.nan)  # draw the visible part of the support
        ax.plot_surface(U, V, z, color=cmap(norm(lev[j])), linewidth=0, antialiased=True, alpha=0.9,
                        rstride=1, cstride=1)
    ax.set_xlabel("u")
    ax.set_ylabel("v")
    ax.set_zlabel("tau_j(u, v)", labelpad=8)
    ax.set_box_aspect((1, 1, 0.5))  # equal u and v axes
    from matplotlib.cm import ScalarMappable

    sm = ScalarMappable(norm=norm, cmap=cmap)
    sm.set_array([])
    cb = ax.figure.colorbar(sm, ax=ax, label="level", shrink=0.6, pad=0.12)
    cb.set_ticks(range(levels))
    if title_text:
        ax.set_title(title_text, fontsize=9)
    return ax


def overview(result: Any, case: str, path: str | os.PathLike | None = None, points: bool = True,
             lines: int | str = "cells") -> Any:
    """Three panels of a :class:`thbcad.Result`: hierarchical mesh, parameter lines with the input boundary,
    scaled Jacobian; the figure title names the case, the method and the key figures. Saved to ``path``."""
    fig, axes = new_axes(3, size=4.4)
    hierarchical_mesh(result.spline.space, axes[0], "hierarchical mesh")
    parameter_lines(result.spline, axes[1], "parameterization", lines=lines,
                    points=result.boundary.points if points else None)
    jacobian(result.spline, axes[2], title_text="scaled Jacobian")
    fig.suptitle(title(case, result.method, result), fontsize=10)
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


def compare(results: dict[str, Any], case: str, path: str | os.PathLike | None = None, points: bool = True,
            lines: int | str = "cells", failures: dict[str, str] | None = None) -> Any:
    """One row per method of ``results`` (name -> :class:`thbcad.Result`): hierarchical mesh, parameter
    lines with the input boundary, scaled Jacobian; each row titled with its method's key figures and
    ``failures`` (name -> reason) listed in the figure title. Saved to ``path``."""
    n = max(len(results), 1)
    fig, axes = new_axes(3, n, size=4.0)
    for row, (name, r) in enumerate(results.items()):
        a = axes[3 * row:3 * row + 3]
        hierarchical_mesh(r.spline.space, a[0], title(f"{name}: hierarchical mesh", None, r, width=48))
        parameter_lines(r.spline, a[1], f"{name}: parameter lines", lines=lines,
                        points=r.boundary.points if points else None)
        jacobian(r.spline, a[2], title_text=f"{name}: scaled Jacobian")
    head = case
    if failures:
        head += "\n" + "; ".join(f"{k}: {v}" for k, v in failures.items())
    fig.suptitle(head, fontsize=11)
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


def save(fig_or_ax: Any, path: str | os.PathLike, dpi: int = 110) -> str:
    """Write a figure (or the figure of an Axes) as PNG, atomically, and close it; returns the path.

    A figure of this module is a plain ``Figure`` and needs no closing; one that pyplot manages (a script's
    ``plt.figure()``) is closed there, so that pyplot does not keep it alive."""
    import sys

    from matplotlib.figure import Figure

    fig = fig_or_ax if isinstance(fig_or_ax, Figure) else fig_or_ax.figure
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = path + ".part.png"
    fig.savefig(tmp, dpi=dpi, format="png")
    os.replace(tmp, path)
    pyplot = sys.modules.get("matplotlib.pyplot")  # loaded only if the caller uses pyplot: never import it here
    if pyplot is not None:
        pyplot.close(fig)
    return path
