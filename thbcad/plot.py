"""Pictures of THB-spline parameterizations and of fields on them (matplotlib).

The figures of Falini, Speh & Juttler (2015) show four kinds of picture, each available here on a matplotlib
``Axes`` (pass ``ax=`` to compose several panels; without it a new figure is made):

- :func:`hierarchical_mesh`: the leaf cells of the hierarchical mesh in the parameter square, coloured by
  level (Figs. 1, 2, 5, 6, 10, 11 left);
- :func:`parameter_lines`: the image s(cell edges) of the leaf cells (or of uniformly spaced iso-parameter
  lines) on the domain, cells filled by level (Figs. 1, 2, 10, 11 right);
- :func:`jacobian`: det J = det [s_u, s_v] or the scaled Jacobian det J / (|s_u| |s_v|) as colour on the domain;
- :func:`field`: a scalar field (an IGA solution, a THB function) as colour on the domain (Figs. 3, 12).

For a :class:`thbcad.Result`: :func:`result_figure` (parameter lines and scaled Jacobian side by side; what
``Result.plot()`` returns) and :func:`result_png` (the same figure as PNG bytes, for Jupyter's ``_repr_png_``);
:func:`face_panel` and :func:`overview_sheet` draw the one-sheet overview of ``thbcad convert --plot``.

Colour scales follow the data: :func:`colour_scale` spans the values' own range with a sequential map when all
are positive, and only when some are zero or negative a diverging map centred on 0, with 0 marked on the colour
bar (so a 0.05..1 scaled Jacobian is not painted one colour by a fixed -1..1 scale, and a fold stands out).
The axes of a map of a CAD face (``Result.frame`` set) are the face plane's local coordinates, and say so
(:func:`axis_labels`).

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
    "axis_labels",
    "colour_scale",
    "result_figure",
    "result_png",
    "face_panel",
    "overview_sheet",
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
        geometric = quality.geometric_boundary_error
        out["boundary_error"] = quality.boundary_error if geometric is None else geometric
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


def _parts(spline: Any) -> list:
    """A map or the patches of one face (a list or tuple of maps) as a list."""
    return list(spline) if isinstance(spline, (list, tuple)) else [spline]


def parameter_lines(spline: Any, ax: Any = None, title_text: str | None = None, lines: int | str = "cells",
                    points: np.ndarray | None = None, samples: int | None = None, fill: bool = True,
                    labels: tuple[str, str] = ("x", "y")) -> Any:
    """The parameterization on the domain: images s(edge) of the leaf-cell edges (``lines="cells"``, the
    physical hierarchical mesh, cells filled by level) or of ``lines`` uniformly spaced iso-parameter lines
    u = const and v = const over the level-filled cells; ``points`` (n, 2) input boundary points drawn in red
    on top. ``spline`` may be a list of maps (the patches of one face; ``points`` then a list too), drawn
    together. Colour bar "level"; ``labels``: the axes' (see :func:`axis_labels`). Returns the Axes."""
    ax = _axes(ax)
    from matplotlib.collections import LineCollection, PolyCollection

    splines = _parts(spline)
    rings = points if isinstance(points, (list, tuple)) else [points]
    levels = max(int(sp.space.num_levels) for sp in splines)
    cmap, norm = _level_colours(levels)
    every = []
    for sp in splines:
        space = sp.space
        cells = space.leaf_cells()
        bounds = space.cell_bounds(cells)
        n = len(cells)
        m = samples or (8 if n < 500 else (4 if n < 4000 else 3))
        xy = sp.evaluate(_edge_uv(bounds, m).reshape(-1, 2)).reshape(n, 4 * m, 2)
        every.append(xy.reshape(-1, 2))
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
            t = np.linspace(0.0, 1.0, 200)
            uu = np.stack([np.repeat(c, t.size), np.tile(t, k)], axis=1)
            vv = uu[:, ::-1]
            pu = sp.evaluate(uu).reshape(k, t.size, 2)
            pv = sp.evaluate(vv).reshape(k, t.size, 2)
            ax.add_collection(LineCollection(np.concatenate([pu, pv]), colors="k", linewidths=0.5))
    for ring in rings:
        if ring is not None:
            p = np.asarray(ring, dtype=float)
            ax.plot(np.append(p[:, 0], p[0, 0]), np.append(p[:, 1], p[0, 1]), "r-", lw=0.8, label="input boundary")
    allxy = np.concatenate(every)
    lo, hi = allxy.min(axis=0), allxy.max(axis=0)
    pad = 0.03 * float(np.max(hi - lo))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    _level_colourbar(ax, levels, cmap, norm, title_text, *labels)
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


