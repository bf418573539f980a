#!/usr/bin/env python
"""Soak test: a long disturbed run on the deforming saddle and many random field evaluations.

Counts what must never happen -- non-finite outputs, commands whose norm is not v_r
(``| |Psi| - v_r | > 1e-9 v_r``), closest points that are not the global ones (against an
independent brute force on a random subsample), exceptions -- and watches memory (the
resident set from /proc/self/statm and ``getrusage().ru_maxrss``, and with
``--tracemalloc`` the traced Python/numpy allocations) and wall time.

1. **Integration.** The deforming saddle of eq. (55) (Sec. VI-C2), ``v_r = 2.1``,
   ``ArctanGain(1.8)``, from ``x0 = [-4.8, -4.9, 4.3]``, with a bounded random disturbance
   ``|delta_u| < 0.3`` (Prop. 3), integrated by :func:`curvefield.sim.simulate_integrator`
   with RK4, ``dt = 0.01``, in chunks of ``--chunk`` steps, each chunk starting from the
   last state and time of the previous one. Also reports the statuses, the tube radius of
   eq. (32) and the samples outside it after the first entry.
2. **Random evaluations** per curve family of ``tests/test_properties.py`` (closed Fourier
   curves, open arcs, closed sampled curves, open waypoint splines, curves on a torus;
   n = 2..6, static or moving, ParametricCurve or SampledCurve) plus the paper's curves
   (figure-eight, trefoil, letters), at points on, 1e-9 from, 1e6 from and around the
   curve, at times in [-1e3, 1e3].

Usage::

    python scripts/soak.py --quick                       # a tiny run (~20 s)
    python scripts/soak.py --steps 20000 --evals 5000    # a medium run
    python scripts/soak.py --json soak.json              # the full run (1e6 steps, 1e5 evals)

Prints a table, writes ``--json``; the exit status is 1 when anything was counted.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import json
import os
import platform
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from curvefield import ArctanGain, VectorField, analysis
from curvefield.curves import deforming_saddle, figure_eight, letter, trefoil
from curvefield.sim import BoundedRandom, simulate_integrator

ROOT = Path(__file__).resolve().parents[1]
NORM_RTOL = 1e-9
DIST_RTOL = 1e-7
V_R, KF, X0, DT, BOUND = 2.1, 1.8, (-4.8, -4.9, 4.3), 0.01, 0.3
MAX_CHUNKS = 10_000_000  # loop caps (far above any --steps / --evals)
BATCH = 50  # points per field call in the random evaluations
POINTS_PER_CURVE = 200  # a new random curve every this many points


def _load_properties():
    """The curve families and the brute-force reference of tests/test_properties.py."""
    path = ROOT / "tests" / "test_properties.py"
    spec = importlib.util.spec_from_file_location("curvefield_test_properties", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}: the soak reuses its curve families")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up by name
    spec.loader.exec_module(mod)
    return mod


# ------------------------------------------------------------------------------------------
# Memory
# ------------------------------------------------------------------------------------------

class Memory:
    """Samples tracemalloc (Python + numpy allocations) and the resident set size."""

    def __init__(self, trace: bool):
        self.trace = trace
        self.samples = []  # (label, traced current MiB, traced peak MiB, rss MiB, maxrss MiB)
        if trace:
            tracemalloc.start()

    @staticmethod
    def rss_mib() -> float:
        try:
            with open("/proc/self/statm") as fh:
                return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
        except (OSError, ValueError, IndexError):
            return float("nan")

    @staticmethod
    def maxrss_mib() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return r / 1024.0 if sys.platform != "darwin" else r / 2**20  # KiB on Linux, bytes on macOS

    def sample(self, label: str):
        cur, peak = tracemalloc.get_traced_memory() if self.trace else (float("nan"), float("nan"))
        self.samples.append((label, cur / 2**20, peak / 2**20, self.rss_mib(), self.maxrss_mib()))

    def summary(self) -> dict:
        """Start (after the warm-up), end and peak; per phase, the growth over its second half
        (a leak shows as a steady slope there; caches and allocator pools settle early)."""
        def num(v):
            v = float(v)
            return None if not np.isfinite(v) else round(v, 3)

        s = np.array([x[1:] for x in self.samples], dtype=float)
        first = 1 if len(self.samples) > 2 else 0
        out = {
            "rss_start_mib": num(s[first, 2]), "rss_end_mib": num(s[-1, 2]),
            "rss_peak_mib": num(np.max(s[:, 3])),
            "traced_start_mib": num(s[first, 0]), "traced_end_mib": num(s[-1, 0]),
            "traced_peak_mib": num(np.max(s[:, 1])) if self.trace else None,
            "samples": len(self.samples), "phases": {},
        }
        labels = [x[0].rsplit(" ", 2)[0] if (" chunk " in x[0] or " batch " in x[0]) else x[0] for x in self.samples]
        for phase in dict.fromkeys(labels):
            rows = s[[i for i, lab in enumerate(labels) if lab == phase]]
            half = rows[len(rows) // 2:]
            out["phases"][phase] = {
                "samples": int(rows.shape[0]), "rss_start_mib": num(rows[0, 2]), "rss_end_mib": num(rows[-1, 2]),
                "rss_growth_second_half_mib": num(half[-1, 2] - half[0, 2]) if len(half) > 1 else 0.0,
                "traced_growth_second_half_mib": (num(half[-1, 0] - half[0, 0]) if len(half) > 1 else 0.0)
                if self.trace else None,
            }
        step = max(1, len(self.samples) // 200)  # at most ~200 samples in the report
        out["trace"] = [[lab] + [num(v) for v in vals] for lab, *vals in self.samples[::step]]
        out["trace_columns"] = ["label", "traced_mib", "traced_peak_mib", "rss_mib", "maxrss_mib"]
        return out


# ------------------------------------------------------------------------------------------
# 1. The long disturbed run on the deforming saddle
# ------------------------------------------------------------------------------------------

def saddle_reference_case(props):
    """Eq. (55) written out independently of curvefield.curves.library, for the brute force."""
    c1, c2, c3, w1, w2, h0 = 5.0, 5.0, 3.5, 0.05, 0.025, 7.0

    def rot(P, t):
        c, s = np.cos(w1 * t), np.sin(w1 * t)
        return np.stack([c * P[:, 0] - s * P[:, 1], s * P[:, 0] + c * P[:, 1], P[:, 2]], -1)

    def r(s, t):
        s = np.asarray(s, float)
        return rot(np.stack([c1 * np.cos(s), c2 * np.sin(s), h0 + c3 * np.cos(w2 * t) * np.cos(s) ** 2], -1), t)

    def dr(s, t):
        s = np.asarray(s, float)
        return rot(np.stack([-c1 * np.sin(s), c2 * np.cos(s), -c3 * np.cos(w2 * t) * np.sin(2 * s)], -1), t)

    return props.Case("deforming saddle", None, r, dr, (0.0, 2 * np.pi), True, None, 5.0,
                      lambda t: np.array([0.0, 0.0, h0]), V_R, ArctanGain(KF), False)


def soak_integration(steps, chunk, seed, check_every, props, memory, progress):
    field = VectorField(deforming_saddle(), V_R, ArctanGain(KF))
    # v_m over a full period of both motions (2 pi / 0.025 s), computed once, not per chunk.
    v_m = analysis.local_speed(field.curve, np.linspace(0.0, 2 * np.pi / 0.025, 257))
    ref = saddle_reference_case(props)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    seeds = np.random.SeedSequence([seed, 2])
    stats = dict(steps=0, samples=0, non_finite=0, norm_violations=0, checked=0, wrong_closest_points=0,
                 exceptions={}, statuses={}, outside_tube_after_entry=0, max_distance_after_entry=0.0,
                 max_norm_error=0.0, max_distance_error=0.0, v_m=float(v_m), tube_radius=None, first_entry=None)
    x, t = np.array(X0, float), 0.0
    t_start = time.perf_counter()
    for i in range(MAX_CHUNKS):  # capped
        if stats["steps"] >= steps:
            break
        k = min(chunk, steps - stats["steps"])
        try:
            res = simulate_integrator(field, x, k * DT, dt=DT, disturbance=BoundedRandom(BOUND),
                                      seed=seeds.spawn(1)[0], t0=t, v_m=v_m, max_steps=k)
        except Exception as exc:  # anything raised here is a finding: count it and stop
            name = type(exc).__name__
            stats["exceptions"][name] = stats["exceptions"].get(name, 0) + 1
            stats["exception_message"] = str(exc)[:500]
            break
        stats["statuses"][res.status] = stats["statuses"].get(res.status, 0) + 1
        first = 0 if i == 0 else 1  # a chunk's first sample is the previous chunk's last
        arrays = [res.x[first:], res.command[first:], res.distance[first:], res.eta[first:],
                  res.feedforward_norm[first:], res.disturbance[first:]]
        finite = np.all(np.isfinite(arrays[0]), axis=1) & np.all(np.isfinite(arrays[1]), axis=1)
        for a in arrays[2:5]:
            finite &= np.isfinite(a)
        stats["non_finite"] += int(np.count_nonzero(~finite))
        err = np.abs(np.linalg.norm(arrays[1], axis=1) - V_R)
        stats["norm_violations"] += int(np.count_nonzero(~(err <= NORM_RTOL * V_R)))
        stats["max_norm_error"] = max(stats["max_norm_error"], float(np.nanmax(err, initial=0.0)) / V_R)
        stats["samples"] += arrays[0].shape[0]
        stats["steps"] += res.t.shape[0] - 1
        if stats["tube_radius"] is None and res.tube_radius is not None:
            stats["tube_radius"] = float(res.tube_radius)
        tube = stats["tube_radius"]
        D = arrays[2]
        if tube is not None:
            if stats["first_entry"] is None and np.any(D < tube):
                j = int(np.flatnonzero(D < tube)[0])
                stats["first_entry"] = float(res.t[first + j])
                D_after = D[j:]
            elif stats["first_entry"] is not None:
                D_after = D
            else:
                D_after = D[:0]
            stats["outside_tube_after_entry"] += int(np.count_nonzero(D_after >= tube))
            if D_after.size:
                stats["max_distance_after_entry"] = max(stats["max_distance_after_entry"], float(D_after.max()))
        # Brute-force closest points on a random subsample (1 in check_every on average).
        pick = np.flatnonzero(rng.random(D.shape[0]) < 1.0 / check_every)
        for j in pick[:1000]:  # capped
            tj = float(res.t[first + j])
            D_ref, _ = props.reference_distance(ref, arrays[0][j:j + 1], tj)
            e = abs(float(D[j]) - float(D_ref[0]))
            stats["checked"] += 1
            stats["max_distance_error"] = max(stats["max_distance_error"], e / max(float(D_ref[0]), 1e-300))
            if not e <= DIST_RTOL * D_ref[0] + 64 * np.finfo(float).eps * 10.0:
                stats["wrong_closest_points"] += 1
        x, t = res.x[-1].copy(), float(res.t[-1])
        if res.status != "success":
            break  # the run ended early (diverged, infeasible, ...): reported in statuses
        memory.sample(f"integration chunk {i}")
        progress(f"integration {stats['steps']}/{steps} steps, t = {t:.1f} s, D = {float(D[-1]):.3g}")
    stats["wall_time_s"] = time.perf_counter() - t_start
    stats["final_t"] = t
    final = field.evaluate(x, t)
    stats["final_distance"] = float(final.distance)
    stats["per_step_ms"] = 1e3 * stats["wall_time_s"] / max(stats["steps"], 1)
    return stats


# ------------------------------------------------------------------------------------------
# 2. Random evaluations per curve family
# ------------------------------------------------------------------------------------------

def _paper_case(props, rng):
    """One of the paper's curves as a Case (reference through the public evaluate/derivative)."""
    choice = int(rng.integers(0, 4))
    if choice == 0:
        curve, v_r, kf, centre, scale = figure_eight(), 1.2, 2.0, np.array([0.0, 0.0, 5.0]), 6.0
    elif choice == 1:
        curve, v_r, kf, centre, scale = trefoil(), 1.0, 1.0, np.zeros(3), 3.0
    else:
        ch = "UFMG"[int(rng.integers(0, 4))]
        curve, v_r, kf, centre, scale = letter(ch), 1.0, 1.0, np.array([0.0, 5.0]), 5.0
    label = f"paper curve {curve!r}"
    return props.Case(label, curve, lambda s, t: curve.evaluate(s, t), lambda s, t: curve.derivative(s, t),
                      curve.s_range, curve.closed, None, scale, lambda t: centre, v_r, ArctanGain(kf), False)


