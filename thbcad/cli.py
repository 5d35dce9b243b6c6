"""The ``thbcad`` command line: ``parameterize``, ``convert``, ``info``, ``demo`` (see the README).

Exit status: 0 success, 2 bad input or usage or an output that cannot be written (one line on stderr, checked
before computing, nothing written), 3 a result was written but misses what was asked (convert: some face missed,
was refused, failed or timed out; parameterize --timeout: the time was up, nothing written), 130/143 interrupted
by SIGINT/SIGTERM (nothing half-written; convert writes the summary of the faces done).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .errors import ThbcadError

EXIT_OK, EXIT_BAD_INPUT, EXIT_MISSED = 0, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # usage errors: one line, status 2
        self.exit(EXIT_BAD_INPUT, f"thbcad: error: {message}\n")


def _describe_space(space) -> list[str]:
    p, q = space.degree
    lines = [
        f"bidegree        ({p}, {q})",
        f"levels          {space.num_levels}",
        f"functions       {space.num_functions}  per level {space.functions_per_level}",
        f"leaf cells      {space.num_leaf_cells}",
    ]
    nu, nv = space.tensor_shape(space.num_levels - 1)
    lines.append(f"tensor-product  {nu * nv} functions at the finest level ({nu} x {nv})")
    return lines


def _builtin_sample():
    """The paper's Table 1 space: bicubic, 4 x 4 elements, boundary cells refined three times."""
    from .splines.thb import THBSpace

    space = THBSpace(degree=(3, 3), elements=(4, 4))
    for _ in range(3):
        space = space.refine(space.finest_boundary_cells())
    return space


def _list_domains() -> int:
    from .domains import list_domains

    print(f"{'name':24s} {'difficulty':10s} {'method':9s} size (defaults)")
    for spec in list_domains():
        sizes = ", ".join(f"{k}={v}" for k, v in spec.defaults.items())
        print(f"{spec.name:24s} {spec.difficulty:10s} {spec.method:9s} {sizes}")
        print(f"{'':24s} {spec.description}")
    return EXIT_OK


def cmd_info(args) -> int:
    from .splines.thb import THBSpace, THBSpline

    if getattr(args, "domains", False):
        return _list_domains()
    if args.input is not None:
        _check_input(args.input)  # before any import of the CAD stack: a missing file is said at once
    if args.input is not None and args.input.lower().endswith(_CAD_SUFFIXES):
        return _info_cad(args.input)
    if args.input is None:
        print("built-in sample: the paper's Table 1 space (boundary refinement, 4 levels)")
        obj = _builtin_sample()
    else:
        obj = _read_any(args.input)
    if isinstance(obj, THBSpline):
        print(f"THB spline with values in R^{obj.dim}")
        if args.input.lower().endswith(".json"):
            from .splines.json_format import made_by

            source = made_by(args.input)
            if source is not None:
                asked = source.get("requested_method")
                print(f"method          {source.get('method')}"
                      + (f" (chosen by {asked})" if asked and asked != source.get("method") else ""))
        obj = obj.space
    if isinstance(obj, THBSpace):
        print("\n".join(_describe_space(obj)))
        return EXIT_OK
    from .geometry.curves import CurveSet

    if isinstance(obj, CurveSet):
        print("\n".join(_describe_curves(obj)))
        return EXIT_OK
    print(obj)
    return EXIT_OK