def _colour(ax, tri, values, name, title_text, cmap, vmin, vmax, contours, labels=("x", "y"), norm=None,
            colourbar=True):
    if norm is not None:
        pm = ax.tripcolor(tri, values, shading="gouraud", cmap=cmap, norm=norm)
    else:
        pm = ax.tripcolor(tri, values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax)
    if contours is not None and np.size(contours) and np.ptp(values) > 0:
        ax.tricontour(tri, values, levels=contours, colors="k", linewidths=0.4)
    ax.autoscale_view()
    return _finish(ax, pm, name, title_text, *labels) if colourbar else None


def colour_scale(values: Any, cmap: str | None = None) -> tuple[Any, Any, bool]:
    """The colour map and norm for a field such as det J or the scaled Jacobian: (cmap, norm, zero_marked).

    All values positive: a sequential map ("viridis" unless ``cmap``) over [min, max] of the values (a constant
    field gets a small range below its value), so the colours resolve where the values are. Some values zero or
    negative: a diverging map ("RdBu": red below 0, blue above) centred on 0 over [min, max] (``zero_marked``
    True: the caller marks 0 on the colour bar)."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize, TwoSlopeNorm

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    if lo > 0:
        if hi - lo <= 1e-9 * hi:
            lo = hi * (1.0 - 1e-3) if hi > 0 else hi - 1.0
        return colormaps[cmap or "viridis"], Normalize(lo, hi), False
    span = max(abs(lo), abs(hi), 1e-300)
    lo = min(lo, -1e-3 * span)  # TwoSlopeNorm needs lo < 0 < hi
    hi = max(hi, 1e-3 * span)
    return colormaps[cmap or "RdBu"], TwoSlopeNorm(0.0, lo, hi), True


def _mark_zero(cb: Any) -> None:
    """A black line and a tick at 0 on a vertical colour bar."""
    cb.ax.axhline(0.0, color="k", lw=1.4)
    ticks = [float(t) for t in cb.get_ticks() if cb.norm.vmin <= t <= cb.norm.vmax]
    cb.set_ticks(sorted({*(t for t in ticks if abs(t) > 1e-12), 0.0}))


def axis_labels(result: Any = None) -> tuple[str, str]:
    """Axis labels of a map's picture: the face plane's local coordinates when ``result`` (a
    :class:`thbcad.Result`, or a plane frame) has a CAD frame, else "x" and "y"."""
    frame = getattr(result, "frame", result) if result is not None else None
    if frame is None or not hasattr(frame, "x_axis"):
        return "x", "y"
    return "local x in the face plane", "local y in the face plane"


def _frame_text(frame: Any) -> str:
    """One line naming the face plane: origin and local axes in model coordinates."""
    def vec(a: Any) -> str:
        a = np.asarray(a, dtype=float)
        a = np.where(np.abs(a) <= 1e-12 * max(float(np.abs(a).max()), 1.0), 0.0, a) + 0.0  # no -0, no 1e-33
        return "(" + ", ".join(f"{x:.3g}" for x in a) + ")"

    return (f"face plane: origin {vec(frame.origin)}, local x axis {vec(frame.x_axis)}, "
            f"local y axis {vec(frame.y_axis)}")


def jacobian(spline: Any, ax: Any = None, title_text: str | None = None, kind: str = "scaled_jacobian",
             per_cell: int | None = None, cmap: str | None = None, labels: tuple[str, str] = ("x", "y"),
             mark_min: bool = True) -> Any:
    """det J (``kind="det_J"``) or the scaled Jacobian det J / (|s_u| |s_v|) (``"scaled_jacobian"``, in
    [-1, 1]) as colour on the domain, on the scale of :func:`colour_scale`: the values' own range, sequential
    when all are positive; diverging around 0 (marked on the colour bar, a black contour on the domain) when
    some are not. ``spline`` may be a list of maps (the patches of one face: one scale for all).
    ``mark_min``: a marker at the smallest sampled value. Returns the Axes."""
    if kind not in ("det_J", "scaled_jacobian"):
        from .errors import ThbcadError

        raise ThbcadError(f"jacobian kind must be 'det_J' or 'scaled_jacobian', not {kind!r}")
    ax = _axes(ax)
    splines = _parts(spline)
    meshes = [_triangulation(sp, per_cell) for sp in splines]
    values = np.concatenate([msh.point_data[kind] for msh, _ in meshes])
    cmap_, norm, zero = colour_scale(values, cmap)
    name = "scaled Jacobian det J / (|s_u| |s_v|)" if kind == "scaled_jacobian" else "det J"
    for sp, (msh, tri) in zip(splines, meshes):
        _outline(ax, sp)
        v = msh.point_data[kind]
        cb = _colour(ax, tri, v, name, title_text, cmap_, None, None, [0.0] if zero and v.min() < 0 else None,
                     labels, norm, colourbar=sp is splines[-1])
    if zero:
        _mark_zero(cb)
    if mark_min and values.size:
        msh = min((m for m, _ in meshes), key=lambda m: float(m.point_data[kind].min()))
        i = int(np.argmin(msh.point_data[kind]))
        ax.plot(msh.points[i, 0], msh.points[i, 1], marker="o", ms=8, mfc="none", mec="m", mew=1.5, ls="none")
        ax.set_title((title_text + "\n" if title_text else "") + f"sampled min {values.min():.3g} (magenta circle)",
                     fontsize=9)
    return ax


def field(spline: Any, values: Any, ax: Any = None, title_text: str | None = None, name: str = "u",
          per_cell: int | None = None, cmap: str = "inferno", vmin: float | None = None,
          vmax: float | None = None, contours: Any = 10, labels: tuple[str, str] = ("x", "y")) -> Any:
    """A scalar field on the domain s([0, 1]^2): ``values`` is a scalar THBSpline on the parameter square (an
    IGA solution u_h(s(u, v))), or a callable f(x, y) of the physical coordinates. Colour bar ``name``."""
    ax = _axes(ax)
    msh, tri = _triangulation(spline, per_cell)
    if callable(values) and not hasattr(values, "evaluate"):
        v = np.asarray(values(msh.points[:, 0], msh.points[:, 1]), dtype=float)
    else:
        v = values.evaluate(msh.uv)[:, 0]
    _outline(ax, spline)
    _colour(ax, tri, v, name, title_text, cmap, vmin, vmax, contours, labels)
    return ax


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
    scaled Jacobian; the figure title names the case, the method and the key figures. Saved to ``path``. A face
    split into patches (``auto`` splits a face whose single patch is poor for analysis) has no one hierarchical
    mesh: its picture is :func:`result_figure`'s, every patch drawn."""
    if getattr(result, "is_multipatch", False):
        fig = result_figure(result, case, lines=lines, points=points)
        if path is not None:
            save(fig, path)
        return fig
    fig, axes = new_axes(3, size=4.4)
    labels = axis_labels(result)
    hierarchical_mesh(result.spline.space, axes[0], "hierarchical mesh")
    parameter_lines(result.spline, axes[1], "parameterization", lines=lines,
                    points=result.boundary.points if points else None, labels=labels)
    jacobian(result.spline, axes[2], title_text="scaled Jacobian", labels=labels)
    head = title(case, result.method, result)
    if getattr(result, "frame", None) is not None:
        head += "\n" + _frame_text(result.frame)
    fig.suptitle(head, fontsize=10)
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
        labels = axis_labels(r)
        parameter_lines(r.spline, a[1], f"{name}: parameter lines", lines=lines,
                        points=r.boundary.points if points else None, labels=labels)
        jacobian(r.spline, a[2], title_text=f"{name}: scaled Jacobian", labels=labels)
    head = case
    if failures:
        head += "\n" + "; ".join(f"{k}: {v}" for k, v in failures.items())
    fig.suptitle(head, fontsize=11)
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


