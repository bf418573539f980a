"""The paper's three quadrotor tasks flown in RotorPy, an independent multirotor simulator.

The figure-eight (eq. 54), the deforming saddle (eq. 55) and the curve of eq. (57) are
flown by RotorPy's ``Multirotor`` (:mod:`curvefield.integrations.rotorpy`) with the
Hummingbird's parameters, in four ways each: our controller through the
collective-thrust + body-rate interface, and ``Psi`` fed to RotorPy's velocity
interface, each in calm air and in RotorPy's gusty wind (:class:`~curvefield.integrations.rotorpy.Gusts`,
seeded). Next to them the same task is flown by our model of eq. (56)
(:func:`curvefield.sim.simulate_quadrotor`) with the same vehicle constants and no
disturbance, so that what RotorPy adds (motor lag, the body-rate loop, its
aerodynamics, wind) shows in the numbers.

Per flight, as in Sec. VI-C (:func:`.fig05_08_flights.flight_stats`): ``Delta_u``, the
largest ``|Psi - v|`` after the transient; the tube radius of eq. (53) it gives; and the
largest distance to the curve in the same window.

Without RotorPy the registry reports this experiment "not available": asking this
module for :func:`run` raises the ImportError that names the extra
(``pip install curvefield[rotorpy]``), while the module itself imports without it.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from .. import analysis
from ..curves import Curve, deforming_saddle, figure_eight, trefoil
from ..field import VectorField
from ..gains import ArctanGain
from ..integrations import rotorpy as rp
from ..sim import simulate_quadrotor
from ..sim.result import SimulationResult
from . import child_seed, new_figure, row, save_figure
from .fig05_08_flights import EIGHT, SADDLE, flight_stats
from .fig09_10_trefoil import KF as TREFOIL_KF
from .fig09_10_trefoil import V_R as TREFOIL_V_R
from .report import format_value

# ``run``, ``parts`` and ``run_part`` are served by the module's __getattr__ (at the end), which checks for RotorPy
# first.
__all__ = ["run", "parts", "run_part", "Task", "TASKS", "FLIGHTS",  # noqa: F822
           "RATE_HZ", "CONTROL_HZ", "QUICK_DURATION", "VEHICLE"]

#: RotorPy's step rate, Hz (see :data:`curvefield.integrations.rotorpy.MIN_CTBR_RATE_HZ`).
RATE_HZ = 500.0
#: The controller's rate, Hz: RotorPy holds each command for 5 steps; our model steps at 10 ms.
CONTROL_HZ = 100.0
#: Flight time of the quick form, s (from rest on the curve).
QUICK_DURATION = 3.0
#: The vehicle: RotorPy's Hummingbird (0.5 kg, the mass of Sec. VI-D), body-rate gain 200 1/s.
VEHICLE = rp.Vehicle("hummingbird")
# The log plots show values below this at this floor (a flight that starts on the curve has D = 0).
_FLOOR = 1e-6
# The demonstration of the Hummingbird's own body-rate gain (full form only), s, and its part.
_OWN_GAIN_DURATION = 10.0
_OWN_GAIN = "eight/own gain"
# Seconds of work per flown second (our model; RotorPy through each interface), for the order of the parts.
_WORK_PER_SECOND = {"model": 0.4, "ctbr": 1.4, "velocity": 1.1}


@dataclass(frozen=True)
class Task:
    """A curve and the field's constants flown on it.

    ``x0`` None: start at rest on the curve at ``s = 0`` (the trefoil of Sec. VI-D, and
    every task in the quick form). ``duration`` is the full form's flight time, s.
    """

    name: str
    label: str
    make_curve: Callable[[], Curve]
    v_r: float
    kf: float
    x0: tuple | None
    duration: float


#: The paper's tasks, with the constants of Sec. VI-C (eight, saddle) and ours for eq. (57)
#: (:mod:`.fig09_10_trefoil`). Flights are shorter than the paper's 95 s and 192 s: the
#: transient is over within 20 s, and the saddle's 90 s include its fastest deformation at 62.8 s.
TASKS = (
    Task("eight", "figure-eight (eq. 54)", figure_eight, EIGHT.v_r, EIGHT.kf, EIGHT.x0, 60.0),
    Task("saddle", "deforming saddle (eq. 55)", deforming_saddle, SADDLE.v_r, SADDLE.kf, SADDLE.x0, 90.0),
    Task("trefoil", "curve of eq. (57)", trefoil, TREFOIL_V_R, TREFOIL_KF, None, 40.0),
)

#: The RotorPy flights of each task: (key, interface, wind). The quick form flies the windy ones.
FLIGHTS = (
    ("ctbr", "ctbr", None),
    ("ctbr+wind", "ctbr", "gusts"),
    ("velocity", "velocity", None),
    ("velocity+wind", "velocity", "gusts"),
)
_QUICK_FLIGHTS = ("ctbr+wind", "velocity+wind")
_LABELS = {
    "model": "our model, eq. (56)",
    "ctbr": "RotorPy, thrust + body rates",
    "ctbr+wind": "RotorPy, thrust + body rates, gusts",
    "velocity": "RotorPy, velocity interface",
    "velocity+wind": "RotorPy, velocity interface, gusts",
}
_COLORS = {"model": "black", "ctbr": "tab:blue", "ctbr+wind": "tab:cyan", "velocity": "tab:red",
           "velocity+wind": "tab:orange"}


@dataclass(frozen=True)
class _Outcome:
    task: Task
    key: str
    result: object
    stats: object  # FlightStats, or None when the flight did not converge or did not end as planned
    v_m: float
    note: str


def _v_m(curve, duration: float) -> float:
    """``v_m`` of eq. (8) over the flight (0 for static curves), every 0.5 s and at the saddle's fastest instant."""
    if curve.is_static:
        return 0.0
    times = np.linspace(0.0, duration, max(3, int(2 * duration) + 1))
    peak = math.pi / (2.0 * 0.025)  # |sin(omega2 t)| = 1 for the saddle's omega2
    if peak < duration:
        times = np.sort(np.append(times, peak))
    return analysis.local_speed(curve, times)


