"""Every benchmark in one command, under 15 minutes on a 2-core machine:

    python benchmarks/run.py [--budget 870] [--quick]

1. each ``benchmarks/bench_*.py`` script in its own subprocess (settings reduced where the defaults would
   not fit the budget, see SCRIPTS; scripts not listed there run with their defaults and a 60 s limit),
   stdout captured, with a time limit each;
2. the peer comparisons (:mod:`benchmarks.peers.run`: THB evaluation against pygismo and nutils,
   parameterizations against splipy, OCC, G+Smo, quad meshes against gmsh), where the peers are installed
   (``.venv-bench``, see benchmarks/peers/__init__.py); what is missing is recorded, not fatal.

Writes ``benchmarks/results/results.json`` (everything, with the date, the machine and every version) and
``benchmarks/results/results.md`` (the fragment for BENCHMARKS.md: script outputs and the peer tables).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from benchmarks.peers import RESULTS, ROOT, machine, versions  # noqa: E402

#: script -> (arguments, time limit in s). Reduced sizes keep the whole run inside the budget.
SCRIPTS = {
    "bench_thb.py": ([], 150),
    "bench_linear.py": (["--repeat", "1"], 60),
    "bench_nonlinear.py": (["--iters", "2", "--sizes", "324", "1024", "2500"], 150),
    "bench_bem.py": (["--reps", "1", "--sizes", "250", "500", "1000"], 90),
    "bench_indirect.py": ([], 90),
    # the fixture table of BENCHMARKS.md at a coarse tolerance (full: bench_indirect_fixtures.py, about 4 min)
    "bench_indirect_fixtures.py": (["1e-2", "4"], 120),
    # full size (about 20-30 min here): python benchmarks/bench_scaling.py
    "bench_scaling.py": (["--max-samples", "3162", "--max-waves", "4", "--nonlinear-max-samples", "316",
                          "--nonlinear-max-waves", "2", "--cap", "20", "--out", "benchmarks/results/reduced"], 150),
}


#: time limit of a bench_*.py script not listed in SCRIPTS (run with its defaults)
DEFAULT_LIMIT = 60


def run_script(name: str, args: list[str], limit: float) -> dict:
    path = HERE / name
    if not path.exists():
        return {"ok": False, "error": "script absent", "seconds": 0.0}
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, str(path), *args], cwd=str(ROOT), env=env, capture_output=True,
                           text=True, timeout=limit)
        rec = {"ok": p.returncode == 0, "returncode": p.returncode, "stdout": p.stdout[-20000:],
               "stderr": p.stderr[-3000:] if p.returncode else ""}
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        rec = {"ok": False, "error": f"timeout after {limit:.0f} s", "stdout": out[-20000:]}
    rec["seconds"] = time.perf_counter() - t0
    rec["args"] = args
    return rec


def main(budget: float = 870.0, quick: bool = False, out_dir: Path = RESULTS) -> dict:
    t_start = time.perf_counter()
    res: dict = {"machine": machine(), "versions": versions(), "scripts": {}}
    script_share = 0.4 * budget
    found = sorted(p.name for p in HERE.glob("bench_*.py"))
    plan = {n: SCRIPTS[n] for n in SCRIPTS if n in found}
    plan.update({n: ([], DEFAULT_LIMIT) for n in found if n not in SCRIPTS})  # scripts added later: defaults
    for name, (args, limit) in plan.items():
        used = time.perf_counter() - t_start
        left = script_share - used
        if left < 10:
            res["scripts"][name] = {"ok": False, "error": "skipped: script share of the budget used up"}
            continue
        res["scripts"][name] = r = run_script(name, args, min(limit, left))
        print(f"[run] {name}: {'ok' if r['ok'] else r.get('error', 'failed')} ({r['seconds']:.0f} s)",
              file=sys.stderr, flush=True)
    from benchmarks.peers import run as peers_run

    left = budget - (time.perf_counter() - t_start) - 20
    try:
        res["peers"] = peers_run.main(out_dir, quick=quick, budget=max(60.0, left))
    except Exception as exc:  # noqa: BLE001 - recorded
        res["peers"] = {"error": f"{type(exc).__name__}: {exc}"}
    res["seconds"] = time.perf_counter() - t_start
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(res, indent=1))
    (out_dir / "results.md").write_text(render(res))
    return res


def render(res: dict) -> str:
    lines = [f"## Benchmark run ({res['machine']['date']}, {res['seconds']:.0f} s in all)", ""]
    for name, r in res["scripts"].items():
        status = "ok" if r.get("ok") else f"FAILED ({r.get('error') or 'exit ' + str(r.get('returncode'))})"
        lines += [f"### {name} {' '.join(r.get('args', []))}: {status}, {r.get('seconds', 0):.0f} s", "", "```",
                  (r.get("stdout") or "").strip(), "```", ""]
        if r.get("stderr"):
            lines += ["stderr (tail):", "```", r["stderr"].strip()[-1500:], "```", ""]
    p = res.get("peers", {})
    if "error" in p:
        lines.append(f"Peer comparison failed: {p['error']}")
    else:
        from benchmarks.peers import run as peers_run

        lines += ["## Peer comparison", "", peers_run.render(p)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=float, default=870.0, help="seconds for everything (default 870)")
    ap.add_argument("--quick", action="store_true", help="peers: 20,000 points, one repetition")
    a = ap.parse_args()
    r = main(a.budget, a.quick)
    print(render(r))