def _describe_curves(cs) -> list[str]:
    """``thbcad info`` of a G+Smo curve file: its loops (the first the outer one, the others holes)."""
    import numpy as np

    holes = cs.num_loops - 1
    lines = [f"G+Smo curves ({cs.kind or 'curves'}): the outer boundary"
             + (f" and {holes} hole{'s' if holes != 1 else ''}" if holes else ", no holes")]
    for k, loop in enumerate(cs.loops):
        degrees = sorted({int(c.degree) for c in loop})
        rational = sum(c.weights is not None for c in loop)
        lines.append(f"{'outer loop' if k == 0 else f'hole {k}':<16}{len(loop)} curve{'s' if len(loop) != 1 else ''}, "
                     f"degree {'/'.join(map(str, degrees))}, {sum(len(c.control_points) for c in loop)} control "
                     f"points" + (f", {rational} rational" if rational else ""))
    pts = np.vstack([c.control_points for loop in cs.loops for c in loop])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lines.append(f"{'control box':<16}x {lo[0]:.6g} .. {hi[0]:.6g}, y {lo[1]:.6g} .. {hi[1]:.6g}")
    lines += [f"{'note':<16}{n}" for n in cs.notes]
    return lines


_CAD_SUFFIXES = (".step", ".stp", ".brep", ".brp")


def _info_cad(path: str) -> int:
    """``thbcad info MODEL.step``: one line per face (thbcad.cad.describe_faces)."""
    from .cad import describe_faces

    rows = describe_faces(path)
    print(f"{'face':>5} {'surface':<18} {'planar':<6} {'holes':>5} {'edges':>5} {'corners':>7} {'area':>12}  plan")
    for r in rows:
        if "error" in r:
            print(f"{r['index']:>5} error: {r['error']}")
            continue
        plan = ("candidate" if r["ok"] else f"split: {r['patches']} patches" if "patches" in r
                else f"split refused: {r['layout_error']}" if "layout_error" in r else "-")
        print(f"{r['index']:>5} {r['surface']:<18} {'yes' if r['planar'] else 'no':<6} {r['holes']:>5} "
              f"{r['edges']:>5} {r['corners']:>7} {r['area']:>12.6g}  {plan}")
    ok = sum(bool(r.get("ok")) for r in rows)
    split = [r for r in rows if "patches" in r]
    print(f"{len(rows)} faces, {sum(bool(r.get('planar')) for r in rows)} planar, "
          f"{sum(r.get('holes', 0) > 0 for r in rows)} with holes, {ok} single-patch candidates, "
          f"{len(split)} planar face{'s' if len(split) != 1 else ''} with holes to split into "
          f"{sum(r['patches'] for r in split)} patches")
    return EXIT_OK


def _check_input(path: str) -> None:
    """The input must be an existing, readable file (before any computing)."""
    import os

    from .errors import FormatError

    if not os.path.exists(path):
        raise FormatError(f"{path}: no such file")
    if os.path.isdir(path):
        raise FormatError(f"{path}: is a folder; give a file")
    if not os.access(path, os.R_OK):
        raise FormatError(f"{path}: permission denied; make the file readable")


def cmd_convert(args) -> int:
    """``thbcad convert MODEL -o OUTDIR``: every selected face (thbcad.convert). Exit 0 when every selected
    face met the tolerance and is certified regular, 3 when any missed, was refused, failed or timed out (the
    last line of the table counts them), 2 for unreadable input, bad options or an output folder that cannot
    be used (checked before computing), 130/143 when interrupted (the summary of the faces done written)."""
    from .cad.sampling import check_sample_tolerance
    from .convert import ConvertOptions, convert, format_table, parse_formats
    from .errors import FormatError

    _check_input(args.input)
    if args.workers < 1:
        raise FormatError(f"--workers {args.workers}: give a positive number")
    options = ConvertOptions(method=args.method, degree=args.degree, tol=args.tol, max_levels=args.max_levels,
                             formats=parse_formats(args.format), mesh_kind=args.mesh_kind,
                             sample_tolerance=None if args.sample_tol is None
                             else check_sample_tolerance(args.sample_tol, "--sample-tol"),
                             exact=not args.no_exact, coons="coons" in args.compare, kinks=not args.no_kinks,
                             split=not args.no_split, improve=args.improve)
    run = convert(args.input, args.output, args.faces, options, workers=args.workers, scheduler=args.scheduler,
                  progress=not args.quiet, face_timeout=_timeout(args.face_timeout, "--face-timeout"),
                  overwrite=args.overwrite, plot=args.plot)
    print(format_table(run))
    return EXIT_OK if run.ok else EXIT_MISSED