def result_figure(result: Any, case: str | None = None, lines: int | str = "cells", points: bool = True) -> Any:
    """The picture of a :class:`thbcad.Result` (what ``Result.plot()`` returns): the parameter lines (images of
    the leaf-cell edges, cells filled by level, the input boundary in red) and the scaled Jacobian side by side.
    The title names ``case`` (default "thbcad map"), the method and the key figures (DOFs, levels, boundary
    error, min scaled Jacobian, regularity); for a CAD face (``result.frame``) the axes are the face plane's
    local coordinates and the title names the plane. A face split into patches (a result with ``patches``, e.g.
    :class:`thbcad.multipatch.MultiPatchResult`) is drawn whole: every patch, one colour scale. A
    :class:`matplotlib.figure.Figure` (no pyplot)."""
    fig, axes = new_axes(2, size=4.4)
    labels = axis_labels(result)
    parts = list(getattr(result, "patches", None) or [result])  # a face split into patches: all of them
    rings = [p.boundary.points if points and getattr(p, "boundary", None) is not None else None for p in parts]
    parameter_lines([p.spline for p in parts], axes[0], "parameter lines" if len(parts) == 1 else
                    f"parameter lines of {len(parts)} patches", lines=lines, points=rings, labels=labels)
    jacobian([p.spline for p in parts], axes[1], title_text="scaled Jacobian", labels=labels)
    if len(parts) == 1:
        head = title(case or "thbcad map", result.method, result, width=90)
    else:
        geometric = result.geometric_boundary_error
        head = title(case or "thbcad map", result.method, None, width=90, patches=len(parts),
                     dofs=int(result.dofs), boundary_error=float(result.boundary_error if geometric is None else geometric),
                     min_scaled_jacobian=float(result.min_scaled_jacobian),
                     regular="certified" if result.certified_regular else "NO certificate")
    if getattr(result, "frame", None) is not None:
        head += "\n" + _frame_text(result.frame)
    fig.suptitle(head, fontsize=9)
    fig.tight_layout()
    return fig


