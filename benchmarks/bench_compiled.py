"""Microseconds per point of the numpy kernels and of their compiled (numba) ports.

For the letter U of Fig. 4 (a SampledCurve of 1000 points), the deforming saddle of
eq. (55) (t = 10 s) and the figure-eight of eq. (54): the closest point alone
(``projection.project`` vs ``Kernel.project``) and the field with its parts
(``VectorField._sample`` vs ``_compiled.evaluate``), for a batch of N = 1e4 points
(us per point) and for one point per call (us per call). Both paths are timed in the
same process, after a warm-up call (the compiled code comes from numba's disk cache, or
is compiled by the warm-up). Medians over repeats.

    python benchmarks/bench_compiled.py [--quick]

Run it on an otherwise idle machine: the batch column uses all of numba's threads.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from curvefield import ArctanGain, VectorField, _compiled
from curvefield.curves import deforming_saddle, figure_eight, letter
from curvefield.projection import project


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def case(name, field, t, X, n_single, repeats, numba):
    curve = field.curve
    kernel = _compiled.kernel_for(curve, t)
    N = X.shape[0]
    one = [X[i:i + 1] for i in range(n_single)]
    # warm-up (compiles on a cold cache) and a check that both paths agree
    ref, got = field._sample(X[:200], t, None), _compiled.evaluate(field, X[:200], t)
    err = float(np.max(np.abs(ref["psi"] - got["psi"])))
    rows = []
    for what, np_fn, c_fn in (
        ("closest point", lambda x: project(curve, x, t), lambda x: kernel.project(x, t)),
        ("field", lambda x: field._sample(x, t, None), lambda x: _compiled.evaluate(field, x, t)),
    ):
        np_batch = median_time(lambda: np_fn(X), repeats) / N
        c_batch = median_time(lambda: c_fn(X), repeats) / N
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            c_serial = median_time(lambda: c_fn(X), repeats) / N
        finally:
            numba.set_num_threads(threads)
        np_single = median_time(lambda: [np_fn(x) for x in one], repeats) / n_single
        c_single = median_time(lambda: [c_fn(x) for x in one], repeats) / n_single
        rows.append((name, what, np_batch * 1e6, c_batch * 1e6, c_serial * 1e6, np_single * 1e6, c_single * 1e6))
    return rows, err


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = ap.parse_args(argv)
    if not _compiled.available():
        print("numba is not available: nothing to compare")
        return 1
    n_batch, n_single, repeats = (1000, 20, 3) if args.quick else (10_000, 200, 5)
    rng = np.random.default_rng(0)
    import numba

    cases = [
        ("letter U (Fig. 4)", VectorField(letter("U"), 1.0, ArctanGain(1.0)), 0.0,
         rng.uniform([-2.0, -2.0], [12.0, 12.0], size=(n_batch, 2))),
        ("saddle (eq. 55)", VectorField(deforming_saddle(), 2.1, ArctanGain(1.8)), 10.0,
         rng.uniform(-10.0, 10.0, size=(n_batch, 3)) + np.array([0.0, 0.0, 5.0])),
        ("figure-eight (eq. 54)", VectorField(figure_eight(), 1.2, ArctanGain(2.0)), 0.0,
         rng.uniform(-10.0, 10.0, size=(n_batch, 3)) + np.array([0.0, 0.0, 5.0])),
    ]
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}, numba {numba.__version__} ({numba.get_num_threads()} threads)")
    print(f"batch of N = {n_batch} (us per point; 'numba 1 thr': numba.set_num_threads(1)), "
          f"and one point per call (us per call)")
    print(f"{'case':22} {'what':14} {'numpy us/pt':>12} {'numba us/pt':>12} {'x':>5} {'numba 1 thr':>12}   "
          f"{'numpy us/call':>13} {'numba us/call':>13} {'x':>5}")
    for name, field, t, X in cases:
        rows, err = case(name, field, t, X, n_single, repeats, numba)
        for r in rows:
            print(f"{r[0]:22} {r[1]:14} {r[2]:12.2f} {r[3]:12.2f} {r[2] / r[3]:5.0f} {r[4]:12.2f}   "
                  f"{r[5]:13.1f} {r[6]:13.1f} {r[5] / r[6]:5.0f}")
        print(f"{'':22} max |psi numpy - psi numba| = {err:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
