"""Figs. 9-10: the quadrotor model of eq. (56) following the knot-like curve of eq. (57) (Sec. VI-D).

The paper's simulation: m = 0.5 kg, 25 ms steps, ``delta_tau ~ N(0, 1.0 N)`` and
``delta_omega ~ N(0, 0.5 rad/s)`` per axis, the controller of ref. [6]. It prints neither
``v_r`` nor ``kf``; we choose ``v_r = 1 m/s`` and ``kf = 3 1/m`` (:data:`V_R`, :data:`KF`;
the reasons are in the report). The drone starts at rest, level, on the curve at
``s = 0``: the distance first grows while the drone accelerates to the field's velocity
("the distance function increases in the beginning", Sec. VI-D), then converges.
``Delta_u``, the window after the transient and the distance after convergence are
measured as for the outdoor flights (:mod:`.fig05_08_flights`).
"""

from __future__ import annotations

import pathlib

import numpy as np

from ..curves import trefoil
from ..gains import ArctanGain
from ..sim import QuadrotorParams
from . import child_seed, new_figure, row, save_figure
from .fig05_08_flights import box_limits, curve_line, draw_flight_3d, flight_stats, fly, plot_distance_history

__all__ = ["run", "V_R", "KF", "SIGMA_TAU", "SIGMA_OMEGA", "MASS", "DT", "PAPER_BOUND", "strand_separation"]

#: Our choice (the paper prints none): the field's speed, m/s.
V_R = 1.0
#: Our choice (the paper prints none): the gain of G = (2/pi) atan(kf D), 1/m.
KF = 3.0
#: The paper's disturbances and model (Sec. VI-D).
SIGMA_TAU, SIGMA_OMEGA, MASS, DT = 1.0, 0.5, 0.5, 0.025
#: The paper's bound on D after the transient, eq. (53), m.
PAPER_BOUND = 0.096
DURATION, QUICK_DURATION = 60.0, 20.0
K_V = 4.0  # the velocity-loop gain of QuadrotorController's default


def strand_separation(curve, samples: int = 1500, min_gap: float = 1.0) -> float:
    """Smallest distance between points of the curve more than ``min_gap`` apart in ``s`` (m)."""
    s0, s1 = curve.s_range
    s = np.linspace(s0, s1, samples, endpoint=False)
    P = curve.evaluate(s)
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=-1)
    ds = np.abs(s[:, None] - s[None, :])
    ds = np.minimum(ds, (s1 - s0) - ds)
    return float(np.min(d[ds > min_gap]))


def _max_curvature(curve, samples: int = 4000) -> float:
    s0, s1 = curve.s_range
    s = np.linspace(s0, s1, samples, endpoint=False)
    d1, d2 = curve.derivative(s), curve.second_derivative(s)
    return float(np.max(np.linalg.norm(np.cross(d1, d2), axis=-1) / np.linalg.norm(d1, axis=-1) ** 3))