def result_png(result: Any, dpi: int = 90, **kwargs: Any) -> bytes:
    """:func:`result_figure` as PNG bytes (for Jupyter's ``Result._repr_png_``); ``kwargs`` go to it."""
    import io

    buf = io.BytesIO()
    result_figure(result, **kwargs).savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


# ---------------------------------------------------------------------------------- overview of many faces
def face_panel(spline: Any, per_cell: int | None = None) -> dict[str, np.ndarray]:
    """What :func:`overview_sheet` draws of one map, small and picklable (``thbcad convert`` makes it in the
    face's own process): ``xy`` (n, 2) mesh points, ``triangles`` (m, 3), ``sj`` (n,) scaled Jacobian at the
    points, ``outline`` (k, 2) the image of the square's boundary. No matplotlib needed."""
    from .export.mesh import mesh

    n = spline.space.num_leaf_cells
    k = per_cell or (3 if n < 300 else (2 if n < 3000 else 1))
    msh = mesh(spline, kind="quad", per_cell=k, refine_inverted=False)
    uv = _edge_uv(np.array([[0.0, 1.0, 0.0, 1.0]]), 100).reshape(-1, 2)
    outline = spline.evaluate(np.concatenate([uv, uv[:1]]))
    return {"xy": msh.points[:, :2].astype(np.float32), "triangles": msh.triangles().astype(np.int32),
            "sj": msh.point_data["scaled_jacobian"].astype(np.float32), "outline": outline.astype(np.float32)}


