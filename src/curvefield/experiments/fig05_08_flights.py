"""Figs. 5-8: the outdoor flights of Sec. VI-C (figure-eight, deforming saddle), flown in simulation.

The paper flew a DJI Matrice 100 outdoors under GPS. Here the same two tasks are flown by
the quadrotor model of eq. (56) (:func:`curvefield.sim.simulate_quadrotor`, 25 ms steps,
0.5 kg) with white thrust and body-rate noise standing in for wind, GPS and the DJI's
inner loops. The noise levels are *chosen* so that the measured ``Delta_u`` is of the
order the paper measured (0.81 and 1.1 m/s); they are not measured.

The paper's way to measure ``Delta_u`` is used: the largest norm of the commanded minus
the performed velocity, ``|Psi(p, t) - v|`` (``QuadrotorResult.delta_u_measured``), after
the initial transient. The window is stated exactly (:func:`settled_window`): it starts
``SETTLE_TIME = 5 s`` after ``t_c``, the first sample at which the drone is within
``ARRIVAL_DISTANCE = 0.5 m`` of the curve and its velocity error is below ``v_r / 2``;
"max distance after convergence" is the largest ``D`` in the same window.

Helpers used by the other quadrotor experiment (:mod:`.fig09_10_trefoil`) live here too:
:func:`fly`, :func:`settled_window`, :func:`flight_stats`, :func:`tube_mesh`,
:func:`draw_flight_3d`, :func:`plot_distance_history`, :class:`ReportingField`.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np

from .. import analysis
from ..curves import deforming_saddle, figure_eight
from ..errors import AssumptionError
from ..field import VectorField
from ..gains import ArctanGain
from ..sim import QuadrotorParams, simulate_quadrotor
from . import child_seed, new_figure, row, save_figure

__all__ = ["run", "Flight", "EIGHT", "SADDLE", "PAPER", "ARRIVAL_DISTANCE", "SETTLE_TIME", "ReportingField", "fly",
           "settled_window", "flight_stats", "FlightStats", "tube_mesh", "draw_flight_3d", "max_curve_speed",
           "curve_line", "box_limits", "plot_distance_history"]

#: The drone counts as arrived at the curve within this distance, m.
ARRIVAL_DISTANCE = 0.5
#: The transient is over this long after the arrival, s (20 time constants of the k_v = 4 1/s velocity loop).
SETTLE_TIME = 5.0


@dataclass(frozen=True)
class Flight:
    """One flight of Sec. VI-C: the paper's constants and our disturbance levels.

    ``sigma_tau`` (N) and ``sigma_omega`` (rad/s, per axis) are ours, chosen to give a
    ``Delta_u`` of the order of the paper's measurement; the rest is the paper's.
    """

    name: str
    v_r: float
    kf: float
    x0: tuple[float, float, float]
    duration: float
    quick_duration: float
    sigma_tau: float
    sigma_omega: float


EIGHT = Flight("eight", v_r=1.2, kf=2.0, x0=(-8.2, -16.1, 4.7), duration=95.0, quick_duration=25.0,
               sigma_tau=2.0, sigma_omega=1.0)
SADDLE = Flight("saddle", v_r=2.1, kf=1.8, x0=(-4.8, -4.9, 4.3), duration=192.0, quick_duration=15.0,
                sigma_tau=2.8, sigma_omega=1.0)

#: The numbers printed in Sec. VI-C.
PAPER = {
    "eight_delta_u": 0.81, "eight_tube": 0.89, "eight_max_D": 0.45, "eight_v_m": 0.0,
    "saddle_v_m": 0.265, "saddle_delta_u": 1.1, "saddle_tube": 0.74, "saddle_max_D": 0.58,
}


class ReportingField(VectorField):
    """A :class:`~curvefield.field.VectorField` that tells ``report(t)`` each time it is evaluated.

    The quadrotor simulation has no progress hook; the controller evaluates the field
    at every step's time, so the times it asks about show how far the flight is.
    """

    def __init__(self, curve, v_r, gain, *, report=None, **options):
        super().__init__(curve, v_r, gain, **options)
        self._report = report

    def evaluate(self, x, t: float = 0.0, prev=None):
        if self._report is not None:
            self._report(float(t))
        return super().evaluate(x, t, prev)


def fly(curve, v_r: float, kf: float, p0, duration: float, sigma_tau: float, sigma_omega: float, seed: int,
        report=None, params: QuadrotorParams = QuadrotorParams()):  # noqa: B008 (a frozen dataclass)
    """Fly ``curve`` with the quadrotor model; ``report(fraction)`` follows the flight.

    Returns ``(field, result)``: the plain field (for post-processing) and the
    :class:`~curvefield.sim.QuadrotorResult`.
    """
    gain = ArctanGain(kf)
    field = VectorField(curve, v_r, gain)
    hook = None
    if report is not None:
        def hook(t):
            report(min(t / duration, 1.0))
    flown = ReportingField(curve, v_r, gain, report=hook)
    res = simulate_quadrotor(flown, p0, duration, params=params, sigma_tau=sigma_tau, sigma_omega=sigma_omega,
                             seed=seed)
    if res.status != "success":
        raise RuntimeError(f"the {duration:g} s flight ended as {res.status!r}: {res.message}")
    return field, res


def settled_window(result, v_r: float) -> tuple[float, float]:
    """``(t_c, t_start)``: the arrival time and the start of the window after the transient.

    ``t_c`` is the first sample with ``D <= ARRIVAL_DISTANCE`` and ``|Psi - v| <= v_r/2``;
    the window is ``t >= t_c + SETTLE_TIME`` (``t >= t_c`` when the flight is too short for
    that to hold 1 s of samples).
    """
    ok = (result.distance <= ARRIVAL_DISTANCE) & (result.delta_u_measured <= 0.5 * v_r)
    if not ok.any():
        raise RuntimeError(f"the drone never came within {ARRIVAL_DISTANCE} m of the curve with its velocity "
                           "error below v_r/2: no converged window to measure")
    t_c = float(result.t[int(np.argmax(ok))])
    start = t_c + SETTLE_TIME
    if start > float(result.t[-1]) - 1.0:
        start = t_c
    return t_c, start


@dataclass(frozen=True)
class FlightStats:
    """The numbers of one flight, measured as in Sec. VI-C.

    Attributes
    ----------
    t_arrive, window_start : float
        See :func:`settled_window`, s.
    delta_u : float
        ``max |Psi - v|`` for ``t >= window_start``, m/s.
    max_distance : float
        ``max D`` for ``t >= window_start``, m.
    tube : float or None
        ``G^-1(Delta_u / (v_r - v_m))`` (eq. 53), m; None if Assumption 5 fails.
    entered_tube_at : float or None
        First time with ``D < tube``, s.
    exits : int
        Samples with ``D >= tube`` after ``entered_tube_at`` ("once D is below the red line
        it does not go back above", Fig. 6).
    """

    t_arrive: float
    window_start: float
    delta_u: float
    max_distance: float
    tube: float | None
    entered_tube_at: float | None
    exits: int


def flight_stats(result, v_r: float, kf: float, v_m: float) -> FlightStats:
    """Measure ``Delta_u``, the tube of eq. (53) and the distance after convergence."""
    t_c, start = settled_window(result, v_r)
    sel = result.t >= start
    du = float(np.max(result.delta_u_measured[sel]))
    dmax = float(np.max(result.distance[sel]))
    try:
        tube = analysis.ultimate_bound(ArctanGain(kf), v_r, v_m, du)
    except AssumptionError:
        tube = None
    entered, exits = None, 0
    if tube is not None:
        inside = np.flatnonzero(result.distance < tube)
        if inside.size:
            k = int(inside[0])
            entered = float(result.t[k])
            exits = int(np.count_nonzero(result.distance[k:] >= tube))
    return FlightStats(t_c, start, du, dmax, tube, entered, exits)


def max_curve_speed(curve, times, samples: int = 2048) -> float:
    """``max |dr/dt|`` over the curve and ``times``: the curve's speed *without* the projection ``Pi_T``."""
    s0, s1 = curve.s_range
    s = np.linspace(s0, s1, samples, endpoint=False)
    return max(float(np.max(np.linalg.norm(curve.time_derivative(s, float(t)), axis=-1))) for t in times)


# ----------------------------------------------------------------------------------------
# Drawing
# ----------------------------------------------------------------------------------------

def tube_mesh(curve, t: float, radius: float, samples: int = 240, sides: int = 18):
    """The tube ``{x : D(x, t) = radius}`` around a 3-D closed curve, as ``X, Y, Z`` of shape (samples+1, sides+1).

    The cross-section is the circle of ``radius`` in the normal plane, framed by the
    vertical direction projected off the tangent (the x axis where the tangent is vertical).
    """
    s0, s1 = curve.s_range
    s = np.linspace(s0, s1, samples + 1)
    P = curve.evaluate(s, t)
    T = curve.unit_tangent(s, t)
    up = np.array([0.0, 0.0, 1.0])
    N1 = up - T * (T @ up)[:, None]
    weak = np.linalg.norm(N1, axis=-1) < 1e-3
    if weak.any():
        ex = np.array([1.0, 0.0, 0.0])
        N1[weak] = ex - T[weak] * (T[weak] @ ex)[:, None]
    N1 /= np.linalg.norm(N1, axis=-1, keepdims=True)
    N2 = np.cross(T, N1)
    phi = np.linspace(0.0, 2.0 * np.pi, sides + 1)
    ring = np.cos(phi)[None, :, None] * N1[:, None, :] + np.sin(phi)[None, :, None] * N2[:, None, :]
    X = P[:, None, :] + radius * ring
    return X[..., 0], X[..., 1], X[..., 2]


def curve_line(curve, t, samples=800):
    """Points ``(samples + 1, n)`` along the curve at ``t``, from ``s0`` to ``s1`` (closed curves closed)."""
    s0, s1 = curve.s_range
    return curve.evaluate(np.linspace(s0, s1, samples + 1), t)


def draw_flight_3d(curve, t: float, path, tube: float | None, ax=None, *, limits=None, tube_color="tab:blue",
                   marker=True, trail: int | None = None):
    """On 3-D axes: the curve at ``t`` (black), the tube (translucent), the path so far (red); returns the axes.

    Parameters
    ----------
    curve : Curve
        A curve in 3 dimensions.
    t : float
        The time at which the curve and the tube are drawn.
    path : ndarray (k, 3)
        The positions flown up to ``t``.
    tube : float or None
        The tube's radius (none drawn for None).
    ax : 3-D axes, optional
        A new figure's 3-D axes when omitted.
    limits : ((x0, x1), (y0, y1), (z0, z1)), optional
    trail : int, optional
        Draw only the last ``trail`` samples of the path in red and the earlier ones
        faintly (a moving curve leaves its old places behind).
    """
    if ax is None:
        ax = new_figure((6.0, 5.0)).add_subplot(projection="3d")
    if tube is not None and tube > 0.0:
        X, Y, Z = tube_mesh(curve, t, tube)
        ax.plot_surface(X, Y, Z, color=tube_color, alpha=0.16, linewidth=0.0, antialiased=False, shade=True)
    c = curve_line(curve, t)
    ax.plot(c[:, 0], c[:, 1], c[:, 2], color="black", lw=1.4)
    recent = path
    if trail is not None and path.shape[0] > trail:
        old = path[: path.shape[0] - trail + 1]
        recent = path[path.shape[0] - trail:]
        ax.plot(old[:, 0], old[:, 1], old[:, 2], color="tab:red", lw=0.6, alpha=0.22)
    ax.plot(recent[:, 0], recent[:, 1], recent[:, 2], color="tab:red", lw=1.1)
    if marker:
        ax.scatter(*path[0], color="tab:red", s=14, marker="o", depthshade=False)
        ax.scatter(*path[-1], color="darkred", s=24, marker="^", depthshade=False)
    if limits is not None:
        (x0, x1), (y0, y1), (z0, z1) = limits
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_zlim(z0, z1)
        span = max(x1 - x0, y1 - y0)
        ax.set_box_aspect((x1 - x0, y1 - y0, max(z1 - z0, 0.3 * span)))
    ax.set_xlabel("x1 [m]")
    ax.set_ylabel("x2 [m]")
    ax.set_zlabel("x3 [m]")
    return ax


def box_limits(*clouds, pad=0.8):
    """``((x0, x1), (y0, y1), (z0, z1))`` around all the 3-D points of ``clouds``, widened by ``pad``."""
    P = np.concatenate([np.asarray(c).reshape(-1, 3) for c in clouds])
    lo, hi = P.min(axis=0) - pad, P.max(axis=0) + pad
    return tuple((float(a), float(b)) for a, b in zip(lo, hi))


def plot_distance_history(result, bound, stats, label_bound, paper_bound=None, inset=True, ax=None):
    """``D(t)`` of a flight with its ultimate bound (red) and the paper's (dashed); returns the axes.

    ``stats`` (:class:`FlightStats`) marks the end of the transient; ``inset`` adds a zoom
    on the part after the arrival.
    """
    if ax is None:
        ax = new_figure((7.0, 3.8)).add_subplot()
    ax.plot(result.t, result.distance, color="black", lw=1.0, label="D(t)")
    if bound is not None:
        ax.axhline(bound, color="tab:red", lw=1.4, label=label_bound)
    if paper_bound is not None:
        ax.axhline(paper_bound, color="gray", lw=1.0, ls="--", label=f"paper's bound {paper_bound:g} m")
    ax.axvline(stats.window_start, color="gray", lw=0.8, ls=":", label="end of transient")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("D [m]")
    ax.set_xlim(result.t[0], result.t[-1])
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="upper right", fontsize=8)
    if inset and bound is not None:
        sub = ax.inset_axes([0.35, 0.3, 0.45, 0.35])
        sel = result.t >= stats.t_arrive
        sub.plot(result.t[sel], result.distance[sel], color="black", lw=0.8)
        sub.axhline(bound, color="tab:red", lw=1.2)
        if paper_bound is not None:
            sub.axhline(paper_bound, color="gray", lw=1.0, ls="--")
        top = max(bound, paper_bound or 0.0, float(np.max(result.distance[sel])))
        sub.set_ylim(0.0, 1.15 * top)
        sub.set_xlim(result.t[sel][0], result.t[-1])
        sub.tick_params(labelsize=7)
        sub.set_title("after arrival", fontsize=7)
    return ax


