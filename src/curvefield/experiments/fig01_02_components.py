"""Figs. 1-2: a field with its converging paths, and the three components of ``Psi`` at one point.

Fig. 1: a smooth closed blob through a few waypoints
(:meth:`curvefield.SampledCurve.from_waypoints`), the normalized field's arrows, and paths
of ``x' = Psi(x)`` from points inside and outside it; all converge to the curve and
circulate (Prop. 2), and none stops elsewhere (there are no equilibria).

Fig. 2: a moving, rotating ellipse ``r(s, t) = c(t) + R(omega t) [a cos s, b sin s]``, so
that ``Psi_T != 0``. At one point ``x``: (a) the closest point ``x*``, the distance
vector ``D = x - x*``, the tangent ``T*`` and the curve's velocity ``dr/dt`` at ``x*``;
(b) the components ``eta Psi_G`` (eq. 19), ``eta Psi_H`` (eq. 20), ``Psi_T`` (eq. 21) and
their sum ``Psi`` (eq. 22) with ``|Psi| = v_r``. The paper's identities at that point
(Lemma 2, Lemma 5, Lemma 6, ``|Psi| = v_r``) are the numbers of this experiment.
"""

from __future__ import annotations

import pathlib

import numpy as np

from ..curves import ParametricCurve, SampledCurve
from ..field import VectorField
from ..gains import ArctanGain
from ..plot import integrate_paths, plot_curve, plot_field_2d
from . import new_figure, row, save_figure

__all__ = ["run", "blob", "moving_ellipse", "WAYPOINTS"]

#: The waypoints of Fig. 1's curve (a bean-shaped blob, not convex).
WAYPOINTS = ((3.2, 0.2), (2.6, 2.2), (0.9, 2.7), (-0.6, 1.7), (-2.2, 2.9), (-3.6, 1.6), (-3.4, -0.9),
             (-1.6, -1.6), (0.1, -3.0), (2.3, -2.5))


#: The gain of Fig. 1's field, 1/m.
KF_FIG1 = 2.0


def blob() -> SampledCurve:
    """Fig. 1's closed curve: a periodic spline through :data:`WAYPOINTS`."""
    return SampledCurve.from_waypoints(np.array(WAYPOINTS), closed=True)


def moving_ellipse(a: float = 3.0, b: float = 1.8, omega: float = 0.15, velocity=(0.3, 0.2)) -> ParametricCurve:
    """``r(s, t) = t velocity + R(omega t) [a cos s, b sin s]`` with exact derivatives (m, s)."""
    u, w = (float(v) for v in velocity)

    def rot(v, t):
        c, s = np.cos(omega * t), np.sin(omega * t)
        return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)

    def body(s):
        return np.stack([a * np.cos(s), b * np.sin(s)], axis=-1)

    def r(s, t):
        return rot(body(s), t) + np.array([u * t, w * t])

    def dr_ds(s, t):
        return rot(np.stack([-a * np.sin(s), b * np.cos(s)], axis=-1), t)

    def d2r_ds2(s, t):
        return rot(np.stack([-a * np.cos(s), -b * np.sin(s)], axis=-1), t)

    def dr_dt(s, t):
        q = rot(body(s), t)
        return omega * np.stack([-q[..., 1], q[..., 0]], axis=-1) + np.array([u, w])

    return ParametricCurve(r, (0.0, 2.0 * np.pi), closed=True, dr_ds=dr_ds, d2r_ds2=d2r_ds2, dr_dt=dr_dt,
                           static=False)


def _arrow(ax, origin, vec, color, label, lw=2.0, zorder=5):
    ax.annotate("", xy=(origin[0] + vec[0], origin[1] + vec[1]), xytext=(origin[0], origin[1]),
                arrowprops=dict(arrowstyle="-|>", color=color, lw=lw, shrinkA=0, shrinkB=0, mutation_scale=14),
                zorder=zorder)
    ax.plot([], [], color=color, lw=lw, label=label)


