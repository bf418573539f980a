#!/usr/bin/env python
"""The figure of ``docs/open-curves.md``: the field near the two ends of an open segment.

(a) ``|Psi| / v_r`` and the field's directions around ``segment([0, 0], [1, 0])`` with the
default fade zones (the last and first 5 % of ``s``), the ends' normal planes dashed, and
a robot's path from ``(0.1, 0.3)``; (b) the same about the final end. (c) Along that run:
the speed ``|Psi|``, the velocity along the segment and the distance to the endpoint,
all falling to 0 without a sign change. (d) A segment sliding along itself at 0.7 m/s,
the robot starting behind it (``v_r = 1``): ``D(t)`` decreases (Prop. 2 with the
endpoint's whole velocity fed forward).

Usage::

    python scripts/open_curve_ends_figure.py            # writes docs/img/open-curve-ends.png
    python scripts/open_curve_ends_figure.py --out f.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from curvefield import ArctanGain, ParametricCurve, VectorField
from curvefield.curves import segment
from curvefield.sim import simulate_integrator

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "img" / "open-curve-ends.png"
V_R, KF = 1.0, 4.0


def _field_panel(ax, field, run, box, arrows, title):
    (x0, x1), (y0, y1) = box
    xs, ys = np.linspace(x0, x1, 401), np.linspace(y0, y1, 201)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1)
    speed = np.linalg.norm(field(grid), axis=-1) / V_R
    mesh = ax.pcolormesh(xs, ys, speed, shading="auto", cmap="viridis", vmin=0.0, vmax=1.0)
    pad = 0.04 * (x1 - x0)
    qx, qy = np.meshgrid(np.linspace(x0 + pad, x1 - pad, arrows[0]), np.linspace(y0 + pad, y1 - pad, arrows[1]))
    psi = field(np.stack([qx, qy], axis=-1))
    ax.quiver(qx, qy, psi[..., 0], psi[..., 1], color="white", scale=20, width=0.004)
    ax.plot([0, 1], [0, 0], color="black", lw=2.5)
    for x in (0.0, 1.0):
        ax.axvline(x, color="white", ls="--", lw=1)
    for x in (0.05, 0.95):
        ax.axvline(x, color="white", ls=":", lw=0.9)
    ax.plot(run.x[:, 0], run.x[:, 1], color="tab:red", lw=1.5, label="robot from (0.1, 0.3)")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    return mesh


def _run_panel(ax, run):
    speed = np.linalg.norm(run.command, axis=-1)
    to_end = np.linalg.norm(run.x - [1.0, 0.0], axis=-1)
    ax.semilogy(run.t, speed, label="speed |Psi| (m/s)")
    ax.semilogy(run.t, to_end, label="distance to the end (m)")
    ax.semilogy(run.t, np.maximum(run.command[:, 0], 1e-16), ls=":", label="velocity along the segment")
    ax.set_xlabel("t (s)")
    ax.set_ylim(1e-9, 3.0)
    ax.set_title("(c) along the run: the robot comes to rest at the end", fontsize=10)
    ax.legend(fontsize=8)


def _sliding_panel(ax):
    u = 0.7
    curve = ParametricCurve(lambda s, t: np.stack([s + u * t, 0.0 * s], axis=-1), (0.0, 1.0), closed=False,
                            dr_ds=lambda s, t: np.stack([1.0 + 0.0 * s, 0.0 * s], axis=-1),
                            dr_dt=lambda s, t: np.stack([u + 0.0 * s, 0.0 * s], axis=-1))
    run = simulate_integrator(VectorField(curve, 1.0, ArctanGain(2.0)), [-1.0, 0.5], 8.0, dt=0.02)
    ax.plot(run.t, run.distance)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("D (m)")
    ax.set_title("(d) a segment sliding at 0.7 m/s, robot behind it, v_r = 1", fontsize=10)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")  # a file, no window
    import matplotlib.pyplot as plt

    field = VectorField(segment([0.0, 0.0], [1.0, 0.0]), V_R, ArctanGain(KF))
    run = simulate_integrator(field, [0.1, 0.3], 4.0, dt=0.01)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), layout="constrained",
                             gridspec_kw=dict(width_ratios=[1.6, 1.0], height_ratios=[1.0, 1.0]))
    (ax_a, ax_b), (ax_c, ax_d) = axes
    mesh = _field_panel(ax_a, field, run, ((-0.3, 1.3), (-0.4, 0.4)), (21, 11),
                        "(a) |Psi| / v_r about the segment; dotted: the default 5 % zones")
    ax_a.legend(loc="lower left", fontsize=8)
    _field_panel(ax_b, field, run, ((0.85, 1.15), (-0.15, 0.15)), (11, 11), "(b) about the final end")
    fig.colorbar(mesh, ax=[ax_a, ax_b], label="|Psi| / v_r", shrink=0.8)
    _run_panel(ax_c, run)
    _sliding_panel(ax_d)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out} (run: {run.status}, last position {run.x[-1].round(6).tolist()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