def _timeout(value: float | None, what: str) -> float | None:
    import math

    from .errors import FormatError

    if value is None or value == 0:
        return None
    if not (math.isfinite(value) and value > 0):
        raise FormatError(f"{what} {value:g}: give a positive number of seconds (0: no limit)")
    return float(value)


def _read_any(path: str):
    from .errors import FormatError

    lower = path.lower()
    if lower.endswith(".json"):
        from .splines.json_format import load

        return load(path)
    if lower.endswith(".xml"):
        from .io.gismo import read_gismo

        return read_gismo(path)
    raise FormatError(f"{path}: unknown input type; give a .json (thbcad map) or .xml (G+Smo) file, or a CAD model "
                      f"({', '.join(_CAD_SUFFIXES)})")


def _parse_corners(text: str | None):
    from .errors import BoundaryError

    if text is None or text.strip().lower() == "auto":
        return None
    try:
        values = [int(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        raise BoundaryError(f"--corners {text!r}: give four comma-separated integers I,J,K,L") from None
    if len(values) != 4:
        raise BoundaryError(f"--corners {text!r}: give exactly four indices I,J,K,L, not {len(values)}")
    return values


def _parse_weights(text: str | None):
    """``u=0,l=0,o=0,s=1,e=0.001`` -> dict; ``auto`` stays a string; None stays None."""
    from .errors import ParameterizationError

    if text is None or text.strip().lower() == "auto":
        return None if text is None else "auto"
    weights = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip().lower()
        try:
            if not sep or key not in ("u", "l", "o", "s", "e"):
                raise ValueError
            weights[key] = float(value)
        except ValueError:
            raise ParameterizationError(
                f"--weights {text!r}: give name=value pairs with names u, l, o, s, e (e.g. s=1,e=0.001) "
                "or 'auto'") from None
    return weights


def cmd_demo(args) -> int:
    from .demo import run_demo

    return EXIT_OK if run_demo(args.outdir)["ok"] else EXIT_MISSED


METHOD_CHOICES = ["auto", "linear", "nonlinear", "indirect"]
METHOD_HELP = ("auto (default: linear (where its kink lines fold it and no split follows, linear without them too), "
               "then the nonlinear improvement and the indirect method, the latter on a time "
               "budget, only while the map is not certified with a min scaled Jacobian of at least 0.05; keeps the "
               "best map and reports the method that made it), linear (the fastest), nonlinear (Gauss-Newton on "
               "quality functionals), indirect (harmonic map by BEM)")
IMPROVE_HELP = ("--improve: run the quality stage on the method's certified map (inner control points moved to raise "
                "the certified min scaled Jacobian and the uniformity of det J, boundary kept bit for bit, kept only "
                "if the certified bound does not fall; at most 20 iterations, about the map's own time; with --improve on "
                "every patch of a split face too); --no-improve: the method's map as it is. Default: the stage runs "
                "for --method auto on a single-patch map only")
NO_KINKS_HELP = "no C0 knot lines at sharp kinks inside sides (by default the linear method follows each one)"
NO_SPLIT_HELP = ("one patch only: refuse a face with holes (exit 2) instead of splitting it into conforming "
                 "four-sided patches, each its own THB map (the default), and with --method auto keep the single "
                 "patch where it has a reflex corner or is not certified (by default such a face is split too)")


def cmd_parameterize(args) -> int:
    """``thbcad parameterize``: everything is checked before computing (the input, every output path, the
    settings); the outputs are written to temporaries beside their targets and renamed at the end, all or none.
    ``--timeout``: the computation runs in a child process, stopped when the time is up (exit 3, nothing
    written)."""
    import os

    from .atomic import check_writable, staged_paths
    from .convert import run_in_child
    from .errors import FormatError
    from .methods.options import DEFAULT_MAX_LEVELS, FitOptions, IndirectOptions
    from .outputs import check_output

    _check_input(args.input)
    for out in args.output:
        check_output(out)
    if args.report is not None and not args.report.lower().endswith(".json"):
        raise FormatError(f"--report {args.report}: the report is JSON; give a .json path")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise FormatError(f"--plot {args.plot}: the figure is a PNG; give a .png path")
    targets = [*args.output, *(x for x in (args.report, args.plot) if x is not None)]
    seen: set[str] = set()
    for target in targets:
        key = os.path.realpath(target)
        if key in seen or key == os.path.realpath(args.input):
            raise FormatError(f"{target}: given twice (or it is the input); give each output its own path")
        seen.add(key)
        option = "--report " if target is args.report else ("--plot " if target is args.plot else "")
        check_writable(target, option + target)
    if args.max_levels is None:
        args.max_levels = DEFAULT_MAX_LEVELS
    FitOptions(degree=args.degree, tol=args.tol, max_levels=args.max_levels, box=args.box)  # refuses bad ones
    IndirectOptions(bem_elements=args.bem_elements)  # refuses 0 and negative numbers
    timeout = _timeout(args.timeout, "--timeout")
    args.corners = _parse_corners(args.corners)
    args.weights = _parse_weights(args.weights)
    try:
        with staged_paths(targets) as temps:
            if timeout is None:
                code, line = _parameterize_job(args, temps)
            else:
                code, line = run_in_child(_parameterize_job, (args, temps), timeout, _PARAMETERIZE_PRELOAD)
    except TimeoutError:
        print(("" if args.quiet else "\n") + f"thbcad: timeout: no result within --timeout {timeout:g} s; nothing written (raise --timeout, "
              "lower --max-levels or try --method linear)", file=sys.stderr)
        return EXIT_MISSED
    if line:
        print(line, file=sys.stderr)
    return code


#: the fork server of ``parameterize --timeout`` preloads nothing: it starts at once and the child (one) imports
#: what it needs itself, so that an interrupt is never held back while a preload runs
_PARAMETERIZE_PRELOAD: tuple[str, ...] = ()


def _parameterize_job(args, temps: dict[str, str]) -> tuple[int, str | None]:
    """Compute the map and write every output to its temporary (``temps``: target -> temporary): (exit
    status, the summary line or None with --quiet). The progress bar starts with the first solve, so that an
    error found in the input is the only line on stderr."""
    import json
    import os
    import warnings

    from .api import parameterize
    from .outputs import write_result

    bar = None

    def show_progress(entry):
        nonlocal bar
        if bar is None:
            import threading

            from tqdm import tqdm

            tqdm.set_lock(threading.RLock())  # not tqdm's multiprocessing lock: a killed child would leak it
            bar = tqdm(desc=f"thbcad {args.method}", unit="iter", file=sys.stderr, leave=True, dynamic_ncols=True)
        bar.set_postfix_str(f"levels={entry.levels} dofs={entry.dofs} fit_error={entry.fit_error:.2e}", refresh=False)
        bar.update(1)

    try:
        with warnings.catch_warnings():
            if args.force:
                warnings.simplefilter("ignore")
            result = parameterize(
                args.input, method=args.method, degree=args.degree, tol=args.tol, max_levels=args.max_levels,
                lam=args.lam, functional=args.functional, corners=args.corners, force=args.force,
                callback=None if args.quiet else show_progress, face=args.face, weights=args.weights,
                max_iter=args.max_iter, untangle=args.untangle, bem_elements=args.bem_elements,
                kinks=not args.no_kinks, box=args.box, split=False if args.no_split else (True if args.split else None),
                improve=args.improve, samples_of_curves=args.samples_of_curves)
    finally:
        if bar is not None:
            bar.close()
    for out in args.output:
        write_result(result, temps[out])
    if args.report is not None:
        from .atomic import write_text

        write_text(temps[args.report], json.dumps(result.report(), indent=2))
    if args.plot is not None:
        from .plot import result_figure

        result_figure(result, os.path.basename(args.input)).savefig(temps[args.plot], format="png", dpi=100)
    code = EXIT_OK if result.ok else EXIT_MISSED
    if args.quiet:
        return code, None
    from .methods.improve import describe

    multipatch = getattr(result, "is_multipatch", False)
    stage = describe(result.improvement if multipatch else result.details.get("improvement"))
    stage = "" if stage is None else f"; {stage}"
    if multipatch:
        return code, "thbcad: " + result.summary() + stage
    q = result.quality
    box = "axis-aligned" if result.box == "axis" else "oriented"
    return code, (
        f"thbcad: {result.method}: levels {result.levels}, dofs {result.dofs} (tensor product "
        f"{result.tensor_product_dofs}), boundary error {q.boundary_figures()} of the {box} box diagonal "
        f"(tol {result.tol:g}, {result.tolerance_verdict}, {_loop_stop(result.stopped_by)}), "
        f"{'certified regular' if q.certified_regular else ('regular by sampling, not certified' if q.regular else 'NOT regular')}"
        f", min scaled Jacobian {q.min_scaled_jacobian:.3g}, {result.seconds:.2f} s" + stage
        + ("" if result.analysis_warning is None else f"; {result.analysis_warning}"))


def _loop_stop(stopped_by: str) -> str:
    """Why the adaptive loop stopped, for the summary line: its "tolerance" is the fit residual at the samples
    it fits (the verdict beside it is the tolerance's, by the geometric figure on a polyline)."""
    return "the loop's fit residual within tol" if stopped_by == "tolerance" else f"stopped by {stopped_by}"


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="thbcad", description="THB-spline parameterizations of planar CAD faces")
    parser.add_argument("--version", action="version", version=f"thbcad {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    info = sub.add_parser("info", help="describe an input file (or the built-in sample)")
    info.add_argument("input", nargs="?", help="a .json THB file, G+Smo .xml, or a .step/.stp/.brep model (its "
                      "faces); omit for the built-in sample")
    info.add_argument("--domains", action="store_true", help="list the built-in sample domains (thbcad.domains)")
    info.set_defaults(func=cmd_info)

    par = sub.add_parser("parameterize", help="compute a THB-spline parameterization of a planar domain",
                         description="Compute a THB-spline map of a planar domain. Exit status: 0 the map meets "
                         "--tol and is certified regular; 3 the outputs were written but miss that (the report "
                         "says what), or --timeout was reached (nothing written); 2 bad input, settings or an "
                         "output that cannot be written (one line on stderr, checked before computing, nothing "
                         "written); 130/143 interrupted (nothing written). The outputs are written all or none.")
    par.add_argument("input", help="boundary: .csv/.txt points (x,y a line), G+Smo .xml curves, or a "
                     ".step/.stp/.brep model with --face")
    par.add_argument("-o", "--output", action="append", required=True, metavar="OUTPUT",
                     help="output file, by ending: .json (thbcad), .xml (G+Smo THBSpline2), .step (B-spline "
                     "patches in the face's plane), .vtu/.vtk/.xdmf/.msh/.ply/.obj/.glb (meshes); repeatable")
    par.add_argument("--face", type=int, default=None, metavar="N",
                     help="face of a STEP/BREP model (0-based, see thbcad info MODEL; default 0)")
    par.add_argument("--method", default="auto", choices=METHOD_CHOICES, help=METHOD_HELP)
    par.add_argument("--weights", default=None, metavar="u=0,l=0,o=0,s=1,e=0.001",
                     help="nonlinear: weights of the functionals (default s=1,e=0.001), or 'auto' for a schedule")
    par.add_argument("--max-iter", type=int, default=90, help="nonlinear: Gauss-Newton iterations (default 90)")
    par.add_argument("--untangle", type=float, default=None, metavar="W",
                     help="nonlinear: weight of the term penalising small or negative det J")
    par.add_argument("--improve", action=argparse.BooleanOptionalAction, default=None, help=IMPROVE_HELP)
    par.add_argument("--bem-elements", type=int, default=None, metavar="N",
                     help="indirect: boundary elements of the BEM (default from the boundary's size)")
    par.add_argument("--degree", type=int, default=3, help="bidegree p (default 3)")
    par.add_argument("--tol", type=float, default=1e-5,
                     help="boundary error tolerance relative to the bounding-box diagonal (default 1e-5); refused "
                          "(exit 2) when tol x diagonal is below 8 units in the last place of the largest coordinate")
    par.add_argument("--max-levels", type=int, default=None, help="most levels of the hierarchy (default 12)")
    par.add_argument("--lambda", dest="lam", type=float, default=None,
                     help="weight of the functional, dimensionless (default 1e-10)")
    par.add_argument("--functional", choices=["length", "uniformity"], default="uniformity",
                     help="Q_l (parametric length) or Q_u (thin plate, default)")
    par.add_argument("--corners", default=None, metavar="I,J,K,L",
                     help="0-based indices of the points going to (0,0), (1,0), (1,1), (0,1); default automatic")
    par.add_argument("--box", choices=["axis", "oriented"], default="axis",
                     help="the bounding box whose diagonal the boundary error and --tol refer to: axis (default, "
                          "the paper's measure) or oriented (the minimum rotated rectangle: the same for a rotated "
                          "input); the report's boundary_error_box says which")
    par.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                     help="stop the computation after this many seconds (exit 3, nothing written); default no limit")
    par.add_argument("--report", default=None, metavar="REPORT.json", help="write the JSON report here")
    par.add_argument("--plot", default=None, metavar="FIGURE.png",
                     help="write a PNG of the map: parameter lines and the scaled Jacobian (colour scale from the "
                          "values; 0 marked if some are not positive), in the face plane's local coordinates for "
                          "a CAD face")
    par.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    par.add_argument("--force", action="store_true", help="accept a reflex corner (warning instead of error)")
    par.add_argument("--samples-of-curves", action="store_true",
                     help="the points of a .csv/.txt sample smooth curves (a digitised contour), not the polyline "
                          "through them: the map is judged by its residual at them and against their polyline "
                          "only beyond the curves' estimated sagitta (default: the points are the polyline)")
    par.add_argument("--no-kinks", action="store_true",
                     help=NO_KINKS_HELP)
    splitting = par.add_mutually_exclusive_group()
    splitting.add_argument("--no-split", action="store_true", help=NO_SPLIT_HELP)
    splitting.add_argument("--split", action="store_true",
                           help="split any face into conforming four-sided patches, holes or not (a face whose "
                                "single patch folds, a boundary with many sharp corners)")
    par.set_defaults(func=cmd_parameterize)

    demo = sub.add_parser("demo", help="the whole pipeline on a built-in build123d face; no input file")
    demo.add_argument("outdir", nargs="?", default="thbcad-demo", help="folder for STEP, VTU, PNG and report")
    demo.set_defaults(func=cmd_demo)
    con = sub.add_parser("convert", help="parameterize every selected face of a STEP/BREP model",
                         description="Parameterize every selected face of a STEP/BREP model into OUTDIR. Exit "
                         "status: 0 every selected face met the tolerance and is certified regular; 3 any face "
                         "missed that, was refused, failed or timed out (the table's last line counts them); 2 bad "
                         "input or options, or an OUTDIR that cannot be used (checked before computing, nothing "
                         "written); 130/143 interrupted by SIGINT/SIGTERM (summary.json of the faces done, marked "
                         "interrupted).")
    con.add_argument("input", help="a .step/.stp/.brep model")
    con.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                     help="folder for face_<i>.* files, MODEL.vtm (a ParaView collection of the faces' VTU "
                          "files), timings.json and summary.json (written last, listing this run's files); created "
                          "if absent, refused if not empty unless --overwrite")
    con.add_argument("--faces", default="all", help="all (default), planar, largest, or indices N,M,...")
    con.add_argument("--format", default="step,vtu,json",
                     help="outputs per face: step,vtu,vtk,xdmf,msh,ply,obj,glb,json,xml (default step,vtu,json)")
    con.add_argument("--method", default="auto", choices=METHOD_CHOICES, help=METHOD_HELP)
    con.add_argument("--improve", action=argparse.BooleanOptionalAction, default=None, help=IMPROVE_HELP)
    con.add_argument("--degree", type=int, default=3, help="bidegree p (default 3)")
    con.add_argument("--tol", type=float, default=1e-5, help="boundary error tolerance (default 1e-5)")
    con.add_argument("--max-levels", type=int, default=12, help="most levels of the hierarchy (default 12)")
    con.add_argument("--sample-tol", default=None, metavar="REL",
                     help="boundary sampling tolerance: largest deviation of the sampled polygon from the edges, "
                          "relative to the face size (1e-7 to 0.1; default 1e-3, and for a face split into "
                          "patches a quarter of --tol where that is smaller)")
    con.add_argument("--no-exact", action="store_true",
                     help="sample every side, even where the CAD edges are lines or B-splines the map could keep "
                          "exactly")
    con.add_argument("--mesh-kind", choices=["quad", "triangle"], default="quad", help="mesh elements")
    con.add_argument("--compare", action="append", default=[], choices=["coons"],
                     help="also compare each map with OCC's Coons patch of the same boundary curves (columns "
                          "'Coons min SJ', 'Coons mean SJ'; off by default: it can take 40%% of a run)")
    con.add_argument("--plot", default=None, metavar="SHEET.png",
                     help="write one overview sheet of all faces with a map: a small panel per face (its scaled "
                          "Jacobian, face number, min SJ) on one colour scale")
    con.add_argument("--no-kinks", action="store_true",
                     help=NO_KINKS_HELP)
    con.add_argument("--no-split", action="store_true", help=NO_SPLIT_HELP)
    con.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    con.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run the faces on a dask.distributed scheduler (pip install 'thbcad[dask]')")
    con.add_argument("--face-timeout", type=float, default=300.0, metavar="SECONDS",
                     help="time budget of one face (default 300; 0: no limit): a face still running then is "
                          "stopped and recorded as timeout, and the run goes on")
    con.add_argument("--overwrite", action="store_true",
                     help="write into a folder that is not empty (replacing the files of an earlier convert); "
                          "without it a non-empty OUTDIR is refused")
    con.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    con.set_defaults(func=cmd_convert)
    return parser


def _negative_values_joined(argv: list[str]) -> list[str]:
    """``--corners -1,2,3,4`` -> ``--corners=-1,2,3,4`` (argparse would take the value for an option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] == "--corners" and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1] != "--":
            out.append(f"--corners={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from .atomic import Interrupted, interrupts_raise

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:  # bare `thbcad`: what it can do, not an error
        parser.print_help()
        return EXIT_OK
    args = parser.parse_args(_negative_values_joined(argv))
    try:
        with interrupts_raise():  # before the heavy imports of the commands: Ctrl-C never gives a traceback
            return args.func(args)
    except ThbcadError as exc:
        print(f"thbcad: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (Interrupted, KeyboardInterrupt) as exc:
        stop = exc if isinstance(exc, Interrupted) else Interrupted(2)
        if stop.run is not None:
            from .convert import format_table

            print(format_table(stop.run))
        print(f"thbcad: interrupted by {stop.name}"
              + (f"; the summary of the faces done is in {stop.run.outdir}/summary.json" if stop.run else
                 "; nothing written"), file=sys.stderr)
        return stop.exit_status
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        sys.stderr.close()
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