def _measure(task, key, result, v_m) -> _Outcome:
    if result.status != "success":
        return _Outcome(task, key, result, None, v_m, f"ended as {result.status!r}: {result.message}")
    try:
        st = flight_stats(result, task.v_r, task.kf, v_m)
    except RuntimeError as exc:  # never converged: there is no window to measure
        return _Outcome(task, key, result, None, v_m, str(exc))
    return _Outcome(task, key, result, st, v_m, "")


def _keys(quick: bool):
    """The RotorPy flights ``(key, interface, wind)`` of each task in this form."""
    return [k for k in FLIGHTS if not quick or k[0] in _QUICK_FLIGHTS]


def _start(task: Task, quick: bool):
    """The field, the flight time, the start and ``v_m`` of a task in this form."""
    curve = task.make_curve()
    field = VectorField(curve, task.v_r, ArctanGain(task.kf))
    duration = QUICK_DURATION if quick else task.duration
    p0 = curve.evaluate(0.0, 0.0) if (quick or task.x0 is None) else np.asarray(task.x0, dtype=float)
    return field, duration, p0, _v_m(curve, duration)


def _parts(quick: bool) -> tuple[tuple[str, float], ...]:
    """Every flight as a part ``(key, cost)``: ``"task/model"``, ``"task/flight"`` (and the own-gain demonstration).

    The cost is the flight time times the seconds of work per flown second measured on a
    shared 2-core machine (RotorPy's step dominates, see benchmarks/README.md).
    """
    out = []
    for task in TASKS:
        duration = QUICK_DURATION if quick else task.duration
        out.append((f"{task.name}/model", _WORK_PER_SECOND["model"] * duration))
        out += [(f"{task.name}/{key}", _WORK_PER_SECOND[iface] * duration) for key, iface, _ in _keys(quick)]
    if not quick:
        out.append((_OWN_GAIN, _WORK_PER_SECOND["ctbr"] * _OWN_GAIN_DURATION))
    return tuple(out)


