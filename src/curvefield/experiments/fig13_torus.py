"""Fig. 13: the replication of a 2-D curve on the torus (Appendix, eqs. 58-63).

The curve ``r(s) = [2 s + 0.6 sin 2s, pi + 1.9 sin s + 0.8 sin 2s]``, ``0 <= s <= 2 pi``, is
open and bounded in R^2, inside the rectangle ``[0, 4 pi] x [0, 2 pi]``: its endpoints
differ by ``(4 pi, 0)`` and its derivatives agree there, so on the torus with periods
``T_1 = 4 pi``, ``T_2 = 2 pi`` it is closed and differentiable. The field is computed
with those periods (``ParametricCurve(..., periods=(4 pi, 2 pi))``): the distance is to
the nearest replica (eq. 61). The figure shows the curve in one cell (top), its replicas
in a 3 x 3 block of cells with the field's arrows, and paths (unwrapped) that cross
cell boundaries while they follow the replicas (bottom).
"""

from __future__ import annotations

import pathlib

import numpy as np

from ..curves import ParametricCurve
from ..field import VectorField
from ..gains import ArctanGain
from ..plot import grid_2d, integrate_paths
from . import new_figure, row, save_figure

__all__ = ["run", "torus_curve", "PERIODS"]

#: The torus' periods (T_1, T_2).
PERIODS = (4.0 * np.pi, 2.0 * np.pi)


def torus_curve() -> ParametricCurve:
    """The curve of Fig. 13 on the torus of :data:`PERIODS`, with exact derivatives."""
    def r(s, t):
        return np.stack([2.0 * s + 0.6 * np.sin(2.0 * s), np.pi + 1.9 * np.sin(s) + 0.8 * np.sin(2.0 * s)], axis=-1)

    def dr(s, t):
        return np.stack([2.0 + 1.2 * np.cos(2.0 * s), 1.9 * np.cos(s) + 1.6 * np.cos(2.0 * s)], axis=-1)

    def ddr(s, t):
        return np.stack([-2.4 * np.sin(2.0 * s), -1.9 * np.sin(s) - 3.2 * np.sin(2.0 * s)], axis=-1)

    return ParametricCurve(r, (0.0, 2.0 * np.pi), closed=True, dr_ds=dr, d2r_ds2=ddr, periods=PERIODS, static=True)


def _crossings(path, periods):
    cells = np.floor(path / np.asarray(periods)).astype(int)  # (steps, 2)
    return int(np.count_nonzero(np.any(np.diff(cells, axis=0) != 0, axis=-1)))