# ----------------------------------------------------------------------------------------
# The experiment
# ----------------------------------------------------------------------------------------

def _phase(progress, lo, hi, label):
    if progress is None:
        return None
    return lambda f: progress(lo + (hi - lo) * f, label)


def _require_tube(stats, name):
    if stats.tube is None:
        raise RuntimeError(f"{name}: the measured Delta_u = {stats.delta_u:.3g} m/s breaks Assumption 5 "
                           "(Delta_u < v_r - v_m): eq. (53) gives no tube; lower the disturbance levels")
    return stats


def _feedforward_along(field, result, max_evaluations=2000):
    """``|Psi_T|`` and ``|dr/dt(s*, t)|`` (no ``Pi_T``) along the flight, at most ``max_evaluations`` samples."""
    stride = max(1, math.ceil(result.t.shape[0] / max_evaluations))
    idx = np.arange(0, result.t.shape[0], stride)
    ff = np.empty(idx.shape[0])
    raw = np.empty(idx.shape[0])
    curve = field.curve
    for j, k in enumerate(idx):
        t = float(result.t[k])
        smp = field.evaluate(result.x[k], t)
        ff[j] = float(np.linalg.norm(smp.feedforward))
        raw[j] = float(np.linalg.norm(curve.time_derivative(smp.s, t)))
    return result.t[idx], ff, raw


