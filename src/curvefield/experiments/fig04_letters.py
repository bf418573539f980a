"""Fig. 4: fields around the letters U, F, M, G given as 1000 points each (Sec. VI-B).

Top row: the curve (black), the normalized field's arrows (blue), paths of ``x' = Psi(x)``
(red) and the points with more than one closest point, the set outside ``U`` (green,
:func:`curvefield.plot.plot_singular_set`). Bottom row: the distance ``D(x)``
(:func:`curvefield.plot.plot_distance_map`).

The paper reports 45 us per arrow (MATLAB R2016a, a third-generation Core i7). We time
the field on the arrow grid of each letter: one batched call for the whole grid
(median of :data:`REPEATS` calls after a warm-up, divided by the number of arrows), and,
for comparison with a per-arrow loop, one point per call.
"""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass

import numpy as np

from ..curves import letter
from ..field import VectorField
from ..gains import ArctanGain
from ..plot import grid_2d, integrate_paths, plot_curve, plot_distance_map, plot_field_2d, plot_singular_set
from . import new_figure, row, save_figure

__all__ = ["run", "LETTERS", "POINTS", "PAPER_US_PER_ARROW", "Settings", "FULL", "QUICK", "time_per_arrow"]

LETTERS = ("U", "F", "M", "G")
#: Points per letter (the paper's 1000).
POINTS = 1000
#: The paper's time per arrow, microseconds.
PAPER_US_PER_ARROW = 45.0
REPEATS = 5
LIMITS = (-8.0, 8.0)
V_R, KF = 1.0, 1.0


@dataclass(frozen=True)
class Settings:
    """Grid sizes and path lengths of the figure."""

    arrows: int
    singular_resolution: int
    distance_resolution: int
    path_duration: float
    path_dt: float
    single_calls: int


FULL = Settings(arrows=30, singular_resolution=240, distance_resolution=200, path_duration=25.0, path_dt=0.05,
                single_calls=300)
QUICK = Settings(arrows=18, singular_resolution=90, distance_resolution=70, path_duration=10.0, path_dt=0.1,
                 single_calls=60)

#: Path starts, around the letter (the box is [-5, 5]^2; the view [-8, 8]^2).
STARTS = np.array([[-7.2, -7.2], [7.2, -7.2], [7.2, 7.2], [-7.2, 7.2], [0.4, 7.4], [-0.4, -7.4], [-7.4, 0.5],
                   [7.4, -0.5]])


