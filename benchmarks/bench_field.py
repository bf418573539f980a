"""Microseconds per point of the field for the paper's figure-eight and deforming saddle.

Prints, for N = 1e4 points at once and for one point per call, our time per point and
that of the paper's algorithm written plainly (``paper_baseline.py``, one point at a
time) measured in the same process, with the speed-up. Medians over repeats.

    python benchmarks/bench_field.py [--quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from paper_baseline import paper_field  # noqa: E402

from curvefield import ArctanGain, VectorField  # noqa: E402
from curvefield.curves import deforming_saddle, figure_eight  # noqa: E402


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def case(name, field, r, kf, t, n_batch, n_single, n_base, repeats, rng):
    X = rng.uniform(-10.0, 10.0, size=(n_batch, 3)) + np.array([0.0, 0.0, 5.0])
    field(X[:10], t)  # warm caches
    batch = median_time(lambda: field(X, t), repeats) / n_batch
    single = median_time(lambda: [field(x, t) for x in X[:n_single]], repeats) / n_single
    base = median_time(lambda: [paper_field(r, x, t, field.v_r, kf) for x in X[:n_base]], repeats) / n_base
    # Both compute the same field: check that they agree in direction.
    ours = field(X[:n_base], t)
    theirs = np.array([paper_field(r, x, t, field.v_r, kf) for x in X[:n_base]])
    cos = np.sum(ours * theirs, axis=-1) / (np.linalg.norm(ours, axis=-1) * np.linalg.norm(theirs, axis=-1))
    return dict(case=name, n_batch=n_batch, us_per_point_batch=batch * 1e6, us_per_call_single=single * 1e6,
                us_per_call_paper_baseline=base * 1e6, speedup_batch=base / batch, speedup_single=base / single,
                min_cosine_vs_baseline=float(cos.min()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    ap.add_argument("--json", type=Path, help="also write the results as JSON here")
    args = ap.parse_args(argv)
    n_batch, n_single, n_base, repeats = (1000, 20, 5, 3) if args.quick else (10_000, 200, 50, 5)
    rng = np.random.default_rng(0)

    c8 = figure_eight()
    cs = deforming_saddle()
    rows = [
        case("figure-eight (eq. 54)", VectorField(c8, 1.2, ArctanGain(2.0)), c8.evaluate, 2.0, 0.0,
             n_batch, n_single, n_base, repeats, rng),
        case("deforming saddle (eq. 55)", VectorField(cs, 2.1, ArctanGain(1.8)), cs.evaluate, 1.8, 10.0,
             n_batch, n_single, n_base, repeats, rng),
    ]
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, numpy {np.__version__}")
    head = f"{'case':28} {'N':>6} {'us/pt batch':>12} {'us/call':>9} {'paper us/call':>14} {'x batch':>8} {'x single':>9} {'min cos':>8}"
    print(head)
    for r in rows:
        print(f"{r['case']:28} {r['n_batch']:6d} {r['us_per_point_batch']:12.2f} {r['us_per_call_single']:9.1f} "
              f"{r['us_per_call_paper_baseline']:14.1f} {r['speedup_batch']:8.1f} {r['speedup_single']:9.2f} "
              f"{r['min_cosine_vs_baseline']:8.5f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