def run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None) -> dict:
    """Fly both tasks, draw Figs. 5-8, and compare ``Delta_u``, ``v_m``, tubes and distances with the paper."""
    out_dir = pathlib.Path(out_dir)
    files, rows, text = [], [], []
    E, S = EIGHT, SADDLE
    T8 = E.quick_duration if quick else E.duration
    TS = S.quick_duration if quick else S.duration

    # ----- the figure-eight (eq. 54) -----
    eight = figure_eight()
    f8, r8 = fly(eight, E.v_r, E.kf, E.x0, T8, E.sigma_tau, E.sigma_omega, child_seed(seed, "eight"),
                 report=_phase(progress, 0.0, 0.07, f"eight: flying {T8:g} s"))
    st8 = _require_tube(flight_stats(r8, E.v_r, E.kf, v_m=0.0), "eight")
    tube8_paper = analysis.ultimate_bound(ArctanGain(E.kf), E.v_r, 0.0, PAPER["eight_delta_u"])
    centre = np.array([0.0, 0.0, eight.evaluate(0.0)[2]])  # (0, 0, h0): midway between the two strands
    gap = float(f8.evaluate(centre).distance)

    fig = new_figure((7.0, 5.6))
    ax = fig.add_subplot(projection="3d")
    draw_flight_3d(eight, 0.0, r8.x, st8.tube, ax=ax, limits=box_limits(r8.x, curve_line(eight, 0.0)))
    ax.view_init(elev=28, azim=-62)
    fig.suptitle(f"Fig. 5: figure-eight (eq. 54), {T8:g} s; tube radius {st8.tube:.2f} m (eq. 53)", fontsize=9,
                 y=0.95)
    fig.subplots_adjust(left=0.0, right=0.96, bottom=0.02, top=1.0)
    files.append(save_figure(fig, out_dir, "fig05_eight.png"))

    fig = new_figure((7.0, 3.8))
    ax = fig.add_subplot()
    plot_distance_history(r8, st8.tube, st8, f"bound (eq. 53) {st8.tube:.2f} m", paper_bound=PAPER["eight_tube"],
                          ax=ax)
    ax.set_title("Fig. 6: distance to the figure-eight and its ultimate bound", fontsize=9)
    fig.tight_layout()
    files.append(save_figure(fig, out_dir, "fig06_eight_distance.png"))

    # ----- the deforming saddle (eq. 55) -----
    saddle = deforming_saddle()
    fS, rS = fly(saddle, S.v_r, S.kf, S.x0, TS, S.sigma_tau, S.sigma_omega, child_seed(seed, "saddle"),
                 report=_phase(progress, 0.07, 0.93, f"saddle: flying {TS:g} s"))
    if progress is not None:
        progress(0.93, "saddle: |Psi_T| along the flight")
    paper_times = np.linspace(0.0, S.duration, 385)  # the paper's 192 s, every 0.5 s
    t_peak = math.pi / (2.0 * 0.025)  # |sin(omega2 t)| = 1: the fastest deformation (62.8 s)
    paper_times = np.sort(np.append(paper_times, t_peak))
    v_m_eq8 = analysis.local_speed(saddle, paper_times)
    v_m_flight_eq8 = analysis.local_speed(saddle, np.linspace(0.0, TS, max(9, int(2 * TS) + 1)))
    speed_raw = max_curve_speed(saddle, paper_times)
    tff, ff, raw = _feedforward_along(fS, rS, max_evaluations=400 if quick else 1000)
    v_m_flight = float(np.max(ff))
    raw_flight = float(np.max(raw))
    stS = _require_tube(flight_stats(rS, S.v_r, S.kf, v_m=v_m_eq8), "saddle")
    g = ArctanGain(S.kf)
    tubeS_paper = analysis.ultimate_bound(g, S.v_r, PAPER["saddle_v_m"], PAPER["saddle_delta_u"])
    tubeS_paper_du_our_vm = analysis.ultimate_bound(g, S.v_r, v_m_eq8, PAPER["saddle_delta_u"])
    # What would give the printed 0.74 m: Delta_u with the printed v_m, or v_m with the printed Delta_u.
    G074 = float(g.G(PAPER["saddle_tube"]))
    du_for_074 = G074 * (S.v_r - PAPER["saddle_v_m"])
    vm_for_074 = S.v_r - PAPER["saddle_delta_u"] / G074

    if progress is not None:
        progress(0.96, "saddle: drawing Figs. 7-8")
    fig = new_figure((9.0, 7.6))
    snap = [TS * k / 4.0 for k in (1, 2, 3, 4)]
    recent = 6.0  # s of recent path in red: the curve turns by only omega1 * 6 s = 17 degrees meanwhile
    trail = int(round(recent / float(rS.t[1] - rS.t[0])))
    all_curves = np.concatenate([curve_line(saddle, tk, 200) for tk in np.linspace(0.0, TS, 9)])
    lim = box_limits(rS.x, all_curves)
    for i, tk in enumerate(snap):
        ax = fig.add_subplot(2, 2, i + 1, projection="3d")
        k = int(np.searchsorted(rS.t, tk - 1e-9))
        draw_flight_3d(saddle, float(rS.t[k]), rS.x[: k + 1], stS.tube, ax=ax, limits=lim, trail=trail)
        ax.view_init(elev=22, azim=-55)
        ax.set_title(f"t = {rS.t[k]:.0f} s", fontsize=9)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"Fig. 7: the deforming saddle (eq. 55) at four instants; tube radius {stS.tube:.2f} m (eq. 53); "
                 f"red: the last {recent:g} s of the path, faint: before", fontsize=10)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.03, top=0.92, wspace=0.05, hspace=0.1)
    files.append(save_figure(fig, out_dir, "fig07_saddle.png"))

    fig = new_figure((7.0, 6.0))
    ax1 = fig.add_subplot(2, 1, 1)
    plot_distance_history(rS, stS.tube, stS, f"bound (eq. 53) {stS.tube:.2f} m", paper_bound=PAPER["saddle_tube"],
                          ax=ax1)
    ax1.set_title("Fig. 8: distance to the saddle and its ultimate bound (top); |Psi_T| (bottom)", fontsize=9)
    ax2 = fig.add_subplot(2, 1, 2)
    ax2.plot(tff, ff, color="black", lw=1.0, label="|Psi_T|(t) (eq. 21)")
    ax2.axhline(v_m_eq8, color="tab:red", lw=1.3, label=f"v_m = {v_m_eq8:.3f} m/s (eq. 8)")
    ax2.axhline(PAPER["saddle_v_m"], color="gray", lw=1.0, ls="--", label=f"paper's v_m = {PAPER['saddle_v_m']} m/s")
    ax2.axhline(S.v_r, color="tab:blue", lw=1.3, label=f"v_r = {S.v_r} m/s")
    ax2.set_xlim(rS.t[0], rS.t[-1])
    ax2.set_ylim(0.0, 1.12 * S.v_r)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("[m/s]")
    ax2.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    files.append(save_figure(fig, out_dir, "fig08_saddle.png"))

    # ----- numbers -----
    sim8 = (f"simulated flight (model of eq. 56, white noise sigma_tau = {E.sigma_tau} N, sigma_omega = "
            f"{E.sigma_omega} rad/s, chosen to give a Delta_u of the paper's order) vs the outdoor flight (GPS, wind, "
            "the DJI's own loops)")
    simS = sim8.replace(f"sigma_tau = {E.sigma_tau} N", f"sigma_tau = {S.sigma_tau} N")
    window8 = f"t >= {st8.window_start:.1f} s of {T8:g} s"
    windowS = f"t >= {stS.window_start:.1f} s of {TS:g} s"
    rows += [
        row("flights", "eight: Delta_u = max |Psi - v| after the transient", PAPER["eight_delta_u"], st8.delta_u,
            "m/s", f"{sim8}; window {window8}" + ("; quick run: shorter flight, fewer noise draws" if quick else "")),
        row("flights", "eight: v_m (static curve)", PAPER["eight_v_m"], 0.0, "m/s", "agrees (the curve is static)"),
        row("flights", "eight: tube radius, eq. (53), from the paper's printed constants (kf 2, v_r 1.2, Delta_u 0.81)",
            PAPER["eight_tube"], tube8_paper, "m", "agrees: eq. (53) reproduces the printed 0.89 m"),
        row("flights", "eight: tube radius, eq. (53), from our Delta_u", PAPER["eight_tube"], st8.tube, "m",
            "follows our Delta_u (" + f"{st8.delta_u:.3f}" + " vs 0.81 m/s) through eq. (53)"),
        row("flights", "eight: max distance after convergence", PAPER["eight_max_D"], st8.max_distance, "m",
            f"{window8}; smaller than outdoors: the white noise of the model averages out, while an outdoor "
            "flight has slow errors (wind gusts, GPS drift) that the velocity loop does not remove"),
        row("flights", "eight: samples above the bound after first entering the tube", 0, st8.exits, "",
            "agrees: \"once D is below the red line it does not go back above\" (Fig. 6)" if st8.exits == 0 else
            "the measured Delta_u is a sample maximum, not a strict bound"),
        row("flights", "eight: half gap between the strands at (0, 0, 5) (widest tube that does not self-intersect "
            "there)",
            None, gap, "m", f"the paper notes its tube does not self-intersect; both tubes ({tube8_paper:.2f} m paper, "
            f"{st8.tube:.2f} m ours) are narrower than this"),
        row("flights", "saddle: Delta_u = max |Psi - v| after the transient", PAPER["saddle_delta_u"], stS.delta_u,
            "m/s", f"{simS}; window {windowS}" + ("; quick run: shorter flight, fewer noise draws" if quick else "")),
        row("flights", "saddle: v_m = max |Psi_T| along our flight (eq. 21)", PAPER["saddle_v_m"], v_m_flight, "m/s",
            "the paper's 0.265 is the curve's speed without the projection Pi_T (next rows); Pi_T removes the "
            "part of the motion along the curve, most of the rotation about z of this saddle, circular in plan"),
        row("flights", f"saddle: v_m = local speed of eq. (8) over the paper's 0-{S.duration:g} s "
            "(analysis.local_speed)",
            PAPER["saddle_v_m"], v_m_eq8, "m/s", "the stated constants give 0.151 m/s; the printed 0.265 m/s "
            "is max |dr/dt| without Pi_T (next row)"),
        row("flights", f"saddle: max |dr/dt| over the curve, 0-{S.duration:g} s, without Pi_T", PAPER["saddle_v_m"],
            speed_raw, "m/s", "agrees with the printed v_m: an implementation that omits the projection of eq. (21) "
            "measures 0.265 m/s (sqrt((omega1 c1)^2 + (c3 omega2)^2) at t = 62.8 s)"),
        row("flights", "saddle: max |dr/dt(s*, t)| along our flight (feedforward without Pi_T)", PAPER["saddle_v_m"],
            raw_flight, "m/s", "what the paper would have logged as max |Psi_T| without Pi_T on our flight"
            + (f" (quick run: {TS:g} s, before the fastest deformation at 62.8 s)" if quick else "")),
        row("flights", "saddle: tube radius, eq. (53), from the paper's printed constants (kf 1.8, v_r 2.1, v_m 0.265, "
            "Delta_u 1.1)", PAPER["saddle_tube"], tubeS_paper, "m",
            f"the printed 0.74 m is inconsistent with the paper's own constants: eq. (53) gives {tubeS_paper:.3f} m; "
            f"0.74 needs Delta_u = {du_for_074:.3f} m/s (1.1 rounded?) or v_m = {vm_for_074:.3f} m/s"),
        row("flights", "saddle: tube radius, eq. (53), paper's Delta_u 1.1 with v_m of eq. (8)", PAPER["saddle_tube"],
            tubeS_paper_du_our_vm, "m", f"v_m = {v_m_eq8:.3f} m/s (eq. 8) instead of 0.265 gives a narrower tube"),
        row("flights", "saddle: tube radius, eq. (53), from our Delta_u and v_m of eq. (8)", PAPER["saddle_tube"],
            stS.tube, "m", f"our Delta_u = {stS.delta_u:.3f} m/s and v_m = {v_m_eq8:.3f} m/s through eq. (53)"),
        row("flights", "saddle: max distance after convergence", PAPER["saddle_max_D"], stS.max_distance, "m",
            f"{windowS}; smaller than outdoors for the same reason as the eight (white noise vs slow outdoor errors)"),
        row("flights", "saddle: samples above the bound after first entering the tube", 0, stS.exits, "",
            "agrees (Fig. 8)" if stS.exits == 0 else "the measured Delta_u is a sample maximum, not a strict bound"),
    ]
    text += [
        "The outdoor flights are flown by the quadrotor model of eq. (56) (`sim.simulate_quadrotor`, m = 0.5 kg, "
        "25 ms steps, the controller of ref. [6] with k_v = 4, k_w = 8) with white disturbances: "
        f"figure-eight sigma_tau = {E.sigma_tau} N, sigma_omega = {E.sigma_omega} rad/s; saddle sigma_tau = "
        f"{S.sigma_tau} N, sigma_omega = {S.sigma_omega} rad/s. These levels are our choice, tuned so that "
        "Delta_u is of the order the paper measured outdoors (0.81 and 1.1 m/s); the thrust noise dominates "
        "|Psi - v| (the body-rate noise is filtered by the attitude loop). The paper's constants are kept: "
        f"eight v_r = {E.v_r} m/s, kf = {E.kf} 1/m, x(0) = {list(E.x0)}, {T8:g} s; saddle v_r = {S.v_r} m/s, "
        f"kf = {S.kf} 1/m, x(0) = {list(S.x0)}, {TS:g} s" + (" (quick run: shortened flights)." if quick else "."),
        "Delta_u is measured as in the paper, max |Psi(p, t) - v| (commanded minus performed velocity), over the "
        f"window after the initial transient: it starts {SETTLE_TIME:g} s after t_c, the first sample with "
        f"D <= {ARRIVAL_DISTANCE} m and |Psi - v| <= v_r/2 (eight: t_c = {st8.t_arrive:.2f} s, window "
        f"t >= {st8.window_start:.2f} s; saddle: t_c = {stS.t_arrive:.2f} s, window t >= {stS.window_start:.2f} s). "
        "The max distance after convergence is taken over the same window. Delta_u is the maximum of a noisy "
        "signal: it changes by about 10 % from one --seed to another (and the tube of eq. 53 more, since "
        "Delta_u / (v_r - v_m) is near 0.7, where tan is steep), so compare orders of magnitude, not digits.",
        f"v_m of the saddle: eq. (8) over the paper's 0-{S.duration:g} s gives {v_m_eq8:.4f} m/s "
        f"(over our flight's 0-{TS:g} s: {v_m_flight_eq8:.4f} m/s), and the largest |Psi_T| along our flight is "
        f"{v_m_flight:.4f} m/s. The paper printed 0.265 m/s. Without the projection Pi_T of eq. (21) the curve's "
        f"speed max |dr/dt| over the curve and 0-{S.duration:g} s is {speed_raw:.4f} m/s: the printed value is what "
        "an implementation that omits the projection measures: the rotation about z moves the saddle, circular in "
        "plan, mostly along itself, and Pi_T removes that part; what remains is the rotation's component normal "
        "to the tilted tangent and the vertical deformation. Along our flight, |dr/dt(s*, t)| (the feedforward "
        f"without Pi_T) reaches {raw_flight:.4f} m/s.",
        f"The paper's own tube numbers from eq. (53): eight {tube8_paper:.4f} m (printed 0.89: agrees); saddle "
        f"{tubeS_paper:.4f} m from kf = 1.8, v_r = 2.1, v_m = 0.265, Delta_u = 1.1, whereas the paper printed 0.74 m: "
        f"the printed value is inconsistent with its own constants (0.74 needs Delta_u = {du_for_074:.3f} m/s or "
        f"v_m = {vm_for_074:.3f} m/s). With v_m from eq. (8) and the paper's Delta_u the tube is "
        f"{tubeS_paper_du_our_vm:.4f} m.",
    ]
    if progress is not None:
        progress(1.0, "done")
    return {"files": files, "numbers": rows, "text": text}