def _fig01(out_dir, quick, progress):
    curve = blob()
    field = VectorField(curve, v_r=1.0, gain=ArctanGain(KF_FIG1))
    lim = (-6.0, 6.0)
    starts = np.array([[-5.5, -5.5], [5.5, 5.5], [-5.5, 5.0], [5.5, -5.0], [0.0, 5.6], [0.0, -5.6], [-5.6, 0.3],
                       [5.6, 0.0], [-0.5, 0.3], [1.4, -0.4], [-2.4, 0.6]])
    duration = 12.0 if quick else 25.0
    fig = new_figure((6.0, 6.0))
    ax = fig.add_subplot()
    plot_field_2d(field, lim, lim, ax=ax, arrows=20 if quick else 26)
    paths = integrate_paths(field, starts, duration, dt=0.1 if quick else 0.05)
    for b in range(paths.shape[1]):
        ax.plot(paths[:, b, 0], paths[:, b, 1], color="tab:red", lw=1.3)
        ax.plot(*paths[0, b], "o", color="tab:red", ms=3.5)
    plot_curve(curve, ax=ax, lw=2.0, zorder=4)  # the curve on top of the paths that follow it
    ax.set_xlim(*lim)
    ax.set_ylim(*lim)
    ax.set_title("Fig. 1: paths following the field converge to the curve", fontsize=10)
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    fig.tight_layout()
    name = save_figure(fig, out_dir, "fig01_field.png")
    final = field.evaluate(paths[-1]).distance
    if progress is not None:
        progress(0.6, "Fig. 2")
    return name, float(np.max(final)), duration, len(starts)


def _fig02(out_dir):
    curve = moving_ellipse()
    v_r = 1.0
    field = VectorField(curve, v_r=v_r, gain=ArctanGain(1.0))
    t = 0.0
    x = np.array([1.4, 3.1])
    smp = field.evaluate(x, t)
    xs, D, T = smp.closest_point, smp.distance_vector, smp.tangent
    vel = curve.time_derivative(smp.s, t)
    eta = float(smp.eta)
    pG, pH, pT, psi = eta * smp.convergence, eta * smp.traversal, smp.feedforward, smp.psi

    fig = new_figure((11.0, 5.2))
    axa = fig.add_subplot(1, 2, 1)
    axb = fig.add_subplot(1, 2, 2)
    for ax in (axa, axb):
        plot_curve(curve, t, ax=ax, label="C(t)")
        ax.plot(*x, "ko", ms=5)
        ax.annotate("x", x, textcoords="offset points", xytext=(6, 4))
    plot_curve(curve, t + 2.0, ax=axa, color="gray", ls="--", lw=1.0, label="C(t + 2 s)")
    axa.plot(*xs, "o", color="black", ms=5)
    axa.annotate("x*", xs, textcoords="offset points", xytext=(6, -12))
    _arrow(axa, xs, D, "tab:purple", "D = x - x* (eq. 3)")
    _arrow(axa, xs, T, "tab:blue", "T* (eq. 6)")
    _arrow(axa, xs, 2.0 * vel, "tab:orange", "dr/dt at x* (x 2 s)")
    axa.set_title("(a) closest point, distance vector, tangent, curve velocity", fontsize=9)
    _arrow(axb, x, pG, "tab:green", "eta Psi_G (convergence, eq. 19)")
    _arrow(axb, x, pH, "tab:blue", "eta Psi_H (traversal, eq. 20)")
    _arrow(axb, x, pT, "tab:orange", "Psi_T (feedforward, eq. 21)")
    tip = x + pG + pH
    axb.plot([x[0] + pG[0], tip[0], x[0] + pH[0]], [x[1] + pG[1], tip[1], x[1] + pH[1]], color="gray", lw=0.8,
             ls=":")
    axb.plot([tip[0], tip[0] + pT[0]], [tip[1], tip[1] + pT[1]], color="tab:orange", lw=0.8, ls=":")
    _arrow(axb, x, psi, "tab:red", f"Psi = eta (Psi_G + Psi_H) + Psi_T, |Psi| = {np.linalg.norm(psi):.3f}", lw=2.6)
    axb.set_title(f"(b) the three components at x (v_r = {v_r}, eta = {eta:.3f})", fontsize=9)
    axa.set_xlim(-3.6, 4.6)
    axa.set_ylim(-2.4, 4.6)
    axb.set_xlim(x[0] - 1.6, x[0] + 1.6)
    axb.set_ylim(x[1] - 1.3, x[1] + 1.0)
    for ax, where in ((axa, "upper left"), (axb, "lower left")):
        ax.set_aspect("equal")
        ax.legend(loc=where, fontsize=7)
        ax.set_xlabel("x1")
        ax.set_ylabel("x2")
    fig.suptitle("Fig. 2: the components of Psi for a moving, rotating ellipse (t = 0)", fontsize=10)
    fig.tight_layout()
    name = save_figure(fig, out_dir, "fig02_components.png")
    numbers = {
        "psi_s": float(np.linalg.norm(smp.convergence + smp.traversal)),
        "G_dot_H": float(smp.convergence @ smp.traversal),
        "T_dot_D": float(T @ D),
        "psi": float(np.linalg.norm(psi)),
        "psi_T": float(np.linalg.norm(pT)),
        "T_dot_psi_T": float(T @ pT),
        "eta": eta,
        "D": float(smp.distance),
        "speed": float(np.linalg.norm(vel)),
    }
    return name, numbers, x