def run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None) -> dict:
    """Draw Fig. 13 and check the replication (no randomness: ``seed`` unused)."""
    out_dir = pathlib.Path(out_dir)
    T1, T2 = PERIODS
    curve = torus_curve()
    field = VectorField(curve, v_r=1.0, gain=ArctanGain(1.0))
    s = np.linspace(0.0, 2.0 * np.pi, 801)
    P = curve.evaluate(s)
    ends = curve.evaluate(np.array([0.0, 2.0 * np.pi]))
    d_ends = curve.derivative(np.array([0.0, 2.0 * np.pi]))
    offset = ends[1] - ends[0]
    mismatch = float(np.linalg.norm(d_ends[1] - d_ends[0]))

    fig = new_figure((10.0, 8.6))
    gs = fig.add_gridspec(2, 1, height_ratios=(1.0, 1.55))
    top = fig.add_subplot(gs[0])
    top.add_patch(_rect(0.0, 0.0, T1, T2, lw=1.2))
    top.plot(P[:, 0], P[:, 1], color="black", lw=1.8)
    for k, (p, d) in enumerate(zip(ends, d_ends)):
        u = d / np.linalg.norm(d)
        top.annotate("", xy=p + 1.3 * u, xytext=p, arrowprops=dict(arrowstyle="-|>", color="tab:red", lw=1.6))
        top.plot(*p, "o", color="tab:red", ms=5)
        top.annotate("r(0)" if k == 0 else "r(s_end) = r(0) + (4 pi, 0)", p, textcoords="offset points",
                     xytext=(6, -14) if k == 0 else (-125, 14), fontsize=8)
    top.set_xlim(-1.0, T1 + 1.0)
    top.set_ylim(-0.6, T2 + 0.6)
    top.set_aspect("equal")
    top.set_title("the curve in one cell, T_1 = 4 pi by T_2 = 2 pi; equal tangents (red) at the ends", fontsize=9)
    top.set_xlabel("x1")
    top.set_ylabel("x2")

    bottom = fig.add_subplot(gs[1])
    xlim, ylim = (-T1, 2.0 * T1), (-T2, 2.0 * T2)
    for i in (-1, 0, 1):
        for j in (-1, 0, 1):
            bottom.add_patch(_rect(i * T1, j * T2, T1, T2, lw=0.7, ls="--", color="gray"))
            main = i == 0 and j == 0
            bottom.plot(P[:, 0] + i * T1, P[:, 1] + j * T2, color="black", lw=1.8 if main else 1.0,
                        alpha=1.0 if main else 0.7)
    nx, ny = (36, 18) if quick else (54, 27)
    G = grid_2d(xlim, ylim, nx, ny)
    psi = field(G)
    u = psi / np.linalg.norm(psi, axis=-1, keepdims=True)
    bottom.quiver(G[..., 0], G[..., 1], u[..., 0], u[..., 1], color="tab:blue", angles="xy", scale_units="xy",
                  scale=1.0 / (0.75 * (xlim[1] - xlim[0]) / nx), width=0.0018, headwidth=3.5, headlength=4.0,
                  headaxislength=3.5)
    starts = np.array([[2.5, 6.0], [9.0, 0.4], [6.5, 3.0], [-6.0, 8.5]])
    duration = 14.0 if quick else 22.0
    paths = integrate_paths(field, starts, duration, dt=0.1 if quick else 0.05)
    crossings = [_crossings(paths[:, b], PERIODS) for b in range(paths.shape[1])]
    for b in range(paths.shape[1]):
        bottom.plot(paths[:, b, 0], paths[:, b, 1], color="tab:red", lw=1.6)
        bottom.plot(*paths[0, b], "o", color="tab:red", ms=4)
    bottom.set_xlim(*xlim)
    bottom.set_ylim(*ylim)
    bottom.set_aspect("equal")
    bottom.set_title("replicas in 3 x 3 cells, the field with periods (4 pi, 2 pi), paths crossing cell boundaries",
                     fontsize=9)
    bottom.set_xlabel("x1")
    bottom.set_ylabel("x2")
    fig.suptitle("Fig. 13: replication of a curve on the torus (Appendix)", fontsize=10)
    fig.tight_layout()
    files = [save_figure(fig, out_dir, "fig13_torus.png")]

    # The field is the same in every cell: Psi(x + k T) = Psi(x), at the points of U (one closest point;
    # at the others, e.g. the cell corners here, the field is not defined and either branch may be taken).
    base = grid_2d((0.0, T1), (0.0, T2), 24, 12).reshape(-1, 2)
    ref = field.evaluate(base)
    keep = ~ref.ambiguous
    worst = 0.0
    for i in (-1, 1, 2):
        for j in (-1, 1, 3):
            other = field.evaluate(base + np.array([i * T1, j * T2]))
            keep &= ~other.ambiguous
            worst = max(worst, float(np.max(np.abs(other.psi - ref.psi)[keep])))
    final = float(np.max(field.evaluate(paths[-1]).distance))
    rows = [
        row("torus", "r(s_end) - r(0), first coordinate", T1, float(offset[0]), "", "agrees: T_1 = 4 pi"),
        row("torus", "r(s_end) - r(0), second coordinate", 0.0, float(offset[1]), "", "agrees"),
        row("torus", "|r'(s_end) - r'(0)| (derivatives agree at the ends)", 0.0, mismatch, "", "agrees"),
        row("torus", f"max |Psi(x + k T) - Psi(x)| over {int(keep.sum())} grid points of U and 9 shifts (replication, "
            "eq. 61)", 0.0, worst, "m/s", f"agrees (rounding); {int((~keep).sum())} grid points with several closest "
            "points (not in U, e.g. the cell corners) are left out: the field is not defined there"),
        row("torus", f"cell boundaries crossed by the {len(starts)} paths (total)", None, float(sum(crossings)), "",
            "the paper's figure shows the replicas only; our paths follow the curve across cells"),
        row("torus", f"largest final distance of the paths after {duration:g} s", 0.0, final, "",
            "Prop. 2 on the torus: D -> 0; ours after a finite time"),
    ]
    text = [
        "The curve r(s) = [2 s + 0.6 sin 2s, pi + 1.9 sin s + 0.8 sin 2s], 0 <= s <= 2 pi, lies in "
        "[0, 4 pi] x [0, 2 pi]; its endpoints differ by (4 pi, 0) and r' agrees at both ends, so it is closed and "
        "differentiable on the torus. `ParametricCurve(..., periods=(4 pi, 2 pi))` measures distances to the "
        f"nearest replica (eqs. 60-63). {len(starts)} paths (RK4, {duration:g} s, in unwrapped coordinates) cross "
        f"{sum(crossings)} cell boundaries in total; the field repeats from cell to cell to {worst:.1e}.",
    ]
    if progress is not None:
        progress(1.0, "done")
    return {"files": files, "numbers": rows, "text": text}


def _rect(x, y, w, h, lw=1.0, ls="-", color="black"):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, fill=False, lw=lw, ls=ls, edgecolor=color)