def overview_sheet(panels: Sequence[dict], heading: str = "", size: float = 2.0) -> Any:
    """One sheet of small panels, one per face: each its map's scaled Jacobian on the face (local coordinates of
    its plane), titled with its ``label`` (e.g. "face 3") and min SJ; one colour scale for all
    (:func:`colour_scale` of all panels' values), so the faces compare at a glance. A panel is a dict of
    :func:`face_panel` plus ``label`` (str), ``min_scaled_jacobian`` (float, the map's certified figure; shown
    in the title) and optionally ``ok`` (False: title in red). Returns a Figure."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.tri import Triangulation

    n = max(len(panels), 1)
    ncols = int(np.ceil(np.sqrt(n * 1.4)))
    nrows = int(np.ceil(n / ncols))
    size = min(size, 22.0 / ncols) if ncols > 8 else size
    fig = _figure((size * ncols + 1.2, size * nrows + 0.9))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    values = np.concatenate([np.asarray(p["sj"], dtype=float) for p in panels]) if panels else np.ones(1)
    cmap, norm, zero = colour_scale(values)
    for ax in axes:
        ax.set_axis_off()
    for ax, p in zip(axes, panels):
        xy = np.asarray(p["xy"], dtype=float)
        tri = Triangulation(xy[:, 0], xy[:, 1], np.asarray(p["triangles"]))
        ax.tripcolor(tri, np.asarray(p["sj"], dtype=float), shading="gouraud", cmap=cmap, norm=norm)
        o = np.asarray(p["outline"], dtype=float)
        ax.plot(o[:, 0], o[:, 1], color="0.35", lw=0.5)
        ax.set_aspect("equal")
        ax.autoscale_view()
        msj = p.get("min_scaled_jacobian")
        head = p.get("label", "") + ("" if msj is None else f"\nmin SJ {msj:.3f}")
        ax.set_title(head, fontsize=7, color="k" if p.get("ok", True) else "tab:red", pad=2)
    import textwrap

    width = max(size * ncols + 1.7, 6.5)
    lines = textwrap.wrap(heading, max(40, int(width * 13)), break_on_hyphens=False) if heading else []
    height = size * nrows + 0.4 + 0.2 * len(lines)
    fig.set_size_inches(width, height)
    bottom, top = 0.15 / height, 1 - (0.4 + 0.2 * len(lines)) / height
    fig.subplots_adjust(left=0.1 / width, right=1 - 1.6 / width, bottom=bottom, top=top, wspace=0.08, hspace=0.35)
    cax = fig.add_axes((1 - 1.35 / width, bottom + 0.05 * (top - bottom), 0.16 / width, 0.85 * (top - bottom)))
    sm = ScalarMappable(norm=norm, cmap=cmap)
    sm.set_array([])
    cb = fig.colorbar(sm, cax=cax, label="scaled Jacobian")
    if zero:
        _mark_zero(cb)
    if lines:
        fig.suptitle("\n".join(lines), fontsize=9, y=1 - 0.06 / height, va="top")
    return fig


def save(fig_or_ax: Any, path: str | os.PathLike, dpi: int = 110) -> str:
    """Write a figure (or the figure of an Axes) as PNG, atomically (:func:`thbcad.atomic.atomic_path`: a
    temporary beside the target, renamed over it), and close it; returns the path.

    A figure of this module is a plain ``Figure`` and needs no closing; one that pyplot manages (a script's
    ``plt.figure()``) is closed there, so that pyplot does not keep it alive."""
    import sys

    from matplotlib.figure import Figure

    from .atomic import atomic_path

    fig = fig_or_ax if isinstance(fig_or_ax, Figure) else fig_or_ax.figure
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    pyplot = sys.modules.get("matplotlib.pyplot")  # loaded only if the caller uses pyplot: never import it here
    if pyplot is not None:
        pyplot.close(fig)
    return path
