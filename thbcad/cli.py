"""The ``thbcad`` command line (see README and ../shared/DESIGN.md for the contract).

Exit status: 0 success, 2 bad input or usage (one line on stderr), 3 a result was written but misses what was
asked.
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
        cells = space.leaf_cells()
        top = cells[:, 0].max()
        fine = cells[cells[:, 0] == top]
        nu, nv = space.level_shape(int(top))
        on = (fine[:, 1] == 0) | (fine[:, 2] == 0) | (fine[:, 1] == nu - 1) | (fine[:, 2] == nv - 1)
        space = space.refine(fine[on])
    return space


def cmd_info(args) -> int:
    from .splines.thb import THBSpace, THBSpline

    if args.input is None:
        print("built-in sample: the paper's Table 1 space (boundary refinement, 4 levels)")
        obj = _builtin_sample()
    else:
        obj = _read_any(args.input)
    if isinstance(obj, THBSpline):
        print(f"THB spline with values in R^{obj.dim}")
        obj = obj.space
    if isinstance(obj, THBSpace):
        print("\n".join(_describe_space(obj)))
        return EXIT_OK
    print(obj)
    return EXIT_OK


def _read_any(path: str):
    from .errors import FormatError

    lower = path.lower()
    if lower.endswith(".json"):
        from .io.json_format import load

        return load(path)
    if lower.endswith(".xml"):
        from .io.gismo import read_gismo

        return read_gismo(path)
    raise FormatError(f"{path}: unknown input type; give a .json (thbcad) or .xml (G+Smo) file")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="thbcad", description="THB-spline parameterizations of planar CAD faces")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    info = sub.add_parser("info", help="describe an input file (or the built-in sample)")
    info.add_argument("input", nargs="?", help="a .json THB file or G+Smo .xml; omit for the built-in sample")
    info.set_defaults(func=cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ThbcadError as exc:
        print(f"thbcad: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
