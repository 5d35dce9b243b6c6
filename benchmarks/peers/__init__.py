"""Peer comparison benchmarks (issue 8): thbcad against G+Smo (pygismo), nutils, splipy, OCC and gmsh.

The peers are *not* thbcad dependencies. Install them into a separate environment::

    python3 -m venv .venv-bench && . .venv-bench/bin/activate
    pip install -e . pygismo==26.9.0 nutils splipy gmsh

and run ``python benchmarks/run.py`` (everything) or ``python -m benchmarks.peers.run`` (the peers only).
A peer that is not importable, or fails on an input, is recorded as such; nothing here installs anything.

Shared helpers: timing medians, the machine and version record, the fixture list.
"""

from __future__ import annotations

import datetime
import importlib
import importlib.metadata
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT.parent / "shared" / "fixtures" / "gismo"
OUTLINES = ROOT.parent / "shared" / "fixtures" / "outlines"
RESULTS = ROOT / "benchmarks" / "results"

#: distributions whose versions every result records (None when not installed)
DISTRIBUTIONS = ("thbcad", "numpy", "scipy", "shapely", "pygismo", "nutils", "splipy", "gmsh",
                 "cadquery-ocp-novtk", "cadquery-ocp", "build123d")


def median_time(fn: Callable[[], object], repeat: int = 3) -> tuple[float, object]:
    """Median wall time of ``repeat`` calls and the last call's return value."""
    times, out = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def one_line(msg: str, n: int = 90) -> str:
    """A message fit for a markdown table cell."""
    return " ".join(str(msg).split())[:n].replace("|", "/")


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in DISTRIBUTIONS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def machine() -> dict[str, object]:
    model = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        uname = subprocess.run(["uname", "-a"], capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        uname = " ".join(platform.uname())
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "uname": uname,
        "nproc": os.cpu_count(),
        "cpu": model,
        "loadavg_at_start": load,
    }


def importable(module: str) -> str | None:
    """None when ``module`` imports, else the error message."""
    try:
        importlib.import_module(module)
        return None
    except Exception as exc:  # noqa: BLE001 - a broken peer install is a recorded result, not a crash
        return f"{type(exc).__name__}: {exc}"


def simply_connected_fixtures() -> list[Path]:
    """Every G+Smo fixture of paper-era/ and barrier-era/ that holds boundary curves of one loop (no holes).

    Files that hold a THB map instead of curves (indiana_thb, thbPuzzlePiece*) are not boundary inputs."""
    from thbcad.io.gismo_curves import read_curves

    out = []
    for folder in ("paper-era", "barrier-era"):
        for path in sorted((FIXTURES / folder).glob("*.xml")):
            try:
                cs = read_curves(path)
            except Exception:  # noqa: BLE001 - not a curve file
                continue
            if cs.num_loops == 1:
                out.append(path)
    return out


def outline_fixtures() -> list[Path]:
    """The twelve real outlines of ``../shared/fixtures/outlines/`` (``NAME.csv`` with ``NAME.json`` beside it),
    smallest tensor net first: the number of control points (n_south + n_north - 1 ...) of a tensor patch whose
    opposite sides share their knots, (distinct knots of sides 0 and 2) x (of sides 1 and 3), which is what
    the tensor peers' time and memory grow with (a peer that runs out of time on one outline is not tried on
    the larger ones)."""
    from benchmarks.peers.surfaces import load_sides, tensor_sides

    paths = [p for p in sorted(OUTLINES.glob("*.csv")) if not p.stem.endswith("_lonlat")]

    def size(p: Path) -> int:
        south, east, _, _ = tensor_sides(load_sides(p)[1])
        return south.num_control_points * east.num_control_points

    return sorted(paths, key=size)
