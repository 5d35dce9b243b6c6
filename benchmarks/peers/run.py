"""All peer comparisons in one call: THB evaluation (pygismo, nutils), parameterizations (splipy, OCC,
G+Smo, thbcad's methods) and quad meshes (gmsh) on the same inputs; results as JSON and a markdown fragment.

    python -m benchmarks.peers.run [--out benchmarks/results] [--quick]

Every part runs in its own subprocess (a crash of a compiled peer ends that part, not the run) with a time
limit; a part that fails or runs out of time is recorded with its message.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.peers import RESULTS, ROOT, machine, versions  # noqa: E402


def _subprocess_json(args: list[str], timeout: float) -> dict:
    """Run ``python -m <args> --json tmp`` and return the JSON it wrote, or {"error": ...}."""
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = f.name
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-X", "faulthandler", "-m", *args, "--json", out], cwd=str(ROOT), env=env,
                           capture_output=True, text=True, timeout=timeout)
        if p.returncode != 0:
            return {"error": f"exit code {p.returncode}: " + " | ".join(p.stderr.strip().splitlines()[-4:])[:600],
                    "seconds": time.perf_counter() - t0}
        res = json.loads(Path(out).read_text())
        res["seconds"] = time.perf_counter() - t0
        return res
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:.0f} s", "seconds": time.perf_counter() - t0}
    finally:
        Path(out).unlink(missing_ok=True)


def main(out_dir: Path = RESULTS, quick: bool = False, budget: float = 600.0) -> dict:
    from benchmarks.peers import parameterize

    t_start = time.perf_counter()
    res: dict = {"machine": machine(), "versions": versions()}
    points, repeat = (20_000, 1) if quick else (200_000, 3)
    res["thb_eval"] = _subprocess_json(["benchmarks.peers.thb_eval", "--points", str(points), "--repeat",
                                        str(repeat)], timeout=min(300.0, budget * 0.4))
    print(f"[peers] THB evaluation: {res['thb_eval'].get('seconds', 0):.0f} s", file=sys.stderr, flush=True)
    res["cad_faces"] = _subprocess_json(["benchmarks.peers.cad_faces", "--methods", "linear"],
                                        timeout=min(240.0, budget * 0.25))
    print(f"[peers] CAD faces: {res['cad_faces'].get('seconds', 0):.0f} s", file=sys.stderr, flush=True)
    left = budget - (time.perf_counter() - t_start)
    # parameterizations: per tool a budget share, per input a timeout
    with tempfile.TemporaryDirectory() as maps:
        os.environ["THBCAD_BENCH_MAPS"] = maps
        parameterize.MAPS_DIR = Path(maps)
        paths = parameterize.simply_connected_fixtures()
        t0 = time.perf_counter()
        par = {"inputs": [p.stem for p in paths], "grid": "401 x 401"}
        fast_budget = 45.0 if quick else 90.0
        par["tools"] = parameterize.run_tools(list(parameterize.tools()), paths, left, fast_budget=fast_budget,
                                              timeout=60.0, reserve=60.0)
        par["seconds"] = time.perf_counter() - t0
        res["parameterize"] = par
        t0 = time.perf_counter()
        res["mesh"] = parameterize.run_tool("mesh:gmsh-vs-thbcad", paths, timeout=30.0, budget=60.0)
        print(f"[peers] meshes: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    res["seconds"] = time.perf_counter() - t_start
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "peers.json").write_text(json.dumps(res, indent=1))
    md = render(res)
    (out_dir / "peers.md").write_text(md)
    return res


def render(res: dict) -> str:
    from benchmarks.peers import cad_faces, gmsh_mesh, parameterize, thb_eval

    m, v = res["machine"], res["versions"]
    parts = [f"Measured {m['date']} on `{m['uname']}`, {m['nproc']} cores ({m['cpu']}), load average at start "
             f"{m['loadavg_at_start']}; the machine is shared, so times are medians and ratios are taken within "
             "one run.", "",
             "Versions: " + ", ".join(f"{k} {x}" for k, x in v.items() if x) + "; not installed: "
             + (", ".join(k for k, x in v.items() if not x) or "none") + ".", "",
             "### THB evaluation and fitting", ""]
    te = res["thb_eval"]
    parts.append(thb_eval.markdown(te) if "error" not in te else f"THB evaluation failed: {te['error']}\n")
    parts += ["### Parameterizations", "", parameterize.markdown(res["parameterize"]), "### Quad meshes", "",
              gmsh_mesh.markdown(res["mesh"])]
    cf = res.get("cad_faces")
    if cf is not None:
        parts += ["### CAD faces (OCC Coons, gmsh transfinite)", "",
                  cad_faces.markdown(cf) if "error" not in cf else f"CAD faces failed: {cf['error']}\n"]
    parts += [f"Peer part of the run: {res['seconds']:.0f} s."]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--quick", action="store_true", help="20,000 points, one repetition")
    ap.add_argument("--budget", type=float, default=600.0, help="seconds for the whole peer part")
    a = ap.parse_args()
    r = main(a.out, a.quick, a.budget)
    print(render(r))