FAMILIES = {
    "closed Fourier (parametric)": lambda p, r, n, mv: p.star_case(int(r.integers(2**32)), n, mv,
                                                                   bool(r.random() < 0.5)),
    "open Fourier arc (parametric)": lambda p, r, n, mv: p.star_case(int(r.integers(2**32)), n, mv,
                                                                     bool(r.random() < 0.5), open_arc=True),
    "closed sampled": lambda p, r, n, mv: p.sampled_case(int(r.integers(2**32)), n, mv),
    "open waypoint spline": lambda p, r, n, mv: p.waypoint_case(int(r.integers(2**32)), n, mv),
    "torus": lambda p, r, n, mv: p.torus_case(int(r.integers(2**32)), min(n, 4), mv, bool(r.random() < 0.5)),
    "paper curves": lambda p, r, n, mv: _paper_case(p, r),
}


def _points(props, case, t, rng, m):
    """m query points: 20% on the curve, 20% 1e-9 from it, 10% 1e6 away, 50% within a few sizes."""
    n = case.curve.dim
    s0, s1 = case.s_range
    L = s1 - s0
    lo, hi = (s0, s1) if case.closed else (s0 + 0.02 * L, s1 - 0.02 * L)
    kind = rng.choice(4, size=m, p=[0.2, 0.2, 0.1, 0.5])
    P = case.r(rng.uniform(lo, hi, m), t)
    X = np.empty((m, n))
    X[kind == 0] = P[kind == 0]
    X[kind == 1] = P[kind == 1] + 1e-9 * case.scale * props.unit(rng, n, int(np.sum(kind == 1)))
    X[kind == 2] = case.centre(t) + 1e6 * props.unit(rng, n, int(np.sum(kind == 2)))
    X[kind == 3] = case.centre(t) + rng.uniform(-2.5, 2.5, (int(np.sum(kind == 3)), n)) * case.scale
    return X