def run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None) -> dict:
    """Draw Figs. 1-2 and check the paper's identities at Fig. 2's point (no randomness: ``seed`` unused)."""
    out_dir = pathlib.Path(out_dir)
    f1, worst, duration, npaths = _fig01(out_dir, quick, progress)
    f2, n, x = _fig02(out_dir)
    rows = [
        row("components", f"Fig. 1: largest final distance of the {npaths} paths after {duration:g} s", 0.0, worst,
            "", "Prop. 2: D -> 0 from every start in U; ours after a finite time (RK4, a finite number of steps)"),
        row("components", "Fig. 2: |Psi_G + Psi_H| (Lemma 5)", 1.0, n["psi_s"], "", "agrees (rounding)"),
        row("components", "Fig. 2: Psi_G . Psi_H (Lemma 5's proof)", 0.0, n["G_dot_H"], "", "agrees (rounding)"),
        row("components", "Fig. 2: T* . D (Lemma 2, eq. 11)", 0.0, n["T_dot_D"], "", "agrees (rounding)"),
        row("components", "Fig. 2: T* . Psi_T (Pi_T removes the tangential part, eq. 21)", 0.0, n["T_dot_psi_T"], "",
            "agrees (rounding)"),
        row("components", "Fig. 2: |Psi| = v_r (eq. 24)", 1.0, n["psi"], "m/s", "agrees (rounding)"),
        row("components", "Fig. 2: |Psi_T| at x (moving curve)", None, n["psi_T"], "m/s",
            f"the paper's Fig. 2 prints no number; the curve moves at {n['speed']:.3f} m/s at x*"),
        row("components", "Fig. 2: eta (Lemma 6: v_r - v_m <= eta <= v_r + v_m)", None, n["eta"], "",
            f"within [1 - |Psi_T|, 1 + |Psi_T|] = [{1 - n['psi_T']:.3f}, {1 + n['psi_T']:.3f}]"),
    ]
    text = [
        "Fig. 1: a closed curve through ten waypoints (a periodic spline, `SampledCurve.from_waypoints`), the "
        f"field with v_r = 1 and G = (2/pi) atan({KF_FIG1:g} D), and {npaths} paths of x' = Psi(x) integrated by RK4 "
        "for "
        f"{duration:g} s; the largest final distance is {worst:.2e}.",
        "Fig. 2: the ellipse r(s, t) = (0.3 t, 0.2 t) + R(0.15 t) [3 cos s, 1.8 sin s] moves and rotates, so the "
        f"feedforward term is not zero. At x = {x.tolist()}, t = 0: D = {n['D']:.3f}, eta = {n['eta']:.4f}, "
        f"|Psi_T| = {n['psi_T']:.4f}, |Psi| = {n['psi']:.12f}.",
    ]
    if progress is not None:
        progress(1.0, "done")
    return {"files": [f1, f2], "numbers": rows, "text": text}