def _run_part(key: str, quick: bool, seed: int, *, progress=None):
    """One flight of :func:`_parts`: an ``_Outcome``, or ``(result, max D)`` for the own-gain demonstration.

    Depends only on ``(key, quick, seed)``: the same flight in any process.
    """
    valid = [k for k, _ in _parts(quick)]
    if key not in valid:
        raise ValueError(f"unknown part {key!r} of the {'quick' if quick else 'full'} form; valid: {', '.join(valid)}")
    tell = progress if progress is not None else (lambda fraction, note="": None)
    if key == _OWN_GAIN:
        tell(0.0, "eight: the Hummingbird's own body-rate gain")
        out = _own_gain_demo(seed)
        tell(1.0, "done")
        return out
    name, flight = key.split("/", 1)
    task = next(t for t in TASKS if t.name == name)
    field, duration, p0, v_m = _start(task, quick)
    note = f"{task.name}: {_LABELS[flight]}"
    tell(0.0, note)
    res: SimulationResult
    if flight == "model":
        res = simulate_quadrotor(field, p0, duration, params=VEHICLE.quadrotor_params(), dt=1.0 / CONTROL_HZ)
    else:
        _, iface, wind = next(k for k in FLIGHTS if k[0] == flight)
        res = rp.fly(field, p0, duration, interface=iface, rate_hz=RATE_HZ, control_hz=CONTROL_HZ, wind=wind,
                     vehicle=VEHICLE, seed=child_seed(seed, "rotorpy", task.name, flight),
                     progress=lambda f: tell(f, note))
    tell(1.0, note)
    return _measure(task, flight, res, v_m)


def _fmt(v):
    return "n/a" if v is None else format_value(v)