def soak_family(name, make, evals, seed, check_every, props, memory, progress):
    rng = np.random.default_rng(np.random.SeedSequence([seed, 3, sum(map(ord, name))]))
    stats = dict(evaluations=0, curves=0, non_finite=0, norm_violations=0, checked=0, wrong_closest_points=0,
                 exceptions={}, max_norm_error=0.0, max_distance_error=0.0, examples=[])
    t_start = time.perf_counter()
    case = None
    for i in range(MAX_CHUNKS):  # capped
        if stats["evaluations"] >= evals:
            break
        if case is None or stats["evaluations"] % POINTS_PER_CURVE < BATCH:
            n = int(rng.integers(2, 7))
            moving = bool(rng.random() < 0.5)
            case = make(props, rng, n, moving)
            field = VectorField(case.curve, case.v_r, case.gain, reverse=case.reverse)
            stats["curves"] += 1
        m = min(BATCH, evals - stats["evaluations"])
        t = float(rng.uniform(-1e3, 1e3)) if not case.curve.is_static else 0.0
        X = _points(props, case, t, rng, m)
        stats["evaluations"] += m
        try:
            e = field.evaluate(X, t)
        except Exception as exc:  # never expected for these curves: count, keep an example
            key = type(exc).__name__
            stats["exceptions"][key] = stats["exceptions"].get(key, 0) + 1
            if len(stats["examples"]) < 5:
                stats["examples"].append(f"{case.label} t={t!r}: {key}: {str(exc)[:300]}")
            continue
        ok = np.ones(m, dtype=bool)
        for k in ("psi", "convergence", "traversal", "feedforward", "distance_vector", "closest_point", "tangent"):
            ok &= np.all(np.isfinite(getattr(e, k)), axis=1)
        for k in ("eta", "distance", "s"):
            ok &= np.isfinite(getattr(e, k))
        stats["non_finite"] += int(np.count_nonzero(~ok))
        err = np.abs(np.linalg.norm(e.psi, axis=1) - case.v_r)
        bad = ~(err <= NORM_RTOL * case.v_r)
        stats["norm_violations"] += int(np.count_nonzero(bad))
        stats["max_norm_error"] = max(stats["max_norm_error"], float(np.nanmax(err)) / case.v_r)
        if (bad | ~ok).any() and len(stats["examples"]) < 5:
            j = int(np.flatnonzero(bad | ~ok)[0])
            stats["examples"].append(f"{case.label} t={t!r} x={X[j].tolist()}: "
                                     f"|psi|={float(np.linalg.norm(e.psi[j]))}")
        pick = np.flatnonzero(rng.random(m) < 1.0 / check_every)
        if pick.size:
            D_ref, _ = props.reference_distance(case, X[pick], t)
            mag = np.maximum(np.max(np.abs(X[pick]), axis=1), case.scale)
            derr = np.abs(e.distance[pick] - D_ref)
            wrong = ~(derr <= DIST_RTOL * D_ref + 64 * np.finfo(float).eps * mag)
            stats["checked"] += int(pick.size)
            stats["wrong_closest_points"] += int(np.count_nonzero(wrong))
            stats["max_distance_error"] = max(stats["max_distance_error"],
                                              float(np.max(derr / np.maximum(D_ref, mag * 1e-300))))
            if wrong.any() and len(stats["examples"]) < 5:
                j = int(pick[np.flatnonzero(wrong)[0]])
                stats["examples"].append(f"{case.label} t={t!r} x={X[j].tolist()}: D={float(e.distance[j])}, "
                                         f"brute force {float(D_ref[np.flatnonzero(wrong)[0]])}")
        if i % 20 == 0:
            memory.sample(f"{name} batch {i}")
            progress(f"{name}: {stats['evaluations']}/{evals} evaluations")
    stats["wall_time_s"] = time.perf_counter() - t_start
    stats["per_point_ms"] = 1e3 * stats["wall_time_s"] / max(stats["evaluations"], 1)
    return stats