def run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None) -> dict:
    """Fly the curve of eq. (57), draw Figs. 9-10 and compare the distance with the paper's 9.6 cm."""
    out_dir = pathlib.Path(out_dir)
    duration = QUICK_DURATION if quick else DURATION
    curve = trefoil()
    p0 = curve.evaluate(0.0)
    report = None if progress is None else (lambda f: progress(0.9 * f, f"flying {duration:g} s"))
    field, res = fly(curve, V_R, KF, p0, duration, SIGMA_TAU, SIGMA_OMEGA, child_seed(seed, "trefoil"),
                     report=report, params=QuadrotorParams(m=MASS))
    if progress is not None:
        progress(0.9, "drawing Figs. 9-10")
    st = flight_stats(res, V_R, KF, v_m=0.0)
    if st.tube is None:
        raise RuntimeError(f"Delta_u = {st.delta_u:.3g} m/s breaks Assumption 5 for v_r = {V_R}: no tube")
    gain = ArctanGain(KF)
    sep = strand_separation(curve)
    kappa = _max_curvature(curve)
    du_for_paper = V_R * float(gain.G(PAPER_BOUND))  # Delta_u that eq. (53) maps to 9.6 cm at our v_r, kf
    kf_for_paper = float(np.tan(0.5 * np.pi * st.delta_u / V_R) / PAPER_BOUND)  # kf giving 9.6 cm from our Delta_u
    loop_rate = V_R * 2.0 * KF / np.pi  # the field's normal gain at the curve, v_r G'(0), 1/s
    d_peak = float(np.max(res.distance[res.t < st.window_start]))  # the transient's largest distance

    # Fig. 9: four instants.
    fig = new_figure((9.0, 7.6))
    lim = box_limits(res.x, curve_line(curve, 0.0), pad=0.5)
    snaps = [duration * f for f in (0.05, 0.25, 0.5, 1.0)]
    for i, tk in enumerate(snaps):
        ax = fig.add_subplot(2, 2, i + 1, projection="3d")
        k = int(np.searchsorted(res.t, tk - 1e-9))
        draw_flight_3d(curve, 0.0, res.x[: k + 1], st.tube, ax=ax, limits=lim)
        ax.view_init(elev=30, azim=-60)
        ax.set_title(f"t = {res.t[k]:.1f} s", fontsize=9)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"Fig. 9: quadrotor model (eq. 56) on the curve of eq. (57); v_r = {V_R} m/s, kf = {KF} 1/m, "
                 f"tube {st.tube:.2f} m", fontsize=10)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.03, top=0.92, wspace=0.05, hspace=0.1)
    files = [save_figure(fig, out_dir, "fig09_trefoil.png")]

    # Fig. 10: distance (top), controls (bottom).
    fig = new_figure((7.0, 6.2))
    ax1 = fig.add_subplot(2, 1, 1)
    plot_distance_history(res, st.tube, st, f"bound (eq. 53) {st.tube:.3f} m", paper_bound=PAPER_BOUND, inset=False,
                          ax=ax1)
    ax1.set_ylim(0.0, 1.15 * max(st.tube, float(np.max(res.distance))))
    ax1.set_title("Fig. 10: distance to the curve (top); control signals (bottom)", fontsize=9)
    ax2 = fig.add_subplot(2, 1, 2)
    res.plot_controls(ax=ax2)
    ax2.set_xlim(res.t[0], res.t[-1])
    ax2.set_ylabel("tau [N], omega [rad/s]")
    lo = min(-1.0, float(np.min(res.body_rate)))
    ax2.set_ylim(1.1 * lo, 1.3 * float(np.max(res.thrust)))
    ax2.legend(loc="upper right", fontsize=7, ncol=4)
    fig.tight_layout()
    files.append(save_figure(fig, out_dir, "fig10_trefoil.png"))

    window = f"t >= {st.window_start:.1f} s of {duration:g} s"
    rows = [
        row("trefoil", "v_r (our choice)", None, V_R, "m/s",
            f"not printed; chosen so the turns need little acceleration (v_r^2 kappa_max = {V_R**2 * kappa:.2f} m/s^2 "
            "against g) with the drone's thrust-to-weight of 2"),
        row("trefoil", "kf (our choice)", None, KF, "1/m",
            f"not printed; 1/kf = {1 / KF:.2f} m is below half the strands' separation ({sep / 2:.2f} m), and the "
            f"field's normal gain at the curve v_r (2/pi) kf = {loop_rate:.2f} 1/s stays below the velocity loop's "
            f"k_v = {K_V:g} 1/s"),
        row("trefoil", "mass m", MASS, MASS, "kg", "agrees (the paper's value)"),
        row("trefoil", "time step", DT, DT, "s", "agrees (the paper's value)"),
        row("trefoil", "sigma_tau", SIGMA_TAU, SIGMA_TAU, "N", "agrees (the paper's value)"),
        row("trefoil", "sigma_omega (per axis)", SIGMA_OMEGA, SIGMA_OMEGA, "rad/s", "agrees (the paper's value)"),
        row("trefoil", "Delta_u = max |Psi - v| after the transient", None, st.delta_u, "m/s",
            f"not printed; {window}; at our v_r and kf the paper's 9.6 cm corresponds to Delta_u = "
            f"{du_for_paper:.3f} m/s"),
        row("trefoil", "tube radius, eq. (53)", PAPER_BOUND, st.tube, "m",
            f"depends on v_r and kf, which the paper does not print (and on its controller's Delta_u): with our "
            f"Delta_u, 9.6 cm needs kf = {kf_for_paper:.1f} 1/m at v_r = {V_R} m/s"),
        row("trefoil", "max distance after convergence", PAPER_BOUND, st.max_distance, "m",
            f"{window}; the paper says D stays below 9.6 cm; ours stays below our bound "
            f"({st.max_distance:.3f} < {st.tube:.3f} m)"
            + (" and also below 9.6 cm" if st.max_distance < PAPER_BOUND else "")),
        row("trefoil", "samples above the bound after first entering the tube", 0, st.exits, "",
            "agrees (Fig. 10)" if st.exits == 0 else "the measured Delta_u is a sample maximum, not a strict bound"),
        row("trefoil", "peak distance of the initial transient (start at rest on the curve)", None, d_peak, "m",
            "the paper: \"the distance function increases in the beginning\" (no number)"),
    ]
    text = [
        f"The quadrotor model of eq. (56), m = {MASS} kg, {DT * 1000:g} ms steps, delta_tau ~ N(0, {SIGMA_TAU} N) and "
        f"delta_omega ~ N(0, {SIGMA_OMEGA} rad/s) per axis (the paper's values), flies the curve of eq. (57) for "
        f"{duration:g} s from rest, level, on the curve at s = 0."
        + (" (Quick run: shortened flight.)" if quick else ""),
        f"The paper prints neither v_r nor kf. We chose v_r = {V_R} m/s and kf = {KF} 1/m: the curve's largest "
        f"curvature is {kappa:.2f} 1/m, so the turns need v_r^2 kappa = {V_R**2 * kappa:.2f} m/s^2 of lateral "
        f"acceleration; the closest strands are {sep:.2f} m apart, so 1/kf = {1 / KF:.2f} m and the tube "
        f"({st.tube:.3f} m) stay below half that, and the tube does not self-intersect; the field's normal gain at "
        f"the curve, v_r (2/pi) kf = {loop_rate:.2f} 1/s, is below the velocity loop's k_v = {K_V:g} 1/s, so the "
        "cascade (field, then velocity loop, then attitude loop) keeps its time-scale separation.",
        f"Measured: Delta_u = {st.delta_u:.3f} m/s (max |Psi - v| for {window}; arrival t_c = {st.t_arrive:.2f} s), "
        f"tube radius (eq. 53) {st.tube:.3f} m, max distance after convergence {st.max_distance:.3f} m, initial "
        f"transient peak {d_peak:.3f} m. The paper's bound of 9.6 cm cannot be checked without its v_r and kf: at "
        f"ours it corresponds to Delta_u = {du_for_paper:.3f} m/s, and with our Delta_u it would need "
        f"kf = {kf_for_paper:.1f} 1/m, a normal gain of {V_R * 2 * kf_for_paper / np.pi:.1f} 1/s above k_v.",
    ]
    if progress is not None:
        progress(1.0, "done")
    return {"files": files, "numbers": rows, "text": text}