def time_per_arrow(field: VectorField, points: np.ndarray, repeats: int = REPEATS, single: int = 200):
    """Microseconds per point: ``(batched, one_per_call)``.

    ``batched``: the median over ``repeats`` calls of ``field(points)`` (after one
    warm-up call) divided by the number of points. ``one_per_call``: the mean time of
    ``field(p)`` for the first ``single`` points, one at a time.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, field.curve.dim)
    field(P)  # warm-up: memoized coarse samples, imports
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        field(P)
        times.append(time.perf_counter() - t0)
    batched = float(np.median(times)) / P.shape[0] * 1e6
    k = min(single, P.shape[0])
    t0 = time.perf_counter()
    for p in P[:k]:
        field(p)
    one = (time.perf_counter() - t0) / k * 1e6
    return batched, one


def run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None) -> dict:
    """Draw Fig. 4 and time the field per arrow (no randomness: ``seed`` unused)."""
    out_dir = pathlib.Path(out_dir)
    cfg = QUICK if quick else FULL
    fig = new_figure((13.0, 6.8))
    batched, single, final = {}, {}, {}
    for j, ch in enumerate(LETTERS):
        if progress is not None:
            progress(j / len(LETTERS), f"letter {ch}")
        curve = letter(ch, POINTS)
        field = VectorField(curve, V_R, ArctanGain(KF))
        top = fig.add_subplot(2, len(LETTERS), j + 1)
        bottom = fig.add_subplot(2, len(LETTERS), len(LETTERS) + j + 1)
        plot_singular_set(curve, LIMITS, LIMITS, ax=top, resolution=cfg.singular_resolution, ms=1.0)
        plot_field_2d(field, LIMITS, LIMITS, ax=top, arrows=cfg.arrows, paths=None)
        paths = integrate_paths(field, STARTS, cfg.path_duration, dt=cfg.path_dt)
        for b in range(paths.shape[1]):
            top.plot(paths[:, b, 0], paths[:, b, 1], color="tab:red", lw=1.0)
            top.plot(*paths[0, b], "o", color="tab:red", ms=2.5)
        plot_curve(curve, ax=top, lw=1.6, zorder=4)  # the curve on top of the paths that follow it
        top.set_xlim(*LIMITS)
        top.set_ylim(*LIMITS)
        final[ch] = float(np.max(field.evaluate(paths[-1]).distance))
        cs = plot_distance_map(curve, LIMITS, LIMITS, ax=bottom, resolution=cfg.distance_resolution)
        fig.colorbar(cs, ax=bottom, shrink=0.8)
        for ax in (top, bottom):
            ax.tick_params(labelsize=7)
        top.set_title(f"{ch}: field, paths, singular set", fontsize=9)
        bottom.set_title(f"{ch}: distance D(x)", fontsize=9)
        batched[ch], single[ch] = time_per_arrow(field, grid_2d(LIMITS, LIMITS, cfg.arrows),
                                                 single=cfg.single_calls)
    fig.suptitle(f"Fig. 4: letters as {POINTS} points each; v_r = {V_R:g}, G = (2/pi) atan({KF:g} D)", fontsize=10)
    fig.tight_layout()
    files = [save_figure(fig, out_dir, "fig04_letters.png")]
    arrows = cfg.arrows ** 2
    med_b = float(np.median(list(batched.values())))
    med_s = float(np.median(list(single.values())))
    from .. import _compiled

    engine = "the compiled kernels (numba)" if _compiled.available() else "the NumPy path"
    hw = ("different hardware and software: the paper used MATLAB R2016a on a 3rd-generation Core i7, "
          f"presumably one arrow at a time; ours is {engine} on this machine (see the header), timed while the "
          "other experiments run, so other load on the machine inflates it (rerun --only letters on an idle machine)")
    rows = [
        row("letters", "points per letter", POINTS, POINTS, "", "agrees (the paper's value)"),
        row("letters", f"time per arrow, batched over the {arrows} arrows of a grid (median of 4 letters)",
            PAPER_US_PER_ARROW, med_b, "us",
            f"{hw}; one vectorized call for the whole grid amortizes the interpreter's overhead"),
        row("letters", "time per arrow, one point per call (median of 4 letters)", PAPER_US_PER_ARROW, med_s, "us",
            f"{hw}; a call from Python for a single point is dominated by per-call overhead "
            "(input checks, array set-up), not by the arithmetic"),
    ]
    rows += [row("letters", f"time per arrow, batched, letter {ch}", PAPER_US_PER_ARROW, batched[ch], "us",
                 "as above") for ch in LETTERS]
    rows.append(row("letters", f"largest final distance of the {len(STARTS)} paths per letter after "
                    f"{cfg.path_duration:g} s", 0.0, max(final.values()), "",
                    "Prop. 2: D -> 0; ours after a finite time"))
    text = [
        f"Each letter is `curves.letter(ch)`, a closed outline given as {POINTS} points (joined by a periodic "
        f"spline); field v_r = {V_R:g}, G = (2/pi) atan({KF:g} D). Grids: {cfg.arrows} x {cfg.arrows} arrows, the "
        f"singular set on {cfg.singular_resolution} x {cfg.singular_resolution} points, the distance map on "
        f"{cfg.distance_resolution} x {cfg.distance_resolution}; {len(STARTS)} paths per letter, RK4 with "
        f"dt = {cfg.path_dt:g} for {cfg.path_duration:g} s.",
        "Time per arrow (microseconds): batched " + ", ".join(f"{c} {batched[c]:.1f}" for c in LETTERS)
        + "; one point per call " + ", ".join(f"{c} {single[c]:.0f}" for c in LETTERS)
        + f". The paper: {PAPER_US_PER_ARROW:g} us per arrow (MATLAB R2016a, 3rd-generation Core i7).",
    ]
    if progress is not None:
        progress(1.0, "done")
    return {"files": files, "numbers": rows, "text": text}
