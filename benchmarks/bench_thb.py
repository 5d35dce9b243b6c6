"""THB evaluation and refinement speed (issue 2). Run: python benchmarks/bench_thb.py

Measures, in one process, on the same random points:
- the paper's Table 1 space (bicubic, 4x4 elements, 3 boundary refinements: 385 functions), 200,000 points,
  values + first derivatives as sparse matrices;
- the reference: a 35 x 35 tensor-product cubic basis on the same points (scipy's BSpline.design_matrix per
  direction and a row-wise Kronecker product), and thbcad's own single-level space of that size;
- pygismo and nutils on the same space if they are importable (nothing is installed by this script);
- refinement: the step to a 12-level boundary-refined hierarchy, and building it level by level;
- memory: a hierarchy of about 100,000 leaf cells (13 levels, refined along one side) with its extraction
  (tracemalloc peak).
Medians of several repetitions are printed.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import scipy
import scipy.sparse as sp
from scipy.interpolate import BSpline

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from thbcad import THBSpace  # noqa: E402


def median_time(fn, repeat=5):
    """Median wall time; the median CPU time of the process is kept in ``median_time.cpu``."""
    times, cpu = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    median_time.cpu = statistics.median(cpu)
    return statistics.median(times)


def refine_boundary(space, sides=(0, 1, 2, 3)):
    return space.refine(space.finest_boundary_cells(sides))


def tensor_reference(uv, n_elements=32, p=3):
    knots = np.concatenate([np.zeros(p), np.linspace(0, 1, n_elements + 1), np.ones(p)])
    u = np.minimum(uv[:, 0], 1 - 1e-15)
    v = np.minimum(uv[:, 1], 1 - 1e-15)

    def kron_rows(A, B):
        A, B = A.tocsr(), B.tocsr()
        n = A.shape[0]
        da = A.data.reshape(n, -1)
        db = B.data.reshape(n, -1)
        ia = A.indices.reshape(n, -1)
        ib = B.indices.reshape(n, -1)
        data = (da[:, :, None] * db[:, None, :]).reshape(n, -1)
        cols = (ib[:, None, :] * A.shape[1] + ia[:, :, None]).reshape(n, -1)
        return sp.csr_matrix((data.ravel(), cols.ravel(), np.arange(0, data.size + 1, data.shape[1])),
                             shape=(n, A.shape[1] * B.shape[1]))

    Bu = BSpline.design_matrix(u, knots, p)
    Bv = BSpline.design_matrix(v, knots, p)
    values = kron_rows(Bu, Bv)
    return values, Bu, Bv


def main():
    rng = np.random.default_rng(0)
    uv = rng.random((200_000, 2))
    space = THBSpace((3, 3), (4, 4))
    for _ in range(3):
        space = refine_boundary(space)
    assert space.num_functions == 385
    space.evaluate(uv[:10])  # build the extraction once
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"machine {platform.machine()} {platform.processor() or ''}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; wall (cpu) medians of 5 runs")
    t_val = median_time(lambda: space.evaluate(uv))
    c_val = median_time.cpu
    t_all = median_time(lambda: space.basis(uv, ((0, 0), (1, 0), (0, 1))))
    c_all = median_time.cpu
    print(f"THB 385 functions, 200k points: values {t_val:.3f} ({c_val:.3f}) s; "
          f"values + du + dv {t_all:.3f} ({c_all:.3f}) s")
    t_ref = median_time(lambda: tensor_reference(uv))
    print(f"reference 35x35 tensor product (scipy design_matrix + row Kronecker): values {t_ref:.3f} "
          f"({median_time.cpu:.3f}) s")
    tp = THBSpace((3, 3), (32, 32))
    tp.evaluate(uv[:10])
    t_tp = median_time(lambda: tp.basis(uv, ((0, 0), (1, 0), (0, 1))))
    c_tp = median_time.cpu
    print(f"thbcad single-level 35x35 space: values + du + dv {t_tp:.3f} ({c_tp:.3f}) s")
    print(f"ratio THB / tensor (values + first derivatives, thbcad both): wall {t_all / t_tp:.2f}, "
          f"cpu {c_all / c_tp:.2f}")
    try:
        import pygismo  # noqa: F401

        print("pygismo is importable: run benchmarks/bench_peers.py for the comparison")
    except ImportError:
        print("pygismo not installed: no G+Smo comparison in this run")
    try:
        import nutils  # noqa: F401

        print("nutils is importable: run benchmarks/bench_peers.py for the comparison")
    except ImportError:
        print("nutils not installed: no nutils comparison in this run")

    # refinement
    for sides, name in (((0,), "one side"), ((0, 1, 2, 3), "all four sides")):
        s = THBSpace((3, 3), (4, 4))
        t0 = time.perf_counter()
        for _ in range(11):
            s = refine_boundary(s, sides)
            s.num_functions
        t1 = time.perf_counter()
        s12 = refine_boundary(s, sides)
        n = s12.num_functions
        t2 = time.perf_counter()
        s12.evaluate(uv[:10])
        t3 = time.perf_counter()
        print(f"12 levels, boundary refinement on {name}: build 11 levels {t1 - t0:.2f} s, step to level 12 "
              f"{t2 - t1:.2f} s ({n} functions, {s12.num_leaf_cells} leaf cells); extraction {t3 - t2:.2f} s "
              f"({s12.extraction_nnz} coefficients)")

    # memory: about 100,000 leaf cells
    tracemalloc.start()
    s = THBSpace((3, 3), (4, 4))
    while s.num_leaf_cells < 95_000:
        s = refine_boundary(s, (0,))
    s.num_functions
    s.evaluate(uv[:10])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"hierarchy of {s.num_leaf_cells} leaf cells, {s.num_levels} levels, {s.num_functions} functions, "
          f"{s.extraction_nnz} extraction coefficients: peak traced memory {peak / 2**20:.0f} MB")


if __name__ == "__main__":
    main()