def _table(outcomes) -> str:
    lines = ["| curve | flown by | status | Delta_u [m/s] | tube, eq. (53) [m] | max D after convergence [m] | "
             "D <= tube | window [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for o in outcomes:
        st = o.stats
        if st is None:
            lines.append(f"| {o.task.name} | {_LABELS[o.key]} | {o.result.status} (no converged window) | "
                         "n/a | n/a | n/a | n/a | n/a |")
            continue
        inside = "n/a" if st.tube is None else ("yes" if st.max_distance <= st.tube else "no")
        lines.append(f"| {o.task.name} | {_LABELS[o.key]} | {o.result.status} | {_fmt(st.delta_u)} | {_fmt(st.tube)} | "
                     f"{_fmt(st.max_distance)} | {inside} | {st.window_start:.1f}-{float(o.result.t[-1]):.0f} |")
    return "\n".join(lines)


def _rows(outcomes) -> list[dict]:
    rows = []
    own = {o.task.name: o.stats for o in outcomes if o.key == "model"}
    for o in outcomes:
        if o.key == "model" or o.stats is None:
            continue
        base, st = own[o.task.name], o.stats

        def vs(attribute, unit, base=base):
            if base is None:
                return ""
            return f"; our model (eq. 56, no disturbance): {_fmt(getattr(base, attribute))} {unit}"

        name = f"{o.task.name}, {_LABELS[o.key]}"
        rows.append(row("rotorpy", f"{name}: Delta_u = max |Psi - v| after convergence", None, st.delta_u, "m/s",
                        f"window t >= {st.window_start:.1f} s" + vs("delta_u", "m/s")))
        if st.tube is not None:
            rows.append(row("rotorpy", f"{name}: tube radius, eq. (53)", None, st.tube, "m",
                            f"from this Delta_u, v_r {o.task.v_r} m/s, kf {o.task.kf} 1/m, v_m {o.v_m:.3f} m/s"
                            + vs("tube", "m")))
        inside = st.tube is not None and st.max_distance <= st.tube
        rows.append(row("rotorpy", f"{name}: max distance after convergence", None, st.max_distance, "m",
                        ("inside the tube of eq. (53)" if inside else
                         "no tube (Assumption 5 fails)" if st.tube is None else "beyond the tube of eq. (53)")
                        + vs("max_distance", "m")))
    for o in outcomes:
        if o.key == "model" and o.stats is not None:
            rows.append(row("rotorpy", f"{o.task.name}, our model (eq. 56, RotorPy's vehicle constants, no "
                            "disturbance): Delta_u after convergence", None, o.stats.delta_u, "m/s",
                            "the reference for the RotorPy flights: what the controller leaves on its own model"))
    return rows


def _draw(outcomes, tasks):
    fig = new_figure((13.0, 6.6))
    axes = fig.subplots(2, len(tasks), squeeze=False)
    for j, task in enumerate(tasks):
        top, bottom = axes[0, j], axes[1, j]
        for o in (o for o in outcomes if o.task.name == task.name):
            r = o.result
            lw = 1.4 if o.key == "model" else 0.9
            top.plot(r.t, np.maximum(r.distance, _FLOOR), color=_COLORS[o.key], lw=lw, label=_LABELS[o.key])
            bottom.plot(r.t, np.maximum(r.delta_u_measured, _FLOOR), color=_COLORS[o.key], lw=lw)
        top.set_yscale("log")
        bottom.set_yscale("log")
        top.set_title(f"{task.label}: v_r {task.v_r} m/s, kf {task.kf} 1/m", fontsize=9)
        top.set_ylabel("D [m]")
        bottom.set_ylabel("|Psi - v| [m/s]")
        bottom.set_xlabel("t [s]")
        for ax in (top, bottom):
            ax.tick_params(labelsize=7)
            ax.grid(True, which="major", lw=0.3, alpha=0.5)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"RotorPy's Hummingbird ({RATE_HZ:g} Hz steps, control at {CONTROL_HZ:g} Hz) and our model of "
                 "eq. (56): distance to the curve (top), commanded minus performed velocity (bottom)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return fig


def _own_gain_demo(seed: int):
    """The eight flown from the curve with the Hummingbird's own body-rate gain (1 1/s); (result, max D after 5 s)."""
    task = TASKS[0]
    curve = task.make_curve()
    field = VectorField(curve, task.v_r, ArctanGain(task.kf))
    res = rp.fly(field, curve.evaluate(0.0), _OWN_GAIN_DURATION, interface="ctbr", rate_hz=RATE_HZ,
                 control_hz=CONTROL_HZ, vehicle=rp.Vehicle("hummingbird", body_rate_gain=None),
                 seed=child_seed(seed, "rotorpy", "own gain"))
    late = res.t >= 0.5 * _OWN_GAIN_DURATION
    d = float(np.max(res.distance[late] if late.any() else res.distance))
    return res, d


def _run(out_dir: pathlib.Path, quick: bool, seed: int, *, progress=None, done=None) -> dict:
    """Fly the three tasks in RotorPy and with our model; the table, the rows and ``rotorpy_flights.png``.

    ``done`` holds parts already flown elsewhere (``{key: run_part(key, quick, seed)}``,
    see :func:`_parts`); the others are flown here, in order.
    """
    out_dir = pathlib.Path(out_dir)
    tell_all = progress if progress is not None else (lambda fraction, note="": None)
    parts = _parts(quick)
    flown = dict(done or {})
    unknown = sorted(set(flown) - {k for k, _ in parts})
    if unknown:
        raise ValueError(f"done holds unknown parts {unknown}; valid: {', '.join(k for k, _ in parts)}")
    todo = [(k, c) for k, c in parts if k not in flown]
    total = sum(c for _, c in todo) or 1.0
    at = 0.0
    for key, cost in todo:
        flown[key] = _run_part(key, quick, seed, progress=_within(tell_all, 0.95 * at / total, 0.95 * cost / total))
        at += cost
    outcomes = [flown[k] for k, _ in parts if k != _OWN_GAIN]
    demo = flown.get(_OWN_GAIN)
    tell_all(0.97, "drawing")
    files = [save_figure(_draw(outcomes, TASKS), out_dir, "rotorpy_flights.png")]

    prm = VEHICLE.quadrotor_params()
    max_thrust = cast(float, prm.max_thrust)  # resolved to a float by QuadrotorParams
    rows = [
        row("rotorpy", "vehicle mass (RotorPy's Hummingbird)", 0.5, prm.m, "kg",
            "agrees with the mass of Sec. VI-D; our model and controller use RotorPy's constants"),
        row("rotorpy", "largest collective thrust n k_eta w_max^2", None, max_thrust, "N",
            f"thrust-to-weight {max_thrust / prm.hover_thrust:.1f}; the same limit for our model"),
        row("rotorpy", "linear drag c_d = n k_d w_hover known to the controller", None, prm.drag, "N s/m",
            "RotorPy's horizontal rotor drag at hover; its vertical inflow drag, lift and wind are not modelled"),
        row("rotorpy", "body-rate gain k_w of RotorPy's thrust + body-rate interface (our choice)", None,
            VEHICLE.rate_gain, "1/s", "the Hummingbird's own value is 1 1/s: too slow for the attitude loop (8 1/s)"),
    ]
    rows += _rows(outcomes)
    if demo is not None:
        res, d = demo
        rows.append(row("rotorpy", f"eight, thrust + body rates, the Hummingbird's own k_w = 1 1/s: max D over "
                        f"{0.5 * _OWN_GAIN_DURATION:g}-{_OWN_GAIN_DURATION:g} s (from the curve)", None, d, "m",
                        f"status {res.status}; with k_w = {VEHICLE.rate_gain:g} 1/s the same flight stays within "
                        "centimetres: why the gain is raised"))

    bad = [o for o in outcomes if o.stats is None]
    gusts = rp.Gusts()
    spread = ", ".join(f"{m:g} +- {d:g}" for m, d in zip(gusts.mean, gusts.spread))
    text = [
        f"RotorPy {_rotorpy_version()} (`rotorpy.vehicles.multirotor.Multirotor`, its RK45 integrator, aerodynamics "
        f"on) flies its Hummingbird: m = {prm.m} kg (the mass of Sec. VI-D), thrust 0-{max_thrust:.1f} N "
        f"(thrust-to-weight {max_thrust / prm.hover_thrust:.1f}), motor lag "
        f"{VEHICLE.quad_params()['tau_m'] * 1e3:g} ms, stepped at {RATE_HZ:g} Hz. 'Thrust + body rates': our "
        f"controller (k_v = 4, k_w = 8, |omega| <= {prm.max_body_rate:g} rad/s) at {CONTROL_HZ:g} Hz drives "
        f"RotorPy's 'cmd_ctbr', whose body-rate loop gain we set to {VEHICLE.rate_gain:g} 1/s (the Hummingbird's own "
        "is 1 1/s, a one-second lag in the body rate that the attitude loop cannot drive"
        + ("" if demo is None else f": with it the figure-eight flown from rest on the curve is up to "
           f"{demo[1]:.2f} m away from it {0.5 * _OWN_GAIN_DURATION:g}-{_OWN_GAIN_DURATION:g} s into the flight") +
        "). 'Velocity interface': Psi(p, t) "
        f"sampled at {CONTROL_HZ:g} Hz is RotorPy's 'cmd_v' (its own controller, velocity gain "
        f"{VEHICLE.quad_params()['k_v']:g} 1/s, no feedforward of dPsi/dt, no drag compensation). 'Gusts': RotorPy's "
        f"LadderWind with random levels (seeded), each axis jumping every {_listing(gusts.period)} s among "
        f"{gusts.levels} levels of mean +- spread = ({spread}) m/s (at most {gusts.max_speed:.1f} m/s); calm "
        "otherwise.",
        f"Our model of eq. (56) flies the same field with the same constants (m, g = 9.81, the thrust range, and "
        f"the linear drag c_d = n k_d w_hover = {prm.drag:.3f} N s/m that the controller compensates; RotorPy's "
        "rotor drag is this at hover horizontally, but grows with the rotor speeds, is twice as large vertically "
        "(induced inflow k_z) and comes with translational lift) at 10 ms steps without disturbance. The mapping of "
        "states is direct: RotorPy's quaternion [i, j, k, w] gives our body-to-world R, its body rates are our "
        "omega of eq. (56c), its thrust is in N along the body z axis.",
        "Delta_u is measured as in Sec. VI-C (`fig05_08_flights.flight_stats`): the largest |Psi(p, t) - v| from "
        "5 s after the first sample with D <= 0.5 m and |Psi - v| <= v_r/2 (from that sample when the flight is "
        "too short); the tube is eq. (53) with this Delta_u (v_m of eq. (8) over the flight for the saddle); the "
        "max distance is taken over the same window. Flights start at the paper's initial points (eight, saddle) "
        "or at rest on the curve (eq. 57)"
        + (f"; quick form: {QUICK_DURATION:g} s from rest on the curve, windy flights only, so the windows are "
           "short and the numbers rough." if quick else
           f"; they last {', '.join(f'{t.duration:g} s' for t in TASKS)} (shorter than the paper's 95 and 192 s: "
           "the transient is over within 20 s)."),
        _table(outcomes),
        _verdict(outcomes),
    ]
    if bad:
        text.append("Flights without a converged window: " + "; ".join(
            f"{o.task.name}, {_LABELS[o.key]}: {o.note}" for o in bad) + ".")
    tell_all(1.0, "done")
    return {"files": files, "numbers": rows, "text": text}


def _within(tell, lo: float, span: float):
    """``tell`` for a part's fractions, mapped onto ``[lo, lo + span]`` of the experiment."""
    return lambda fraction, note="": tell(lo + span * fraction, note)


def _listing(values) -> str:
    return ", ".join(f"{v:g}" for v in values)


def _verdict(outcomes) -> str:
    """What the table says about eq. (53) and about the models, in words (computed, not written in advance)."""
    done = [o for o in outcomes if o.stats is not None]
    tubes = [o for o in done if o.stats.tube is not None]
    outside = [o for o in tubes if o.stats.max_distance > o.stats.tube]
    no_tube = [o for o in done if o.stats.tube is None]
    rotorpy = [o for o in tubes if o.key != "model"]
    rotorpy_in = [o for o in rotorpy if o.stats.max_distance <= o.stats.tube]
    text = (f"Eq. (53): in {len(tubes) - len(outside)} of the {len(tubes)} converged flights with a tube "
            f"({len(rotorpy_in)} of the {len(rotorpy)} in RotorPy) the largest distance after convergence stays inside "
            "the tube computed from the flight's own Delta_u")
    if outside:
        text += (" (outside: " + ", ".join(f"{o.task.name}, {_LABELS[o.key]}: {o.stats.max_distance:.4g} m > "
                                           f"{o.stats.tube:.4g} m" for o in outside)
                 + "; the measured Delta_u is a maximum over samples 10 ms apart, not the supremum eq. (53) assumes)")
    if no_tube:
        text += "; no tube where Delta_u >= v_r - v_m (Assumption 5): " + ", ".join(
            f"{o.task.name}, {_LABELS[o.key]}" for o in no_tube)
    text += (". With the same controller, what RotorPy adds to eq. (56) (motor lag, the body-rate loop, its "
             "aerodynamics) and its wind show as Delta_u")
    parts = []
    for task in {o.task.name: o.task for o in done}.values():
        du = {o.key: o.stats.delta_u for o in done if o.task.name == task.name}
        if "model" in du and len(du) > 1:
            words = {"ctbr": "RotorPy calm", "ctbr+wind": "RotorPy in gusts", "velocity": "velocity interface calm",
                     "velocity+wind": "velocity interface in gusts"}
            parts.append(f"{task.name} {_fmt(du['model'])} m/s on our model, " + ", ".join(
                f"{_fmt(du[k])} {w}" for k, w in words.items() if k in du))
    return text + (": " + "; ".join(parts) if parts else "") + "."


def _rotorpy_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rotorpy")
    except PackageNotFoundError:  # a source checkout without metadata: the version is a courtesy
        return "(version unknown)"


def __getattr__(name):
    # The registry imports this module and then asks for ``run`` (or ``parts``): without RotorPy
    # that raises the ImportError naming the extra, and the experiment is "not available".
    served = {"run": _run, "parts": _parts, "run_part": _run_part}
    if name in served:
        rp.require_rotorpy()
        return served[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + ["run", "parts", "run_part"])