# ------------------------------------------------------------------------------------------
# Report
# ------------------------------------------------------------------------------------------

def _table(report) -> str:
    rows = [("section", "evaluations", "non-finite", "norm viol.", "wrong x* / checked", "exceptions", "time [s]")]
    it = report["integration"]
    rows.append((f"saddle RK4 ({it['steps']:d} steps)", str(4 * it["steps"]), str(it["non_finite"]),
                 str(it["norm_violations"]), f"{it['wrong_closest_points']} / {it['checked']}",
                 str(sum(it["exceptions"].values())), f"{it['wall_time_s']:.1f}"))
    for name, f in report["families"].items():
        rows.append((name, str(f["evaluations"]), str(f["non_finite"]), str(f["norm_violations"]),
                     f"{f['wrong_closest_points']} / {f['checked']}", str(sum(f["exceptions"].values())),
                     f"{f['wall_time_s']:.1f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    mem = report["memory"]
    lines += ["",
              f"integration: statuses {it['statuses']}, tube radius {it['tube_radius']}, first entry t = "
              f"{it['first_entry']}, samples outside the tube after entry {it['outside_tube_after_entry']} "
              f"(max D after entry {it['max_distance_after_entry']:.4g}), final D {it['final_distance']:.3g}, "
              f"{it['per_step_ms']:.2f} ms per RK4 step, max | |psi|/v_r - 1 | {it['max_norm_error']:.2e}",
              f"memory: RSS start {mem['rss_start_mib']} MiB, end {mem['rss_end_mib']} MiB, peak "
              f"{mem['rss_peak_mib']} MiB" + (f"; traced start {mem['traced_start_mib']} MiB, end "
                                              f"{mem['traced_end_mib']} MiB, peak {mem['traced_peak_mib']} MiB"
                                              if report["settings"]["tracemalloc"] else " (tracemalloc off)"),
              *[f"  {name}: RSS {p['rss_start_mib']} -> {p['rss_end_mib']} MiB over {p['samples']} samples, "
                f"second-half growth {p['rss_growth_second_half_mib']} MiB"
                + (f" (traced {p['traced_growth_second_half_mib']} MiB)" if report["settings"]["tracemalloc"] else "")
                for name, p in mem["phases"].items() if p["samples"] > 1],
              f"wall time {report['wall_time_s']:.1f} s"]
    for name, f in report["families"].items():
        for ex in f["examples"]:
            lines.append(f"  example ({name}): {ex}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="RK4 steps on the deforming saddle")
    ap.add_argument("--evals", type=int, default=100_000, help="random field evaluations per curve family")
    ap.add_argument("--quick", action="store_true", help="a tiny run: 2000 steps and 500 evaluations per family")
    ap.add_argument("--seed", type=int, default=0, help="seed of everything random (default 0)")
    ap.add_argument("--chunk", type=int, default=2000, help="RK4 steps per simulate_integrator call")
    ap.add_argument("--check-every", type=int, default=100,
                    help="brute-force closest-point check on 1 in this many samples (default 100)")
    ap.add_argument("--tracemalloc", action="store_true",
                    help="also trace Python/numpy allocations with tracemalloc (about 3x slower)")
    ap.add_argument("--json", type=Path, help="write the report to this JSON file")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.evals = min(args.steps, 2000), min(args.evals, 500)
    for name in ("steps", "evals", "chunk", "check_every"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.seed < 0:
        ap.error("--seed must be >= 0")

    last = [0.0]

    def progress(msg):
        now = time.perf_counter()
        if not args.quiet and now - last[0] > 5.0:
            print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)
            last[0] = now

    t0 = time.perf_counter()
    props = _load_properties()
    memory = Memory(args.tracemalloc)
    memory.sample("start")
    VectorField(deforming_saddle(), V_R, ArctanGain(KF))(np.array(X0), 0.0)  # warm-up
    memory.sample("warm-up")
    report = {
        "command": " ".join([Path(sys.executable).name, "scripts/soak.py",
                             *(argv if argv is not None else sys.argv[1:])]),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                    "processor": platform.processor() or platform.machine(), "numpy": np.__version__},
        "settings": {"steps": args.steps, "evals_per_family": args.evals, "seed": args.seed, "chunk": args.chunk,
                     "check_every": args.check_every, "dt": DT, "v_r": V_R, "kf": KF, "x0": list(X0),
                     "disturbance_bound": BOUND, "tracemalloc": args.tracemalloc},
    }
    report["integration"] = soak_integration(args.steps, args.chunk, args.seed, args.check_every, props, memory,
                                             progress)
    report["families"] = {}
    for name, make in FAMILIES.items():
        report["families"][name] = soak_family(name, make, args.evals, args.seed, args.check_every, props, memory,
                                               progress)
    memory.sample("end")
    report["memory"] = memory.summary()
    report["wall_time_s"] = time.perf_counter() - t0
    bad = report["integration"]["non_finite"] + report["integration"]["norm_violations"] + \
        report["integration"]["wrong_closest_points"] + sum(report["integration"]["exceptions"].values())
    for f in report["families"].values():
        bad += f["non_finite"] + f["norm_violations"] + f["wrong_closest_points"] + sum(f["exceptions"].values())
    report["findings"] = bad
    print(_table(report))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2, default=float, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
